"""Accuracy of the RGB-D path on recorded simulated sequences, beside the simulated tracker.

For every sequence folder with a ``truth.json`` (``hiddenkin record``), the joint is
estimated twice with the same belief settings (``hiddenkin estimate`` defaults): from this
package's tracks of the RGB-D frames, and from ``sim_tracks.npz`` (the environment's point
tracker on the same frames). One JSON line per sequence (resumable), then a summary::

    python -m hiddenkin.perception.evaluate SEQS/ --out eval.jsonl
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

__all__ = ["score", "evaluate_folder", "summarize", "main"]


def score(est, truth: dict) -> dict:
    """Type correctness, ASR_10, axis error (deg) and pivot error (cm) of one estimate."""
    from hiddenkin.articulation.metrics import axis_angle_error, pivot_line_distance

    jt, et = truth["joint"]["type"], est.type
    ok = et == jt
    out = {"type_ok": bool(ok), "asr10": False, "axis_deg": None, "pivot_cm": None}
    if not ok or est.axis is None:
        return out
    ta = torch.tensor([truth["joint"]["axis"]], dtype=torch.float64)
    ea = torch.tensor([est.axis], dtype=torch.float64)
    out["axis_deg"] = float(axis_angle_error(ea, ta)[0])
    good = out["axis_deg"] < 10
    if jt == "revolute":
        tp = torch.tensor([truth["joint"]["pivot"]], dtype=torch.float64)
        ep = torch.tensor([est.pivot], dtype=torch.float64)
        out["pivot_cm"] = float(pivot_line_distance(ea, ep, ta, tp)[0]) * 100
        good = good and out["pivot_cm"] < 10
    out["asr10"] = bool(good)
    return out


def evaluate_folder(folder: Path) -> dict:
    """Track, estimate and score one recorded sequence."""
    from hiddenkin.articulation.tracks import Tracks, load_tracks
    from hiddenkin.estimate import estimate_from_tracks
    from hiddenkin.perception.segment import MaskFile
    from hiddenkin.perception.sequence import open_sequence
    from hiddenkin.perception.track import track_sequence

    truth = json.loads((folder / "truth.json").read_text())
    seq = open_sequence(folder)
    res = track_sequence(seq, MaskFile().segment(seq))
    est = estimate_from_tracks(
        Tracks(
            res.points,
            res.part_points,
            res.object_points,
            registration_sigma=res.registration_sigma,
        )
    )
    sim = estimate_from_tracks(load_tracks(folder / "sim_tracks.npz"))
    return {
        "seq": folder.name,
        "object": truth["object"],
        "type": truth["joint"]["type"],
        "icp": score(est, truth),
        "sim": score(sim, truth),
        "icp_est": est.type,
        "sim_est": sim.type,
        "ms_median": float(np.median([r.ms for r in res.reports])),
        "lost": int(sum(r.lost for r in res.reports)),
        "vouched": float(np.isfinite(res.points[1:, :, 0]).mean()),
        "reg_sigma_mm": res.registration_sigma * 1000,
    }


def summarize(rows: list[dict]) -> str:
    """Per split prefix: type accuracy and ASR_10 (percent) of both tracking paths."""
    lines = []
    groups = {"all": rows}
    for r in rows:
        groups.setdefault(r["seq"].rsplit("_", 1)[0], []).append(r)
    for name, rs in groups.items():

        def pct(path: str, key: str, rs=rs) -> float:
            return 100 * float(np.mean([r[path][key] for r in rs]))

        lines.append(
            f"{name:10s} n={len(rs):3d}  RGB-D tracks: type {pct('icp', 'type_ok'):5.1f}"
            f" ASR10 {pct('icp', 'asr10'):5.1f} | simulated tracker: type "
            f"{pct('sim', 'type_ok'):5.1f} ASR10 {pct('sim', 'asr10'):5.1f}"
        )
    for path in ("icp", "sim"):
        ax = [r[path]["axis_deg"] for r in rows if r[path]["axis_deg"] is not None]
        pv = [r[path]["pivot_cm"] for r in rows if r[path]["pivot_cm"] is not None]
        lines.append(
            f"{path}: median axis error {np.median(ax) if ax else math.nan:.2f} deg, "
            f"median pivot error {np.median(pv) if pv else math.nan:.2f} cm"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("seqs", help="folder of recorded sequences (hiddenkin record --out)")
    ap.add_argument("--out", required=True, help="JSONL of per-sequence results (resumed)")
    args = ap.parse_args(argv)
    out = Path(args.out)
    rows = [json.loads(x) for x in out.read_text().splitlines()] if out.exists() else []
    done = {r["seq"] for r in rows}
    folders = sorted(p for p in Path(args.seqs).iterdir() if (p / "truth.json").exists())
    for folder in folders:
        if folder.name in done:
            continue
        rec = evaluate_folder(folder)
        with out.open("a") as f:
            f.write(json.dumps(rec) + "\n")
        rows.append(rec)
        print(
            f"{folder.name}: {rec['type']} -> {rec['icp_est']} (sim {rec['sim_est']})", flush=True
        )
    print(summarize(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
