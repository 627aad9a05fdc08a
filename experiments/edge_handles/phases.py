"""Diagnostic: the state teacher's phase (``StateTeacher.label(scene).phase``) at every
step of a student's own episodes on chosen objects, printed as counts and as the sequence
of phases. Run from the repository root, e.g.
``MUJOCO_GL=egl python results/manipulation_cpu/edge_handles/phases.py shipped val_drawer
cab_drawer_f070_s300010,cab_drawer_f070_s300020 0`` (checkpoint or ``shipped``, split,
objects, evaluation seed)."""

import collections
import dataclasses
import sys

from hiddenkin.assets import load_split
from hiddenkin.eval.manipulation import episode_seed
from hiddenkin.experts.teacher import StateTeacher
from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
from hiddenkin.learning.wrapper import BeliefVecEnv

ck = sys.argv[1]
split = sys.argv[2]
names = sys.argv[3].split(",")
seed = int(sys.argv[4]) if len(sys.argv) > 4 else 0
ck = shipped_policy_path() if ck == "shipped" else ck
pol = StudentPolicy.load(ck)
cfg = pol.config
objs = [o for o in load_split(split) if o.name in names]
n = len(objs)
cfg = dataclasses.replace(cfg, env=dataclasses.replace(cfg.env, num_envs=n), device="cpu")
env = BeliefVecEnv(cfg, seed=seed, objects=objs, terminate_on_success=False, teacher=None)
T = StateTeacher()
td = env.reset_to(list(range(n)), [episode_seed(o.name, seed) for o in objs])
trace = [[] for _ in range(n)]
for _ in range(cfg.env.episode_length):
    for i, e in enumerate(env.venv.envs):
        lab = T.label(e.scene)
        trace[i].append(lab.phase)
    td, _, _, ex = env.step(pol.act(td))
for i, o in enumerate(objs):
    p = o.params
    h = p["parts"][p["target"]]["handle"]["kind"]
    c = collections.Counter(trace[i])
    first = {ph: trace[i].index(ph) for ph in c}
    # compress the phase sequence
    seq = [trace[i][0]]
    for ph in trace[i][1:]:
        if ph != seq[-1]:
            seq.append(ph)
    print(o.name, h, dict(c), "first", first, "seq", ">".join(seq[:30]))
env.close()
