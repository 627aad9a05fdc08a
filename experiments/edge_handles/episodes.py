"""The episode loop that ``threshold`` and ``holdswap`` share: a student (the shipped one
unless told) on the objects of a split with given handle kinds, at the harness's episode
seeds of evaluation seeds 0-2, with its action edited at every step."""

from __future__ import annotations

import collections
from collections.abc import Callable
from pathlib import Path

from experiments.common import (
    SEEDS,
    checkpoint_path,
    eval_config,
    objects_with_handles,
    start_episodes,
)
from hiddenkin.learning.policy import StudentPolicy

__all__ = ["edited_episodes"]


def edited_episodes(
    split: str, kinds: list[str], edit: Callable, checkpoint: str | Path = "shipped"
) -> tuple[int, int, dict]:
    """Run the episodes; ``edit(a, td, env)`` changes the ``(N, 7)`` actions ``a`` in
    place before each step (``td["teacher"]``: the state teacher's labels). Returns
    (episodes opened, episodes, {object: times shut})."""
    pol = StudentPolicy.load(checkpoint_path(checkpoint))
    objs = objects_with_handles(split, kinds)
    cfg = eval_config(pol.config, len(objs))
    opened, shut = 0, collections.Counter()
    for seed in SEEDS:
        env, td = start_episodes(cfg, objs, seed, teacher="state")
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
    return opened, len(SEEDS) * len(objs), {k: v for k, v in shut.items() if v}
