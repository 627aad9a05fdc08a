"""Hypothesis container, canonical pivots and rigid joint motion."""

import math

import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.joints import (
    Hypotheses,
    JointType,
    apply_joint_motion,
    canonical_pivot,
    normalize_axis,
    rodrigues,
)

F64 = torch.float64


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 10_000), angle=st.floats(-6.0, 6.0))
def test_rodrigues_is_a_rotation_about_its_axis(seed, angle):
    g = torch.Generator().manual_seed(seed)
    u = normalize_axis(torch.randn(3, dtype=F64, generator=g))
    r = rodrigues(u, torch.tensor(angle, dtype=F64))
    torch.testing.assert_close(r @ r.T, torch.eye(3, dtype=F64), atol=1e-12, rtol=0)
    assert float(torch.linalg.det(r)) == pytest.approx(1.0)
    torch.testing.assert_close(r @ u, u, atol=1e-12, rtol=0)
    assert float(torch.trace(r)) == pytest.approx(1 + 2 * math.cos(angle), abs=1e-12)


@settings(max_examples=30, deadline=None)
@given(seed=st.integers(0, 10_000), dq=st.floats(-2.0, 2.0))
def test_joint_motion_is_rigid_and_keeps_the_axis_line(seed, dq):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(20, 3, dtype=F64, generator=g)
    u = normalize_axis(torch.randn(3, dtype=F64, generator=g))
    p = torch.randn(3, dtype=F64, generator=g)
    for jt in JointType:
        y = apply_joint_motion(torch.tensor(int(jt)), u, p, torch.tensor(dq, dtype=F64), x)
        torch.testing.assert_close(torch.cdist(y, y), torch.cdist(x, x), atol=1e-10, rtol=0)
        if jt == JointType.REVOLUTE:
            on_axis = p + 0.7 * u
            moved = apply_joint_motion(
                torch.tensor(0), u, p, torch.tensor(dq, dtype=F64), on_axis[None]
            )
            torch.testing.assert_close(moved[0], on_axis, atol=1e-12, rtol=0)
        if jt == JointType.PRISMATIC:
            torch.testing.assert_close(y - x, (dq * u).expand_as(x), atol=1e-12, rtol=0)
        if jt == JointType.FIXED:
            torch.testing.assert_close(y, x)


def test_canonical_pivot_is_closest_point_and_line_invariant():
    u = normalize_axis(torch.tensor([1.0, 2.0, -0.5], dtype=F64))
    p = torch.tensor([0.3, -0.1, 0.9], dtype=F64)
    ref = torch.tensor([1.0, 1.0, 1.0], dtype=F64)
    c1 = canonical_pivot(u, p, ref)
    c2 = canonical_pivot(u, p + 3.2 * u, ref)
    torch.testing.assert_close(c1, c2)
    assert abs(float((ref - c1) @ u)) < 1e-12


def test_create_canonicalises_and_normalises():
    types = torch.tensor([[0, 1, 2]])
    axis = torch.tensor([[[0.0, 0.0, 2.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]])
    pivot = torch.tensor([[[1.0, 0.0, 5.0], [9.0, 9.0, 9.0], [9.0, 9.0, 9.0]]])
    ref = torch.zeros(1, 3)
    h = Hypotheses.create(types, axis, pivot, ref, torch.tensor([[0.0, 1.0, 2.0]]))
    torch.testing.assert_close(h.axis.norm(dim=-1), torch.ones(1, 3))
    torch.testing.assert_close(h.pivot[0, 0], torch.tensor([1.0, 0.0, 0.0]))
    torch.testing.assert_close(h.pivot[0, 1:], ref.expand(2, 3))  # unused pivots: reference
    assert float(torch.logsumexp(h.log_weights, -1)) == pytest.approx(0.0, abs=1e-6)
    torch.testing.assert_close(h.type_probs().sum(-1), torch.ones(1))


@pytest.mark.parametrize(
    "kw, match",
    [
        (dict(axis=torch.zeros(1, 3, 3)), "non-zero"),
        (dict(axis=torch.full((1, 3, 3), math.nan)), "finite"),
        (dict(pivot=torch.zeros(1, 2, 3)), r"\(N, K, 3\)"),
        (dict(log_weights=torch.full((1, 3), -math.inf)), "all -inf"),
        (dict(log_weights=torch.tensor([[0.0, math.nan, 0.0]])), "NaN"),
        (dict(reference=torch.zeros(2, 3)), "reference"),
    ],
)
def test_create_rejects_bad_input(kw, match):
    args = dict(
        types=torch.tensor([[0, 1, 2]]),
        axis=torch.ones(1, 3, 3),
        pivot=torch.zeros(1, 3, 3),
        reference=torch.zeros(1, 3),
        log_weights=None,
    )
    args.update(kw)
    with pytest.raises(ValueError, match=match):
        Hypotheses.create(**args)
