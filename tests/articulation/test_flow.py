"""Tests for the belief's articulation flow."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.flow import belief_flow, particle_flow, particle_normalizers
from hiddenkin.articulation.joints import Hypotheses, JointType

R, P, F = int(JointType.REVOLUTE), int(JointType.PRISMATIC), int(JointType.FIXED)


def random_case(seed: int, n: int, k: int, p: int, dtype=torch.float64, types=None):
    g = torch.Generator().manual_seed(seed)
    if types is None:
        types = torch.randint(0, 3, (n, k), generator=g)
    ref = torch.randn(n, 3, generator=g) * 0.5
    axis = torch.randn(n, k, 3, generator=g)
    pivot = ref[:, None] + 0.4 * torch.randn(n, k, 3, generator=g)
    lw = torch.randn(n, k, generator=g)
    h = Hypotheses.create(types, axis.to(dtype), pivot.to(dtype), ref.to(dtype), lw.to(dtype))
    pts = (ref[:, None] + 0.3 * torch.randn(n, p, 3, generator=g)).to(dtype)
    mask = torch.rand(n, p, generator=g) < 0.7
    return h, pts, mask


def brute_flow(h: Hypotheses, pts: torch.Tensor, mask: torch.Tensor) -> np.ndarray:
    """Explicit loop over environments, particles and points (float64 numpy)."""
    n, k = h.types.shape
    out = np.zeros(tuple(pts.shape))
    for e in range(n):
        on = [j for j in range(pts.shape[1]) if bool(mask[e, j])]
        if not on:
            continue
        for i in range(k):
            t = int(h.types[e, i])
            if t == F:
                continue
            u = h.axis[e, i].double().numpy()
            pv = h.pivot[e, i].double().numpy()
            fields = {}
            for j in on:
                x = pts[e, j].double().numpy()
                fields[j] = np.cross(u, x - pv) if t == R else u.copy()
            s = np.mean([np.linalg.norm(f) for f in fields.values()])
            if s < 1e-12:
                continue
            w = math.exp(float(h.log_weights[e, i]))
            for j in on:
                out[e, j] += w * fields[j] / s
    return out


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000), k=st.integers(1, 8), p=st.integers(1, 12))
def test_matches_brute_force(seed, k, p):
    h, pts, mask = random_case(seed, 3, k, p)
    got = belief_flow(h, pts, mask).numpy()
    np.testing.assert_allclose(got, brute_flow(h, pts, mask), rtol=1e-9, atol=1e-10)


def test_fast_path_matches_particle_flow_float32():
    h, pts, mask = random_case(1, 4, 200, 500, dtype=torch.float32)
    fast = belief_flow(h, pts, mask)
    slow = (particle_flow(h, pts, mask) * h.weights[:, :, None, None]).sum(1)
    assert fast.dtype == torch.float32
    torch.testing.assert_close(fast, slow, rtol=1e-4, atol=1e-5)
    h64, pts64 = h.to(dtype=torch.float64), pts.double()
    torch.testing.assert_close(fast.double(), belief_flow(h64, pts64, mask), rtol=1e-4, atol=1e-5)


def test_normalizers_match_direct_mean_distance():
    h, pts, mask = random_case(2, 2, 30, 200, types=torch.full((2, 30), R))
    s = particle_normalizers(h, pts, mask)
    d = torch.linalg.cross(
        h.axis[:, :, None].expand(-1, -1, 200, -1), pts[:, None] - h.pivot[:, :, None]
    )
    direct = (d.norm(dim=-1) * mask[:, None]).sum(-1) / mask.sum(-1, keepdim=True)
    torch.testing.assert_close(s, direct, rtol=1e-10, atol=1e-12)


def test_prismatic_belief_gives_uniform_unit_flow():
    k, n = 10, 2
    axis = torch.tensor([0.0, 0.6, 0.8]).expand(n, k, 3)
    h = Hypotheses.create(
        torch.full((n, k), P), axis, torch.zeros(n, k, 3), torch.zeros(n, 3), torch.randn(n, k)
    )
    pts = torch.randn(n, 50, 3)
    f = belief_flow(h, pts)
    torch.testing.assert_close(f, torch.tensor([0.0, 0.6, 0.8]).expand(n, 50, 3))


def test_revolute_magnitude_grows_with_distance_from_axis():
    # Axis z through the origin: the normalised field at radius r is r / mean radius.
    radii = torch.linspace(0.05, 1.0, 20, dtype=torch.float64)
    pts = torch.stack(
        [radii, torch.zeros(20, dtype=torch.float64), torch.zeros(20, dtype=torch.float64)], -1
    )[None]
    h = Hypotheses.create(
        torch.tensor([[R]]),
        torch.tensor([[[0.0, 0.0, 1.0]]], dtype=torch.float64),
        torch.zeros(1, 1, 3, dtype=torch.float64),
        torch.zeros(1, 3, dtype=torch.float64),
    )
    f = belief_flow(h, pts)[0]
    mag = f.norm(dim=-1)
    assert (mag[1:] > mag[:-1]).all()
    torch.testing.assert_close(mag, radii / radii.mean())
    torch.testing.assert_close(mag.mean(), torch.tensor(1.0, dtype=torch.float64))
    # Tangent: perpendicular to the axis and to the radius.
    assert torch.allclose(f[:, 0], torch.zeros(20, dtype=torch.float64))
    assert torch.allclose(f[:, 2], torch.zeros(20, dtype=torch.float64))


def test_zero_off_mask_and_mask_defines_normaliser():
    h, pts, mask = random_case(4, 3, 20, 100)
    f = belief_flow(h, pts, mask)
    assert torch.equal(f[~mask], torch.zeros_like(f[~mask]))
    # Off-part points are ignored entirely, even when they are garbage.
    junk = pts.clone()
    junk[~mask] = math.nan
    torch.testing.assert_close(belief_flow(h, junk, mask), f)
    # Empty mask: zero flow, no NaN.
    empty = torch.zeros_like(mask)
    assert torch.equal(belief_flow(h, pts, empty), torch.zeros_like(pts))


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 10_000))
def test_invariant_to_particle_order(seed):
    h, pts, mask = random_case(seed, 2, 25, 40)
    perm = torch.randperm(25, generator=torch.Generator().manual_seed(seed))
    hp = Hypotheses(
        h.types[:, perm], h.axis[:, perm], h.pivot[:, perm], h.log_weights[:, perm], h.reference
    )
    torch.testing.assert_close(belief_flow(hp, pts, mask), belief_flow(h, pts, mask))


def test_all_fixed_gives_zero_flow():
    h, pts, mask = random_case(5, 2, 10, 30, types=torch.full((2, 10), F))
    f = belief_flow(h, pts, mask)
    assert torch.equal(f, torch.zeros_like(f))
    assert torch.equal(particle_flow(h, pts, mask), torch.zeros(2, 10, 30, 3, dtype=f.dtype))


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_axis_through_all_points_is_guarded(dtype):
    # All part points on the line of a revolute particle: s = 0, the particle adds nothing.
    t = torch.linspace(-0.5, 0.5, 30, dtype=dtype)
    pts = (
        torch.tensor([0.3, 0.1, 0.0], dtype=dtype)
        + t[:, None] * torch.tensor([0.0, 0.0, 1.0], dtype=dtype)
    )[None]
    axis = torch.tensor([[[0.0, 0.0, 1.0], [1.0, 0.0, 0.0]]], dtype=dtype)
    pivot = torch.tensor([[[0.3, 0.1, 0.0], [0.0, 0.0, 0.0]]], dtype=dtype)
    h = Hypotheses.create(
        torch.tensor([[R, P]]), axis, pivot, torch.tensor([[0.3, 0.1, 0.05]], dtype=dtype)
    )
    f = belief_flow(h, pts)
    assert torch.isfinite(f).all()
    torch.testing.assert_close(f, 0.5 * torch.tensor([1.0, 0.0, 0.0], dtype=dtype).expand(1, 30, 3))
    assert torch.isfinite(particle_flow(h, pts)).all()


def test_batched_equals_per_env_loop():
    h, pts, mask = random_case(6, 4, 30, 60)
    batched = belief_flow(h, pts, mask)
    for e in range(4):
        he = Hypotheses(
            h.types[e : e + 1],
            h.axis[e : e + 1],
            h.pivot[e : e + 1],
            h.log_weights[e : e + 1],
            h.reference[e : e + 1],
        )
        torch.testing.assert_close(
            belief_flow(he, pts[e : e + 1], mask[e : e + 1]), batched[e : e + 1]
        )


def test_bad_input_raises():
    h, pts, mask = random_case(7, 2, 5, 10)
    with pytest.raises(ValueError, match="points must be"):
        belief_flow(h, pts[:1], mask[:1])
    with pytest.raises(ValueError, match="mask"):
        belief_flow(h, pts, mask.float())
    bad = pts.clone()
    bad[mask] = math.inf
    with pytest.raises(ValueError, match="finite"):
        belief_flow(h, bad, mask)
    with pytest.raises(ValueError, match="dtype"):
        belief_flow(h, pts.float(), mask)


def test_chunked_normalizers_match_one_block(monkeypatch):
    import hiddenkin.articulation.flow as flow_mod

    h, pts, mask = random_case(8, 5, 20, 50)
    full = belief_flow(h, pts, mask)
    monkeypatch.setattr(flow_mod, "MAX_BLOCK_ELEMENTS", 1)
    torch.testing.assert_close(belief_flow(h, pts, mask), full)
    monkeypatch.setattr(flow_mod, "MAX_BLOCK_ELEMENTS", 2500)
    torch.testing.assert_close(belief_flow(h, pts, mask), full)


def test_non_unit_axes_are_normalised_away():
    # The raw constructor does not normalise; the normalised fields do not depend on |u|.
    h, pts, mask = random_case(9, 2, 12, 40)
    scale = torch.rand(2, 12, 1, generator=torch.Generator().manual_seed(0), dtype=h.axis.dtype)
    hs = Hypotheses(h.types, h.axis * (0.5 + 2 * scale), h.pivot, h.log_weights, h.reference)
    torch.testing.assert_close(belief_flow(hs, pts, mask), belief_flow(h, pts, mask))
    torch.testing.assert_close(particle_flow(hs, pts, mask), particle_flow(h, pts, mask))
