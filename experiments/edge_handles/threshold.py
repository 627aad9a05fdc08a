"""Diagnostic (not a method): does the shipped student open edge handles if it closes its
fingers earlier? Its gripper command is a regression of the teacher's +1 / -1 label and
is executed as a decision at 0; here the decision is moved to ``tau`` (close when
``a[6] < tau``), so a command that hovers at +0.1..+0.6 where the teacher's label has
turned to closing closes the fingers at ``tau = 0.6``. Episodes start as the harness's
(``episode_seed``, evaluation seeds 0-2).

Run from the repository root::

    MUJOCO_GL=egl python -m experiments.edge_handles.threshold SPLIT KINDS TAUS \\
        [--checkpoint PATH] [--out FILE]

e.g. ``val_drawer edge 0,0.3,0.6`` or ``val_door edge,knob 0,0.3,0.6``; prints, per
``tau``, the episodes opened and the objects left shut (with how many of their three
episodes), and appends the lines to ``--out`` (default
``results/manipulation_cpu/edge_handles/threshold.md``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from experiments.common import RESULTS, append_line
from experiments.edge_handles.episodes import edited_episodes

OUT = RESULTS / "edge_handles" / "threshold.md"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.edge_handles.threshold", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("split", help="e.g. val_drawer")
    p.add_argument("kinds", help="handle kinds, comma-separated (bar, knob, edge)")
    p.add_argument("taus", help="decision thresholds, comma-separated")
    p.add_argument("--checkpoint", default="shipped", help="policy.pt, run folder or 'shipped'")
    p.add_argument("--out", type=Path, default=OUT, help="the file the lines are appended to")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    split, kinds = args.split, args.kinds.split(",")
    for tau in [float(x) for x in args.taus.split(",")]:

        def edit(a, td, env, tau=tau):
            a[:, 6] = a[:, 6] - tau

        opened, total, shut = edited_episodes(split, kinds, edit, args.checkpoint)
        append_line(f"{split} {kinds} tau={tau}: {opened} of {total}; shut {shut}", args.out)


if __name__ == "__main__":
    main()
