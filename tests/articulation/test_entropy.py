"""Tests for the belief entropy, the info gain and the KL ablation."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.entropy import (
    DEFAULT_MIN_BANDWIDTH,
    belief_entropy,
    belief_entropy_terms,
    belief_kl,
    info_gain,
)
from hiddenkin.articulation.joints import Hypotheses, JointType

R, P, F = int(JointType.REVOLUTE), int(JointType.PRISMATIC), int(JointType.FIXED)


def random_belief(
    seed: int,
    n: int,
    k: int,
    type_probs=(0.4, 0.4, 0.2),
    spread: float = 0.3,
    dtype=torch.float64,
    uniform: bool = False,
) -> Hypotheses:
    g = torch.Generator().manual_seed(seed)
    types = torch.multinomial(torch.tensor(type_probs), n * k, True, generator=g).view(n, k)
    base = torch.tensor([0.0, 0.0, 1.0])
    axis = base + spread * torch.randn(n, k, 3, generator=g)
    pivot = torch.tensor([0.3, -0.2, 0.5]) + spread * torch.randn(n, k, 3, generator=g)
    ref = torch.randn(n, 3, generator=g) * 0.1
    lw = None if uniform else torch.randn(n, k, generator=g)
    return Hypotheses.create(
        types,
        axis.to(dtype),
        pivot.to(dtype),
        ref.to(dtype),
        None if lw is None else lw.to(dtype),
    )


def gaussian_branch(k: int, sig, seed: int, jt: int = R, n: int = 1) -> Hypotheses:
    """Raw (not canonicalised) particles with independent Gaussian coordinates."""
    g = torch.Generator().manual_seed(seed)
    d = torch.randn(n, k, 6, generator=g, dtype=torch.float64) * torch.tensor(
        list(sig) + [1.0] * (6 - len(sig)), dtype=torch.float64
    )
    lw = torch.full((n, k), -math.log(k), dtype=torch.float64)
    return Hypotheses(
        torch.full((n, k), jt), d[..., :3], d[..., 3:], lw, torch.zeros(n, 3, dtype=torch.float64)
    )


def brute_entropy(
    h: Hypotheses, env: int, floor=DEFAULT_MIN_BANDWIDTH, count: str = "particles"
) -> float:
    """Per-particle double loop, float64 numpy, straight from the paper's equations."""
    t = h.types[env].numpy()
    w = h.weights[env].double().numpy()
    ax = h.axis[env].double().numpy()
    pv = h.pivot[env].double().numpy()
    pc = np.array([w[t == c].sum() for c in range(3)])
    total = -sum(p * math.log(p) for p in pc if p > 0)
    for c, m in ((R, 4), (P, 2)):
        idx = [i for i in range(len(t)) if t[i] == c and w[i] > 0]
        if not idx:
            continue
        d = np.stack([np.concatenate([ax[i], pv[i]]) if c == R else ax[i] for i in idx])
        wb = np.array([w[i] for i in idx]) / pc[c]
        mean = (wb[:, None] * d).sum(0)
        sig = np.sqrt((wb[:, None] * (d - mean) ** 2).sum(0))
        n_c = len(idx) if count == "particles" else 1.0 / (wb**2).sum()
        bw = np.maximum(n_c ** (-1.0 / (m + 4)) * sig, floor)
        dim = d.shape[1]
        hc = 0.0
        for a in range(len(idx)):
            f = 0.0
            for b in range(len(idx)):
                z = (d[a] - d[b]) / bw
                f += wb[b] * math.exp(-0.5 * z @ z) / ((2 * math.pi) ** (dim / 2) * np.prod(bw))
            hc -= wb[a] * math.log(f)
        total += pc[c] * hc
    return total


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 12), uniform=st.booleans())
def test_matches_brute_force(seed, k, uniform):
    h = random_belief(seed, 3, k, uniform=uniform)
    for count in ("particles", "ess"):
        got = belief_entropy(h, count=count)
        for e in range(3):
            ref = brute_entropy(h, e, count=count)
            assert got[e].item() == pytest.approx(ref, rel=1e-9, abs=1e-9)


def test_type_term_is_exact_and_terms_sum():
    h = random_belief(3, 4, 50)
    terms = belief_entropy_terms(h)
    p = h.type_probs()
    exact = -(p * p.log()).sum(-1)
    torch.testing.assert_close(terms["type"], exact)
    torch.testing.assert_close(
        terms["total"], terms["type"] + terms["revolute"] + terms["prismatic"]
    )
    torch.testing.assert_close(terms["revolute"], p[:, R] * terms["revolute_branch"])
    torch.testing.assert_close(terms["prismatic"], p[:, P] * terms["prismatic_branch"])


def test_type_only_belief_is_type_entropy():
    # Fixed particles only: H = 0. Two fixed particles? still the type entropy (0).
    k = 5
    h = Hypotheses.create(
        torch.full((2, k), F), torch.randn(2, k, 3), torch.randn(2, k, 3), torch.zeros(2, 3)
    )
    assert torch.equal(belief_entropy(h), torch.zeros(2))


@pytest.mark.parametrize("k", [2000])
def test_gaussian_cloud_matches_analytic(k):
    # Resubstitution KDE with the paper's m-based Scott bandwidth is biased low in D=6
    # (the self-kernel term): measured -1.54 +- 0.04 nats at K=2000 over 20 seeds, and the
    # bias shrinks with K (-1.93 at K=200, -1.76 at K=500). We claim |error| < 1.7 nats,
    # i.e. < 0.3 nats per dimension, and a negative bias that decreases in K.
    sig = [0.1, 0.2, 0.3, 0.05, 0.02, 0.5]
    analytic = 0.5 * 6 * math.log(2 * math.pi * math.e) + sum(math.log(s) for s in sig)
    err = belief_entropy(gaussian_branch(k, sig, 0, n=2)) - analytic
    assert (err.abs() < 1.7).all(), err
    err_small = belief_entropy(gaussian_branch(200, sig, 0, n=2)) - analytic
    assert (err < 0).all() and (err_small.mean() < err.mean())


def test_prismatic_gaussian_cloud_matches_analytic():
    # D=3, m=2: measured bias -0.16 +- 0.03 nats at K=2000 over 20 seeds (-0.30 at K=200).
    sig = [0.1, 0.2, 0.05]
    analytic = 0.5 * 3 * math.log(2 * math.pi * math.e) + sum(math.log(s) for s in sig)
    err = belief_entropy(gaussian_branch(2000, sig, 1, jt=P, n=2)) - analytic
    assert (err.abs() < 0.25).all(), err


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000), scale=st.floats(0.05, 20.0))
def test_scaling_shifts_entropy_by_log_det(seed, scale):
    # Away from the bandwidth floor the estimator is scale-equivariant:
    # H[c d] = H[d] + D log c exactly (D = 6 for a revolute branch).
    h = gaussian_branch(40, [0.1, 0.2, 0.3, 0.05, 0.02, 0.5], seed)
    hs = h.replace(axis=h.axis * scale, pivot=h.pivot * scale)
    assert belief_entropy(hs).item() == pytest.approx(
        belief_entropy(h).item() + 6 * math.log(scale), abs=1e-8
    )


def test_entropy_falls_as_belief_concentrates():
    h = random_belief(5, 3, 100, spread=1.0)
    center_ax = torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    prev = None
    for s in [1.0, 0.3, 0.1, 0.03, 0.01]:
        ax = center_ax + s * (h.axis - center_ax)
        pv = h.reference[:, None] + s * (h.pivot - h.reference[:, None])
        ent = belief_entropy(h.replace(axis=ax, pivot=pv))
        if prev is not None:
            assert (ent < prev).all()
        prev = ent


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_invariant_to_particle_order(seed):
    h = random_belief(seed, 2, 30)
    perm = torch.randperm(30, generator=torch.Generator().manual_seed(seed))
    hp = Hypotheses(
        h.types[:, perm], h.axis[:, perm], h.pivot[:, perm], h.log_weights[:, perm], h.reference
    )
    torch.testing.assert_close(belief_entropy(hp), belief_entropy(h), rtol=1e-10, atol=1e-10)


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), extra=st.integers(1, 10))
def test_zero_weight_particles_do_not_matter(seed, extra):
    h = random_belief(seed, 2, 20)
    g = torch.Generator().manual_seed(seed + 1)
    more = random_belief(seed + 7, 2, extra, spread=5.0)
    h2 = Hypotheses(
        torch.cat([h.types, more.types], 1),
        torch.cat([h.axis, more.axis], 1),
        torch.cat([h.pivot, more.pivot + torch.randn(2, extra, 3, generator=g).double()], 1),
        torch.cat([h.log_weights, torch.full((2, extra), -math.inf, dtype=torch.float64)], 1),
        h.reference,
    )
    torch.testing.assert_close(belief_entropy(h2), belief_entropy(h), rtol=1e-10, atol=1e-10)
    torch.testing.assert_close(
        belief_entropy(h2, count="particles"),
        belief_entropy(h, count="particles"),
        rtol=1e-10,
        atol=1e-10,
    )


def test_degenerate_branches_are_finite_and_documented():
    floor = DEFAULT_MIN_BANDWIDTH
    k = 8
    ax = torch.tensor([0.0, 1.0, 0.0]).expand(1, k, 3)
    pv = torch.tensor([0.2, 0.0, 0.1]).expand(1, k, 3)
    # Identical revolute particles: the floored kernel value.
    h = Hypotheses.create(torch.full((1, k), R), ax, pv, torch.zeros(1, 3))
    expected = 3 * math.log(2 * math.pi) + 6 * math.log(floor)
    assert belief_entropy(h).item() == pytest.approx(expected, rel=1e-5)
    # A single particle in each moving branch, one empty branch elsewhere.
    types = torch.tensor([[R, P, F, F], [F, F, F, F], [R, R, R, R]])
    h = Hypotheses.create(types, torch.randn(3, 4, 3), torch.randn(3, 4, 3), torch.zeros(3, 3))
    t = belief_entropy_terms(h)
    for v in t.values():
        assert torch.isfinite(v).all()
    h1r = 3 * math.log(2 * math.pi) + 6 * math.log(floor)
    h1p = 1.5 * math.log(2 * math.pi) + 3 * math.log(floor)
    assert t["revolute_branch"][0].item() == pytest.approx(h1r, rel=1e-5)
    assert t["prismatic_branch"][0].item() == pytest.approx(h1p, rel=1e-5)
    assert t["prismatic"][2].item() == 0.0 and t["prismatic_branch"][2].item() == 0.0
    assert t["total"][1].item() == 0.0


def test_float32_matches_float64():
    h = random_belief(11, 3, 200)
    e64 = belief_entropy(h)
    e32 = belief_entropy(h.to(dtype=torch.float32))
    assert e32.dtype == torch.float32
    torch.testing.assert_close(e32.double(), e64, rtol=1e-4, atol=1e-4)


def test_batched_equals_per_env_loop():
    h = random_belief(13, 5, 40)
    batched = belief_entropy(h)
    for e in range(5):
        he = Hypotheses(
            h.types[e : e + 1],
            h.axis[e : e + 1],
            h.pivot[e : e + 1],
            h.log_weights[e : e + 1],
            h.reference[e : e + 1],
        )
        torch.testing.assert_close(belief_entropy(he), batched[e : e + 1], rtol=1e-12, atol=1e-12)


def test_bad_input_raises():
    h = random_belief(1, 1, 5)
    with pytest.raises(ValueError, match="NaN"):
        belief_entropy(h.replace(log_weights=torch.full((1, 5), math.nan, dtype=torch.float64)))
    with pytest.raises(ValueError, match="min_bandwidth"):
        belief_entropy(h, min_bandwidth=0.0)
    bad = h.axis.clone()
    bad[0, :, 0] = math.nan
    with pytest.raises(ValueError, match="non-finite"):
        belief_entropy(h.replace(types=torch.full((1, 5), R), axis=bad))


def test_info_gain_zero_for_same_belief_and_sign():
    h = random_belief(17, 4, 60, dtype=torch.float32)
    same = Hypotheses(
        h.types.clone(), h.axis.clone(), h.pivot.clone(), h.log_weights.clone(), h.reference.clone()
    )
    assert torch.equal(info_gain(h, same), torch.zeros(4))
    # Concentrating the belief is a positive gain of exactly H_before - H_after.
    c = h.replace(pivot=h.reference[:, None] + 0.1 * (h.pivot - h.reference[:, None]))
    g = info_gain(h, c)
    assert (g > 0).all()
    torch.testing.assert_close(g, belief_entropy(h) - belief_entropy(c))


def test_kl_zero_for_unchanged_and_nonnegative():
    h = random_belief(19, 4, 80)
    assert torch.equal(belief_kl(h, h), torch.zeros(4, dtype=torch.float64))
    # Reweighting and moving particles: a clearly positive divergence.
    g = torch.Generator().manual_seed(0)
    h2 = Hypotheses.create(
        h.types,
        h.axis + 0.2 * torch.randn(4, 80, 3, generator=g).double(),
        h.pivot + 0.2 * torch.randn(4, 80, 3, generator=g).double(),
        h.reference,
        torch.randn(4, 80, generator=g).double() * 2,
    )
    kl = belief_kl(h, h2)
    assert torch.isfinite(kl).all() and (kl > 0).all()


@settings(max_examples=10, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_kl_of_resample_is_approximately_nonnegative(seed):
    # Resampling with replacement changes the support; the divergence of the resampled
    # belief from the original is small and >= 0 up to estimation error.
    h = random_belief(seed, 2, 150, uniform=False)
    g = torch.Generator().manual_seed(seed)
    idx = torch.multinomial(h.weights, 150, replacement=True, generator=g)
    take = lambda x: torch.gather(x, 1, idx if x.dim() == 2 else idx[..., None].expand(-1, -1, 3))  # noqa: E731
    hr = Hypotheses.create(take(h.types), take(h.axis), take(h.pivot), h.reference)
    kl = belief_kl(h, hr)
    assert (kl > -0.3).all(), kl
    assert torch.isfinite(kl).all()


def test_kl_new_type_is_finite_and_large():
    k = 10
    a = Hypotheses.create(
        torch.full((1, k), P), torch.randn(1, k, 3), torch.randn(1, k, 3), torch.zeros(1, 3)
    )
    b = a.replace(types=torch.full((1, k), R))
    kl = belief_kl(a, b)
    assert torch.isfinite(kl).all() and kl.item() > 10


def test_chunked_kernel_blocks_match_one_block():
    from hiddenkin.articulation.entropy import branch_coordinates, branch_kde, branch_log_density

    h = random_belief(23, 7, 30)
    coords, mask = branch_coordinates(h, JointType.REVOLUTE)
    kde = branch_kde(coords, mask, h.log_weights, 4)
    full = branch_log_density(kde, coords)
    for budget in (1, 900, 2000):
        torch.testing.assert_close(branch_log_density(kde, coords, max_elements=budget), full)


def test_gain_and_kl_accept_different_particle_counts():
    a = random_belief(29, 3, 40)
    b = random_belief(31, 3, 25)
    kl = belief_kl(a, b)
    gain = info_gain(a, b)
    assert torch.isfinite(kl).all() and torch.isfinite(gain).all()
    torch.testing.assert_close(gain, belief_entropy(a) - belief_entropy(b))
    with pytest.raises(ValueError, match="environments"):
        info_gain(a, random_belief(1, 2, 40))


def test_resampling_moves_the_entropy_little_with_the_particle_count():
    # Resampling adds no information. With n_c = particle count (the default, the paper's
    # definition) the entropy moves far less than with n_c = ESS, which jumps to K.
    n, k = 40, 200
    g = torch.Generator().manual_seed(0)
    ax = torch.tensor([0.0, 0.0, 1.0]) + 0.2 * torch.randn(n, k, 3, generator=g)
    pv = 0.05 * torch.randn(n, k, 3, generator=g)
    h = Hypotheses.create(
        torch.full((n, k), R),
        ax.double(),
        pv.double(),
        torch.zeros(n, 3, dtype=torch.float64),
        2.0 * torch.randn(n, k, generator=g).double(),
    )
    idx = torch.multinomial(h.weights, k, True, generator=g)
    take = lambda x: torch.gather(x, 1, idx[..., None].expand(-1, -1, 3))  # noqa: E731
    hr = Hypotheses.create(h.types, take(h.axis), take(h.pivot), h.reference)
    by_count = info_gain(h, hr).mean().item()
    by_ess = info_gain(h, hr, count="ess").mean().item()
    assert abs(by_count) < 0.6 and by_ess > 1.0 and by_ess > 2 * abs(by_count)
