"""Diagnostic (not a method): ours' three students on the val drawers with edge (or bar)
handles, each at its own evaluation seed, with the rotation part of their action zeroed
while the gripper command is closed (a drawer's hold needs none). The episodes are the
harness's (``run_learned``, the same seeds as ``runs/val_full``, the README's val_full
command), only the policy's action is changed.

Run from the repository root::

    MUJOCO_GL=egl python -m experiments.edge_handles.norot edge|bar \\
        [--checkpoint PATH[,PATH...]] [--episodes DIR] [--out FILE]

The students are the ``ours`` recipe's committed checkpoints (``--checkpoint``: others,
one per seed); episodes go to ``--episodes`` (default ``runs/edge_norot``); writes
``--out`` (default ``results/manipulation_cpu/edge_handles/norot_KIND.jsonl``: object,
seed, success, opening)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from unittest import mock

from experiments.common import (
    RESULTS,
    RUNS,
    Row,
    objects_with_handles,
    parse_checkpoints,
    row_checkpoints,
)
from hiddenkin.eval.harness import read_jsonl
from hiddenkin.eval.manipulation import run_learned
from hiddenkin.learning.policy import StudentPolicy

EPISODES = RUNS / "edge_norot"
RECIPE = "ours"


def _act_without_twist(act):
    """``StudentPolicy.act`` with the rotation zeroed where the gripper command closes."""

    def act_(self, obs):
        a = act(self, obs).clone()
        a[a[:, 6] < 0, 3:6] = 0.0
        return a

    return act_


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.edge_handles.norot", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("kind", choices=("edge", "bar"), help="the handles")
    p.add_argument(
        "--checkpoint",
        type=parse_checkpoints,
        metavar="PATH[,PATH...]",
        help=f"the students, one per seed (default: the {RECIPE} recipe's committed ones)",
    )
    p.add_argument("--episodes", type=Path, default=EPISODES, help="episode folder")
    p.add_argument("--out", type=Path, help="the episodes kept (JSONL)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    kind = args.kind
    out = args.out or RESULTS / "edge_handles" / f"norot_{kind}.jsonl"
    given = {RECIPE: args.checkpoint} if args.checkpoint else {}
    checkpoints = row_checkpoints([Row(RECIPE)], given)[RECIPE]
    objs = objects_with_handles("val_drawer", [kind])
    lines = []
    with mock.patch.object(StudentPolicy, "act", _act_without_twist(StudentPolicy.act)):
        for seed, ck in enumerate(checkpoints):
            p = run_learned(
                f"ours@norot-{kind}",
                ck,
                "val",
                "drawer",
                seed,
                None,
                args.episodes,
                "franka",
                objects=objs,
            )
            for r in read_jsonl(p):
                keep = ("object", "seed", "success", "opening")
                lines.append(json.dumps({k: r[k] for k in keep}))
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
