"""The belief's predicted motion at a grasp point: a brute-force reference, the rigid
motion of a converged belief, and the certainty its norm reads."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.grasp import grasp_motion
from hiddenkin.articulation.joints import Hypotheses, JointType

from .test_flow import random_case


def brute(h: Hypotheses, g: torch.Tensor, rmin: float) -> tuple[np.ndarray, np.ndarray]:
    n, k = h.types.shape
    d, om = np.zeros((n, 3)), np.zeros((n, 3))
    for i in range(n):
        for j in range(k):
            w = math.exp(float(h.log_weights[i, j]))
            u, p, x = (t.double().numpy() for t in (h.axis[i, j], h.pivot[i, j], g[i]))
            t = int(h.types[i, j])
            if t == int(JointType.REVOLUTE):
                v = np.cross(u, x - p)
                r = max(np.linalg.norm(v), rmin)
                d[i] += w * v / r
                om[i] += w * u / r
            elif t == int(JointType.PRISMATIC):
                d[i] += w * u
    return d, om


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 30))
def test_matches_brute_force(seed, k):
    h, pts, _ = random_case(seed, 3, k, 5)
    g = pts[:, 0]
    d, om = grasp_motion(h, g, min_radius=0.05)
    bd, bo = brute(h, g, 0.05)
    np.testing.assert_allclose(d.numpy(), bd, atol=1e-10)
    np.testing.assert_allclose(om.numpy(), bo, atol=1e-10)
    assert bool((d.norm(dim=-1) <= 1 + 1e-9).all())


def _one(t: JointType, axis, pivot) -> Hypotheses:
    f = torch.float64
    return Hypotheses.create(
        torch.tensor([[int(t)]]),
        torch.tensor([[axis]], dtype=f),
        torch.tensor([[pivot]], dtype=f),
        torch.zeros(1, 3, dtype=f),
    )


def test_a_converged_revolute_belief_predicts_the_joints_rigid_motion():
    """Moving the grasp point by s d and turning by s omega is the hinge's rotation by the
    angle s / r about its axis, to first order."""
    u = np.array([0.0, 0.0, 1.0])
    h = _one(JointType.REVOLUTE, u.tolist(), [0.3, 0.0, 0.0])
    g = torch.tensor([[0.3, 0.4, 0.5]], dtype=torch.float64)
    d, om = (x[0].numpy() for x in grasp_motion(h, g))
    assert np.isclose(np.linalg.norm(d), 1.0) and abs(d @ u) < 1e-12
    s = 1e-4  # metres of grasp-point travel
    th = s * np.linalg.norm(om)
    assert np.isclose(th, s / 0.4)  # r = 0.4
    c, sn = math.cos(th), math.sin(th)
    rot = np.array([[c, -sn, 0], [sn, c, 0], [0, 0, 1]])
    moved = rot @ (g[0].numpy() - [0.3, 0, 0]) + [0.3, 0, 0]
    np.testing.assert_allclose(moved, g[0].numpy() + s * d, atol=1e-8)
    np.testing.assert_allclose(om / np.linalg.norm(om), u)


def test_prismatic_fixed_and_disagreement():
    h = _one(JointType.PRISMATIC, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    d, om = grasp_motion(h, torch.zeros(1, 3, dtype=torch.float64))
    assert torch.equal(d, torch.tensor([[1.0, 0.0, 0.0]], dtype=torch.float64))
    assert float(om.abs().max()) == 0.0
    h = _one(JointType.FIXED, [1.0, 0.0, 0.0], [0.0, 0.0, 0.0])
    d, om = grasp_motion(h, torch.zeros(1, 3, dtype=torch.float64))
    assert float(d.abs().max()) == 0.0 and float(om.abs().max()) == 0.0
    # two prismatic particles pointing apart: a belief that cannot say which way
    f = torch.float64
    h = Hypotheses.create(
        torch.tensor([[1, 1]]),
        torch.tensor([[[1.0, 0, 0], [-1.0, 0, 0]]], dtype=f),
        torch.zeros(1, 2, 3, dtype=f),
        torch.zeros(1, 3, dtype=f),
    )
    d, _ = grasp_motion(h, torch.zeros(1, 3, dtype=f))
    assert float(d.norm()) < 1e-12


def test_a_grasp_on_the_axis_is_floored_and_bad_input_is_refused():
    h = _one(JointType.REVOLUTE, [0.0, 0.0, 1.0], [0.0, 0.0, 0.0])
    d, om = grasp_motion(h, torch.tensor([[0.0, 0.0, 0.2]], dtype=torch.float64))
    assert torch.isfinite(d).all() and torch.isfinite(om).all()
    assert float(om.norm()) <= 1 / 0.03 + 1e-9
    with pytest.raises(ValueError, match=r"point must be \(N, 3\)"):
        grasp_motion(h, torch.zeros(2, 3, dtype=torch.float64))
    with pytest.raises(ValueError, match="dtype"):
        grasp_motion(h, torch.zeros(1, 3, dtype=torch.float32))
    with pytest.raises(ValueError, match="finite"):
        grasp_motion(h, torch.full((1, 3), float("nan"), dtype=torch.float64))
