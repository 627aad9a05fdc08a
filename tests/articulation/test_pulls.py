"""Evidence from a pull that moves nothing (hiddenkin.articulation.pulls): the likelihood,
its compiled twin, the record, the births, and the update with and without an interaction."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation import fused as F
from hiddenkin.articulation.belief import ArticulationBelief
from hiddenkin.articulation.config import BeliefConfig, StillPullConfig
from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.articulation.pulls import (
    Interaction,
    PullRecord,
    pull_log_likelihood,
    pull_proposal,
    pull_sample,
    record_pulls,
)
from hiddenkin.articulation.state import reset_rows
from hiddenkin.articulation.synthetic import (
    SyntheticJoint,
    TrackNoise,
    make_tracks,
    move_points,
    random_joint,
    random_panel,
)
from hiddenkin.articulation.update import update_belief
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.uniform import UniformPrior

BACKENDS = ["fused", "torch"]
PC = StillPullConfig()


def _unit(rng, n):
    v = rng.normal(size=(n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _record(rng, n, b, used):
    """A record of ``used`` random still pulls per environment out of ``b`` slots."""
    w = np.zeros((n, b))
    w[:, :used] = rng.integers(PC.settle + 1, PC.max_repeats + 1, size=(n, used))
    dirs = _unit(rng, n * b).reshape(n, b, 3)
    pts = rng.uniform(-0.4, 0.4, size=(n, b, 3))
    return PullRecord(*(torch.tensor(a) for a in (pts, dirs, w)))


def _particles(rng, n, k):
    types = torch.tensor(rng.integers(0, 3, size=(n, k)))
    axis = torch.tensor(_unit(rng, n * k).reshape(n, k, 3))
    pivot = torch.tensor(rng.uniform(-0.5, 0.5, size=(n, k, 3)))
    return types, axis, pivot


def _motion_at(h: Hypotheses, g: np.ndarray) -> torch.Tensor:
    """``(K,)``-batched unit motion direction of env 0's particles at ``g`` (0 for fixed)."""
    u, p = h.axis[0].double(), h.pivot[0].double()
    gg = torch.as_tensor(g, dtype=torch.float64)
    rev = (h.types[0] == JointType.REVOLUTE)[:, None]
    v = torch.where(rev, torch.linalg.cross(u, gg - p, dim=-1), u)
    v = v / v.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    return torch.where((h.types[0] == JointType.FIXED)[:, None], 0.0, v)


# --- the likelihood -----------------------------------------------------------------------


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    used=st.integers(0, 6),
    opening=st.booleans(),
    floor=st.sampled_from([0.01, 0.05, 0.3]),
    width=st.sampled_from([0.2, 0.5, 1.0]),
    lever=st.sampled_from([0.05, 0.1, 0.5]),
)
def test_likelihood_kernel_equals_the_tensor_path(seed, used, opening, floor, width, lever):
    rng = np.random.default_rng(seed)
    rec = _record(rng, 3, 6, used)
    types, axis, pivot = _particles(rng, 3, 40)
    cfg = StillPullConfig(floor=floor, width=width, lever=lever)
    a = pull_log_likelihood(rec, types, axis, pivot, cfg, opening)
    b = F.pull_log_likelihood_kernel(
        rec.points.numpy(),
        rec.directions.numpy(),
        rec.effective(cfg.settle).numpy(),
        types.numpy(),
        axis.numpy(),
        pivot.numpy(),
        floor,
        width,
        cfg.lever,
        opening,
    )
    np.testing.assert_allclose(a.numpy(), b, rtol=1e-12, atol=1e-12)


@settings(max_examples=25, deadline=None)
@given(seed=st.integers(0, 10_000), used=st.integers(1, 6))
def test_likelihood_is_bounded_by_the_floor_and_zero_where_nothing_contradicts(seed, used):
    rng = np.random.default_rng(seed)
    rec = _record(rng, 2, 6, used)
    types, axis, pivot = _particles(rng, 2, 60)
    ll = pull_log_likelihood(rec, types, axis, pivot, PC)
    assert bool((ll <= 0).all()) and bool((ll >= math.log(PC.floor) - 1e-12).all())
    assert bool((ll[types == JointType.FIXED] == 0).all())


def test_a_slide_orthogonal_to_the_pull_or_against_it_is_not_contradicted():
    c = torch.tensor([[[0.0, 0.0, 1.0]]], dtype=torch.float64)
    one = torch.full((1, 1), PC.settle + 1.0, dtype=torch.float64)
    rec = PullRecord(torch.zeros(1, 1, 3, dtype=torch.float64), c, one)
    axes = torch.tensor([[[1.0, 0, 0], [0, 0, -1.0], [0, 0, 1.0], [0, 0.6, 0.8]]]).double()
    types = torch.full((1, 4), int(JointType.PRISMATIC))
    ll = pull_log_likelihood(rec, types, axes, axes, PC)[0]
    q = torch.tensor([0.0, 0.0, 1.0, 0.8], dtype=torch.float64)
    want = torch.log(PC.floor + (1 - PC.floor) * torch.exp(-(q**2) / (2 * PC.width**2)))
    assert torch.allclose(ll, want, atol=1e-15) and ll[0] == 0 and ll[1] == 0
    sym = pull_log_likelihood(rec, types, axes, axes, PC, opening_only=False)[0]
    assert sym[0] == 0 and torch.allclose(sym[1], sym[2])


def test_empty_record_scores_exactly_zero_and_repeats_only_lower():
    rng = np.random.default_rng(0)
    types, axis, pivot = _particles(rng, 2, 50)
    empty = PullRecord.empty(2, 4)
    z = pull_log_likelihood(empty, types, axis, pivot, PC)
    assert bool((z == 0).all())
    x = torch.tensor([0.0, -0.0, -3.5, 1e-300], dtype=torch.float64)
    assert torch.equal(torch.signbit(x + z[0, :4]), torch.signbit(x))  # adds nothing
    rec = _record(rng, 2, 4, 2)
    more = PullRecord(rec.points, rec.directions, rec.weights + (rec.weights > 0))
    assert bool(
        (
            pull_log_likelihood(more, types, axis, pivot, PC)
            <= pull_log_likelihood(rec, types, axis, pivot, PC) + 1e-15
        ).all()
    )


def test_a_hinge_through_the_grasp_point_is_not_contradicted():
    g = torch.tensor([[[0.1, 0.2, 0.3]]], dtype=torch.float64)
    one = torch.full((1, 1), PC.settle + 1.0, dtype=torch.float64)
    rec = PullRecord(g, torch.tensor([[[1.0, 0.0, 0.0]]]).double(), one)
    types = torch.tensor([[int(JointType.REVOLUTE)] * 2])
    axis = torch.tensor([[[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    pivot = torch.cat([g, g - torch.tensor([0.0, 0.3, 0.0]).double()], 1)
    ll = pull_log_likelihood(rec, types, axis, pivot, PC)
    # on the axis: no motion; 0.3 m off along -y: u x (g - p) = -x, against the pull
    assert float(ll[0, 0]) == 0.0 and float(ll[0, 1]) == 0.0
    ll_sym = pull_log_likelihood(rec, types, axis, pivot, PC, opening_only=False)
    assert float(ll_sym[0, 1]) < math.log(0.5)
    # a hinge half the lever from the grasp point: half the share of the pull
    near = g + torch.tensor([0.0, 0.5 * PC.lever, 0.0], dtype=torch.float64)
    ll_near = pull_log_likelihood(rec, types[:, :1], axis[:, :1], near, PC)
    n = PC.settle + 1.0 - PC.settle
    want = math.log(PC.floor + (1 - PC.floor) * math.exp(-n * 0.25 / (2 * PC.width**2)))
    assert float(ll_near[0, 0]) == pytest.approx(want, rel=1e-12)


# --- the record ----------------------------------------------------------------------------


def _inter(g, c, a=None, hold=True, n=1):
    g = np.broadcast_to(np.asarray(g, float), (n, 3)).copy()
    c = np.broadcast_to(np.asarray(c, float), (n, 3)).copy()
    a = np.zeros((n, 3)) if a is None else np.broadcast_to(np.asarray(a, float), (n, 3)).copy()
    return Interaction.create(g, c, a, np.broadcast_to(np.asarray(hold), (n,)).copy())


def test_record_merges_repeats_caps_them_and_fills_slots():
    cfg = StillPullConfig(slots=2, max_repeats=3)
    rec, ch = record_pulls(None, _inter([0, 0, 0], [0.02, 0, 0]), cfg)
    assert ch.tolist() == [True] and rec.weights.tolist() == [[1.0, 0.0]]
    for want, changed in ((2.0, True), (3.0, True), (3.0, False)):  # repeats, capped
        rec, ch = record_pulls(rec, _inter([0.005, 0, 0], [0.03, 0.001, 0]), cfg)
        assert rec.weights[0, 0] == want and ch.item() == changed
    rec, ch = record_pulls(rec, _inter([0, 0, 0], [0, 0.02, 0]), cfg)
    assert ch.item() and rec.weights.tolist() == [[3.0, 1.0]]
    # no slot left: a third direction repeats the nearest remembered one
    rec, ch = record_pulls(rec, _inter([0, 0, 0], [0.001, 0.02, 0.01]), cfg)
    assert ch.item() and rec.weights.tolist() == [[3.0, 2.0]]
    # not still, not held, too short: nothing is recorded
    for it in (
        _inter([0, 0, 0], [0, 0, 0.02], a=[0, 0, 0.005]),
        _inter([0, 0, 0], [0, 0, 0.02], hold=False),
        _inter([0, 0, 0], [0, 0, 0.002]),
        _inter([0, 0, math.nan], [0, 0, 0.02]),
    ):
        same, ch = record_pulls(rec, it, cfg)
        assert same is rec and not ch.item()


def test_interaction_is_checked():
    with pytest.raises(ValueError, match="grasp"):
        Interaction.create(np.zeros((2, 2)), np.zeros((2, 3)), np.zeros((2, 3)), np.ones(2, bool))
    with pytest.raises(TypeError, match="holding"):
        Interaction.create(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.ones(1))
    b, frames, _ = _belief("torch", seed=0)
    with pytest.raises(ValueError, match="environments"):
        b.update(frames[1][None], _inter([0, 0, 0], [0.02, 0, 0], n=2))
    with pytest.raises(ValueError, match="anchored"):
        ArticulationBelief(b.hypotheses, BeliefConfig(mode="pairs")).update(
            frames[0][None], _inter([0, 0, 0], [0.02, 0, 0])
        )
    with pytest.raises(ValueError, match="StillPullConfig"):
        StillPullConfig(floor=0.0)


# --- births ---------------------------------------------------------------------------------


def test_births_draw_the_girdle_on_both_backends():
    rng = np.random.default_rng(1)
    rec = _record(rng, 2, 3, 2)
    cfg = StillPullConfig(girdle_deg=12.0)
    sigma = math.radians(cfg.girdle_deg)
    prop = pull_proposal(rec, torch.zeros(2, dtype=torch.bool), cfg)
    types = torch.full((2, 4000), int(JointType.PRISMATIC))
    axis = torch.zeros(2, 4000, 3, dtype=torch.float64)
    u_t = pull_sample(types, axis, prop, torch.Generator().manual_seed(0)).numpy()
    u_f = F.pull_sample_kernel(rec.directions.numpy(), prop.shares.numpy(), sigma, 4000, 7)
    for u in (u_t, u_f):
        assert np.allclose(np.linalg.norm(u, axis=-1), 1.0)
        for i in range(2):
            t = np.einsum("kd,bd->kb", u[i], rec.directions[i, :2].numpy())
            near = np.abs(t).min(-1)  # each draw lies in the girdle of one of the pulls
            assert np.quantile(near, 0.9) < 2.0 * sigma
            # the two girdles are drawn in proportion to their counts
            pick = np.abs(t).argmin(-1)
            n = rec.effective(cfg.settle)
            share = float(n[i, 0] / n[i, :2].sum())
            assert abs((pick == 0).mean() - share) < 0.1


# --- the update -------------------------------------------------------------------------------


def _belief(backend, seed=3, k=300, joint=None, dq=None):
    rng = np.random.default_rng(seed)
    pts, frame = random_panel(rng, 150)
    side = frame[:, 0] / np.linalg.norm(frame[:, 0])
    j = joint(pts, frame, rng) if joint else SyntheticJoint(JointType.PRISMATIC, side, pts.mean(0))
    q = np.zeros(12) if dq is None else dq
    frames = make_tracks(pts, j, q, TrackNoise(sigma=0.0015), rng)
    gen = torch.Generator().manual_seed(seed)
    h = UniformPrior().sample(PartObservation(torch.tensor(frames[0][None])), k, gen)
    b = ArticulationBelief(h, BeliefConfig(backend=backend), generator=gen)
    b.update(frames[0][None])
    b._geometry = (pts, frame, j)
    return b, frames, rng


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_sideways_slider_pulled_outward_moves_mass_to_sideways_hypotheses(backend):
    """Held, pulled outward ten times, the grasp point still: the outward-moving
    hypotheses lose their mass to those whose motion at the grasp point is sideways
    (prismatic and revolute alike), and a still pull is recorded and folded in."""
    b, frames, _ = _belief(backend)
    pts, frame, _ = b._geometry
    n_out = frame[:, 2]
    g = pts.mean(0) + 0.3 * frame[:, 0]
    side = torch.tensor(frame[:, 0] / np.linalg.norm(frame[:, 0]))

    def masses():
        v = _motion_at(b.hypotheses, g)
        w = b.hypotheses.weights[0].double()
        out = float(w[(v @ torch.tensor(n_out)) > 0.7].sum())
        sideways = float(w[(v @ side).abs() > 0.95].sum())
        return out, sideways

    out0, side0 = masses()
    h0 = b.entropy()
    folded = []
    for f in frames[1:11]:
        info = b.update(f[None], _inter(g, 0.02 * n_out))
        folded.append(bool(info.still_pull[0]))
    out1, side1 = masses()
    # the first still step settles the hand; repeats count up to max_repeats
    n, m = PC.settle, PC.max_repeats
    assert folded == [False] * n + [True] * (m - n) + [False] * (10 - m)
    assert out1 < 0.15 * out0
    assert side1 > 1.05 * side0
    assert not torch.equal(h0, b.entropy())  # Delta H != 0 for a failed pull
    fixed = float(b.type_probs()[0, JointType.FIXED])
    assert 1 / 3 < fixed < 0.6  # fixed gains, gently (the floor bounds it)


def _hinge(pts, frame, rng):
    return random_joint(rng, pts, frame, JointType.REVOLUTE)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_hinge_that_moves_under_its_pull_scores_exactly_as_from_tracks_alone(backend):
    dq = np.linspace(0.0, 0.5, 9)
    runs = []
    for with_inter in (False, True):
        b, frames, _ = _belief(backend, seed=5, k=150, joint=_hinge, dq=dq)
        pts, _, j = b._geometry
        g0 = pts[np.argmax(np.linalg.norm(pts - j.pivot, axis=1))]
        out = []
        for t in range(1, len(frames)):
            g_prev = move_points(g0[None], j, dq[t - 1])[0]
            g_now = move_points(g0[None], j, dq[t])[0]
            it = _inter(g_prev, 2.5 * (g_now - g_prev), a=g_now - g_prev) if with_inter else None
            info = b.update(frames[t][None], it)
            s = b.state
            out.append((s.hypotheses.axis, s.hypotheses.pivot, s.hypotheses.log_weights, s.loglik))
            assert not bool(info.skipped[0])
        assert b.state.pulls is None or not bool(b.state.pulls.active.any())
        runs.append(out)
    for a, c in zip(*runs, strict=True):
        for x, y in zip(a, c, strict=True):
            assert torch.equal(x, y)
    assert int(b.estimate().type[0]) == JointType.REVOLUTE


@pytest.mark.parametrize("backend", BACKENDS)
def test_without_a_transmitted_pull_a_still_part_leaves_the_belief_untouched(backend):
    b, frames, _ = _belief(backend)
    pts, frame, _ = b._geometry
    before = b.state
    for hold, c in ((False, 0.02), (True, 0.0)):  # an open hand; a hand that does not pull
        for f in frames[1:6]:
            info = b.update(f[None], _inter(pts.mean(0), c * frame[:, 2], hold=hold))
            assert bool(info.skipped[0]) and not bool(info.still_pull[0])
    s = b.state
    assert s.hypotheses is before.hypotheses or all(
        torch.equal(getattr(s.hypotheses, f), getattr(before.hypotheses, f))
        for f in ("types", "axis", "pivot", "log_weights")
    )
    assert torch.equal(s.loglik, before.loglik) and s.pulls is None
    # and the tracks alone would have called it fixed
    b2, frames2, _ = _belief(backend)
    for f in frames2[1:6]:
        b2.update(f[None])
    assert float(b2.type_probs()[0, JointType.FIXED]) > 0.9


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_batch_folds_each_environment_on_its_own(backend):
    """Env 0 is pulled and stays still, env 1 is not held: env 1 keeps its particles;
    reset_rows forgets env 0's pulls."""
    rng = np.random.default_rng(2)
    pts, frame = random_panel(rng, 120)
    still = make_tracks(pts, random_joint(rng, pts, frame, JointType.FIXED), np.zeros(6),
                        TrackNoise(sigma=0.001), rng)  # fmt: skip
    gen = torch.Generator().manual_seed(0)
    obs = PartObservation(torch.tensor(np.stack([still[0], still[0]])))
    b = ArticulationBelief(UniformPrior().sample(obs, 120, gen), BeliefConfig(backend=backend),
                           generator=gen)  # fmt: skip
    b.update(np.stack([still[0], still[0]]))
    h1 = b.hypotheses
    g = np.stack([pts.mean(0)] * 2)
    c = np.stack([0.02 * frame[:, 2]] * 2)
    for f in still[1:]:
        info = b.update(np.stack([f, f]), (g, c, np.zeros((2, 3)), np.array([True, False])))
    assert info.skipped.tolist() == [True, True]  # the last pull repeats a saturated one
    h2 = b.hypotheses
    assert torch.equal(h2.axis[1], h1.axis[1]) and torch.equal(h2.log_weights[1], h1.log_weights[1])
    assert not torch.equal(h2.log_weights[0], h1.log_weights[0])
    rows = torch.tensor([True, False])
    s = reset_rows(b.state, rows, h1, torch.tensor(np.stack([still[0], still[0]])))
    assert s.pulls.weights[0].sum() == 0 and s.pulls.weights[1].sum() == 0
    assert torch.equal(s.loglik[0], torch.zeros_like(s.loglik[0]))


def test_both_backends_fold_a_still_pull_into_the_same_posterior():
    res = []
    for backend in BACKENDS:
        b, frames, _ = _belief(backend, k=400)
        pts, frame, _ = b._geometry
        g = pts.mean(0) + 0.3 * frame[:, 0]
        for f, d in zip(frames[1:7], [frame[:, 2]] * 3 + [frame[:, 1]] * 3, strict=True):
            b.update(f[None], _inter(g, 0.02 * d / np.linalg.norm(d)))
        res.append(b.type_probs()[0])
    assert torch.allclose(res[0], res[1], atol=0.03), res


@pytest.mark.parametrize("backend", BACKENDS)
def test_with_an_interaction_a_placeholder_frame_counts_as_no_frame(backend):
    """Frames of a part that has not moved leave a placeholder without points as the
    frame scored last; with an interaction the first real motion is then scored exactly
    as if no frame had been scored (the tracks-only update keeps its old behaviour, in
    which the placeholder's far-pivot prior reads its empty statistics as points at the
    origin)."""
    rng = np.random.default_rng(21)
    pts, frame = random_panel(rng, 120)
    hinge = random_joint(rng, pts, frame, JointType.REVOLUTE)
    tracks = make_tracks(pts, hinge, [0.0, 0.0, 0.15], TrackNoise(sigma=0.001), rng)
    gen = torch.Generator().manual_seed(0)
    h = UniformPrior().sample(PartObservation(torch.tensor(tracks[:1])), 100, gen)
    bel = ArticulationBelief(h, BeliefConfig(backend=backend), generator=gen)
    bel.update(tracks[0][None])
    idle = (np.zeros((1, 3)), np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1, bool))
    bel.update(tracks[1][None], idle)
    placeholder = bel.state
    assert placeholder.scored is not None and float(placeholder.scored[0].m[0]) == 0.0
    none = replace(placeholder, scored=None)
    runs = {}
    for name, state, inter in (
        ("interaction", placeholder, idle),
        ("no frame", none, idle),
        ("tracks alone", placeholder, None),
    ):
        g = torch.Generator()
        g.set_state(gen.get_state())
        new, _ = update_belief(state, tracks[2][None], bel.config, g, interaction=inter)
        runs[name] = new.hypotheses
    for f in ("axis", "pivot", "log_weights"):
        assert torch.equal(getattr(runs["interaction"], f), getattr(runs["no frame"], f))
    assert not torch.equal(runs["tracks alone"].axis, runs["interaction"].axis)
