"""What a split contains: counts and distributions of the target parts, as JSON and PNG."""

from __future__ import annotations

import collections
import math
from pathlib import Path

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.spec import ArticulatedObject

__all__ = ["split_stats", "plot_stats"]


def _target(obj: ArticulatedObject) -> dict:
    p = obj.params
    return p["parts"][p["target"]] if "parts" in p else {}


def split_stats(objs: list[ArticulatedObject]) -> dict:
    """Summary of a list of objects (no compilation).

    Args:
        objs: the objects.

    Returns:
        JSON-serialisable dict: counts by look / joint type / hinge edge / handle kind /
        edit, and per-object arrays (handle height, cabinet height, width, depth, joint
        range, number of fronts) under ``"values"``.
    """
    if not objs:
        raise ValueError("split_stats needs at least one object")
    looks, edges, hkinds, jtypes, edits, fams = (collections.Counter() for _ in range(6))
    vals: dict[str, list[float]] = collections.defaultdict(list)
    for o in objs:
        t = _target(o)
        looks[t.get("look", o.kind)] += 1
        jtypes[o.joint.type.name.lower()] += 1
        edges[str(t.get("motion", {}).get("edge", "slide"))] += 1
        hkinds[o.handle.kind] += 1
        fams[o.family] += 1
        edit = (o.params.get("edit") or {}).get("kind")
        if edit:
            edits[edit] += 1
        c = o.params.get("carcass", {})
        vals["handle_height_m"].append(float(o.handle.pos[2]))
        vals["cabinet_height_m"].append(float(c.get("height", math.nan)))
        vals["cabinet_width_m"].append(float(c.get("width", math.nan)))
        vals["cabinet_depth_m"].append(float(c.get("depth", math.nan)))
        vals["fronts"].append(float(len(o.params.get("parts", []))))
        if o.joint.type == JointType.REVOLUTE:
            vals["hinge_range_deg"].append(math.degrees(o.joint.upper - o.joint.lower))
        else:
            vals["slide_range_m"].append(o.joint.upper - o.joint.lower)
    summary = {
        k: {"min": float(np.min(v)), "median": float(np.median(v)), "max": float(np.max(v))}
        for k, v in vals.items()
        if v
    }
    return {
        "objects": len(objs),
        "families": len(fams),
        "looks": dict(looks),
        "joint_types": dict(jtypes),
        "edges": dict(edges),
        "handle_kinds": dict(hkinds),
        "edits": dict(edits),
        "summary": summary,
        "values": {k: v for k, v in vals.items()},
    }


def plot_stats(stats: dict, path: str | Path, title: str = "") -> Path:
    """Histograms of the per-object values and bar charts of the counts, as one PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    hists = [k for k, v in stats["values"].items() if v]
    bars = [k for k in ("looks", "joint_types", "edges", "handle_kinds", "edits") if stats[k]]
    n = len(hists) + len(bars)
    cols = 4
    rows = math.ceil(n / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 3 * rows), squeeze=False)
    for ax, k in zip(axes.flat, hists, strict=False):
        ax.hist(stats["values"][k], bins=20, color="#4a7ab0")
        ax.set_title(k, fontsize=9)
    for ax, k in zip(list(axes.flat)[len(hists) :], bars, strict=False):
        items = sorted(stats[k].items())
        ax.bar([str(a) for a, _ in items], [b for _, b in items], color="#b0704a")
        ax.set_title(k, fontsize=9)
        ax.tick_params(axis="x", labelrotation=45, labelsize=7)
    for ax in list(axes.flat)[n:]:
        ax.axis("off")
    fig.suptitle(f"{title} ({stats['objects']} objects, {stats['families']} families)")
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
