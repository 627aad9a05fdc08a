"""Diagnostic (not a method): which part of the shipped student's action loses a held
edge handle? The student drives every val drawer with an edge handle; at the steps whose
state teacher's phase is ``holding`` (fingers closed on the handle, pulling) one part of
its action is replaced by the teacher's label of the same state:

- ``none``: nothing (the student's own episodes);
- ``trans``: the translation (how it pulls);
- ``rot``: the rotation (how it turns the hand while it pulls);
- ``both``: translation and rotation (its gripper command is kept).

Episodes start as the harness's (``episode_seed``, evaluation seeds 0-2). Run from the
repository root: ``MUJOCO_GL=egl python results/manipulation_cpu/edge_handles/holdswap.py
[MODES]`` (default ``none,trans,rot,both``); prints, per mode, the episodes opened and the
objects left shut (with how many of their three episodes), and appends the lines to
``holdswap.md`` beside this file.
"""

import collections
import dataclasses
import sys
from pathlib import Path

import torch

from hiddenkin.assets import load_split
from hiddenkin.eval.manipulation import episode_seed
from hiddenkin.experts.teacher import StateTeacher
from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
from hiddenkin.learning.wrapper import BeliefVecEnv

HERE = Path(__file__).parent
PARTS = {"none": [], "trans": [0, 1, 2], "rot": [3, 4, 5], "both": [0, 1, 2, 3, 4, 5]}


def main() -> None:
    modes = sys.argv[1].split(",") if len(sys.argv) > 1 else list(PARTS)
    pol = StudentPolicy.load(shipped_policy_path())
    objs = [
        o
        for o in load_split("val_drawer")
        if o.params["parts"][o.params["target"]]["handle"]["kind"] == "edge"
    ]
    n = len(objs)
    env_cfg = dataclasses.replace(pol.config.env, num_envs=n)
    cfg = dataclasses.replace(pol.config, env=env_cfg, device="cpu")
    phase = StateTeacher()
    for mode in modes:
        cols = PARTS[mode]
        opened, shut = 0, collections.Counter()
        for seed in (0, 1, 2):
            env = BeliefVecEnv(
                cfg, seed=seed, objects=objs, terminate_on_success=False, teacher="state"
            )
            td = env.reset_to(list(range(n)), [episode_seed(o.name, seed) for o in objs])
            done = {}
            for _ in range(cfg.env.episode_length):
                a = pol.act(td).clone()
                label = td["teacher"]
                hold = torch.tensor(
                    [phase.label(e.scene).phase == "holding" for e in env.venv.envs]
                )
                for j in cols:
                    a[hold, j] = label[hold, j]
                td, _, _, extras = env.step(a)
                for r in extras["episodes"]:
                    done.setdefault(r.env, r)
            env.close()
            for r in done.values():
                opened += r.success
                shut[r.object] += not r.success
        shut = {k: v for k, v in shut.items() if v}
        line = f"{mode}: {opened} of {3 * n} opened; shut {shut}"
        print(line, flush=True)
        with open(HERE / "holdswap.md", "a") as f:
            f.write(line + "\n\n")


if __name__ == "__main__":
    main()
