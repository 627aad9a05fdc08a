"""``hiddenkin bench perception``: tracking speed per 640x480 frame at M = 4000 points.

On a synthetic RGB-D sequence (:mod:`hiddenkin.perception.synthetic`: a door swinging
open, a hand box holding its handle, depth noise), or on a recorded sequence folder
(``--out`` is not used for input; set ``HIDDENKIN_BENCH_SEQ``), every registration backend
tracks the same frames. Per backend: the median time per frame of the tracker (crop,
registration, candidate choice, refinement and checks; image decoding excluded), in wall
time and in the process's CPU time (the tracker is single-threaded: its CPU time is
what it takes on a quiet core, whatever else runs), the
median over frames of the mean distance between the tracked points and their true
positions (synthetic truth), and the share of points vouched for. The reference is a naive
point-to-point ICP with brute-force nearest neighbours in NumPy, in the same pipeline;
``icp-all-points`` is the default with the registration on all ``M`` points.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

__all__ = ["run", "track_errors"]


def track_errors(points: np.ndarray, truth_points: np.ndarray) -> np.ndarray:
    """``(T,)`` mean distance (m) of the vouched tracks of frames 1..T to the truth."""
    e = np.linalg.norm(points[1:] - truth_points[1:], axis=-1)
    return np.array([np.nanmean(r) if np.isfinite(r).any() else np.nan for r in e])


def _truth_points(seq_truth: dict, x0: np.ndarray) -> np.ndarray:
    from hiddenkin.perception.synthetic import _scene

    motion = "slide" if seq_truth.get("motion") == "slide" else seq_truth["type"]
    sc = _scene(motion, False)
    out = []
    for q in seq_truth["q"]:
        t = sc.transform(q)
        out.append(x0 @ t[:3, :3].T + t[:3, 3])
    return np.stack(out)


def run(args: argparse.Namespace) -> dict:
    from hiddenkin.perception.register import RegistrationConfig
    from hiddenkin.perception.segment import MaskFile
    from hiddenkin.perception.synthetic import synthetic_sequence
    from hiddenkin.perception.track import TrackConfig, track_sequence

    quick = getattr(args, "quick", False)
    frames = 5 if quick else 10
    seq, truth = synthetic_sequence(
        "revolute", total=0.3 if quick else 0.6, frames=frames, size=(640, 480), seed=0
    )
    mask = MaskFile().segment(seq)
    methods = ["icp", "plane", "gicp", "vgicp"]
    try:
        import open3d  # noqa: F401

        methods += ["open3d-plane", "open3d-gicp"]
    except ImportError:
        pass
    methods += ["icp-all-points", "naive"]
    rows = {}
    for m in methods:
        # icp-all-points: the default registration on all M points
        # (TrackConfig.register_points = 0), not a prefix
        everything = m == "icp-all-points"
        reg = RegistrationConfig(
            method="icp" if everything else m, max_iterations=10 if m == "naive" else 20
        )
        cfg = TrackConfig(
            points=4000, registration=reg, **({"register_points": 0} if everything else {})
        )
        t0 = time.perf_counter()
        res = track_sequence(seq, mask, cfg)
        wall = time.perf_counter() - t0
        err = track_errors(res.points, _truth_points(truth, res.points[0]))
        ms = [r.ms for r in res.reports]
        rows[m] = {
            "ms_per_frame": float(np.median(ms)),
            "cpu_ms_per_frame": float(np.median([r.cpu_ms for r in res.reports])),
            "track_err_mm": float(np.nanmedian(err) * 1000),
            "final_err_mm": float(err[-1] * 1000),
            "vouched": float(np.isfinite(res.points[1:, :, 0]).mean()),
            "wall_s": wall,
        }
        if not getattr(args, "json", False):
            r = rows[m]
            print(
                f"{m:14s} {r['ms_per_frame']:8.1f} ms/frame ({r['cpu_ms_per_frame']:7.1f} ms CPU)"
                f"  track error {r['track_err_mm']:6.2f}"
                f" mm (final {r['final_err_mm']:6.2f})  vouched {r['vouched']:.2f}",
                flush=True,
            )
    ref = rows["naive"]["ms_per_frame"]
    result = {
        "frame": "640x480",
        "points": 4000,
        "frames": frames,
        "methods": rows,
        "ratio_naive_over_icp": ref / rows["icp"]["ms_per_frame"],
        "ratio_all_points_over_icp": rows["icp-all-points"]["ms_per_frame"]
        / rows["icp"]["ms_per_frame"],
        "cpu_threads": os.cpu_count(),
    }
    if not getattr(args, "json", False):
        print(f"default (icp) vs naive NN-ICP reference: {result['ratio_naive_over_icp']:.1f}x")
        print(
            "default (icp, registering the first 1000 points) vs registering all 4000: "
            f"{result['ratio_all_points_over_icp']:.2f}x"
        )
    out = getattr(args, "out", None)
    if out:
        Path(out).mkdir(parents=True, exist_ok=True)
        (Path(out) / "perception.json").write_text(json.dumps(result, indent=1))
    return result
