"""Diagnostic (not a method): does the state teacher's drawer lead (how far ahead of the
measured opening its hold commands the drawer: 4.5 cm on the Franka) pull edge handles
out of the hand? The teacher's own labels are executed on every val drawer with an edge
handle, at the harness's episode seeds 0-2, with the default lead and with shorter ones.
Run from the repository root: ``MUJOCO_GL=egl python
results/manipulation_cpu/edge_handles/lead.py``; writes ``lead.jsonl`` (lead, object,
seed, success, opening) beside this file and prints a count per lead."""

import dataclasses
import json
from pathlib import Path

import torch

from hiddenkin.assets import load_split
from hiddenkin.eval.manipulation import episode_seed
from hiddenkin.experts.teacher import StateTeacher, TeacherParams
from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
from hiddenkin.learning.wrapper import BeliefVecEnv

HERE = Path(__file__).parent
LEADS = (0.045, 0.025, 0.015)


def main() -> None:
    cfg = StudentPolicy.load(shipped_policy_path()).config
    objs = [
        o
        for o in load_split("val_drawer")
        if o.params["parts"][o.params["target"]]["handle"]["kind"] == "edge"
    ]
    n = len(objs)
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=n), device="cpu")
    rows = []
    for lead in LEADS:
        for seed in (0, 1, 2):
            env = BeliefVecEnv(cfg, seed=seed, objects=objs, terminate_on_success=False)
            env.teacher = StateTeacher(
                params=TeacherParams(lead_dist_robot={"gripper": 0.03, "franka": lead})
            )
            td = env.reset_to(list(range(n)), [episode_seed(o.name, seed) for o in objs])
            label = torch.as_tensor(env._labels(env._raw), dtype=torch.float32)
            for _ in range(cfg.env.episode_length):
                td, _, _, extras = env.step(label)
                label = td["teacher"]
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
    (HERE / "lead.jsonl").write_text("".join(json.dumps(r) + "\n" for r in rows))
    for lead in LEADS:
        got = [r for r in rows if r["lead"] == lead]
        shut = sorted({r["object"] for r in got if not r["success"]})
        print(f"lead {lead} m: {sum(r['success'] for r in got)} of {len(got)} opened; shut {shut}")


if __name__ == "__main__":
    main()
