"""The depth sensor setting of training: ``--depth-sensor`` and the ``ours-sim2real``
recipe reach the environments, and the names agree with the simulation's presets."""

import os
from dataclasses import asdict

os.environ.setdefault("MUJOCO_GL", "egl")

import pytest  # noqa: E402

from hiddenkin.learning.config import (  # noqa: E402
    DEPTH_SENSORS,
    EnvSettings,
    config_from_dict,
    config_to_dict,
)
from hiddenkin.learning.recipes import recipe_config  # noqa: E402
from hiddenkin.sim.depth_sensor import SENSOR_PRESETS, DepthSensorModel  # noqa: E402


def test_names_agree_and_bad_names_fail():
    assert DEPTH_SENSORS == SENSOR_PRESETS
    with pytest.raises(ValueError, match="EnvSettings.depth_sensor"):
        EnvSettings(depth_sensor="kinect")


def test_recipe_and_flag_turn_the_sensor_on():
    from hiddenkin.cli import build_parser
    from hiddenkin.commands.train import train_config

    cfg = recipe_config("ours-sim2real", 0)
    assert cfg.env.depth_sensor == "d455"
    assert config_from_dict(config_to_dict(cfg)).env.depth_sensor == "d455"
    argv = ["train", "--out", "x", "--depth-sensor", "d455"]
    assert train_config(build_parser(argv).parse_args(argv)).env.depth_sensor == "d455"
    argv = ["train", "--out", "x"]
    assert train_config(build_parser(argv).parse_args(argv)).env.depth_sensor is None


def test_wrapper_builds_envs_with_the_sensor():
    from hiddenkin.learning.config import preset
    from hiddenkin.learning.wrapper import BeliefVecEnv

    env_kw = {"num_envs": 1, "max_objects": 1, "num_points": 32, "camera_size": 16}
    for sensor, expected in ((None, None), ("d455", DepthSensorModel.d455())):
        cfg = preset("cpu", env={**env_kw, "depth_sensor": sensor})
        env = BeliefVecEnv(cfg, seed=0, teacher=None, belief=False)
        try:
            assert env.venv.envs[0].sensor == expected
            assert env.cfg["randomization"]["sensor"] == (
                None if expected is None else asdict(expected)
            )
        finally:
            env.close()
