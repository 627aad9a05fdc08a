"""The policy's action box and the run configuration."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.learning.actions import DeltaActionConfig, absolute_to_delta, delta_to_absolute
from hiddenkin.learning.config import (
    METHODS,
    TrainConfig,
    config_from_dict,
    config_to_dict,
    preset,
)
from hiddenkin.sim.robots import FINGER_MAX


def _unit(v):
    v = np.asarray(v, float)
    return v / np.linalg.norm(v)


@settings(max_examples=40, deadline=None)
@given(
    d=st.lists(st.floats(-1, 1), min_size=7, max_size=7),
    q=st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1),
    p=st.lists(st.floats(-1, 1), min_size=3, max_size=3),
)
def test_delta_round_trip(d, q, p):
    d = np.array([d])
    q = _unit(q)[None]
    p = np.array([p])
    # a linear gripper round-trips every command
    cfg = DeltaActionConfig(binary_gripper=False)
    a = delta_to_absolute(d, p, q, cfg)
    assert np.isclose(np.linalg.norm(a[0, 3:7]), 1.0)
    assert 0 <= a[0, 7] <= FINGER_MAX and a[0, 7] == a[0, 8]
    back = absolute_to_delta(a, p, q, cfg)
    np.testing.assert_allclose(back, d, atol=1e-7)
    # the default one executes the command's sign: fully open at >= 0, closed below
    cfg = DeltaActionConfig()
    a = delta_to_absolute(d, p, q, cfg)
    assert a[0, 7] == a[0, 8] == (FINGER_MAX if d[0, 6] >= 0 else 0.0)
    back = absolute_to_delta(a, p, q, cfg)
    np.testing.assert_allclose(back[:, :6], d[:, :6], atol=1e-7)
    assert back[0, 6] == (1.0 if d[0, 6] >= 0 else -1.0)


def test_absolute_targets_beyond_the_box_are_clipped_per_component():
    cfg = DeltaActionConfig(max_translation=0.05, max_rotation=0.1)
    p = np.zeros((1, 3))
    q = np.array([[1.0, 0, 0, 0]])
    far = np.array([[1.0, 0.02, -1.0, 1, 0, 0, 0, FINGER_MAX, FINGER_MAX]])
    d = absolute_to_delta(far, p, q, cfg)
    np.testing.assert_allclose(d[0, :3], [1.0, 0.4, -1.0])
    assert d[0, 6] == pytest.approx(1.0)
    # a half turn about z reads as the largest rotation the box allows about z
    turn = np.array([[0, 0, 0, 0, 0, 0, 1.0, 0, 0]])
    d = absolute_to_delta(turn, p, q, cfg)
    np.testing.assert_allclose(d[0, 3:6], [0, 0, 1.0], atol=1e-9)
    assert d[0, 6] == pytest.approx(-1.0)


def test_action_errors_name_the_problem():
    cfg = DeltaActionConfig()
    with pytest.raises(ValueError, match=r"delta must be \(N, 7\)"):
        delta_to_absolute(np.zeros((1, 6)), np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), cfg)
    with pytest.raises(ValueError, match="finite"):
        delta_to_absolute(
            np.full((1, 7), np.nan), np.zeros((1, 3)), np.array([[1.0, 0, 0, 0]]), cfg
        )
    with pytest.raises(ValueError, match="max_translation"):
        DeltaActionConfig(max_translation=0.0)


def test_presets_and_round_trip():
    cpu = preset("cpu")
    paper = preset("paper", method="partmanip", seed=3)
    assert cpu.env.num_points < paper.env.num_points == 4000
    assert paper.belief.num_particles == 200 and paper.method == "partmanip"
    assert paper.preset == "paper" and paper.flow_source == "none"
    for cfg in (cpu, paper):
        assert config_from_dict(config_to_dict(cfg)) == cfg
    assert {preset("cpu", method=m).flow_source for m in METHODS} == {
        "posterior",
        "prior",
        "observed",
        "none",
    }
    assert preset("cpu", env={"robot": "gripper"}).env.num_points == cpu.env.num_points


def test_config_errors_name_the_field():
    with pytest.raises(ValueError, match="unknown preset"):
        preset("gpu")
    with pytest.raises(ValueError, match="method must be one of"):
        TrainConfig(method="nap")
    with pytest.raises(ValueError, match="LatentConfig.history must be an integer >= 5"):
        preset("cpu", latent={"history": 4})  # two convolutions of kernel 3 need 5 steps
    with pytest.raises(ValueError, match=r"unknown EnvSettings field\(s\) \['nope'\]"):
        config_from_dict({"env": {"nope": 1}})
    with pytest.raises(ValueError, match="num_envs"):
        preset("cpu", env={"num_envs": 0})
    with pytest.raises(ValueError, match="beta0"):
        preset("cpu", dagger={"beta0": 2.0})
    for bad in ((1.0,) * 6, (1.0,) * 6 + (-1.0,), (0.0,) * 7, (1.0,) * 6 + (float("nan"),)):
        with pytest.raises(ValueError, match="DaggerConfig.action_weights must be 7"):
            preset("cpu", dagger={"action_weights": bad})


def test_weighted_behaviour_loss_is_the_brute_force_weighted_mean():
    """All ones: the library's mean squared error, exactly; other weights: the mean over
    the batch of ``sum_j w_j e_j^2 / 7``, written out element by element."""
    import torch

    from hiddenkin.learning.dagger import DAgger

    g = torch.Generator().manual_seed(0)
    a, t = torch.randn(5, 7, generator=g), torch.randn(5, 7, generator=g)
    plain = DAgger.__new__(DAgger)
    plain.action_weights, plain.loss_fn = None, torch.nn.functional.mse_loss
    assert float(plain.behaviour_loss(a, t)) == float(torch.nn.functional.mse_loss(a, t))
    w = [1.0, 1.0, 1.0, 4.0, 4.0, 4.0, 0.5]
    weighted = DAgger.__new__(DAgger)
    weighted.action_weights = torch.tensor(w)
    ref = sum(w[j] * float(a[i, j] - t[i, j]) ** 2 for i in range(5) for j in range(7)) / 35
    assert np.isclose(float(weighted.behaviour_loss(a, t)), ref, rtol=1e-6)
    # stored through the run's config and back
    cfg = preset("cpu", dagger={"action_weights": tuple(w)})
    assert config_from_dict(config_to_dict(cfg)).dagger.action_weights == tuple(w)
