"""Diagnostic (not a method): does the state teacher's drawer lead (how far ahead of the
measured opening its hold commands the drawer: 4.5 cm on the Franka) pull edge handles
out of the hand? The teacher's own labels are executed on every val drawer with an edge
handle, at the harness's episode seeds 0-2, with the default lead and with shorter ones
(the environments are the shipped student's configuration).

Run from the repository root::

    MUJOCO_GL=egl python -m experiments.edge_handles.lead [--out FILE]

writes ``--out`` (default ``results/manipulation_cpu/edge_handles/lead.jsonl``: lead,
object, seed, success, opening) and prints a count per lead."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from experiments.common import (
    RESULTS,
    SEEDS,
    checkpoint_path,
    eval_config,
    objects_with_handles,
    start_episodes,
)
from hiddenkin.experts.teacher import StateTeacher, TeacherParams
from hiddenkin.learning.policy import StudentPolicy

OUT = RESULTS / "edge_handles" / "lead.jsonl"
LEADS = (0.045, 0.025, 0.015)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.edge_handles.lead", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--out", type=Path, default=OUT, help="the episodes (JSONL)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    objs = objects_with_handles("val_drawer", ["edge"])
    cfg = eval_config(StudentPolicy.load(checkpoint_path("shipped")).config, len(objs))
    rows = []
    for lead in LEADS:
        params = TeacherParams(lead_dist_robot={"gripper": 0.03, "franka": lead})
        for seed in SEEDS:
            env, td = start_episodes(cfg, objs, seed, teacher=StateTeacher(params=params))
            for _ in range(cfg.env.episode_length):
                td, _, _, extras = env.step(td["teacher"])
                for r in extras["episodes"]:
                    rows.append(
                        {
                            "lead": lead,
                            "object": r.object,
                            "seed": seed,
                            "success": r.success,
                            "opening": round(r.opening, 4),
                        }
                    )
            env.close()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    for lead in LEADS:
        got = [r for r in rows if r["lead"] == lead]
        shut = sorted({r["object"] for r in got if not r["success"]})
        print(f"lead {lead} m: {sum(r['success'] for r in got)} of {len(got)} opened; shut {shut}")


if __name__ == "__main__":
    main()
