"""The episode loop that ``threshold.py`` and ``holdswap.py`` share: the shipped student
on the objects of a split with given handle kinds, at the harness's episode seeds 0-2,
with its action edited at every step."""

import collections
import dataclasses
from collections.abc import Callable
from pathlib import Path

from hiddenkin.assets import load_split
from hiddenkin.eval.manipulation import episode_seed
from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
from hiddenkin.learning.wrapper import BeliefVecEnv


def edited_episodes(split: str, kinds: list[str], edit: Callable) -> tuple[int, int, dict]:
    """Run the episodes; ``edit(a, td, env)`` changes the ``(N, 7)`` actions ``a`` in
    place before each step. Returns (episodes opened, episodes, {object: times shut})."""
    pol = StudentPolicy.load(shipped_policy_path())
    objs = [
        o
        for o in load_split(split)
        if o.params["parts"][o.params["target"]]["handle"]["kind"] in kinds
    ]
    n = len(objs)
    env_cfg = dataclasses.replace(pol.config.env, num_envs=n)
    cfg = dataclasses.replace(pol.config, env=env_cfg, device="cpu")
    opened, shut = 0, collections.Counter()
    for seed in (0, 1, 2):
        env = BeliefVecEnv(
            cfg, seed=seed, objects=objs, terminate_on_success=False, teacher="state"
        )
        td = env.reset_to(list(range(n)), [episode_seed(o.name, seed) for o in objs])
        done = {}
        for _ in range(cfg.env.episode_length):
            a = pol.act(td).clone()
            edit(a, td, env)
            td, _, _, extras = env.step(a)
            for r in extras["episodes"]:
                done.setdefault(r.env, r)
        env.close()
        for r in done.values():
            opened += r.success
            shut[r.object] += not r.success
    return opened, 3 * n, {k: v for k, v in shut.items() if v}


def report(line: str, name: str) -> None:
    """Print ``line`` and append it to the file ``name`` beside this one."""
    print(line, flush=True)
    with open(Path(__file__).parent / name, "a") as f:
        f.write(line + "\n\n")
