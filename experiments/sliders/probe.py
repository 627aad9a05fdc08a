"""Diagnostic (not a method): where a student moves the hand while it holds the handle of
a sideways-sliding ``door_slides`` ArticuRiddle door, split along the door's true slide
axis (the probe that opens it) and along the panel's outward normal (the pull a hinged
door of that look would take). One evaluation seed per training (seed s runs training
s), the harness's episode seeds, 200 steps; the state teacher's phase says when the hand
holds.

Run from the repository root::

    MUJOCO_GL=egl python -m experiments.sliders.probe ROW[:EDIT] ... \\
        [--checkpoint ROW=PATH[,PATH...]] [--cache DIR] [--out FILE]

ROW a row of ``focus`` (a recipe name, ``experiments.sliders.rows.ROWS``); EDIT one of
:data:`EDITS`, see :func:`travel`. Episodes are kept in ``--cache`` (default
``runs/slider_probe``, as ``ROW_EDIT_sSEED.json`` with ROW the harness row) and reused;
the table goes to ``--out`` (default ``results/manipulation_cpu/sliders/probe.md``). Per
row: the mean holding steps per episode, the mean hand travel while holding along the
slide axis (either way), the part of it towards closed (against the opening direction,
into the stop), the travel outward, the hand's mean turn per holding step, the episodes
whose holding travel along the slide axis exceeds 5 cm, and those opened past 0.2 m.
Travel is summed step by step: a hand that goes and comes back counts both ways.
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

import numpy as np
import torch

from experiments.common import (
    RESULTS,
    RUNS,
    eval_config,
    parse_row_checkpoints,
    row_checkpoints,
    start_episodes,
)
from experiments.sliders.rows import door_slides_doors, rows_named, sideways
from hiddenkin.experts.teacher import StateTeacher
from hiddenkin.learning.policy import StudentPolicy
from hiddenkin.sim.transforms import quat_angle

OUT = RESULTS / "sliders" / "probe.md"
CACHE = RUNS / "slider_probe"

EDITS = ("none", "teacher-rot", "zero-rot")


def travel(checkpoint, objs, seed: int, edit: str = "none") -> list[dict]:
    """Per episode: holding steps, hand travel while holding along the slide axis and
    outward (m), the hand's turn while holding (rad), final opening (m). ``edit`` changes
    the rotation of the student's action at the holding steps: the state teacher's label
    (``teacher-rot``, which knows the joint) or none at all (``zero-rot``)."""
    pol = StudentPolicy.load(checkpoint)
    n = len(objs)
    cfg = eval_config(pol.config, n)
    env, td = start_episodes(cfg, objs, seed, teacher="state" if edit == "teacher-rot" else None)
    teacher = StateTeacher()
    scenes = [e.scene for e in env.venv.envs]
    axes = [s.joint_world().axis for s in scenes]
    normals = [s.front_normal_world() for s in scenes]
    out = [{"hold": 0, "slide": 0.0, "back": 0.0, "out": 0.0, "turn": 0.0} for _ in range(n)]
    for _ in range(cfg.env.episode_length):
        before = [s.robot.ee_pose(s.data) for s in scenes]
        holding = [teacher.label(s).phase == "holding" for s in scenes]
        a = pol.act(td).clone()
        hold = torch.tensor(holding)
        if edit == "teacher-rot":
            a[hold, 3:6] = td["teacher"][hold, 3:6]
        elif edit == "zero-rot":
            a[hold, 3:6] = 0.0
        td, _, _, _ = env.step(a)
        for i, s in enumerate(scenes):
            if holding[i]:
                pos, quat = s.robot.ee_pose(s.data)
                d = pos - before[i][0]
                out[i]["turn"] += float(quat_angle(quat, before[i][1]))
                out[i]["hold"] += 1
                along = float(d @ axes[i])  # + opens the door
                out[i]["slide"] += abs(along)
                out[i]["back"] += max(-along, 0.0)
                out[i]["out"] += abs(float(d @ normals[i]))
    for i, s in enumerate(scenes):
        out[i]["q"] = s.target_q()
    env.close()
    return out


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.sliders.probe", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("specs", nargs="+", metavar="ROW[:EDIT]", help=f"EDIT one of {EDITS}")
    p.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="ROW=PATH[,PATH...]",
        help="a row's students, one per seed, instead of its recipe's committed ones",
    )
    p.add_argument("--cache", type=Path, default=CACHE, help="episode cache folder")
    p.add_argument("--out", type=Path, default=OUT, help="the table (markdown)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    specs = []
    for spec in args.specs:
        name, _, edit = spec.partition(":")
        edit = edit or "none"
        if edit not in EDITS:
            raise SystemExit(f"unknown edit {edit!r} in {spec!r}: one of {EDITS}")
        specs.append((spec, rows_named([name])[0], edit))
    checkpoints = row_checkpoints([r for _, r, _ in specs], parse_row_checkpoints(args.checkpoint))
    objs = [o for o in door_slides_doors() if sideways(o)]
    lines = [
        f"Hand travel while holding, on the {len(objs)} sideways `door_slides` ArticuRiddle "
        "doors, one evaluation seed per training (`experiments/sliders/probe.py`).",
        "",
        "| Row | rotation while holding | episodes | holding steps | travel along slide (cm) "
        "| of it towards closed (cm) | travel outward (cm) | turn (deg per holding step) "
        "| slide travel > 5 cm | opened > 0.2 m |",
        "|---|---|---|---|---|---|---|---|---|---|",
    ]
    for spec, row, edit in specs:
        eps = []
        for seed, ck in enumerate(checkpoints[row.name]):
            cache = args.cache / f"{row.harness}_{edit}_s{seed}.json"
            if not cache.exists():
                cache.parent.mkdir(parents=True, exist_ok=True)
                tmp = cache.with_suffix(".tmp")
                tmp.write_text(json.dumps(travel(ck, objs, seed, edit)))
                tmp.replace(cache)
            eps += json.loads(cache.read_text())
            print(spec, seed, "done", flush=True)
        held = [e for e in eps if e["hold"]]
        turn = sum(e["turn"] for e in held) / max(sum(e["hold"] for e in held), 1)
        lines.append(
            f"| {row.harness} | {edit} | {len(eps)} | {np.mean([e['hold'] for e in eps]):.0f} | "
            f"{100 * np.mean([e['slide'] for e in held]):.1f} | "
            f"{100 * np.mean([e['back'] for e in held]):.1f} | "
            f"{100 * np.mean([e['out'] for e in held]):.1f} | {math.degrees(turn):.2f} | "
            f"{sum(e['slide'] > 0.05 for e in eps)} | {sum(e['q'] > 0.2 for e in eps)} |"
        )
        print(lines[-1], flush=True)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
