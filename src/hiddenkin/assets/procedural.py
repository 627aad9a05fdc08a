"""Procedural articulated cabinets: a seed (and a shape family) to an ``ArticulatedObject``.

Generation has two stages. ``sample_params`` draws a JSON-serialisable description of a
cabinet (carcass, a grid of compartments, one front per compartment with its look, its
motion and its handle, and which front is the target). ``build_object`` turns any such
description into MJCF text and exact metadata without compiling anything, so a split of
hundreds of objects builds in well under a second per object. ArticuRiddle edits the
description (a joint or a handle) and rebuilds it.

Object frame: root body at the origin, z up, the closed fronts (the side with the handles)
facing +x, the bottom on z = 0. The carcass spans ``x in [-D/2, D/2]``, ``y in [-W/2, W/2]``,
``z in [0, H]``; fronts overlay the carcass at ``x in [D/2, D/2 + t_front]``. Looking at the
cabinet from the front (from +x), the viewer's left is ``-y``.

Shape families fix the style (layout grid, proportions, handle preferences, palette); the
seed draws one instance of the style. Splits hold out whole families.

Hinges sit on the front face's outer edge (``x = D/2 + t_front``), which lets a panel swing
out by well over 90 degrees without sweeping through its neighbours. Gravity: a part whose
joint gravity would load (a flap on a horizontal hinge, a front sliding up) is
counterbalanced (MuJoCo ``gravcomp=1``, a gas strut), so every part stays put when closed
and opens against its dry friction and damping only, a few newtons at the handle.

Length (about 800 lines): one deterministic pipeline from a seed to an object (parameter
sampling, then the geometry of every family); the splits' seeds depend on its order of
draws, so it is kept in one place.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.mjcf import (
    BodyDesc,
    GeomDesc,
    JointDesc,
    body_aabb,
    to_mjcf_string,
)
from hiddenkin.assets.spec import ArticulatedObject, HandleSpec, JointSpec, PartKind

__all__ = [
    "generate_object",
    "sample_params",
    "build_object",
    "object_name",
    "HANDLE_HEIGHT_RANGE",
    "PARAMS_VERSION",
]

PARAMS_VERSION = 1
HANDLE_HEIGHT_RANGE = (0.25, 1.0)
"""Target handle height above the floor reachable by a Panda standing in front (m)."""

_FAMILY_SALT = 0x5EED_CAB
_SEED_SALT = 0xD00D
_KIND_CODE = {"door": 0, "drawer": 1}
_FACE_KEEP_OUT = 0.03  # handle clearance from a front's border (m)
_MAX_DRAWER_ROW = 0.32  # tallest compartment that holds a single drawer (m)
_BAR_QUAT = {
    "vertical": (1.0, 0.0, 0.0, 0.0),
    "horizontal": (math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0),
}

_PALETTE_CARCASS = [
    (0.93, 0.92, 0.89),
    (0.78, 0.64, 0.45),
    (0.55, 0.38, 0.24),
    (0.35, 0.36, 0.38),
    (0.20, 0.21, 0.23),
    (0.86, 0.80, 0.70),
    (0.62, 0.66, 0.60),
    (0.42, 0.30, 0.22),
]
_PALETTE_FRONT = [
    (0.95, 0.95, 0.93),
    (0.82, 0.70, 0.52),
    (0.60, 0.42, 0.28),
    (0.30, 0.42, 0.55),
    (0.56, 0.62, 0.50),
    (0.75, 0.30, 0.25),
    (0.25, 0.26, 0.28),
    (0.88, 0.84, 0.66),
]
_PALETTE_HANDLE = [
    (0.75, 0.76, 0.78),
    (0.10, 0.10, 0.11),
    (0.72, 0.58, 0.30),
    (0.55, 0.56, 0.58),
    (0.90, 0.90, 0.88),
]


def object_name(kind: str, family: int, seed: int) -> str:
    """Canonical name (and MuJoCo prefix) of a generated object."""
    return f"cab_{kind}_f{family:03d}_s{seed}"


# --------------------------------------------------------------------------- sampling


def _family_style(family: int) -> dict[str, Any]:
    """Style of a shape family: everything that is shared by its instances."""
    r = np.random.default_rng([_FAMILY_SALT, family])
    layout = str(r.choice(["single", "double", "stack", "grid", "mixed", "wide"]))
    return {
        "layout": layout,
        "width": float(r.uniform(0.45, 1.1)),
        "height": float(r.uniform(0.35, 1.15)),
        "depth": float(r.uniform(0.42, 0.6)),
        "carcass_t": float(r.uniform(0.015, 0.025)),
        "front_t": float(r.uniform(0.016, 0.024)),
        "plinth": float(r.choice([0.0, r.uniform(0.04, 0.1)])),
        "handle_pref": str(r.choice(["bar", "bar", "knob", "edge"])),
        "bar_style": str(r.choice(["standard", "standard", "standard", "all_horizontal"])),
        "drawer_handle_place": str(r.choice(["centre", "top"])),
        "p_flap": float(r.uniform(0.0, 0.5)),
        "p_open": float(r.uniform(0.0, 0.2)),
        "carcass_rgba": int(r.integers(len(_PALETTE_CARCASS))),
        "front_rgba": int(r.integers(len(_PALETTE_FRONT))),
        "handle_rgba": int(r.integers(len(_PALETTE_HANDLE))),
        "same_colour": bool(r.random() < 0.4),
        "row_alpha": float(r.uniform(1.5, 6.0)),
        # where side doors carry their handle: near the top edge (base cabinets) or at
        # the middle of the front, capped at a comfortable height
        "door_handle_place": str(r.choice(["top", "top", "middle"])),
    }


def _jitter(r: np.random.Generator, x: float, rel: float, lo: float, hi: float) -> float:
    return float(np.clip(x * (1.0 + r.uniform(-rel, rel)), lo, hi))


def _colour(r: np.random.Generator, base: tuple[float, float, float], amount: float = 0.05):
    c = np.clip(np.asarray(base) + r.uniform(-amount, amount, 3), 0.0, 1.0)
    return [round(float(x), 4) for x in c] + [1.0]


def _front_rect(p: dict, row: int, col: int) -> tuple[float, float, float, float]:
    """Front rectangle ``(y0, y1, z0, z1)`` of compartment ``(row, col)`` (overlay)."""
    c = p["carcass"]
    w, h, t, g = c["width"], c["height"], c["thickness"], p["gap"]
    rows = p["rows"]
    rz0, rz1 = rows[row]["z"]
    cy0, cy1 = rows[row]["cols"][col]
    y0 = -w / 2 if col == 0 else cy0 - t / 2
    y1 = w / 2 if col == len(rows[row]["cols"]) - 1 else cy1 + t / 2
    z0 = c["plinth"] if row == 0 else rz0 - t / 2
    z1 = h if row == len(rows) - 1 else rz1 + t / 2
    return y0 + g / 2, y1 - g / 2, z0 + g / 2, z1 - g / 2


def _handle_height_ok(p: dict, part: dict) -> bool:
    _, _, z0, z1 = _front_rect(p, part["row"], part["col"])
    lo, hi = HANDLE_HEIGHT_RANGE
    return z0 + _FACE_KEEP_OUT + 0.01 <= hi and z1 - _FACE_KEEP_OUT - 0.01 >= lo


def _sample_motion(r: np.random.Generator, p: dict, part: dict, ncols: int) -> dict:
    look = part["look"]
    if look == "drawer":
        depth = p["rows"][part["row"]]["box_depth"]
        return {
            "type": "prismatic",
            "dir": [1.0, 0.0, 0.0],
            "upper": round(float(min(0.6, depth * r.uniform(0.78, 0.9))), 4),
            "damping": round(float(r.uniform(1.0, 3.0)), 3),
            "frictionloss": round(float(r.uniform(0.5, 1.5)), 3),
        }
    if look == "door":
        if ncols == 2:
            edge = "left" if part["col"] == 0 else "right"
            if r.random() < 0.1:
                edge = "right" if edge == "left" else "left"
        elif ncols > 2:
            edge = "left" if part["col"] < ncols / 2 else "right"
        else:
            edge = str(r.choice(["left", "right"]))
        upper = math.radians(r.uniform(100.0, 125.0))
    elif look == "flap":
        _, _, z0, z1 = _front_rect(p, part["row"], part["col"])
        down_ok = z0 >= 0.2 * (z1 - z0) + 0.05
        edge = "bottom" if (down_ok and r.random() < 0.6) else "top"
        upper = math.radians(r.uniform(100.0, 110.0))
    else:
        return {"type": "fixed"}
    return {
        "type": "revolute",
        "edge": edge,
        "upper": math.ceil(float(upper) * 1e4) / 1e4,
        "damping": round(float(r.uniform(0.2, 0.8)), 3),
        "frictionloss": round(float(r.uniform(0.08, 0.25)), 3),
    }


def _sample_handle(r: np.random.Generator, p: dict, part: dict, style: dict) -> dict:
    """Handle of a front: kind, orientation, size and its centre on the front face."""
    look, motion = part["look"], part["motion"]
    y0, y1, z0, z1 = _front_rect(p, part["row"], part["col"])
    fw, fh = y1 - y0, z1 - z0
    # Most cabinets share one handle kind; a few mix kinds (e.g. knobs on small drawers).
    kind = style["object_handle"] if r.random() < 0.9 else str(r.choice(["bar", "knob", "edge"]))
    edge = motion.get("edge")
    if look == "drawer" or look == "flap":
        orient = "horizontal"
    else:
        orient = "horizontal" if style["bar_style"] == "all_horizontal" else "vertical"
    span = fw if orient == "horizontal" else fh
    max_len = max(0.05, min(0.3, 0.7 * span - 2 * _FACE_KEEP_OUT))
    h: dict[str, Any] = {"kind": kind, "orient": orient}
    if kind == "bar":
        h["radius"] = round(float(r.uniform(0.005, 0.0125)), 4)
        h["length"] = round(float(r.uniform(min(0.08, max_len), max_len)), 4)
        h["standoff"] = round(float(r.uniform(0.03, 0.05)), 4)
    elif kind == "knob":
        h["neck_radius"] = round(float(r.uniform(0.005, 0.008)), 4)
        h["neck_length"] = round(float(r.uniform(0.025, 0.035)), 4)
        h["head_radius"] = round(float(r.uniform(0.015, 0.024)), 4)
        h["head_half"] = round(float(r.uniform(0.007, 0.012)), 4)
        h["length"] = 2 * h["head_radius"]
    else:  # edge pull: a flange standing off the face with a lip at its tip
        h["length"] = round(float(r.uniform(min(0.1, max_len), max_len)), 4)
        h["thickness"] = round(float(r.uniform(0.012, 0.02)), 4)
        h["protrusion"] = round(float(r.uniform(0.03, 0.04)), 4)
    half_len = h["length"] / 2
    # Grasp centre on the face: near the free edge for hinged parts, centred on drawers.
    m = _FACE_KEEP_OUT + (h.get("radius", 0.0) if kind == "bar" else 0.0)
    if look == "drawer":
        y = (y0 + y1) / 2
        zpref = (
            z1 - max(0.25 * fh, 0.04) if style["drawer_handle_place"] == "top" else ((z0 + z1) / 2)
        )
        z = zpref
    elif edge in ("left", "right"):
        free = y1 if edge == "left" else y0
        inset = m + (h["length"] / 2 if orient == "horizontal" else 0.02)
        y = free - inset if edge == "left" else free + inset
        if style["door_handle_place"] == "top":
            z = min(
                z1 - max(0.15 * fh, 0.06) - (h["length"] / 2 if orient == "vertical" else 0.0), 0.95
            )
        else:
            z = min((z0 + z1) / 2, 0.95)
    else:  # flaps: handle near the free (opposite) edge, centred left-right
        y = (y0 + y1) / 2
        inset = m + 0.02 + (h["length"] / 2 if orient == "vertical" else 0.0)
        z = z1 - inset if edge == "bottom" else z0 + inset
    y_half = half_len if orient == "horizontal" else 0.02
    z_half = half_len if orient == "vertical" else 0.02
    y = float(np.clip(y, y0 + y_half + _FACE_KEEP_OUT, y1 - y_half - _FACE_KEEP_OUT))
    z = float(np.clip(z, z0 + z_half + _FACE_KEEP_OUT, z1 - z_half - _FACE_KEEP_OUT))
    h["y"], h["z"] = round(y, 4), round(z, 4)
    return h


def _clip_handle_height(p: dict, part: dict) -> None:
    """Move the target handle into the reachable height band (within its front)."""
    h = part["handle"]
    _, _, z0, z1 = _front_rect(p, part["row"], part["col"])
    z_half = h["length"] / 2 if h["orient"] == "vertical" else 0.02
    lo = max(HANDLE_HEIGHT_RANGE[0], z0 + z_half + _FACE_KEEP_OUT)
    hi = min(HANDLE_HEIGHT_RANGE[1], z1 - z_half - _FACE_KEEP_OUT)
    if lo > hi:  # a long vertical bar on a short band: shorten it
        h["length"] = round(max(0.04, h["length"] - 2 * (lo - hi) - 0.01), 4)
        z_half = h["length"] / 2 if h["orient"] == "vertical" else 0.02
        lo = max(HANDLE_HEIGHT_RANGE[0], z0 + z_half + _FACE_KEEP_OUT)
        hi = min(HANDLE_HEIGHT_RANGE[1], z1 - z_half - _FACE_KEEP_OUT)
    h["z"] = round(float(np.clip(h["z"], lo, max(lo, hi))), 4)


def sample_params(seed: int, kind: PartKind, family: int | None = None) -> dict:
    """Draw the description of one cabinet whose target part looks like ``kind``.

    Args:
        seed: instance seed (non-negative).
        kind: ``"door"`` (side-hinged doors and flaps) or ``"drawer"``.
        family: shape family; derived from the seed when None.

    Returns:
        A JSON-serialisable dict accepted by ``build_object``.
    """
    if kind not in _KIND_CODE:
        raise ValueError(f"kind must be 'door' or 'drawer', got {kind!r}")
    if int(seed) < 0:
        raise ValueError(f"seed must be non-negative, got {seed}")
    seed = int(seed)
    if family is None:
        family = int(np.random.default_rng([_SEED_SALT, seed]).integers(0, 1000))
    family = int(family)
    if family < 0:
        raise ValueError(f"family must be non-negative, got {family}")
    style = _family_style(family)
    r = np.random.default_rng([_SEED_SALT, family, seed, _KIND_CODE[kind]])
    style["object_handle"] = (
        style["handle_pref"] if r.random() < 0.75 else str(r.choice(["bar", "knob", "edge"]))
    )

    tc = _jitter(r, style["carcass_t"], 0.1, 0.012, 0.03)
    width = _jitter(r, style["width"], 0.12, 0.4, 1.2)
    height = _jitter(r, style["height"], 0.12, 0.3, 1.2)
    depth = _jitter(r, style["depth"], 0.08, 0.4, 0.65)
    plinth = style["plinth"] if height > 0.45 else 0.0
    p: dict[str, Any] = {
        "version": PARAMS_VERSION,
        "name": object_name(kind, family, seed),
        "seed": seed,
        "kind": kind,
        "family": family,
        "carcass": {
            "width": round(width, 4),
            "depth": round(depth, 4),
            "height": round(height, 4),
            "thickness": round(tc, 4),
            "plinth": round(plinth, 4),
            "rgba": _colour(r, _PALETTE_CARCASS[style["carcass_rgba"]]),
        },
        "front_thickness": round(_jitter(r, style["front_t"], 0.1, 0.015, 0.026), 4),
        "gap": round(float(r.uniform(0.002, 0.004)), 4),
        "edit": None,
    }

    # Rows (bottom to top) of compartments, separated by dividers of thickness tc.
    inner_h = height - plinth - 2 * tc
    max_rows = max(1, int((inner_h + tc) // (0.12 + tc)))
    layout = style["layout"]
    nrows = {"single": 1, "double": 1, "wide": 1}.get(layout, int(r.integers(2, 5)))
    nrows = min(nrows, max_rows)
    heights = r.dirichlet(np.full(nrows, style["row_alpha"])) * (inner_h - (nrows - 1) * tc)
    if layout == "mixed" and nrows > 1:  # one tall bottom compartment under short ones
        heights = np.full(nrows, (inner_h - (nrows - 1) * tc) * 0.4 / max(nrows - 1, 1))
        heights[0] = inner_h - (nrows - 1) * tc - heights[1:].sum()
    heights = np.maximum(heights, 0.1)
    heights *= (inner_h - (nrows - 1) * tc) / heights.sum()
    inner_w = width - 2 * tc
    rows = []
    z = plinth + tc
    for i in range(nrows):
        if layout == "double" or (layout == "grid" and inner_w > 0.5):
            ncols = 2
        elif layout == "wide" and inner_w > 0.75:
            ncols = 3
        else:
            ncols = 1
        cw = (inner_w - (ncols - 1) * tc) / ncols
        cols = [
            [round(-inner_w / 2 + j * (cw + tc), 4), round(-inner_w / 2 + j * (cw + tc) + cw, 4)]
            for j in range(ncols)
        ]
        rows.append(
            {
                "z": [round(z, 4), round(z + float(heights[i]), 4)],
                "cols": cols,
                "box_depth": round(depth - tc - 0.03, 4),
            }
        )
        z += float(heights[i]) + tc
    p["rows"] = rows

    # Look of each row: drawers in short rows, doors in tall rows, some flaps and shelves.
    looks = []
    for row in rows:
        rh = row["z"][1] - row["z"][0]
        cw = row["cols"][0][1] - row["cols"][0][0]
        u = r.random()
        if rh < 0.3 and u < 0.7:
            look = "drawer"
        elif cw > 1.2 * rh and r.random() < style["p_flap"]:
            look = "flap"
        elif r.random() < style["p_open"] and nrows > 1:
            look = "open"
        else:
            look = "door" if rh >= 0.2 else "drawer"
        looks.append(look)

    def make_parts() -> list[dict]:
        parts = []
        for i, row in enumerate(rows):
            ncols = len(row["cols"])
            for j in range(ncols):
                part = {"row": i, "col": j, "look": looks[i]}
                part["motion"] = _sample_motion(r, p, part, ncols)
                part["rgba"] = (
                    p["carcass"]["rgba"]
                    if style["same_colour"]
                    else _colour(r, _PALETTE_FRONT[style["front_rgba"]])
                )
                if looks[i] != "open":
                    part["handle"] = _sample_handle(r, p, part, style)
                    part["handle"]["rgba"] = _colour(r, _PALETTE_HANDLE[style["handle_rgba"]], 0.03)
                if looks[i] == "drawer":
                    rh = row["z"][1] - row["z"][0]
                    part["box_height"] = round(float(rh * r.uniform(0.6, 0.85)), 4)
                parts.append(part)
        return parts

    want = {"door": ("door", "flap"), "drawer": ("drawer",)}[kind]
    parts = make_parts()
    cands = [k for k, q in enumerate(parts) if q["look"] in want and _handle_height_ok(p, q)]
    if not cands:
        # Turn the row that best covers the reachable band into the wanted look.
        def overlap(i: int) -> float:
            _, _, z0, z1 = _front_rect(p, i, 0)
            return min(z1, HANDLE_HEIGHT_RANGE[1]) - max(z0, HANDLE_HEIGHT_RANGE[0])

        best = max(range(nrows), key=overlap)
        bz0, bz1 = rows[best]["z"]
        bh = bz1 - bz0
        if kind == "drawer" and bh > _MAX_DRAWER_ROW:
            # A tall compartment becomes a stack of drawers, not one tall drawer.
            n = int(math.ceil((bh + tc) / (_MAX_DRAWER_ROW + tc)))
            sub = (bh - (n - 1) * tc) / n
            new_rows = [
                dict(
                    rows[best],
                    z=[round(bz0 + i * (sub + tc), 4), round(bz0 + i * (sub + tc) + sub, 4)],
                )
                for i in range(n)
            ]
            new_rows[-1]["z"][1] = bz1
            rows[best : best + 1] = new_rows
            looks[best : best + 1] = ["drawer"] * n
            nrows = len(rows)
        elif kind == "drawer":
            looks[best] = "drawer"
        else:
            cw = rows[best]["cols"][0][1] - rows[best]["cols"][0][0]
            looks[best] = "flap" if cw > 1.2 * bh and bh < 0.2 else "door"
        parts = make_parts()
        cands = [k for k, q in enumerate(parts) if q["look"] in want and _handle_height_ok(p, q)]
    if not cands:
        raise RuntimeError(f"no reachable {kind} in {p['name']}")  # cannot happen: band > 0
    target = int(cands[int(r.integers(len(cands)))])
    _clip_handle_height(p, parts[target])
    p["parts"] = parts
    p["target"] = target
    return p


# --------------------------------------------------------------------------- building


_EDGE_AXIS = {
    "left": (0.0, 0.0, -1.0),
    "right": (0.0, 0.0, 1.0),
    "bottom": (0.0, 1.0, 0.0),
    "top": (0.0, -1.0, 0.0),
}


def _box(name, lo, hi, rgba, density=500.0) -> GeomDesc:
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    return GeomDesc(
        name, "box", tuple((hi - lo) / 2), tuple((hi + lo) / 2), tuple(rgba), density=density
    )


def _carcass_geoms(p: dict, pre: str) -> list[GeomDesc]:
    c = p["carcass"]
    w, d, h, t, pl = c["width"], c["depth"], c["height"], c["thickness"], c["plinth"]
    rgba = c["rgba"]
    g = [
        _box(pre + "side_left", (-d / 2, -w / 2, 0), (d / 2, -w / 2 + t, h), rgba),
        _box(pre + "side_right", (-d / 2, w / 2 - t, 0), (d / 2, w / 2, h), rgba),
        _box(pre + "top", (-d / 2, -w / 2 + t, h - t), (d / 2, w / 2 - t, h), rgba),
        _box(pre + "bottom", (-d / 2, -w / 2 + t, pl), (d / 2, w / 2 - t, pl + t), rgba),
        _box(pre + "back", (-d / 2, -w / 2 + t, pl + t), (-d / 2 + t, w / 2 - t, h - t), rgba),
    ]
    if pl > 0:
        g.append(
            _box(
                pre + "plinth",
                (d / 2 - t - 0.03, -w / 2 + t, 0),
                (d / 2 - 0.03, w / 2 - t, pl),
                rgba,
            )
        )
    rows = p["rows"]
    for i, row in enumerate(rows):
        z0, z1 = row["z"]
        if i > 0:
            g.append(
                _box(
                    pre + f"shelf{i}",
                    (-d / 2 + t, -w / 2 + t, z0 - t),
                    (d / 2, w / 2 - t, z0),
                    rgba,
                )
            )
        for j in range(1, len(row["cols"])):
            y = row["cols"][j][0]
            g.append(_box(pre + f"divider{i}_{j}", (-d / 2 + t, y - t, z0), (d / 2, y, z1), rgba))
    return g


def _handle_geoms(pre: str, h: dict, face_x: float) -> tuple[list[GeomDesc], HandleSpec]:
    """Handle geoms in the object frame and its metadata. The grasp geom is ``pre+handle``."""
    kind, orient, y, z = h["kind"], h["orient"], h["y"], h["z"]
    rgba = tuple(h["rgba"])
    long_axis = "z" if orient == "vertical" else "y"
    quat = np.array(_BAR_QUAT[orient])
    geoms: list[GeomDesc] = []
    if kind == "bar":
        r, L, s = h["radius"], h["length"], h["standoff"]
        cx = face_x + s + r
        geoms.append(
            GeomDesc(pre + "handle", "cylinder", (r, L / 2), (cx, y, z), rgba, long_axis, 2000.0)
        )
        post_r = max(0.004, 0.8 * r)
        off = L / 2 - max(post_r, 0.01)
        for k, sgn in enumerate((-1.0, 1.0)):
            py, pz = (y + sgn * off, z) if orient == "horizontal" else (y, z + sgn * off)
            geoms.append(
                GeomDesc(
                    pre + f"handle_post{k}",
                    "cylinder",
                    (post_r, (s + r) / 2),
                    (face_x + (s + r) / 2, py, pz),
                    rgba,
                    "x",
                    2000.0,
                )
            )
        size = np.array([r, r, L / 2])
    elif kind == "knob":
        nr, nl, hr, hh = h["neck_radius"], h["neck_length"], h["head_radius"], h["head_half"]
        cx = face_x + nl + hh
        geoms.append(GeomDesc(pre + "handle", "cylinder", (hr, hh), (cx, y, z), rgba, "x", 2000.0))
        geoms.append(
            GeomDesc(
                pre + "handle_neck",
                "cylinder",
                (nr, nl / 2 + 0.001),
                (face_x + nl / 2, y, z),
                rgba,
                "x",
                2000.0,
            )
        )
        quat = np.array(_BAR_QUAT["vertical"])
        size = np.array([hh, hr, hr])
    elif kind == "edge":
        L, th, pr = h["length"], h["thickness"], h["protrusion"]
        cx = face_x + pr / 2
        lip_t, lip_h = 0.006, 0.02
        if orient == "horizontal":
            geoms.append(
                _box(
                    pre + "handle",
                    (face_x, y - L / 2, z - th / 2),
                    (face_x + pr, y + L / 2, z + th / 2),
                    rgba,
                    2000.0,
                )
            )
            geoms.append(
                _box(
                    pre + "handle_lip",
                    (face_x + pr - lip_t, y - L / 2, z - th / 2 - lip_h),
                    (face_x + pr, y + L / 2, z - th / 2),
                    rgba,
                    2000.0,
                )
            )
        else:
            geoms.append(
                _box(
                    pre + "handle",
                    (face_x, y - th / 2, z - L / 2),
                    (face_x + pr, y + th / 2, z + L / 2),
                    rgba,
                    2000.0,
                )
            )
            geoms.append(
                _box(
                    pre + "handle_lip",
                    (face_x + pr - lip_t, y + th / 2, z - L / 2),
                    (face_x + pr, y + th / 2 + lip_h, z + L / 2),
                    rgba,
                    2000.0,
                )
            )
        size = np.array([pr / 2, th / 2, L / 2])
    else:
        raise ValueError(f"unknown handle kind {kind!r}")
    spec = HandleSpec(kind=kind, pos=np.array([cx, y, z]), quat=quat, size=size)
    return geoms, spec


def _part_body(p: dict, k: int, pre: str) -> tuple[BodyDesc, HandleSpec | None, list[GeomDesc]]:
    """Body of front ``k`` (object-frame geoms shifted into the body frame).

    Returns:
        The body, the handle metadata (object frame) and geoms that stay on the carcass
        (the box of a drawer front whose box does not move).
    """
    part = p["parts"][k]
    c = p["carcass"]
    d, tf = c["depth"], p["front_thickness"]
    y0, y1, z0, z1 = _front_rect(p, part["row"], part["col"])
    ppre = f"{pre}part{k}/"
    rgba = part["rgba"]
    face = d / 2 + tf
    geoms = [_box(ppre + "front", (d / 2, y0, z0), (face, y1, z1), rgba)]
    fixed_geoms: list[GeomDesc] = []
    handle = None
    if "handle" in part:
        hg, handle = _handle_geoms(ppre, part["handle"], face)
        geoms += hg
    if part["look"] == "drawer":
        row = p["rows"][part["row"]]
        cy0, cy1 = row["cols"][part["col"]]
        bz0 = row["z"][0] + 0.004
        bz1 = bz0 + part["box_height"]
        by0, by1 = cy0 + 0.012, cy1 - 0.012
        bx0, bx1 = d / 2 - row["box_depth"], d / 2
        bt = 0.01
        brgba = [min(1.0, x * 0.9 + 0.05) for x in rgba[:3]] + [1.0]
        box = [
            _box(ppre + "box_left", (bx0, by0, bz0), (bx1, by0 + bt, bz1), brgba, 400.0),
            _box(ppre + "box_right", (bx0, by1 - bt, bz0), (bx1, by1, bz1), brgba, 400.0),
            _box(
                ppre + "box_bottom", (bx0, by0 + bt, bz0), (bx1, by1 - bt, bz0 + bt), brgba, 400.0
            ),
            _box(
                ppre + "box_back",
                (bx0, by0 + bt, bz0 + bt),
                (bx0 + bt, by1 - bt, bz1),
                brgba,
                400.0,
            ),
        ]
        if part.get("box_fixed", False):
            fixed_geoms = box
        else:
            geoms += box
    m = part["motion"]
    if m["type"] == "revolute":
        edge = m["edge"]
        anchor = {
            "left": (face, y0, (z0 + z1) / 2),
            "right": (face, y1, (z0 + z1) / 2),
            "bottom": (face, (y0 + y1) / 2, z0),
            "top": (face, (y0 + y1) / 2, z1),
        }[edge]
        axis = _EDGE_AXIS[edge]
    elif m["type"] == "prismatic":
        anchor = (d / 2 + tf / 2, (y0 + y1) / 2, (z0 + z1) / 2)
        axis = tuple(float(a) for a in m["dir"])
    elif m["type"] == "fixed":
        anchor = (d / 2 + tf / 2, (y0 + y1) / 2, (z0 + z1) / 2)
        axis = None
    else:
        raise ValueError(f"part {k}: unknown motion type {m['type']!r}")
    anchor_a = np.asarray(anchor, dtype=float)
    body_geoms = [
        GeomDesc(
            g.name, g.type, g.size, tuple(np.asarray(g.pos) - anchor_a), g.rgba, g.axis, g.density
        )
        for g in geoms
    ]
    joint = None
    if axis is not None:
        jtype = "hinge" if m["type"] == "revolute" else "slide"
        damping, friction = float(m["damping"]), float(m["frictionloss"])
        # A part whose joint gravity loads (a flap, a vertical slide) is counterbalanced,
        # like a lid on a gas strut: it stays put and opens with the same few newtons.
        ax = np.asarray(axis, dtype=float)
        loaded = abs(ax[2]) < 1 - 1e-9 if jtype == "hinge" else abs(ax[2]) > 1e-9
        gravcomp = 1.0 if loaded else 0.0
        joint = JointDesc(
            ppre + "joint", jtype, tuple(axis), (0.0, float(m["upper"])), damping, friction
        )
    else:
        gravcomp = 0.0
    body = BodyDesc(
        f"{pre}part{k}", tuple(float(a) for a in anchor_a), joint, body_geoms, gravcomp=gravcomp
    )
    return body, handle, fixed_geoms


def _validate_params(p: dict) -> None:
    for key in ("name", "kind", "family", "carcass", "rows", "parts", "target"):
        if key not in p:
            raise ValueError(f"object params lack {key!r}")
    if p["kind"] not in _KIND_CODE:
        raise ValueError(f"kind must be 'door' or 'drawer', got {p['kind']!r}")
    t = p["target"]
    if not 0 <= t < len(p["parts"]):
        raise ValueError(f"target {t} is not a part index (0..{len(p['parts']) - 1})")
    tp = p["parts"][t]
    if tp["motion"]["type"] not in ("revolute", "prismatic"):
        raise ValueError(f"target part {t} must be revolute or prismatic")
    if "handle" not in tp:
        raise ValueError(f"target part {t} has no handle")
    for k, part in enumerate(p["parts"]):
        m = part["motion"]
        if m["type"] == "prismatic":
            dvec = np.asarray(m["dir"], dtype=float)
            if dvec.shape != (3,) or abs(np.linalg.norm(dvec) - 1.0) > 1e-6:
                raise ValueError(f"part {k}: prismatic dir must be a unit 3-vector")
        if m["type"] == "revolute" and m.get("edge") not in _EDGE_AXIS:
            raise ValueError(f"part {k}: revolute edge must be one of {sorted(_EDGE_AXIS)}")


def build_object(params: dict) -> ArticulatedObject:
    """Build MJCF text and metadata from a description (no compilation).

    Args:
        params: a dict from ``sample_params`` (possibly edited).

    Returns:
        The object; ``params`` is stored as a deep copy.
    """
    _validate_params(params)
    p = copy.deepcopy(params)
    name = p["name"]
    pre = name + "/"
    root = BodyDesc(pre + "root", (0.0, 0.0, 0.0), None, _carcass_geoms(p, pre))
    handles: dict[int, HandleSpec | None] = {}
    for k in range(len(p["parts"])):
        if p["parts"][k]["look"] == "open":  # an open shelf has no front
            continue
        body, handle, fixed = _part_body(p, k, pre)
        root.children.append(body)
        root.geoms.extend(fixed)
        handles[k] = handle
    t = p["target"]
    tbody = next(b for b in root.children if b.name == f"{pre}part{t}")
    lo, hi = body_aabb(tbody, np.asarray(tbody.pos))
    centre, extent = (lo + hi) / 2, (hi - lo) / 2
    j = tbody.joint
    assert j is not None
    axis = np.asarray(j.axis, dtype=float)
    if j.type == "hinge":
        anchor = np.asarray(tbody.pos, dtype=float)
        pivot = anchor + np.dot(centre - anchor, axis) * axis
        jtype = JointType.REVOLUTE
    else:
        pivot = centre.copy()
        jtype = JointType.PRISMATIC
    joint = JointSpec(jtype, axis, pivot, float(j.range[0]), float(j.range[1]))
    handle = handles[t]
    assert handle is not None
    return ArticulatedObject(
        name=name,
        kind=p["kind"],
        family=int(p["family"]),
        joint=joint,
        handle=handle,
        target_body=tbody.name,
        target_joint=j.name,
        part_center=centre,
        part_extent=extent,
        mjcf=to_mjcf_string(name, root),
        params=p,
        handle_geom=f"{pre}part{t}/handle",
        root_body=root.name,
    )


def generate_object(seed: int, kind: PartKind, family: int | None = None) -> ArticulatedObject:
    """One procedurally generated cabinet whose target part looks like ``kind``.

    Args:
        seed: instance seed (non-negative); same seed, kind and family give the same MJCF.
        kind: ``"door"`` (side doors and flaps) or ``"drawer"``.
        family: shape family (splits hold out whole families); derived from the seed when
            None.

    Returns:
        The object with its metadata in the object frame.
    """
    return build_object(sample_params(seed, kind, family))
