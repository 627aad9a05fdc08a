"""Configuration validation: bad values fail with an error naming the field."""

import math

import pytest

from hiddenkin.envs.config import OpenPartConfig, RandomizationConfig, RewardConfig


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"robot": "ur5"}, "robot"),
        ({"obs_mode": "rgb"}, "obs_mode"),
        ({"splits": ("nope",)}, "split"),
        ({"splits": ()}, "split"),
        ({"num_points": 0}, "num_points"),
        ({"num_tracks": -1}, "num_tracks"),
        ({"episode_length": 0}, "episode_length"),
        ({"control_substeps": 0}, "control_substeps"),
        ({"timestep": 0.0}, "timestep"),
        ({"max_objects": 0}, "max_objects"),
        ({"objects": ()}, "objects"),
    ],
)
def test_open_part_config_rejects(kw, field):
    with pytest.raises(ValueError, match=field):
        OpenPartConfig(**kw)


@pytest.mark.parametrize(
    "kw, field",
    [
        ({"object_pos_range": -0.1}, "object_pos_range"),
        ({"object_yaw_range": 4.0}, "object_yaw_range"),
        ({"depth_noise": math.nan}, "depth_noise"),
        ({"initial_q_range": 1.0}, "initial_q_range"),
    ],
)
def test_randomization_config_rejects(kw, field):
    with pytest.raises(ValueError, match=field):
        RandomizationConfig(**kw)


def test_reward_config_rejects():
    with pytest.raises(ValueError, match="lambda_dist"):
        RewardConfig(lambda_dist=-1)
    with pytest.raises(ValueError, match="bonus_drawer"):
        RewardConfig(bonus_drawer=0)


def test_defaults_follow_the_paper():
    c = OpenPartConfig()
    r = c.randomization
    assert c.num_points == 4000
    assert r.object_pos_range == 0.05 and abs(r.object_yaw_range - math.radians(15)) < 1e-12
    assert RandomizationConfig.none().depth_noise == 0.0
