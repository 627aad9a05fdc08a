"""The environments on an arm from an MJCF file: the ur6 by name and by path, end to end."""

import numpy as np
import pytest

from hiddenkin.envs.config import OpenPartConfig
from hiddenkin.envs.task import OpenPartEnv
from hiddenkin.experts.scripted import ScriptedExpert
from hiddenkin.sim.robots import robot_spec
from hiddenkin.sim.ur6 import write_ur6


def _expert_episode(env: OpenPartEnv, seed: int) -> dict:
    obs, _ = env.reset(seed=seed)
    expert = ScriptedExpert(env.scene)
    for _ in range(env.config.episode_length):
        obs, _, term, trunc, info = env.step(np.concatenate(expert.act()))
        assert env.observation_space.contains(obs)
        if term or trunc:
            break
    return info


@pytest.mark.parametrize("split", ["val_door", "val_drawer"])
def test_the_expert_opens_a_door_and_a_drawer_with_the_ur6(split):
    env = OpenPartEnv(robot="ur6", splits=(split,), max_objects=1, obs_mode="state", num_tracks=32)
    assert env.observation_space["proprio"].shape == (2 * 10 + 10 + 3,)
    assert env.proprio_names[2] == "qpos/shoulder_pan"
    out = _expert_episode(env, seed=0)
    assert not out["fault"] and out["success"], out


def test_the_ur6_by_path_is_the_same_environment(tmp_path):
    spec = robot_spec(str(write_ur6(tmp_path)), "ee", "finger0,finger1")
    kw = dict(splits=("val_drawer",), max_objects=1, num_points=128, camera_size=16)
    obs = []
    for robot in ("ur6", spec):
        env = OpenPartEnv(OpenPartConfig(robot=robot, **kw))
        o, _ = env.reset(seed=3)
        rng = np.random.default_rng(0)
        for _ in range(5):
            o, *_ = env.step(rng.uniform(env.action_space.low, env.action_space.high))
        obs.append(o)
    for k in obs[0]:
        np.testing.assert_array_equal(obs[0][k], obs[1][k], err_msg=k)


def test_a_bad_robot_is_refused_by_the_config(tmp_path):
    with pytest.raises(ValueError, match="must be one of .* or an MJCF file"):
        OpenPartConfig(robot="kuka")
    with pytest.raises(ValueError, match="does not exist"):
        OpenPartConfig(robot=str(tmp_path / "arm.xml"))
