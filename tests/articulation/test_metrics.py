"""Tests for the estimation metrics."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.articulation.metrics import (
    JointEstimate,
    asr,
    axis_angle_error,
    credible_set,
    credible_set_contains,
    opening_direction_ok,
    pivot_line_distance,
    point_estimate,
    type_accuracy,
    type_correct,
)

R, P, F = int(JointType.REVOLUTE), int(JointType.PRISMATIC), int(JointType.FIXED)
D64 = torch.float64

vec = st.lists(st.floats(-1, 1, allow_nan=False), min_size=3, max_size=3).filter(
    lambda v: sum(x * x for x in v) > 1e-2
)
pt = st.lists(st.floats(-2, 2, allow_nan=False), min_size=3, max_size=3)


def t(v) -> torch.Tensor:
    return torch.tensor(v, dtype=D64)


@settings(max_examples=50, deadline=None)
@given(a=vec, b=vec, sa=st.sampled_from([-1.0, 1.0]), sb=st.sampled_from([-1.0, 1.0]))
def test_angle_error_symmetric_bounded_sign_invariant(a, b, sa, sb):
    ua, ub = t(a), t(b)
    e = axis_angle_error(ua, ub)
    assert 0.0 <= e.item() <= 90.0 + 1e-9
    assert e.item() == pytest.approx(axis_angle_error(ub, ua).item(), abs=1e-9)
    assert e.item() == pytest.approx(axis_angle_error(sa * ua, sb * ub).item(), abs=1e-9)
    cos = abs(float(ua @ ub)) / (float(ua.norm()) * float(ub.norm()))
    assert e.item() == pytest.approx(math.degrees(math.acos(min(1.0, cos))), abs=1e-5)


def test_angle_error_known_values_and_opening_direction():
    z = t([0.0, 0.0, 1.0])
    assert axis_angle_error(z, -z).item() == 0.0
    assert axis_angle_error(z, t([1.0, 0.0, 0.0])).item() == pytest.approx(90.0)
    tilt = t([math.sin(math.radians(30)), 0.0, -math.cos(math.radians(30))])
    assert axis_angle_error(tilt, z).item() == pytest.approx(30.0)
    assert not bool(opening_direction_ok(tilt, z))
    assert bool(opening_direction_ok(-tilt, z))
    with pytest.raises(ValueError, match="non-zero"):
        axis_angle_error(torch.zeros(3), z)


def brute_line_distance(u1, p1, u2, p2) -> float:
    """Distance between two lines in 50-digit arithmetic (mpmath), as the reference.

    Skew or intersecting lines: ``|(p2 - p1) . n| / |n|`` with ``n = u1 x u2``, exact at
    this precision however far away the lines meet; lines within ``sqrt(eps)`` of parallel
    (the documented convention of ``pivot_line_distance``, which would otherwise report
    "intersecting" for lines meeting kilometres away): the distance from ``p2`` to line 1.
    Examples within a factor 2 of that switch are not drawn.
    """
    import mpmath

    mpmath.mp.dps = 50
    a = [mpmath.mpf(float(v)) for v in u1]
    b = [mpmath.mpf(float(v)) for v in u2]
    d = [mpmath.mpf(float(q)) - mpmath.mpf(float(p)) for p, q in zip(p1, p2, strict=True)]
    n = [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
    nn = mpmath.sqrt(sum(x * x for x in n))
    tol = float(np.finfo(np.float64).eps) ** 0.5
    assume(not (tol / 2 <= float(nn) <= 2 * tol))
    if nn > 2 * tol:
        return float(abs(sum(x * y for x, y in zip(d, n, strict=True))) / nn)
    an = mpmath.sqrt(sum(x * x for x in a))
    along = sum(x * y for x, y in zip(d, a, strict=True)) / an
    return float(mpmath.sqrt(max(sum(x * x for x in d) - along * along, 0)))


@settings(max_examples=50, deadline=None)
@given(u1=vec, p1=pt, u2=vec, p2=pt)
def test_line_distance_matches_brute_force(u1, p1, u2, p2):
    u1n = np.asarray(u1) / np.linalg.norm(u1)
    u2n = np.asarray(u2) / np.linalg.norm(u2)
    got = pivot_line_distance(t(u1), t(p1), t(u2), t(p2)).item()
    assert got == pytest.approx(brute_line_distance(u1n, p1, u2n, p2), abs=1e-6)
    # Symmetric up to the parallel switch (the two parallel formulas differ by ~ sin * |d|).
    assert got == pytest.approx(pivot_line_distance(t(u2), t(p2), t(u1), t(p1)).item(), abs=1e-7)


@settings(max_examples=30, deadline=None)
@given(u=vec, p1=pt, p2=pt, s=st.floats(-3, 3), sign=st.sampled_from([-1.0, 1.0]))
def test_parallel_lines_distance(u, p1, p2, s, sign):
    un = np.asarray(u) / np.linalg.norm(u)
    p2s = np.asarray(p2) + s * un  # another point on the same line 2
    d = pivot_line_distance(t(u), t(p1), sign * t(u), t(p2s)).item()
    diff = np.asarray(p2) - np.asarray(p1)
    expected = np.linalg.norm(diff - (diff @ un) * un)
    assert d == pytest.approx(expected, abs=1e-9)
    assert d == pytest.approx(brute_line_distance(un, p1, sign * un, p2s), abs=1e-6)


def test_intersecting_lines_distance_zero_and_float32_parallel():
    c = t([0.3, -0.2, 0.5])
    d = pivot_line_distance(
        t([1.0, 0, 0]), c + 2 * t([1.0, 0, 0]), t([0, 1.0, 1.0]), c - t([0, 1.0, 1.0])
    )
    assert d.item() == pytest.approx(0.0, abs=1e-12)
    # Nearly parallel in float32: finite and close to the parallel distance.
    u = torch.tensor([0.0, 0.0, 1.0])
    u2 = torch.tensor([1e-6, 0.0, 1.0])
    d32 = pivot_line_distance(u, torch.zeros(3), u2, torch.tensor([0.1, 0.0, 0.0]))
    assert d32.item() == pytest.approx(0.1, abs=1e-5)


def est(types, axis, pivot) -> JointEstimate:
    tt = torch.tensor(types)
    return JointEstimate(tt, torch.nn.functional.one_hot(tt, 3).to(D64), t(axis), t(pivot))


def test_asr_thresholds():
    z, x = [0.0, 0.0, 1.0], [1.0, 0.0, 0.0]
    a5 = [math.sin(math.radians(5)), 0.0, math.cos(math.radians(5))]
    a15 = [math.sin(math.radians(15)), 0.0, math.cos(math.radians(15))]
    e = est(
        [R, R, R, P, P, P, F, R],
        [a5, a5, a15, a5, a15, a5, x, z],
        [
            [0, 0.05, 0],
            [0, 0.12, 0],
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
            [0, 0, 0],
        ],
    )
    tt = torch.tensor([R, R, R, P, P, R, F, P])
    ta = t([z] * 8)
    tp = t([[0, 0, 0]] * 8)
    tp[[3, 4, 6]] = math.nan  # never read for prismatic / fixed truths
    ta[6] = math.nan
    got10 = asr(e, tt, ta, tp, 10.0).tolist()
    # rev ok; rev pivot 12 cm > 10; rev 15 deg; pri 5 deg ok; pri 15 deg; wrong type (P vs R);
    # fixed right; wrong type (R vs P).
    assert got10 == [True, False, False, True, False, False, True, False]
    got20 = asr(e, tt, ta, tp, 20.0).tolist()
    assert got20 == [True, True, True, True, True, False, True, False]
    # The axis criterion is on lines: a flipped axis still passes.
    e_flip = est([P], [[-v for v in a5]], [[0, 0, 0]])
    assert asr(e_flip, torch.tensor([P]), t([z]), t([[0.0, 0, 0]]), 10.0).item()
    assert type_correct(e, tt).tolist() == [True] * 5 + [False, True, False]
    assert type_accuracy(e, tt).item() == pytest.approx(6 / 8)


def make(types, axis, pivot, lw=None, ref=None) -> Hypotheses:
    n = len(types)
    ref = torch.zeros(n, 3, dtype=D64) if ref is None else t(ref)
    return Hypotheses.create(
        torch.tensor(types), t(axis), t(pivot), ref, None if lw is None else t(lw)
    )


def test_point_estimate_single_particle_returns_it():
    g = torch.Generator().manual_seed(0)
    for jt in (R, P, F):
        ax = torch.randn(3, 1, 3, generator=g, dtype=D64)
        pv = torch.randn(3, 1, 3, generator=g, dtype=D64)
        ref = torch.randn(3, 3, generator=g, dtype=D64)
        h = Hypotheses.create(torch.full((3, 1), jt), ax, pv, ref)
        e = point_estimate(h)
        assert e.type.tolist() == [jt] * 3
        torch.testing.assert_close(e.axis, h.axis[:, 0])
        torch.testing.assert_close(e.pivot, h.pivot[:, 0])
        torch.testing.assert_close(e.type_probs, torch.nn.functional.one_hot(e.type, 3).to(D64))


def test_point_estimate_weighted_means_and_map_type():
    z = [0.0, 0.0, 1.0]
    s = math.sin(0.2)
    c = math.cos(0.2)
    h = make(
        [[R, R, P, F]],
        [[[s, 0, c], [-s, 0, c], [1.0, 0, 0], [0, 1.0, 0]]],
        [[[0.1, 0, 0], [0.3, 0, 0], [0, 0, 0], [0, 0, 0]]],
        lw=[[math.log(0.3), math.log(0.3), math.log(0.25), math.log(0.15)]],
    )
    e = point_estimate(h)
    assert e.type.item() == R
    torch.testing.assert_close(e.axis[0], t(z))
    # Mean of the two canonical pivots, moved along the estimated line to its canonical point.
    mean = 0.5 * (h.pivot[0, 0] + h.pivot[0, 1])
    expected = mean - (mean @ t(z)) * t(z)  # reference at the origin
    torch.testing.assert_close(e.pivot[0], expected)
    torch.testing.assert_close(e.type_probs[0], t([0.6, 0.25, 0.15]))


def test_point_estimate_cancellation_falls_back_to_best_particle():
    z = [0.0, 0.0, 1.0]
    h = make(
        [[P, P]],
        [[z, [0.0, 0.0, -1.0]]],
        [[[0.0] * 3] * 2],
        lw=[[math.log(0.5001), math.log(0.4999)]],
    )
    e = point_estimate(h)
    torch.testing.assert_close(e.axis[0], t(z))
    assert torch.isfinite(e.axis).all()


def cluster(seed, n, k, jt, spread, center_axis, center_pivot) -> Hypotheses:
    g = torch.Generator().manual_seed(seed)
    ax = t(center_axis) + spread * torch.randn(n, k, 3, generator=g, dtype=D64)
    pv = t(center_pivot) + spread * torch.randn(n, k, 3, generator=g, dtype=D64)
    return Hypotheses.create(torch.full((n, k), jt), ax, pv, torch.zeros(n, 3, dtype=D64))


def test_credible_set_mass_and_ranking():
    h = cluster(0, 3, 200, R, 0.05, [0, 0, 1.0], [0.2, 0, 0])
    for level in (0.5, 0.9, 1.0):
        s = credible_set(h, level)
        mass = (h.weights * s).sum(-1)
        assert (mass >= level - 1e-9).all()
        # Smallest prefix: dropping any single member falls below the level.
        assert (mass - (h.weights * s).amax(-1) < level + 1e-9).all()
    # A cluster (holding a heavy particle) is ranked before an isolated light particle.
    ax = [[0, 0, 1.0], [0.01, 0, 1], [-0.01, 0, 1], [0.02, 0, 1], [1, 0, 0]]
    lw = [[math.log(5.0), 0.0, 0.0, 0.0, 0.0]]
    h2 = make([[P] * 5], [ax], [[[0.0] * 3] * 5], lw=lw)
    assert credible_set(h2, 0.5)[0].tolist() == [True, True, True, True, False]
    assert credible_set(h2, 0.85)[0].tolist() == [True, True, True, True, False]
    assert credible_set(h2, 0.9)[0].all()


def test_credible_set_contains_truth():
    n = 4
    h = cluster(1, n, 300, R, 0.02, [0, 0, 1.0], [0.2, 0, 0])
    tt = torch.full((n,), R)
    truth_axis = t([[0, 0, 1.0]] * n)
    truth_piv = t([[0.2, 0, 0.5]] * n)  # another point of the same line
    assert credible_set_contains(h, tt, truth_axis, truth_piv).all()
    far = t([[1.0, 0, 0]] * n)
    assert not credible_set_contains(h, tt, far, truth_piv).any()
    # Wrong type: not contained. Fixed truth: contained iff the set holds fixed particles.
    assert not credible_set_contains(h, torch.full((n,), P), truth_axis, truth_piv).any()
    nan = torch.full((n, 3), math.nan, dtype=D64)
    assert not credible_set_contains(h, torch.full((n,), F), nan, nan).any()
    hf = h.replace(types=torch.where(torch.arange(300) < 200, R, F).expand(n, -1))
    hf = Hypotheses.create(hf.types, hf.axis, hf.pivot, hf.reference)
    assert credible_set_contains(hf, torch.full((n,), F), nan, nan).all()
    # A collapsed belief only covers the exact truth (bandwidth floor).
    hc = make([[R] * 10], [[[0, 0, 1.0]] * 10], [[[0.2, 0, 0]] * 10])
    assert credible_set_contains(hc, torch.tensor([R]), t([[0, 0, 1.0]]), t([[0.2, 0, 0]])).all()
    off = t([[math.sin(0.01), 0, math.cos(0.01)]])
    assert not credible_set_contains(hc, torch.tensor([R]), off, t([[0.2, 0, 0]])).any()
    # The sign of the axis is not identified by motion: a flipped truth is covered.
    assert credible_set_contains(hc, torch.tensor([R]), t([[0, 0, -1.0]]), t([[0.2, 0, 0]])).all()


@pytest.mark.parametrize("jt", [R, P])
def test_credible_set_is_calibrated_for_a_gaussian_posterior(jt):
    # Particles and truth from the same distribution: coverage ~ level. Measured at
    # N=400, K=200: revolute 0.51 / 0.92 and prismatic 0.50 / 0.91 at levels 0.5 / 0.9.
    n, k = 200, 150
    g = torch.Generator().manual_seed(jt)
    ax = t([0.0, 0.0, 1.0]) + 0.1 * torch.randn(n, k + 1, 3, generator=g, dtype=D64)
    pv = t([0.2, 0.0, 0.0]) + 0.03 * torch.randn(n, k + 1, 3, generator=g, dtype=D64)
    h = Hypotheses.create(
        torch.full((n, k), jt), ax[:, :k], pv[:, :k], torch.zeros(n, 3, dtype=D64)
    )
    tt = torch.full((n,), jt)
    for level, tol in ((0.5, 0.12), (0.9, 0.07)):
        cov = credible_set_contains(h, tt, ax[:, k], pv[:, k], level=level).double().mean()
        assert abs(cov.item() - level) < tol, (level, cov)


def test_credible_set_invariant_to_particle_order():
    h = cluster(2, 2, 100, P, 0.1, [0, 1.0, 0], [0, 0, 0])
    h = Hypotheses.create(
        h.types,
        h.axis,
        h.pivot,
        h.reference,
        torch.randn(2, 100, generator=torch.Generator().manual_seed(3), dtype=D64),
    )
    perm = torch.randperm(100, generator=torch.Generator().manual_seed(4))
    hp = Hypotheses(
        h.types[:, perm], h.axis[:, perm], h.pivot[:, perm], h.log_weights[:, perm], h.reference
    )
    assert torch.equal(credible_set(hp, 0.9), credible_set(h, 0.9)[:, perm])


def test_batched_equals_per_env_loop():
    g = torch.Generator().manual_seed(5)
    n, k = 5, 40
    types = torch.randint(0, 3, (n, k), generator=g)
    h = Hypotheses.create(
        types,
        torch.tensor([0.0, 0.0, 1.0], dtype=D64)
        + 0.3 * torch.randn(n, k, 3, generator=g, dtype=D64),
        0.1 * torch.randn(n, k, 3, generator=g, dtype=D64),
        torch.zeros(n, 3, dtype=D64),
        torch.randn(n, k, generator=g, dtype=D64),
    )
    tt = torch.tensor([R, P, F, R, P])
    ta = t([[0.0, 0.0, 1.0]] * n)
    tp = t([[0.02, 0.0, 0.0]] * n)
    est_all = point_estimate(h)
    cont = credible_set_contains(h, tt, ta, tp)
    cs = credible_set(h)
    for e in range(n):
        sl = slice(e, e + 1)
        he = Hypotheses(h.types[sl], h.axis[sl], h.pivot[sl], h.log_weights[sl], h.reference[sl])
        ee = point_estimate(he)
        assert ee.type.item() == est_all.type[e].item()
        torch.testing.assert_close(ee.axis[0], est_all.axis[e])
        torch.testing.assert_close(ee.pivot[0], est_all.pivot[e])
        assert credible_set_contains(he, tt[sl], ta[sl], tp[sl]).item() == cont[e].item()
        assert torch.equal(credible_set(he)[0], cs[e])


def test_unused_nan_parameters_never_leak():
    # Fixed particles may carry no axis and non-revolute ones no pivot (raw constructor).
    from hiddenkin.articulation.entropy import belief_entropy
    from hiddenkin.articulation.flow import belief_flow

    nan3 = [math.nan] * 3
    types = torch.tensor([[R, P, F, F]])
    axis = t([[[0, 0, 1.0], [1.0, 0, 0], nan3, nan3]])
    pivot = t([[[0.1, 0, 0], nan3, nan3, nan3]])
    lw = torch.log(t([[0.2, 0.2, 0.3, 0.3]]))
    h = Hypotheses(types, axis, pivot, lw, torch.zeros(1, 3, dtype=D64))
    e = point_estimate(h)
    assert e.type.item() == F and torch.isfinite(e.axis).all() and torch.isfinite(e.pivot).all()
    assert torch.isfinite(belief_entropy(h)).all()
    assert torch.isfinite(belief_flow(h, torch.randn(1, 20, 3, dtype=D64))).all()
    assert torch.isfinite(credible_set(h).double()).all()
    nan = torch.full((1, 3), math.nan, dtype=D64)
    assert credible_set_contains(h, torch.tensor([F]), nan, nan).item()
    hr = h.replace(log_weights=torch.log(t([[0.7, 0.1, 0.1, 0.1]])))
    er = point_estimate(hr)
    assert er.type.item() == R and torch.isfinite(er.pivot).all()
