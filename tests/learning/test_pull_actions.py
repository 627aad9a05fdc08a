"""The pull along the belief: an eight-component action commands the seven-component one
it should, a teacher's label splits into a pull and the rest and back, and a pull follows
the belief's direction whatever the object looks like."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.learning.actions import DeltaActionConfig, delta_to_pull, pull_to_delta

CFG = DeltaActionConfig(pull=True)


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _labels(seed, certainty, n=16):
    """Random labels (fingers open or closed) and a belief's direction and turn."""
    rng = np.random.default_rng(seed)
    label = rng.uniform(-0.4, 0.4, (n, 7))
    label[:, 6] = rng.choice([-1.0, 1.0], n)
    d = certainty * _unit(rng.normal(size=(n, 3)))
    return label, d, 0.5 * rng.normal(size=(n, 3))


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000), certainty=st.floats(0.0, 1.0))
def test_a_label_splits_and_recombines(seed, certainty):
    label, d, w = _labels(seed, certainty)
    n = len(label)
    a8 = delta_to_pull(label, d, w, CFG)
    assert a8.shape == (n, 8) and np.abs(a8).max() <= 1
    # open fingers: no pull; closed: the ridge projection of the translation on d
    opened = label[:, 6] > 0
    assert np.all(a8[opened, 7] == 0) and np.array_equal(a8[opened, :7], label[opened])
    proj = (label[:, :3] * d).sum(1) / ((d * d).sum(1) + CFG.pull_ridge)
    inside = np.abs(a8[:, :7]).max(1) < 1
    np.testing.assert_allclose(a8[~opened, 7], np.clip(proj[~opened], -1, 1))
    back = pull_to_delta(a8, d, w, CFG)
    np.testing.assert_allclose(back[inside], label[inside], atol=1e-12)


def test_a_pull_goes_where_the_belief_says():
    """The same action (pull, nothing else) moves the hand along whichever direction the
    belief holds: out for a drawer, sideways for a door that slides."""
    a8 = np.zeros((2, 8))
    a8[:, 6], a8[:, 7] = -1.0, 0.5
    d = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    out = pull_to_delta(a8, d, np.zeros((2, 3)), CFG)
    np.testing.assert_allclose(out[:, :3], 0.5 * d)
    assert np.all(out[:, 3:6] == 0) and np.all(out[:, 6] == -1)
    # a hinge's turn rides with the pull: omega (rad/m) times the metres travelled
    w = np.array([[0.0, 0.0, 2.0], [0.0, 0.0, 0.0]])
    out = pull_to_delta(a8, d, w, CFG)
    turn_rad = out[0, 5] * CFG.max_rotation
    assert np.isclose(turn_rad, 0.5 * CFG.max_translation * 2.0)


HELD = DeltaActionConfig(pull=True, pull_residual=0.2, pull_ridge=0.05)


@settings(max_examples=50, deadline=None)
@given(seed=st.integers(0, 10_000), certainty=st.floats(0.0, 1.0))
def test_a_held_pull_label_splits_and_recombines(seed, certainty):
    """``pull_residual``: a closed label's remainder is stored before its scale, so that
    it recombines to the label wherever it fits the box; an open label is the label."""
    label, d, w = _labels(seed, certainty)
    a8 = delta_to_pull(label, d, w, HELD)
    opened = label[:, 6] > 0
    assert np.all(a8[opened, 7] == 0) and np.array_equal(a8[opened, :7], label[opened])
    inside = np.abs(a8[:, :7]).max(1) < 1
    back = pull_to_delta(a8, d, w, HELD)
    np.testing.assert_allclose(back[inside], label[inside], atol=1e-12)


def test_a_held_hand_goes_the_beliefs_way():
    """While closed, whatever the six say, the hand departs from the belief's direction by
    at most ``pull_residual`` of the box; while open, the pull does nothing and the six
    act in full."""
    rng = np.random.default_rng(0)
    a8 = rng.uniform(-1, 1, (64, 8))
    a8[:32, 6], a8[32:, 6] = -1.0, 1.0
    d = _unit(rng.normal(size=(64, 3)))
    out = pull_to_delta(a8, d, np.zeros((64, 3)), HELD)
    held = out[:32, :3] - a8[:32, 7:8] * d[:32]
    assert np.abs(held).max() <= HELD.pull_residual + 1e-12
    np.testing.assert_array_equal(out[32:], np.clip(a8[32:, :7], -1, 1))
    with pytest.raises(ValueError, match="pull_residual must be None or in"):
        DeltaActionConfig(pull=True, pull_residual=0.0)
    with pytest.raises(ValueError, match="pull_residual needs pull"):
        DeltaActionConfig(pull_residual=0.5)


def test_pull_errors_name_the_problem():
    with pytest.raises(ValueError, match=r"action must be \(N, 8\)"):
        pull_to_delta(np.zeros((2, 7)), np.zeros((2, 3)), np.zeros((2, 3)), CFG)
    with pytest.raises(ValueError, match="direction and turn must be"):
        delta_to_pull(np.zeros((2, 7)), np.zeros((3, 3)), np.zeros((2, 3)), CFG)
    with pytest.raises(ValueError, match="turn must be finite"):
        pull_to_delta(np.zeros((1, 8)), np.zeros((1, 3)), np.full((1, 3), np.nan), CFG)
    with pytest.raises(ValueError, match="pull_ridge"):
        DeltaActionConfig(pull=True, pull_ridge=0.0)
    assert DeltaActionConfig().dim == 7 and CFG.dim == 8


def test_a_pull_student_trains_loads_and_acts(tmp_path):
    """The wrapper with the pull: 8-component actions and labels, the belief's motion at
    the hand in the proprioception; a tiny DAgger run's policy loads and acts; the
    zero-flow diagnostic zeroes that input."""
    import dataclasses
    import os

    pytest.importorskip("rsl_rl")
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from hiddenkin.learning.observation import CUE_DIM
    from hiddenkin.learning.policy import StudentPolicy
    from hiddenkin.learning.runner import DaggerRunner
    from hiddenkin.learning.wrapper import BeliefVecEnv

    from .test_wrapper_runner import TINY, tiny

    cfg = tiny(actions={"pull": True}, dagger={**TINY["dagger"], "iterations": 2})
    run = DaggerRunner(cfg, tmp_path / "run")
    run.learn()
    run.close()
    pol = StudentPolicy.load(tmp_path / "run" / "policy.pt")
    assert pol.config.actions.pull
    env = BeliefVecEnv(pol.config, seed=0)
    td = env.get_observations()
    j = env.assembler.layout.joints
    assert td["proprio"].shape[1] == 2 * j + 13 + CUE_DIM + 6
    assert td["teacher"].shape[1] == 8
    grasp = td["proprio"][:, -6:-3]
    assert bool((grasp.norm(dim=-1) <= 1 + 1e-5).all())
    a = pol.act(td)
    assert a.shape == (cfg.env.num_envs, 8)
    td, *_ = env.step(a)
    with pytest.raises(ValueError, match=r"actions must be \(N, 8\)"):
        env.step(torch.zeros(cfg.env.num_envs, 7))
    env.close()
    z = dataclasses.replace(
        pol.config, belief=dataclasses.replace(pol.config.belief, zero_flow=True)
    )
    env = BeliefVecEnv(z, seed=0)
    td = env.get_observations()
    assert float(td["proprio"][:, -6:].abs().max()) == 0.0
    assert float(td["points"][:, :, 6:].abs().max()) == 0.0
    env.close()


def test_converged_fraction_starts_beliefs_at_the_jittered_true_joint():
    """``converged_fraction``: those episodes' particles are all the true type, their axes
    within a few degrees of the true one; 0 leaves the prior's sample as it was."""
    import os

    pytest.importorskip("rsl_rl")
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from hiddenkin.envs.layout import PRIVILEGED
    from hiddenkin.learning.wrapper import BeliefVecEnv

    from .test_wrapper_runner import tiny

    base = tiny(belief={"num_particles": 20})
    env = BeliefVecEnv(base, seed=0, teacher="scripted")
    env.get_observations()
    prior = env.belief.hypotheses
    env.close()
    env = BeliefVecEnv(tiny(belief={"num_particles": 20, "converged_fraction": 1.0}), seed=0)
    env.get_observations()
    h = env.belief.hypotheses
    priv = env._raw["privileged"]
    true_type = priv[:, PRIVILEGED.joint_type].argmax(1)
    assert bool((h.types == torch.as_tensor(true_type)[:, None]).all())
    cos = (h.axis * torch.as_tensor(priv[:, None, PRIVILEGED.axis], dtype=h.axis.dtype)).sum(-1)
    assert float(cos.min()) > np.cos(np.radians(25))
    assert not torch.equal(h.axis, prior.axis)
    env.close()
    with pytest.raises(ValueError, match="converged_fraction"):
        tiny(belief={"converged_fraction": 1.5})


def test_still_pulls_reach_the_belief_from_the_wrapper():
    """``BeliefSettings.still_pulls``: each step's interaction (the hand before it, the
    commanded and achieved displacement, whether the fingers hold the handle) goes to the
    belief; the teacher's own grasp of a drawer is read as holding, and the run stays
    finite; off, no interaction is formed."""
    import os

    pytest.importorskip("rsl_rl")
    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from hiddenkin.learning.wrapper import BeliefVecEnv

    from .test_wrapper_runner import tiny

    cfg = tiny(
        belief={"num_particles": 20, "still_pulls": True},
        env={
            "num_envs": 1,
            "num_points": 64,
            "camera_size": 16,
            "num_tracks": 32,
            "episode_length": 80,
            "max_objects": 1,
            "splits": ("train_drawer",),
        },
    )
    env = BeliefVecEnv(cfg, seed=0, teacher="state")
    seen = []
    orig = env._interaction

    def spy(*a):
        out = orig(*a)
        seen.append(out)
        return out

    env._interaction = spy
    td = env.get_observations()
    for _ in range(90):
        td, rew, _, extras = env.step(td["teacher"])
        assert torch.isfinite(rew).all() and np.isfinite(extras["terms"]["info_gain"]).all()
    env.close()
    grasp, commanded, achieved, holding = seen[-1]
    assert grasp.shape == commanded.shape == achieved.shape == (1, 3)
    assert any(bool(s[3].any()) for s in seen)  # the teacher's hand held the handle
    assert BeliefVecEnv(tiny(), seed=0)._interaction is not None  # the method exists
    off = BeliefVecEnv(tiny(), seed=0)
    off.get_observations()
    raw = off._raw
    assert off._interaction(raw, raw, np.zeros((2, 9)), np.zeros(2, bool)) is None
    off.close()


def test_the_held_pull_shows_the_beliefs_motion_only_after_a_closed_command():
    pytest.importorskip("rsl_rl")
    import os

    os.environ.setdefault("MUJOCO_GL", "egl")
    import torch

    from hiddenkin.learning.wrapper import BeliefVecEnv

    from .test_wrapper_runner import tiny

    cfg = tiny(actions={"pull": True, "pull_residual": 0.2})
    env = BeliefVecEnv(cfg, seed=0)
    td = env.get_observations()
    assert float(td["proprio"][:, -6:].abs().max()) == 0.0  # reset: open
    assert np.abs(env.assembler.grasp_direction).max() > 0  # the action still reads it
    a = torch.zeros(cfg.env.num_envs, 8)
    a[:, 6] = -1.0
    td, *_ = env.step(a)
    assert float(td["proprio"][:, -6:-3].norm(dim=-1).max()) > 0
    a[:, 6] = 1.0
    td, *_ = env.step(a)
    assert float(td["proprio"][:, -6:].abs().max()) == 0.0
    env.close()
