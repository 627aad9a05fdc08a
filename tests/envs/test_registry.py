"""Every registered id passes gymnasium's env checker (small clouds, short episodes)."""

import warnings

import gymnasium as gym
import pytest
from gymnasium.utils.env_checker import check_env

import hiddenkin.envs
from hiddenkin.sim.tracking import TrackerConfig

TINY = dict(
    robot="gripper",
    max_objects=2,
    num_points=128,
    num_tracks=8,
    camera_size=32,
    episode_length=4,
    tracker=TrackerConfig.exact(8),
)


def test_ids_are_registered_on_import():
    assert set(hiddenkin.envs.ENV_IDS) <= set(gym.registry)
    assert {
        "hiddenkin/OpenDoor-v0",
        "hiddenkin/OpenDrawer-v0",
        "hiddenkin/OpenPart-v0",
        "hiddenkin/ArticuRiddle-v0",
    } <= set(hiddenkin.envs.ENV_IDS)
    assert hiddenkin.envs.register_envs() == list(hiddenkin.envs.ENV_IDS)  # idempotent


@pytest.mark.parametrize("env_id", list(hiddenkin.envs.ENV_IDS))
@pytest.mark.parametrize("obs_mode", ["pointcloud", "state"])
def test_check_env(env_id, obs_mode):
    env = gym.make(env_id, obs_mode=obs_mode, **TINY)
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(env.unwrapped)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    env.close()


def test_pools_hold_the_right_kinds():
    kinds = {}
    for env_id in ("hiddenkin/OpenDoor-v0", "hiddenkin/OpenDrawer-v0"):
        env = gym.make(env_id, **TINY).unwrapped
        kinds[env_id] = {env.pool[i].kind for i in range(len(env.pool))}
    assert kinds == {"hiddenkin/OpenDoor-v0": {"door"}, "hiddenkin/OpenDrawer-v0": {"drawer"}}
    both = gym.make("hiddenkin/OpenPart-v0", **TINY).unwrapped
    assert {both.pool[i].kind for i in range(len(both.pool))} == {"door", "drawer"}
