"""``hiddenkin bench accuracy``: how precise and how calibrated the belief is.

Synthetic hinged, sliding and fixed panels (200 tracked points) are observed through a
tracker-like noise model (1.5 mm per coordinate, and optionally 10% glitches of ~5 cm and
20% missing points per frame) while they open over ``steps`` frames; the belief starts from
the uniform prior with K = 200 and is run batched over all joints at once.

Reported per setting: joint-type accuracy, median / max axis error (deg, between lines),
median / max pivot error (cm, line to line) and ASR_10, the share of joints whose truth
lies in the belief's 90% credible region, for the default tempering and for tau = 1
(untempered), and the false-alarm rate of the evidence status
(:mod:`hiddenkin.articulation.evidence`): the share of joints whose status is not the one
their data deserve (``ok`` for a moving joint; ``ok`` or ``no_motion_observed`` for a fixed
one). A PNG with coverage against tempering sits next to the JSON when ``--out``
is given.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from hiddenkin.articulation.belief import ArticulationBelief
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.metrics import (
    asr,
    axis_angle_error,
    credible_set_contains,
    pivot_line_distance,
    point_estimate,
)
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.uniform import UniformPrior

__all__ = ["run", "evaluate_setting"]


def _problems(n: int, steps: int, glitchy: bool, seed: int):
    rng = np.random.default_rng(seed)
    noise = TrackNoise(
        sigma=0.0015, glitch_prob=0.1 if glitchy else 0.0, missing_prob=0.2 if glitchy else 0.0
    )
    frames, parts, joints = [], [], []
    for i in range(n):
        pts, frame = random_panel(rng, 200)
        jt = JointType(i % 3)
        joint = random_joint(rng, pts, frame, jt)
        total = rng.uniform(0.1, 0.5) if jt == JointType.REVOLUTE else rng.uniform(0.03, 0.2)
        frames.append(make_tracks(pts, joint, np.linspace(0, total, steps + 1), noise, rng))
        parts.append(pts)
        joints.append(joint)
    tracks = torch.tensor(np.stack(frames, 1), dtype=torch.float32)
    truth = (
        torch.tensor([int(j.type) for j in joints]),
        torch.tensor(np.stack([j.axis for j in joints]), dtype=torch.float32),
        torch.tensor(np.stack([j.pivot for j in joints]), dtype=torch.float32),
    )
    return tracks, torch.tensor(np.stack(parts), dtype=torch.float32), truth


def evaluate_setting(
    n: int, steps: int, glitchy: bool, temperature: float, seed: int = 0
) -> dict[str, float]:
    """Run the belief on ``n`` synthetic joints; returns the accuracy and coverage figures."""
    tracks, parts, (tt, ta, tp) = _problems(n, steps, glitchy, seed)
    gen = torch.Generator().manual_seed(seed)
    prior = UniformPrior().sample(PartObservation(parts), 200, gen)
    belief = ArticulationBelief(prior, BeliefConfig(temperature=temperature), generator=gen)
    for frame in tracks:
        belief.update(frame)
    est = point_estimate(belief.hypotheses)
    status = [e.status for e in belief.evidence()]
    fixed = (tt == JointType.FIXED).tolist()
    alarms = [
        s != "ok" and not (f and s == "no_motion_observed")
        for s, f in zip(status, fixed, strict=True)
    ]
    right = est.type == tt
    moving = right & (tt != JointType.FIXED)
    rev = right & (tt == JointType.REVOLUTE)
    ax = axis_angle_error(est.axis, ta)[moving]
    pv = 100 * pivot_line_distance(est.axis, est.pivot, ta, tp)[rev]
    return {
        "joints": n,
        "steps": steps,
        "glitchy": glitchy,
        "temperature": temperature,
        "type_accuracy": float(right.float().mean()),
        "axis_err_median_deg": float(ax.median()) if ax.numel() else float("nan"),
        "axis_err_max_deg": float(ax.max()) if ax.numel() else float("nan"),
        "pivot_err_median_cm": float(pv.median()) if pv.numel() else float("nan"),
        "pivot_err_max_cm": float(pv.max()) if pv.numel() else float("nan"),
        "asr10": float(asr(est, tt, ta, tp, 10.0).float().mean()),
        "coverage90": float(
            credible_set_contains(belief.hypotheses, tt, ta, tp, 0.9).float().mean()
        ),
        "false_alarm_rate": sum(alarms) / n,
        "status_counts": {s: status.count(s) for s in sorted(set(status))},
    }


def run(args: argparse.Namespace) -> dict:
    torch.set_num_threads(1)
    quick = getattr(args, "quick", False)
    n = 30 if quick else 150
    default_tau = BeliefConfig().temperature
    rows = []
    for glitchy in (False, True):
        for steps in (6,) if quick else (3, 6, 12):
            for tau in (default_tau, 1.0):
                rows.append(evaluate_setting(n, steps, glitchy, tau))
                if not getattr(args, "json", False):
                    r = rows[-1]
                    print(
                        f"glitchy={glitchy!s:5} steps={steps:2d} tau={tau:.2f}: "
                        f"type {r['type_accuracy']:.3f}  axis {r['axis_err_median_deg']:.2f}/"
                        f"{r['axis_err_max_deg']:.2f} deg  pivot {r['pivot_err_median_cm']:.2f}/"
                        f"{r['pivot_err_max_cm']:.2f} cm  ASR10 {r['asr10']:.3f}  "
                        f"coverage90 {r['coverage90']:.3f}  false alarms "
                        f"{r['false_alarm_rate']:.3f}",
                        flush=True,
                    )
    out = getattr(args, "out", None)
    if out:
        _write(rows, Path(out))
    return {"rows": rows}


def _write(rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.mkdir(parents=True, exist_ok=True)
    (out / "accuracy.json").write_text(json.dumps(rows, indent=1))
    fig, ax = plt.subplots(figsize=(5, 3.5))
    for glitchy in (False, True):
        for tau in sorted({r["temperature"] for r in rows}):
            sel = [r for r in rows if r["glitchy"] == glitchy and r["temperature"] == tau]
            ax.plot(
                [r["steps"] for r in sel],
                [r["coverage90"] for r in sel],
                marker="o",
                label=f"tau={tau:.1f}{', glitches' if glitchy else ''}",
            )
    ax.axhline(0.9, color="k", ls="--", lw=0.8)
    ax.set_xlabel("steps observed")
    ax.set_ylabel("truth in 90% credible region")
    ax.set_ylim(0, 1.02)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "coverage.png", dpi=120)
    plt.close(fig)
