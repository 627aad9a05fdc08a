"""End to end: the privileged expert opens doors and drawers through the env's action API."""

import numpy as np
import pytest

from hiddenkin.envs.task import OpenPartEnv
from hiddenkin.experts.scripted import ScriptedExpert


def run_expert(env: OpenPartEnv, seed: int) -> dict:
    obs, _ = env.reset(seed=seed)
    expert = ScriptedExpert(env.scene)
    total, paid = 0.0, 0.0
    for _ in range(env.config.episode_length):
        pos, quat, fingers = expert.act()
        obs, r, term, trunc, info = env.step(np.concatenate([pos, quat, fingers]))
        total += r
        paid += info["reward_succ"]
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
    return dict(info, ret=total, paid=paid)


@pytest.mark.parametrize("split", ["train_door", "train_drawer"])
def test_expert_opens_parts_with_the_gripper(split):
    env = OpenPartEnv(
        robot="gripper",
        splits=(split,),
        max_objects=3,
        obs_mode="state",
        num_tracks=32,
        episode_length=200,
    )
    out = run_expert(env, seed=0)
    assert not out["fault"] and out["success"], out
    assert out["paid"] == 1.0  # the bonus is paid exactly once


@pytest.mark.slow
@pytest.mark.parametrize("split", ["train_door", "train_drawer"])
def test_expert_opens_parts_with_the_franka(split):
    env = OpenPartEnv(
        robot="franka",
        splits=(split,),
        max_objects=6,
        obs_mode="state",
        num_tracks=32,
        episode_length=300,
    )
    wins = [run_expert(env, seed)["success"] for seed in range(4)]
    assert sum(wins) >= 2, wins
