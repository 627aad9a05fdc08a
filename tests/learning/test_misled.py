"""Misled beliefs (``BeliefSettings.misled_fraction``, :mod:`hiddenkin.learning.misled`)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.learning.misled import CANDIDATES, misled_joints, mix_particles, panel_joints
from hiddenkin.priors.panel import Panel

REV, PRI = int(JointType.REVOLUTE), int(JointType.PRISMATIC)


def _panel(n: int = 1) -> Panel:
    """An upright 0.4 x 0.6 m front at x = 0.5 facing -x (towards a robot at the origin)."""
    d = torch.float64
    rep = lambda v: torch.tensor(v, dtype=d).expand(n, 3).clone()  # noqa: E731
    return Panel(
        centre=rep([0.5, 0.0, 0.5]),
        horizontal=rep([0.0, -1.0, 0.0]),
        vertical=rep([0.0, 0.0, 1.0]),
        normal=rep([-1.0, 0.0, 0.0]),
        half_extent=torch.tensor([[0.2, 0.3]], dtype=d).expand(n, 2).clone(),
        reference=rep([0.51, 0.0, 0.5]),
        outward_known=torch.ones(n, dtype=torch.bool),
        thickness=torch.full((n,), 0.02, dtype=d),
    )


def test_each_candidate_opens_outward_at_the_handle():
    """Every hinge's motion at the handle points out of the front; the slides are the
    normal and the two in-plane horizontals; the hinges sit on the panel's edges."""
    panel = _panel()
    handle = torch.tensor([[0.48, -0.15, 0.5]], dtype=torch.float64)  # by the right edge
    types, axis, pivot = panel_joints(panel, handle)
    assert types[0].tolist() == [REV, REV, REV, PRI, PRI, PRI]
    for c in range(3):
        motion = torch.linalg.cross(axis[0, c], handle[0] - pivot[0, c], dim=-1)
        assert float(motion @ panel.normal[0]) > 0, CANDIDATES[c]
    np.testing.assert_allclose(axis[0, 3], panel.normal[0])
    np.testing.assert_allclose(axis[0, 4], -panel.horizontal[0])
    np.testing.assert_allclose(axis[0, 5], panel.horizontal[0])
    np.testing.assert_allclose(pivot[0, 0], [0.5, 0.2, 0.5])  # centre - hw * horizontal
    np.testing.assert_allclose(pivot[0, 2], [0.5, 0.0, 0.2])  # the bottom edge


@pytest.mark.parametrize("true", range(len(CANDIDATES)))
def test_a_misled_belief_never_holds_the_true_joint(true):
    """Whatever the true joint among the panel's, the misled particles sit on another one,
    and over many draws every other candidate comes up."""
    n, k = 400, 8
    panel = _panel(n)
    handle = torch.tensor([0.48, -0.15, 0.5], dtype=torch.float64).expand(n, 3)
    types, axis, pivot = panel_joints(panel, handle)
    g = torch.Generator().manual_seed(true)
    h = misled_joints(panel, handle, types[:, true], axis[:, true], pivot[:, true], k, g, 0.0, 0.0)
    assert isinstance(h, Hypotheses) and h.types.shape == (n, k)
    seen = set()
    for c in range(len(CANDIDATES)):
        on = (h.types[:, 0] == types[0, c]) & ((h.axis[:, 0] @ axis[0, c]) > 0.999)
        if types[0, c] == REV:  # the same hinge line: the canonical pivots agree
            ref = torch.tensor([0.51, 0.0, 0.5], dtype=torch.float64)
            want = Hypotheses.create(
                types[:1, c : c + 1], axis[:1, c : c + 1], pivot[:1, c : c + 1], ref[None]
            )
            on &= (h.pivot[:, 0] - want.pivot[0, 0]).norm(dim=-1) < 1e-9
        if bool(on.any()):
            seen.add(c)
    assert true not in seen
    # each other candidate is drawn (the slides' signs tell left from right)
    assert seen == set(range(len(CANDIDATES))) - {true}


def test_mixing_keeps_the_unmisled_particles():
    """``mix_particles``: the particles not taken are the prior's, weights renormalised."""
    panel = _panel(2)
    handle = torch.tensor([0.48, -0.15, 0.5], dtype=torch.float64).expand(2, 3)
    types, axis, pivot = panel_joints(panel, handle)
    g = torch.Generator().manual_seed(0)
    wrong = misled_joints(panel, handle, types[:, 3], axis[:, 3], pivot[:, 3], 6, g)
    prior = Hypotheses.create(
        torch.full((2, 6), PRI), axis[:, 3:4].expand(-1, 6, -1), pivot[:, 3:4].expand(-1, 6, -1),
        panel.reference, torch.randn(2, 6, generator=g, dtype=torch.float64),
    )  # fmt: skip
    take = torch.tensor([[True, True, False, False, True, False], [False] * 6])
    h = mix_particles(take, wrong, prior)
    assert torch.equal(h.types[~take], prior.types[~take])
    assert torch.equal(h.axis[1], prior.axis[1])
    np.testing.assert_allclose(h.log_weights[1], prior.log_weights[1], atol=1e-12)
    np.testing.assert_allclose(torch.logsumexp(h.log_weights, -1), 0.0, atol=1e-12)


def test_misled_fraction_moves_the_share_of_particles_off_the_true_joint():
    """In the wrapper: with ``misled_fraction = 1`` about ``misled_share`` of each belief's
    particles sit away from the true joint; 0 leaves the prior's sample (and its random
    stream) as it was; bad settings name the field."""
    import os

    pytest.importorskip("rsl_rl")
    os.environ.setdefault("MUJOCO_GL", "egl")

    from hiddenkin.envs.layout import PRIVILEGED
    from hiddenkin.learning.wrapper import BeliefVecEnv

    from .test_wrapper_runner import tiny

    def start(**belief):
        env = BeliefVecEnv(tiny(belief={"num_particles": 40, **belief}), seed=0)
        env.get_observations()
        h, priv = env.belief.hypotheses, env._raw["privileged"]
        env.close()
        return h, priv

    prior, priv = start()
    same, _ = start(misled_fraction=0.0, misled_share=0.3)
    assert torch.equal(prior.axis, same.axis) and torch.equal(prior.types, same.types)
    h, _ = start(misled_fraction=1.0, misled_share=0.7)
    true_type = torch.as_tensor(priv[:, PRIVILEGED.joint_type].argmax(1))
    true_axis = torch.as_tensor(priv[:, PRIVILEGED.axis], dtype=h.axis.dtype)
    changed = (h.types != prior.types) | ((h.axis - prior.axis).norm(dim=-1) > 1e-9)
    share = float(changed.double().mean())
    assert 0.5 < share < 0.85, share
    # the changed particles are not the true joint (type or an axis 30 deg away at least)
    cos = (h.axis * true_axis[:, None]).sum(-1)
    is_true = (h.types == true_type[:, None]) & (cos > np.cos(np.radians(25)))
    rev = true_type[:, None] == REV
    assert not bool((changed & is_true & ~rev).any())
    for bad in ({"misled_fraction": 1.5}, {"misled_share": -0.1}):
        with pytest.raises(ValueError, match=next(iter(bad))):
            tiny(belief=bad)


def test_an_evaluation_starts_every_belief_from_the_prior(monkeypatch, tmp_path):
    """``BeliefSettings.evaluated``: the training-only starts off, every other field kept;
    ``eval manipulation`` builds its environments from it (a checkpoint trained with
    converged or misled episodes is evaluated from the prior alone)."""
    import dataclasses

    from hiddenkin.eval import manipulation
    from hiddenkin.learning import policy as policy_mod
    from hiddenkin.learning import wrapper
    from hiddenkin.learning.config import BeliefSettings
    from hiddenkin.learning.recipes import recipe_config

    b = BeliefSettings(
        converged_fraction=0.3, misled_fraction=0.2, misled_share=0.5, num_particles=7
    )
    e = b.evaluated()
    assert (e.converged_fraction, e.misled_fraction) == (0.0, 0.0)
    assert (e.misled_share, e.num_particles, e.prior) == (0.5, 7, b.prior)

    cfg = recipe_config("ours-bt-misled", 0)
    cfg = dataclasses.replace(cfg, belief=dataclasses.replace(cfg.belief, converged_fraction=0.4))
    seen = {}

    class Loaded:
        config, iteration = cfg, cfg.iterations

    class Stop(Exception):
        pass

    def env(c, **kw):
        seen["belief"] = c.belief
        raise Stop

    monkeypatch.setattr(policy_mod.StudentPolicy, "load", classmethod(lambda cls, p: Loaded()))
    monkeypatch.setattr(wrapper, "BeliefVecEnv", env)
    with pytest.raises(Stop):
        manipulation.run_learned("ours", "x.pt", "val", "door", 0, 1, tmp_path, cfg.env.robot)
    assert (seen["belief"].misled_fraction, seen["belief"].converged_fraction) == (0.0, 0.0)
    assert seen["belief"].still_pulls
