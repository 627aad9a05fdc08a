"""Closed-form fits against brute force, and the robust rigid fit."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.fit import (
    fit_displacement,
    log_likelihood,
    motion_stats,
    rigid_fit_numpy,
    robust_rigid_fit,
    screw_from_rigid,
)
from hiddenkin.articulation.joints import JointType, apply_joint_motion, normalize_axis, rodrigues

F64 = torch.float64


def _explicit_sse(jt, u, p, dq, x, y):
    moved = apply_joint_motion(torch.tensor(jt), u, p, torch.tensor(dq, dtype=F64), x)
    return float(((moved - y) ** 2).sum())


def _brute_force(jt, u, p, x, y, lo, hi):
    """Grid search with explicit per-point residuals, refined to ~1e-7."""
    grid = np.linspace(lo, hi, 801)
    for _ in range(3):
        vals = [_explicit_sse(jt, u, p, float(q), x, y) for q in grid]
        i = int(np.argmin(vals))
        step = grid[1] - grid[0]
        grid = np.linspace(max(lo, grid[i] - 2 * step), min(hi, grid[i] + 2 * step), 81)
    vals = [_explicit_sse(jt, u, p, float(q), x, y) for q in grid]
    i = int(np.argmin(vals))
    return float(grid[i]), vals[i]


def _scene(seed, m):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(1, m, 3, dtype=F64, generator=g) * 0.2 + torch.tensor(
        [0.5, 0.0, 0.8], dtype=F64
    )
    u = normalize_axis(torch.randn(1, 3, dtype=F64, generator=g))
    p = torch.randn(1, 3, dtype=F64, generator=g) * 0.3
    return g, x, u, p


@settings(max_examples=15, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    jt=st.sampled_from([0, 1]),
    m=st.integers(3, 60),
    dq=st.floats(-1.2, 1.2),
    noise=st.floats(0.0, 0.02),
)
def test_closed_form_equals_brute_force(seed, jt, m, dq, noise):
    g, x, u, p = _scene(seed, m)
    # Data from a *different* random joint, so the hypothesis is generally wrong.
    u2 = normalize_axis(torch.randn(1, 3, dtype=F64, generator=g))
    y = apply_joint_motion(torch.tensor([jt]), u2, p + 0.05, torch.tensor([dq], dtype=F64), x)
    y = y + noise * torch.randn(y.shape, dtype=F64, generator=g)
    stats = motion_stats(x, y)
    q, sse, _ = fit_displacement(stats, torch.tensor([[jt]]), u[:, None], p[:, None])
    lo, hi = (-math.pi, math.pi) if jt == 0 else (-3.0, 3.0)
    q_bf, sse_bf = _brute_force(jt, u[0], p[0], x[0], y[0], lo, hi)
    # The closed-form residual equals the explicit one at its own optimum ...
    assert float(sse[0, 0]) == pytest.approx(
        _explicit_sse(jt, u[0], p[0], float(q[0, 0]), x[0], y[0]), abs=1e-9
    )
    # ... and is never beaten by the brute force; the optima agree where the minimum is sharp.
    assert float(sse[0, 0]) <= sse_bf + 1e-9
    curv = _explicit_sse(jt, u[0], p[0], float(q[0, 0]) + 1e-3, x[0], y[0]) - float(sse[0, 0])
    if curv > 1e-6:
        diff = abs(float(q[0, 0]) - q_bf)
        if jt == 0:
            diff = min(diff, 2 * math.pi - diff)
        assert diff < 1e-6 or abs(sse_bf - float(sse[0, 0])) < 1e-12


@settings(max_examples=10, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    jt=st.sampled_from([0, 1]),
    lo=st.floats(-0.5, 0.3),
    width=st.floats(0.05, 1.0),
)
def test_limits_equal_brute_force(seed, jt, lo, width):
    g, x, u, p = _scene(seed, 30)
    y = x + 0.1 * torch.randn(x.shape, dtype=F64, generator=g)
    hi = lo + width
    stats = motion_stats(x, y)
    q, sse, _ = fit_displacement(
        stats, torch.tensor([[jt]]), u[:, None], p[:, None], lower=(lo, lo), upper=(hi, hi)
    )
    q_bf, sse_bf = _brute_force(jt, u[0], p[0], x[0], y[0], lo, hi)
    assert lo - 1e-12 <= float(q[0, 0]) <= hi + 1e-12
    assert float(sse[0, 0]) <= sse_bf + 1e-9
    assert abs(float(q[0, 0]) - q_bf) < 1e-6 or abs(float(sse[0, 0]) - sse_bf) < 1e-10


def test_exact_motion_recovered_for_each_type():
    g, x, u, p = _scene(3, 100)
    types = torch.tensor([[0, 1, 2]])
    axes = u[:, None].expand(1, 3, 3)
    piv = p[:, None].expand(1, 3, 3)
    for jt, dq in [(0, 0.7), (1, 0.25), (2, 0.0)]:
        y = apply_joint_motion(torch.tensor([jt]), u, p, torch.tensor([dq], dtype=F64), x)
        q, sse, _ = fit_displacement(motion_stats(x, y), types, axes, piv)
        assert float(q[0, jt]) == pytest.approx(dq, abs=1e-9)
        assert float(sse[0, jt]) == pytest.approx(0.0, abs=1e-9)


def test_float32_inputs_keep_precision():
    g, x, u, p = _scene(5, 4000)
    x = x + 3.0  # far from the origin: large raw sums
    y = apply_joint_motion(torch.tensor([0]), u, p, torch.tensor([0.3], dtype=F64), x)
    y = y + 0.002 * torch.randn(y.shape, dtype=F64, generator=g)
    s64 = fit_displacement(motion_stats(x, y), torch.tensor([[0]]), u[:, None], p[:, None])[1]
    s32 = fit_displacement(
        motion_stats(x.float(), y.float()),
        torch.tensor([[0]]),
        u[:, None].float(),
        p[:, None].float(),
    )[1]
    assert float(s32) == pytest.approx(float(s64), rel=1e-3)


def test_weights_equal_dropping_points_and_order_invariant():
    g, x, u, p = _scene(7, 50)
    y = x + 0.05 * torch.randn(x.shape, dtype=F64, generator=g)
    w = torch.ones(1, 50, dtype=F64)
    w[0, :10] = 0
    s_w = motion_stats(x, y, w)
    s_d = motion_stats(x[:, 10:], y[:, 10:])
    args = (torch.tensor([[0, 1]]), u[:, None].expand(1, 2, 3), p[:, None].expand(1, 2, 3))
    a, b = fit_displacement(s_w, *args), fit_displacement(s_d, *args)
    for ta, tb in zip(a, b, strict=True):
        torch.testing.assert_close(ta, tb)
    perm = torch.randperm(50, generator=g)
    c = fit_displacement(motion_stats(x[:, perm], y[:, perm]), *args)
    for ta, tc in zip(fit_displacement(motion_stats(x, y), *args), c, strict=True):
        torch.testing.assert_close(ta, tc)


def test_nan_points_are_ignored():
    g, x, u, p = _scene(8, 40)
    y = x + 0.01
    y2 = y.clone()
    y2[0, :5] = math.nan
    s = motion_stats(x, y2)
    assert int(s.count) == 35
    assert torch.isfinite(s.sxy).all()


def test_occam_lets_fixed_win_without_motion_and_lose_with_motion():
    g, x, u, p = _scene(9, 200)
    types = torch.tensor([[0, 1, 2]])
    axes, piv = u[:, None].expand(1, 3, 3), p[:, None].expand(1, 3, 3)
    y = x + 0.002 * torch.randn(x.shape, dtype=F64, generator=g)
    for occam in ("laplace", "bic"):
        ll, _ = log_likelihood(motion_stats(x, y), types, axes, piv, 0.002, occam=occam)
        assert int(ll.argmax()) == JointType.FIXED
    ll, _ = log_likelihood(motion_stats(x, y), types, axes, piv, 0.002, occam="none")
    assert float(ll[0, 2]) <= float(ll[0, :2].max())  # maximised dq: fixed can never win
    y = apply_joint_motion(torch.tensor([1]), u, p, torch.tensor([0.01], dtype=F64), x)
    y = y + 0.002 * torch.randn(y.shape, dtype=F64, generator=g)
    ll, _ = log_likelihood(motion_stats(x, y), types, axes, piv, 0.002)
    assert int(ll.argmax()) == JointType.PRISMATIC


def test_robust_fit_trims_glitches():
    g, x, u, p = _scene(10, 300)
    r = rodrigues(u, torch.tensor([0.4], dtype=F64))
    y = (x - p[:, None]) @ r.transpose(1, 2) + p[:, None]
    y = y + 0.0015 * torch.randn(y.shape, dtype=F64, generator=g)
    glitch = torch.rand(1, 300, generator=g) < 0.1
    y = torch.where(glitch[..., None], y + 0.05 * torch.randn(y.shape, dtype=F64, generator=g), y)
    fit = robust_rigid_fit(x, y)
    big = (fit.residual > 0.02) & glitch
    assert not (fit.inliers & big).any()
    assert fit.inliers[~glitch].float().mean() > 0.98
    assert float(fit.scale) == pytest.approx(0.0015, rel=0.3)
    torch.testing.assert_close(fit.rotation, r, atol=2e-3, rtol=0)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), m=st.sampled_from([8, 128, 3000]))
def test_numpy_rigid_fit_equals_tensor_fit(seed, m):
    g, x, u, p = _scene(seed, m)
    r = rodrigues(u, torch.tensor([0.3], dtype=F64))
    y = (x - p[:, None]) @ r.transpose(1, 2) + p[:, None] + 0.01 * u[:, None]
    y = y + 0.0015 * torch.randn(y.shape, dtype=F64, generator=g)
    glitch = torch.rand(1, m, generator=g) < 0.1
    y = torch.where(glitch[..., None], y + 0.05 * torch.randn(y.shape, dtype=F64, generator=g), y)
    y[0, : m // 8] = float("nan")  # unseen points
    fit = robust_rigid_fit(x, y)
    rn, tn, keep, scale = rigid_fit_numpy(x[0].numpy(), y[0].numpy())
    np.testing.assert_allclose(rn, fit.rotation[0].numpy(), atol=1e-6)
    np.testing.assert_allclose(tn, fit.translation[0].numpy(), atol=1e-6)
    assert (keep != fit.inliers[0].numpy()).sum() <= 1  # float32 residuals at the cut
    assert scale == pytest.approx(float(fit.scale[0]), rel=1e-4)


def test_numpy_rigid_fit_degenerate_and_bad_input():
    x = np.full((5, 3), np.nan)
    r, t, keep, scale = rigid_fit_numpy(x, x)
    assert np.array_equal(r, np.eye(3)) and not keep.any() and scale == 2e-4
    with pytest.raises(ValueError, match=r"\(M, 3\)"):
        rigid_fit_numpy(np.zeros((4, 3)), np.zeros((5, 3)))


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), angle=st.floats(0.05, 3.0))
def test_screw_recovers_axis_and_pivot(seed, angle):
    g, x, u, p = _scene(seed, 10)
    r = rodrigues(u, torch.tensor([angle], dtype=F64))
    t = p[0] - r[0] @ p[0]
    ref = torch.zeros(1, 3, dtype=F64)
    axis, ang, pivot, slide = screw_from_rigid(r, t[None], ref)
    assert float(ang) == pytest.approx(angle, abs=1e-6)
    torch.testing.assert_close(axis, u, atol=1e-6, rtol=0)
    d = pivot[0] - p[0]
    assert float((d - (d @ u[0]) * u[0]).norm()) < 1e-6
    assert abs(float(slide)) < 1e-6


def test_bad_shapes_raise():
    x = torch.zeros(1, 10, 3)
    with pytest.raises(ValueError, match=r"\(N, M, 3\)"):
        motion_stats(x, torch.zeros(1, 9, 3))
    with pytest.raises(ValueError, match="weights"):
        motion_stats(x, x, torch.ones(1, 9))
    with pytest.raises(ValueError, match="finite"):
        motion_stats(x, x, torch.full((1, 10), -1.0))


def test_reference_scorer_agrees_with_closed_form():
    from hiddenkin.articulation.config import BeliefConfig
    from hiddenkin.articulation.fit import trimmed_stats
    from hiddenkin.articulation.reference import ReferenceScorer
    from hiddenkin.articulation.scoring import ClosedFormScorer

    g, x, u, p = _scene(12, 80)
    y = apply_joint_motion(torch.tensor([0]), u, p, torch.tensor([0.3], dtype=F64), x)
    y = y + 0.002 * torch.randn(y.shape, dtype=F64, generator=g)
    k = 9
    types = torch.arange(k)[None] % 3
    axis = normalize_axis(u[:, None] + 0.2 * torch.randn(1, k, 3, dtype=F64, generator=g))
    pivot = p[:, None] + 0.05 * torch.randn(1, k, 3, dtype=F64, generator=g)
    stats, fit = trimmed_stats(x, y)
    sigma = torch.tensor([0.002], dtype=F64)
    for cfg in (BeliefConfig(), BeliefConfig(occam="bic", temperature=0.5)):
        fast = ClosedFormScorer(x, y, fit.inliers, stats, sigma, cfg)(types, axis, pivot)
        ref = ReferenceScorer(x, y, fit.inliers, stats, sigma, cfg)(types, axis, pivot)
        torch.testing.assert_close(fast, ref, rtol=1e-6, atol=1e-3)
