"""Diagnostic (not a method): how often a labelling teacher opens the parts when its own
labels drive the environment, on a split (the training wrapper's ``cpu`` preset, Franka,
200 steps, episodes never end at the success line, as the tables score them; episode
seed 0 on every object). Per ArticuRiddle edit too, for ``riddle``.

Run from the repository root::

    MUJOCO_GL=egl python -m experiments.teachers.rate TEACHER SPLIT [--limit N] [--out FILE]

TEACHER one of ``hiddenkin.learning.config.TEACHERS`` but ``scripted`` (``state``: the
privileged state teacher; ``belief``: the same opening along the belief's estimate among
its moving joints, the belief reading still pulls, ``hiddenkin.learning.teachers``).
The lines printed are appended to ``--out`` when given.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from dataclasses import replace
from pathlib import Path

import numpy as np


def rate(teacher: str, split: str, limit: int | None = None) -> dict:
    """``{"success": %, "n": episodes, "edits": {edit: (%, n)}, "wall_s": s}``."""
    from hiddenkin.assets.split_table import SPLIT_SIZES
    from hiddenkin.learning.config import preset
    from hiddenkin.learning.wrapper import BeliefVecEnv

    cfg = preset("cpu")
    cfg = replace(
        cfg,
        teacher=teacher,
        belief=replace(cfg.belief, still_pulls=True),
        env=replace(cfg.env, splits=(split,), terminate_on_success=False),
    )
    env = BeliefVecEnv(cfg)
    n = min(limit or SPLIT_SIZES[split], SPLIT_SIZES[split])
    t0, recs = time.perf_counter(), []
    for start in range(0, n, env.num_envs):
        idx = list(range(start, min(n, start + env.num_envs)))
        pad = idx + [idx[-1]] * (env.num_envs - len(idx))
        got = env.first_episodes(lambda td: td["teacher"], pad, [0] * env.num_envs)
        recs += got[: len(idx)]
    out = {
        "success": 100.0 * float(np.mean([r.success for r in recs])),
        "n": len(recs),
        "edits": {},
        "wall_s": time.perf_counter() - t0,
    }
    if split == "riddle":
        from hiddenkin.assets.riddle import riddle_entries

        by = defaultdict(list)
        for e, r in zip(riddle_entries(), recs, strict=False):
            by[e.edit].append(r.success)
        out["edits"] = {k: (100.0 * float(np.mean(v)), len(v)) for k, v in by.items()}
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(
        prog="python -m experiments.teachers.rate", description=__doc__.split("\n\n")[0]
    )
    ap.add_argument("teacher", choices=("state", "belief"))
    ap.add_argument("split")
    ap.add_argument("--limit", type=int, default=None)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    r = rate(a.teacher, a.split, a.limit)
    lines = [f"{a.teacher} {a.split} ({r['n']} objects): {r['success']:.1f}% opened"]
    lines += [f"  {k}: {p:.0f}% of {m}" for k, (p, m) in r["edits"].items()]
    text = "\n".join(lines)
    print(text, f"\n({r['wall_s']:.0f} s)")
    if a.out:
        with Path(a.out).open("a") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
