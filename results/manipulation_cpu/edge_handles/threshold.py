"""Diagnostic (not a method): does the shipped student open edge handles if it closes its
fingers earlier? Its gripper command is a regression of the teacher's +1 / -1 label and
is executed as a decision at 0; here the decision is moved to ``tau`` (close when
``a[6] < tau``), so a command that hovers at +0.1..+0.6 where the teacher's label has
turned to closing closes the fingers at ``tau = 0.6``. Episodes start as the harness's
(``episode_seed``, evaluation seeds 0-2).

Run from the repository root: ``MUJOCO_GL=egl python
results/manipulation_cpu/edge_handles/threshold.py SPLIT KINDS TAUS``, e.g. ``val_drawer
edge 0,0.3,0.6`` or ``val_door edge,knob 0,0.3,0.6``; prints, per ``tau``, the episodes
opened and the objects left shut (with how many of their three episodes), and appends the
lines to ``threshold.md`` beside this file.
"""

import collections
import dataclasses
import sys
from pathlib import Path

from hiddenkin.assets import load_split
from hiddenkin.eval.manipulation import episode_seed
from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
from hiddenkin.learning.wrapper import BeliefVecEnv

HERE = Path(__file__).parent


def main() -> None:
    split, kinds = sys.argv[1], sys.argv[2].split(",")
    taus = [float(x) for x in sys.argv[3].split(",")]
    pol = StudentPolicy.load(shipped_policy_path())
    objs = [
        o
        for o in load_split(split)
        if o.params["parts"][o.params["target"]]["handle"]["kind"] in kinds
    ]
    n = len(objs)
    env_cfg = dataclasses.replace(pol.config.env, num_envs=n)
    cfg = dataclasses.replace(pol.config, env=env_cfg, device="cpu")
    for tau in taus:
        opened, shut = 0, collections.Counter()
        for seed in (0, 1, 2):
            env = BeliefVecEnv(cfg, seed=seed, objects=objs, terminate_on_success=False)
            td = env.reset_to(list(range(n)), [episode_seed(o.name, seed) for o in objs])
            done = {}
            for _ in range(cfg.env.episode_length):
                a = pol.act(td).clone()
                a[:, 6] = a[:, 6] - tau
                td, _, _, extras = env.step(a)
                for r in extras["episodes"]:
                    done.setdefault(r.env, r)
            env.close()
            for r in done.values():
                opened += r.success
                shut[r.object] += not r.success
        shut = {k: v for k, v in shut.items() if v}
        line = f"{split} {kinds} tau={tau}: {opened} of {3 * n}; shut {shut}"
        print(line, flush=True)
        with open(HERE / "threshold.md", "a") as f:
            f.write(line + "\n\n")


if __name__ == "__main__":
    main()
