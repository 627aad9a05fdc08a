"""Diagnostic (not a method): which part of the shipped student's action loses a held
edge handle? The student drives every val drawer with an edge handle; at the steps whose
state teacher's phase is ``holding`` (fingers closed on the handle, pulling) one part of
its action is replaced by the teacher's label of the same state:

- ``none``: nothing (the student's own episodes);
- ``trans``: the translation (how it pulls);
- ``rot``: the rotation (how it turns the hand while it pulls);
- ``both``: translation and rotation (its gripper command is kept).

Episodes start as the harness's (``episode_seed``, evaluation seeds 0-2). Run from the
repository root::

    MUJOCO_GL=egl python -m experiments.edge_handles.holdswap [MODES] \\
        [--checkpoint PATH] [--out FILE]

(MODES default ``none,trans,rot,both``); prints, per mode, the episodes opened and the
objects left shut (with how many of their three episodes), and appends the lines to
``--out`` (default ``results/manipulation_cpu/edge_handles/holdswap.md``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from experiments.common import RESULTS, append_line
from experiments.edge_handles.episodes import edited_episodes
from hiddenkin.experts.teacher import StateTeacher

OUT = RESULTS / "edge_handles" / "holdswap.md"
PARTS = {"none": [], "trans": [0, 1, 2], "rot": [3, 4, 5], "both": [0, 1, 2, 3, 4, 5]}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.edge_handles.holdswap", description=__doc__.split("\n\n")[0]
    )
    p.add_argument(
        "modes", nargs="?", default=",".join(PARTS), help=f"comma-separated, of {list(PARTS)}"
    )
    p.add_argument("--checkpoint", default="shipped", help="policy.pt, run folder or 'shipped'")
    p.add_argument("--out", type=Path, default=OUT, help="the file the lines are appended to")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    modes = args.modes.split(",")
    bad = [m for m in modes if m not in PARTS]
    if bad:
        raise SystemExit(f"unknown mode(s) {bad}: choose from {list(PARTS)}")
    phase = StateTeacher()
    for mode in modes:

        def edit(a, td, env, cols=PARTS[mode]):
            hold = torch.tensor([phase.label(e.scene).phase == "holding" for e in env.venv.envs])
            for j in cols:
                a[hold, j] = td["teacher"][hold, j]

        opened, total, shut = edited_episodes("val_drawer", ["edge"], edit, args.checkpoint)
        append_line(f"{mode}: {opened} of {total} opened; shut {shut}", args.out)


if __name__ == "__main__":
    main()
