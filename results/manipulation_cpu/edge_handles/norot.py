"""Diagnostic (not a method): ours' three students on the val drawers with edge (or bar)
handles, each at its own evaluation seed, with the rotation part of their action zeroed
while the gripper command is closed (a drawer's hold needs none). Compare with the same
episodes in ``runs/val_full`` (the README's val_full command). Run from the repository
root: ``MUJOCO_GL=egl python results/manipulation_cpu/edge_handles/norot.py edge``;
writes ``norot_edge.jsonl`` beside this file."""

import dataclasses
import json
import sys
from pathlib import Path

from hiddenkin.assets import load_split
from hiddenkin.eval.manipulation import episode_seed
from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
from hiddenkin.learning.wrapper import BeliefVecEnv

R = "results/manipulation_cpu/"
cks = [shipped_policy_path(), R + "ours_s1.pt", R + "ours_s2.pt"]
kind = sys.argv[1]  # edge | bar
objs = [
    o
    for o in load_split("val_drawer")
    if o.params["parts"][o.params["target"]]["handle"]["kind"] == kind
]
out = open(Path(__file__).parent / f"norot_{kind}.jsonl", "w")
for seed, ck in enumerate(cks):
    pol = StudentPolicy.load(ck)
    cfg = pol.config
    n = 8
    cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=n), device="cpu")
    env = BeliefVecEnv(cfg, seed=seed, objects=objs, terminate_on_success=False, teacher=None)
    for start in range(0, len(objs), n):
        wave = list(range(start, min(start + n, len(objs))))
        rows = wave + [wave[0]] * (n - len(wave))
        td = env.reset_to(rows, [episode_seed(objs[i].name, seed) for i in rows])
        recs = {}
        for _ in range(cfg.env.episode_length):
            a = pol.act(td).clone()
            closed = a[:, 6] < 0
            a[closed, 3:6] = 0.0
            td, _, _, ex = env.step(a)
            for r in ex["episodes"]:
                recs.setdefault(r.env, r)
            if len(recs) == n:
                break
        for j, i in enumerate(wave):
            r = recs[j]
            out.write(
                json.dumps(
                    {
                        "object": objs[i].name,
                        "seed": seed,
                        "success": bool(r.success),
                        "opening": r.opening,
                    }
                )
                + "\n"
            )
            out.flush()
    env.close()
