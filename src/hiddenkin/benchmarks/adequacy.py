"""``hiddenkin bench adequacy``: what the estimate says on data no rigid joint explains.

Synthetic cases, several seeds each, through :func:`estimate_from_tracks` (K = 100, uniform
prior, 20 frames):

* ``random_walk``: every point wanders on its own (rms 4.5 cm), no rigid motion;
* ``two_parts_50`` / ``two_parts_75``: a hinged and a sliding panel tracked as one part,
  half / three quarters of the points on the hinged one;
* ``millimetres``: a tracker-like hinge with every length in mm;
* ``mm_points_m_part``: ``points`` in mm, ``part_points`` in m;
* ``all_nan`` / ``two_points``: nothing usable observed.

Reported per case: the outcomes (status or error), and ``unflagged_confident``: how many
runs gave a type with probability above 0.9 without a ``poor_fit`` / units flag (the goal
is none).
"""

from __future__ import annotations

import argparse
from collections import Counter

import numpy as np
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.synthetic import (
    TrackNoise,
    make_tracks,
    random_joint,
    random_panel,
    random_walk_tracks,
    two_part_tracks,
)
from hiddenkin.articulation.tracks import Tracks, TracksError
from hiddenkin.estimate import estimate_from_tracks

__all__ = ["run", "CASES"]

_TRACKER = TrackNoise(sigma=0.0015, glitch_prob=0.1, missing_prob=0.2)


def _hinge(rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    pts, frame = random_panel(rng, 300)
    joint = random_joint(rng, pts, frame, JointType.REVOLUTE)
    return make_tracks(pts, joint, np.linspace(0, 0.6, 21), _TRACKER, rng), pts


def _case(name: str, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    if name == "random_walk":
        return random_walk_tracks(rng, 300, 20)
    if name.startswith("two_parts"):
        return two_part_tracks(rng, 300, 20, share=int(name[-2:]) / 100)
    tracks, part = _hinge(rng)
    if name == "millimetres":
        return tracks * 1000, part * 1000
    if name == "mm_points_m_part":
        return tracks * 1000, part
    if name == "all_nan":
        return np.full_like(tracks, np.nan), part
    if name == "two_points":
        return tracks[:, :2], part
    raise ValueError(f"unknown case {name!r}")


CASES = (
    "random_walk",
    "two_parts_50",
    "two_parts_75",
    "millimetres",
    "mm_points_m_part",
    "all_nan",
    "two_points",
)


def run_case(name: str, seeds: int) -> dict:
    """Outcomes of one case over ``seeds`` seeds."""
    outcomes: Counter[str] = Counter()
    unflagged = 0
    top = []
    for seed in range(seeds):
        pts, part = _case(name, np.random.default_rng(seed))
        try:
            r = estimate_from_tracks(Tracks(pts, part), particles=100, seed=seed)
        except TracksError as e:
            outcomes["units error" if "--units" in str(e) else "error"] += 1
            continue
        outcomes[r.status] += 1
        p = max(r.type_probs.values())
        top.append(p)
        if r.type is not None and p > 0.9 and r.status != "poor_fit":
            unflagged += 1
    return {
        "case": name,
        "runs": seeds,
        "outcomes": dict(outcomes),
        "unflagged_confident": unflagged,
        "max_type_prob": max(top) if top else None,
    }


def run(args: argparse.Namespace) -> dict:
    torch.set_num_threads(1)
    seeds = 3 if getattr(args, "quick", False) else 10
    rows = []
    for name in CASES:
        rows.append(run_case(name, seeds))
        if not getattr(args, "json", False):
            r = rows[-1]
            print(
                f"{name:18s} {r['outcomes']}  unflagged p>0.9: {r['unflagged_confident']}",
                flush=True,
            )
    return {"rows": rows}
