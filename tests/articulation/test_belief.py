"""The particle filter: convergence, invariances, resampling, and bad input."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.belief import ArticulationBelief
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.articulation.resampling import effective_sample_size, stratified_resample
from hiddenkin.articulation.state import init_belief
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.articulation.update import update_belief
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.uniform import UniformPrior


def line_angle_deg(a, b):
    c = abs(float(np.dot(a, b)) / (np.linalg.norm(a) * np.linalg.norm(b)))
    return math.degrees(math.acos(min(1.0, c)))


def line_distance(u1, p1, u2, p2):
    n = np.cross(u1, u2)
    d = p2 - p1
    if np.linalg.norm(n) < 1e-9:
        return float(np.linalg.norm(d - np.dot(d, u1) * u1))
    return float(abs(np.dot(d, n / np.linalg.norm(n))))


def map_estimate(h: Hypotheses, env: int = 0):
    w = h.weights[env].double().numpy()
    types = h.types[env].numpy()
    mt = int(h.type_probs()[env].argmax())
    sel = types == mt
    u = (w[sel, None] * h.axis[env].double().numpy()[sel]).sum(0)
    u = u / np.linalg.norm(u)
    p = (w[sel, None] * h.pivot[env].double().numpy()[sel]).sum(0) / w[sel].sum()
    return JointType(mt), u, p


def run_filter(
    joint_type, seed, noise, steps=8, total=None, k=200, m=200, config=None, transform=None
):
    rng = np.random.default_rng(seed)
    pts, frame = random_panel(rng, m)
    joint = random_joint(rng, pts, frame, joint_type)
    if total is None:
        total = 0.5 if joint_type == JointType.REVOLUTE else 0.15
    tracks = make_tracks(pts, joint, np.linspace(0, total, steps + 1), noise, rng)
    if transform is not None:
        r, t = transform
        tracks = tracks @ r.T + t
        pts = pts @ r.T + t
    obs = PartObservation(torch.tensor(pts[None], dtype=torch.float32))
    gen = torch.Generator().manual_seed(seed)
    h = UniformPrior().sample(obs, k, gen)
    belief = ArticulationBelief(h, config or BeliefConfig(), generator=gen)
    infos = [belief.update(torch.tensor(f[None], dtype=torch.float32)) for f in tracks]
    return belief, joint, infos


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 100_000), jt=st.sampled_from(list(JointType)))
def test_converges_from_uniform_prior(seed, jt):
    belief, joint, _ = run_filter(jt, seed, TrackNoise(sigma=0.002))
    t, u, p = map_estimate(belief.hypotheses)
    assert t == jt
    if jt != JointType.FIXED:
        assert line_angle_deg(u, joint.axis) < 2.0
        assert np.dot(u, joint.axis) > 0  # opening direction
    if jt == JointType.REVOLUTE:
        assert line_distance(u, p, joint.axis, joint.pivot) < 0.01


@pytest.mark.parametrize("jt", list(JointType))
def test_converges_under_tracker_glitches_and_missing_points(jt):
    noise = TrackNoise(sigma=0.0015, glitch_prob=0.1, glitch_scale=0.05, missing_prob=0.2)
    belief, joint, infos = run_filter(jt, 11, noise, steps=12)
    t, u, p = map_estimate(belief.hypotheses)
    assert t == jt
    if jt != JointType.FIXED:
        assert line_angle_deg(u, joint.axis) < 2.0
    if jt == JointType.REVOLUTE:
        assert line_distance(u, p, joint.axis, joint.pivot) < 0.01
    assert 0.8 < float(infos[-1].inlier_fraction) < 0.95


def test_trimming_keeps_a_glitchy_fixed_part_fixed():
    noise = TrackNoise(sigma=0.0015, glitch_prob=0.1, glitch_scale=0.05)
    for seed in (3, 4, 5):
        trimmed, _, infos = run_filter(
            JointType.FIXED, seed, noise, steps=6, config=BeliefConfig(sigma=0.0015)
        )
        assert map_estimate(trimmed.hypotheses)[0] == JointType.FIXED
        assert float(trimmed.type_probs()[0, JointType.FIXED]) > 0.9
        assert float(infos[-1].inlier_fraction) < 0.95


def test_pairs_mode_finds_the_type():
    for jt in (JointType.REVOLUTE, JointType.PRISMATIC):
        belief, joint, _ = run_filter(
            jt, 5, TrackNoise(sigma=0.001), steps=8, config=BeliefConfig(mode="pairs")
        )
        t, u, _ = map_estimate(belief.hypotheses)
        assert t == jt
        assert line_angle_deg(u, joint.axis) < 20.0


def test_rigid_transform_of_the_scene_transforms_the_estimate():
    rng = np.random.default_rng(0)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    t = np.array([0.3, -1.2, 0.5])
    noise = TrackNoise(sigma=0.0015)
    b0, j0, _ = run_filter(JointType.REVOLUTE, 21, noise)
    b1, _, _ = run_filter(JointType.REVOLUTE, 21, noise, transform=(q, t))
    _, u0, p0 = map_estimate(b0.hypotheses)
    _, u1, p1 = map_estimate(b1.hypotheses)
    assert line_angle_deg(q @ u0, u1) < 1.0
    assert line_distance(q @ u0, q @ p0 + t, u1, p1) < 0.005


def test_point_order_does_not_matter():
    rng = np.random.default_rng(4)
    pts, frame = random_panel(rng, 150)
    joint = random_joint(rng, pts, frame, JointType.REVOLUTE)
    tracks = make_tracks(pts, joint, np.linspace(0, 0.4, 7), TrackNoise(sigma=0.0015), rng)
    perm = rng.permutation(150)
    results = []
    for order in (np.arange(150), perm):
        obs = PartObservation(torch.tensor(pts[None, order], dtype=torch.float32))
        gen = torch.Generator().manual_seed(0)
        b = ArticulationBelief(UniformPrior().sample(obs, 200, gen), generator=gen)
        for f in tracks:
            b.update(torch.tensor(f[None, order], dtype=torch.float32))
        results.append(map_estimate(b.hypotheses))
    assert results[0][0] == results[1][0]
    assert line_angle_deg(results[0][1], results[1][1]) < 0.5


def test_batched_environments_are_independent():
    rng = np.random.default_rng(2)
    frames, parts, joints = [], [], []
    for jt in JointType:
        pts, frame = random_panel(rng, 120)
        j = random_joint(rng, pts, frame, jt)
        total = 0.5 if jt == JointType.REVOLUTE else 0.15
        frames.append(make_tracks(pts, j, np.linspace(0, total, 9), TrackNoise(sigma=0.0015), rng))
        parts.append(pts)
        joints.append(j)
    obs = PartObservation(torch.tensor(np.stack(parts), dtype=torch.float32))
    gen = torch.Generator().manual_seed(1)
    b = ArticulationBelief(UniformPrior().sample(obs, 150, gen), generator=gen)
    tracks = np.stack(frames, 1)  # (T+1, N, M, 3)
    for f in tracks:
        b.update(torch.tensor(f, dtype=torch.float32))
    for env, jt in enumerate(JointType):
        assert map_estimate(b.hypotheses, env)[0] == jt


def _belief_with_masses(masses, k=60, seed=0):
    gen = torch.Generator().manual_seed(seed)
    types = torch.arange(k) % 3
    axis = torch.randn(1, k, 3, generator=gen)
    pivot = torch.randn(1, k, 3, generator=gen)
    lw = torch.randn(1, k, generator=gen) + torch.log(torch.tensor(masses))[types][None]
    return Hypotheses.create(types[None], axis, pivot, torch.zeros(1, 3), lw), gen


@pytest.mark.parametrize("masses", [(0.6, 0.3, 0.1), (1 - 2e-9, 1e-9, 1e-9), (0.2, 0.5, 0.3)])
def test_stratified_resampling_preserves_type_mass_and_keeps_every_type(masses):
    h, gen = _belief_with_masses(masses)
    new, parent = stratified_resample(h, gen, min_type_fraction=0.05)
    torch.testing.assert_close(new.type_probs(), h.type_probs(), atol=1e-6, rtol=1e-5)
    counts = torch.bincount(new.types[0], minlength=3)
    assert (counts >= 3).all()
    assert torch.equal(new.types, h.types.gather(1, parent))
    assert torch.allclose(torch.logsumexp(new.log_weights, -1), torch.zeros(1), atol=1e-6)


def test_resampling_follows_the_weights():
    k = 3000
    types = torch.zeros(1, k, dtype=torch.int64)
    lw = torch.full((1, k), -30.0)
    lw[0, 7] = 0.0
    lw[0, 8] = math.log(3.0)
    h = Hypotheses.create(types, torch.randn(1, k, 3), torch.randn(1, k, 3), torch.zeros(1, 3), lw)
    new, parent = stratified_resample(h, torch.Generator().manual_seed(0), 0.0)
    share = (parent == 8).float().mean()
    assert float(share) == pytest.approx(0.75, abs=0.01)


def test_ess():
    assert float(effective_sample_size(torch.zeros(1, 50))) == pytest.approx(50.0)
    lw = torch.full((1, 50), -math.inf)
    lw[0, 3] = 0
    assert float(effective_sample_size(lw)) == pytest.approx(1.0)


# --- bad input --------------------------------------------------------------------------


def _fresh(m=50, k=30):
    rng = np.random.default_rng(0)
    pts, _ = random_panel(rng, m)
    obs = PartObservation(torch.tensor(pts[None], dtype=torch.float32))
    gen = torch.Generator().manual_seed(0)
    return ArticulationBelief(UniformPrior().sample(obs, k, gen), generator=gen), pts


def test_unobserved_frames_leave_the_belief_unchanged():
    b, pts = _fresh()
    b.update(torch.tensor(pts[None], dtype=torch.float32))
    before = b.hypotheses
    h0 = b.entropy()
    nan = torch.full((1, 50, 3), math.nan)
    info = b.update(nan)
    assert bool(info.skipped.all()) and "fewer than" in info.reason
    assert torch.equal(b.hypotheses.log_weights, before.log_weights)
    assert torch.equal(b.hypotheses.axis, before.axis)
    few = nan.clone()
    few[0, :2] = torch.tensor(pts[:2], dtype=torch.float32)
    assert bool(b.update(few).skipped.all())
    inf = torch.tensor(pts[None], dtype=torch.float32)
    inf[0, :] = math.inf
    assert bool(b.update(inf).skipped.all())
    assert float(b.entropy() - h0) == 0.0


def test_coincident_points_are_skipped():
    b, pts = _fresh()
    same = torch.zeros(1, 50, 3)
    b.update(same)
    info = b.update(same + 0.01)
    assert bool(info.skipped.all())
    assert torch.isfinite(b.hypotheses.log_weights).any()


def test_zero_motion_favours_fixed_without_nan():
    b, pts = _fresh(m=200, k=60)
    f = torch.tensor(pts[None], dtype=torch.float32)
    g = torch.Generator().manual_seed(3)
    for _ in range(3):
        b.update(f + 0.001 * torch.randn(f.shape, generator=g))
    assert not torch.isnan(b.hypotheses.log_weights).any()
    assert int(b.type_probs()[0].argmax()) == JointType.FIXED


def test_shape_errors_name_the_problem():
    b, pts = _fresh()
    with pytest.raises(ValueError, match=r"\(N, M, 3\)"):
        b.update(torch.zeros(50, 3))
    with pytest.raises(ValueError, match=r"N = 1"):
        b.update(torch.zeros(2, 50, 3))
    b.update(torch.tensor(pts[None], dtype=torch.float32))
    with pytest.raises(ValueError, match="shape of the first observation"):
        b.update(torch.zeros(1, 49, 3))
    with pytest.raises(ValueError, match="floating"):
        ArticulationBelief(b.hypotheses).update(torch.zeros(1, 50, 3, dtype=torch.int64))


def test_config_validation():
    for kw in [
        dict(mode="x"),
        dict(temperature=0),
        dict(temperature=1.5),
        dict(sigma=-1.0),
        dict(min_type_fraction=0.5),
        dict(min_points=2),
    ]:
        with pytest.raises(ValueError):
            BeliefConfig(**kw)


def test_same_seed_same_result():
    outs = []
    for _ in range(2):
        b, _, _ = run_filter(JointType.PRISMATIC, 9, TrackNoise(sigma=0.002), steps=4)
        outs.append(b.hypotheses)
    assert torch.equal(outs[0].axis, outs[1].axis)
    assert torch.equal(outs[0].log_weights, outs[1].log_weights)


def test_state_api_is_pure():
    b, pts = _fresh()
    s0 = init_belief(b.hypotheses)
    f = torch.tensor(pts[None], dtype=torch.float32)
    s1, _ = update_belief(s0, f, BeliefConfig(), torch.Generator().manual_seed(0))
    assert s0.anchor is None and s1.anchor is not None


@pytest.mark.parametrize("glitch", [0.0, 0.1])
def test_credible_regions_cover_the_truth_at_about_their_level(glitch):
    from hiddenkin.articulation.metrics import credible_set_contains

    rng = np.random.default_rng(123)
    n = 160  # binomial std of the coverage at 0.9: 2.4 points
    frames, parts, joints = [], [], []
    for i in range(n):
        pts, frame = random_panel(rng, 200)
        jt = JointType(i % 2)
        j = random_joint(rng, pts, frame, jt)
        total = rng.uniform(0.05, 0.4) if jt == JointType.REVOLUTE else rng.uniform(0.02, 0.15)
        noise = TrackNoise(sigma=0.0015, glitch_prob=glitch, missing_prob=2 * glitch)
        frames.append(make_tracks(pts, j, np.linspace(0, total, 7), noise, rng))
        parts.append(pts)
        joints.append(j)
    obs = PartObservation(torch.tensor(np.stack(parts), dtype=torch.float32))
    gen = torch.Generator().manual_seed(0)
    b = ArticulationBelief(UniformPrior().sample(obs, 200, gen), generator=gen)
    for f in torch.tensor(np.stack(frames, 1), dtype=torch.float32):
        b.update(f)
    inside = credible_set_contains(
        b.hypotheses,
        torch.tensor([int(j.type) for j in joints]),
        torch.tensor(np.stack([j.axis for j in joints]), dtype=torch.float32),
        torch.tensor(np.stack([j.pivot for j in joints]), dtype=torch.float32),
        0.9,
    )
    coverage = float(inside.float().mean())
    assert 0.8 <= coverage <= 0.99, coverage


def test_small_hinge_motion_is_not_mistaken_for_a_slide():
    # A 6-degree swing seen over 6 frames from the uniform prior: the first informative
    # update is violent (no revolute particle is near the truth), which without adaptive
    # tempering left the revolute branch with too little mass ever to recover.
    from hiddenkin.benchmarks.accuracy import evaluate_setting

    r = evaluate_setting(30, 6, glitchy=False, temperature=BeliefConfig().temperature)
    assert r["type_accuracy"] == 1.0
    assert r["axis_err_max_deg"] < 2.0
    one = evaluate_setting(30, 6, glitchy=False, temperature=1.0)
    assert one["type_accuracy"] >= 0.95


def test_single_level_updates_are_still_valid():
    cfg = BeliefConfig(max_tempering_levels=1)
    belief, joint, _ = run_filter(JointType.REVOLUTE, 5, TrackNoise(sigma=0.0015), config=cfg)
    t, u, _ = map_estimate(belief.hypotheses)
    assert t == JointType.REVOLUTE
    assert line_angle_deg(u, joint.axis) < 2.0


def test_resampling_keeps_a_type_whose_mass_underflows_exp():
    gen = torch.Generator().manual_seed(0)
    k = 60
    types = (torch.arange(k) % 3)[None]
    lw = torch.where(types == JointType.REVOLUTE, -2000.0, 0.0).to(torch.float64)
    h = Hypotheses.create(
        types, torch.randn(1, k, 3, generator=gen), torch.randn(1, k, 3), torch.zeros(1, 3), lw
    )
    new, _ = stratified_resample(h, gen, 0.05)
    assert int((new.types == JointType.REVOLUTE).sum()) >= 3
    log_rev = torch.logsumexp(new.log_weights[new.types == JointType.REVOLUTE], 0)
    assert float(log_rev) == pytest.approx(-2000 - math.log(2), abs=1e-3)  # float32 weights


@pytest.mark.parametrize("backend", ["auto", "torch"])
def test_reset_rows_starts_one_environment_over(backend):
    """A row reset mid-episode takes the new prior and anchor and then finds the new joint;
    the other rows keep their particles, anchors and step counts."""
    rng = np.random.default_rng(5)
    parts, tracks = [], []
    for jt in (JointType.REVOLUTE, JointType.PRISMATIC):
        pts, frame = random_panel(rng, 120)
        j = random_joint(rng, pts, frame, jt)
        total = 0.5 if jt == JointType.REVOLUTE else 0.15
        tracks.append(make_tracks(pts, j, np.linspace(0, total, 9), TrackNoise(sigma=0.0015), rng))
        parts.append(pts)
    cfg = BeliefConfig(backend=backend)
    obs = PartObservation(torch.tensor(np.stack(parts), dtype=torch.float32))
    gen = torch.Generator().manual_seed(3)
    b = ArticulationBelief(UniformPrior().sample(obs, 150, gen), cfg, generator=gen)
    frames = np.stack(tracks, 1)  # (T+1, N, M, 3)
    for f in frames[:5]:
        b.update(torch.tensor(f, dtype=torch.float32))
    before = b.state
    # env 1 starts a new episode on a hinged panel
    pts, frame = random_panel(rng, 120)
    j = random_joint(rng, pts, frame, JointType.REVOLUTE)
    new = make_tracks(pts, j, np.linspace(0, 0.5, 9), TrackNoise(sigma=0.0015), rng)
    fresh = UniformPrior().sample(
        PartObservation(torch.tensor(np.stack([parts[0], pts]), dtype=torch.float32)), 150, gen
    )
    rows = torch.tensor([False, True])
    anchor = torch.tensor(np.stack([frames[5, 0], new[0]]), dtype=torch.float32)
    b.reset_rows(rows, fresh, anchor)
    s = b.state
    assert torch.equal(s.hypotheses.types[0], before.hypotheses.types[0])
    assert torch.equal(s.hypotheses.axis[0], before.hypotheses.axis[0])
    assert torch.equal(s.anchor[0], before.anchor[0])
    assert torch.equal(s.loglik[0], before.loglik[0])
    assert int(s.steps[0]) == int(before.steps[0]) and int(s.steps[1]) == 0
    assert torch.equal(s.hypotheses.types[1], fresh.types[1])
    assert torch.equal(s.anchor[1], anchor[1]) and torch.equal(s.previous[1], anchor[1])
    assert torch.all(s.loglik[1] == 0)
    assert torch.equal(s.hypotheses.reference[1], fresh.reference[1])
    for t in range(1, 9):
        f = np.stack([frames[min(5 + t, 8), 0], new[t]])
        b.update(torch.tensor(f, dtype=torch.float32))
    assert map_estimate(b.hypotheses, 0)[0] == JointType.REVOLUTE
    jt1, u1, _ = map_estimate(b.hypotheses, 1)
    assert jt1 == JointType.REVOLUTE
    assert line_angle_deg(u1, j.axis) < 5.0


def test_reset_rows_checks_its_input():
    gen = torch.Generator().manual_seed(0)
    obs = PartObservation(torch.rand(2, 50, 3))
    h = UniformPrior().sample(obs, 20, gen)
    b = ArticulationBelief(h, generator=gen)
    b.update(torch.rand(2, 30, 3))
    with pytest.raises(ValueError, match="rows must be"):
        b.reset_rows(torch.tensor([True]), h, torch.rand(2, 30, 3))
    with pytest.raises(ValueError, match="anchor is needed"):
        b.reset_rows(torch.tensor([True, False]), h)
    with pytest.raises(ValueError, match="anchor must be"):
        b.reset_rows(torch.tensor([True, False]), h, torch.rand(2, 31, 3))


@pytest.mark.parametrize("backend", ["torch", "fused"])
@pytest.mark.parametrize("jt", [JointType.REVOLUTE, JointType.PRISMATIC])
def test_a_part_that_moves_back_keeps_the_evidence_of_its_excursion(backend, jt):
    """Opened, then closed again (a door that swings back): the last frames alone look like
    no motion at all, but the excursion is still evidence. The belief must not end
    ``fixed``; frames back below half the largest motion leave it as it was."""
    pytest.importorskip("numba") if backend == "fused" else None
    rng = np.random.default_rng(4)
    pts, frame = random_panel(rng, 200)
    joint = random_joint(rng, pts, frame, jt)
    top = 0.6 if jt == JointType.REVOLUTE else 0.15
    dq = np.concatenate([np.linspace(0, top, 13), np.linspace(top, 0, 13)[1:], np.zeros(10)])
    tracks = make_tracks(pts, joint, dq, TrackNoise(sigma=0.0015), rng)
    obs = PartObservation(torch.tensor(pts[None], dtype=torch.float32))
    gen = torch.Generator().manual_seed(0)
    belief = ArticulationBelief(
        UniformPrior().sample(obs, 200, gen), BeliefConfig(backend=backend), generator=gen
    )
    infos = [belief.update(torch.tensor(f[None], dtype=torch.float32)) for f in tracks]
    t, u, _ = map_estimate(belief.hypotheses)
    assert t == jt
    assert line_angle_deg(u, joint.axis) < 3.0
    held = [bool(i.skipped[0]) for i in infos]
    # frame 0 is the anchor; the peak is frame 12; from frame 19 on the part is back below
    # half its largest motion (frame 18 sits on the line)
    assert not any(held[1:18]) and all(held[19:])
    assert "moved back" in infos[-1].reason
    # held off, the last frames decide: the old behaviour, for the record
    gen = torch.Generator().manual_seed(0)
    off = ArticulationBelief(
        UniformPrior().sample(obs, 200, gen),
        BeliefConfig(backend=backend, hold_fraction=0.0),
        generator=gen,
    )
    for f in tracks:
        off.update(torch.tensor(f[None], dtype=torch.float32))
    assert map_estimate(off.hypotheses)[0] == JointType.FIXED
    with pytest.raises(ValueError, match="hold_fraction"):
        BeliefConfig(hold_fraction=1.0)
    with pytest.raises(ValueError, match="hold_min"):
        BeliefConfig(hold_min=0.0)
