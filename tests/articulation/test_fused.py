"""The compiled CPU kernels against the tensor path they replace, piece by piece, and the
fused update's own properties (same posterior, batch independence, bad input)."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation import fused as F
from hiddenkin.articulation.belief import ArticulationBelief
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.entropy import belief_entropy, belief_entropy_terms
from hiddenkin.articulation.fit import (
    log_likelihood,
    pack_stats,
    screw_from_rigid,
    trimmed_stats,
    use_fused,
)
from hiddenkin.articulation.flow import belief_flow, particle_flow
from hiddenkin.articulation.joints import Hypotheses, JointType, rodrigues
from hiddenkin.articulation.layout import OCCAM_CODES
from hiddenkin.articulation.metrics import axis_angle_error
from hiddenkin.articulation.moves import Proposal, data_log_q, kappa
from hiddenkin.articulation.resampling import stratified_resample
from hiddenkin.articulation.state import init_belief
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.articulation.update import update_belief
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.uniform import UniformPrior

F64 = torch.float64


def _motion(seed, n=3, m=400, glitch=0.1, missing=0.1, dtype=F64):
    g = torch.Generator().manual_seed(seed)
    x = torch.randn(n, m, 3, generator=g, dtype=F64) * 0.2 + 0.5
    axis = torch.randn(n, 3, generator=g, dtype=F64)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    ang = torch.rand(n, generator=g, dtype=F64) * 1.5
    r = rodrigues(axis, ang)
    t = torch.randn(n, 3, generator=g, dtype=F64) * 0.1
    y = x @ r.transpose(1, 2) + t[:, None] + torch.randn(n, m, 3, generator=g, dtype=F64) * 1e-3
    bad = torch.rand(n, m, generator=g) < glitch
    y = torch.where(bad[..., None], y + 0.05, y)
    gone = torch.rand(n, m, generator=g) < missing
    y = torch.where(gone[..., None], torch.nan, y)
    return x.to(dtype), y.to(dtype)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("weighted", [False, True])
def test_trimmed_stats_kernel_equals_the_tensor_path(seed, weighted):
    x, y = _motion(seed)
    w = torch.rand(x.shape[:2], generator=torch.Generator().manual_seed(seed), dtype=F64)
    w = w if weighted else None
    sf, ff = trimmed_stats(x, y, w, backend="fused")
    st_, ft = trimmed_stats(x, y, w, backend="torch")
    assert torch.equal(ff.inliers, ft.inliers)
    assert torch.allclose(ff.rotation, ft.rotation, atol=1e-9)
    assert torch.allclose(ff.translation, ft.translation, atol=1e-9)
    assert torch.allclose(ff.scale, ft.scale, rtol=1e-5)
    assert torch.allclose(pack_stats(sf), pack_stats(st_), rtol=1e-10, atol=1e-9)
    assert torch.equal(sf.count, st_.count)
    fin = torch.isfinite(ft.residual)
    assert torch.equal(torch.isfinite(ff.residual), fin)
    assert torch.allclose(ff.residual[fin], ft.residual[fin].to(ff.residual.dtype), atol=1e-6)


def test_horn_rotation_handles_half_turns_and_pure_translation():
    g = torch.Generator().manual_seed(3)
    x = torch.randn(3, 50, 3, generator=g, dtype=F64)
    axes = torch.tensor([[0.0, 0, 1], [1, 1, 0], [0.3, -0.2, 0.9]], dtype=F64)
    axes = axes / axes.norm(dim=-1, keepdim=True)
    r = rodrigues(axes, torch.tensor([math.pi, math.pi - 1e-6, 0.0], dtype=F64))
    y = x @ r.transpose(1, 2) + 0.2
    _, fit = trimmed_stats(x, y, backend="fused")
    assert torch.allclose(fit.rotation, r, atol=1e-7)
    assert torch.allclose(fit.translation, torch.full((3, 3), 0.2, dtype=F64), atol=1e-7)


@pytest.mark.parametrize("occam", ["laplace", "bic", "none"])
@pytest.mark.parametrize("opening", [True, False])
@pytest.mark.parametrize("reach", [0.0, 0.05])
def test_likelihood_kernel_equals_the_tensor_path(occam, opening, reach):
    x, y = _motion(4, glitch=0.0)
    stats, _ = trimmed_stats(x, y, backend="torch")
    g = torch.Generator().manual_seed(5)
    n, k = 3, 64
    types = torch.randint(0, 3, (n, k), generator=g)
    axis = torch.randn(n, k, 3, generator=g, dtype=F64)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    pivot = torch.randn(n, k, 3, generator=g, dtype=F64) * 0.3
    sigma = torch.tensor([1e-3, 2e-3, 5e-3], dtype=F64)
    lims = ((0.0, 0.0), (math.pi, math.inf)) if opening else (None, None)
    ref, _ = log_likelihood(
        stats,
        types,
        axis,
        pivot,
        sigma,
        temperature=0.8,
        occam=occam,
        dq_range=(math.pi, 0.6),
        lower=lims[0],
        upper=lims[1],
        pivot_reach=reach,
    )
    out = F.log_likelihood_kernel(
        pack_stats(stats).numpy(),
        types.numpy(),
        axis.numpy(),
        pivot.numpy(),
        sigma.numpy(),
        0.8,
        OCCAM_CODES[occam],
        math.log(math.pi),
        math.log(0.6),
        opening,
        reach,
    )
    np.testing.assert_allclose(out, ref.numpy(), rtol=1e-9, atol=1e-6)


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 10_000),
    masses=st.lists(st.floats(1e-6, 1.0), min_size=3, max_size=3),
    spread=st.floats(0.1, 5.0),
)
def test_resampling_kernel_equals_the_tensor_path(seed, masses, spread):
    g = torch.Generator().manual_seed(seed)
    n, k = 2, 60
    types = torch.randint(0, 3, (n, k), generator=g)
    lw = torch.randn(n, k, generator=g, dtype=F64) * spread
    lw = lw + torch.tensor(masses, dtype=F64).log()[types]
    h = Hypotheses.create(
        types,
        torch.randn(n, k, 3, generator=g, dtype=F64),
        torch.zeros(n, k, 3, dtype=F64),
        torch.zeros(n, 3, dtype=F64),
        lw,
    )
    u0 = torch.rand(n, 1, generator=torch.Generator().manual_seed(seed + 1), dtype=F64)
    new, parent = stratified_resample(h, torch.Generator().manual_seed(seed + 1), 0.05)
    p_k, lw_k = F.stratified_resample_kernel(
        h.types.numpy(), h.log_weights.numpy(), u0[:, 0].numpy(), 0.05
    )
    np.testing.assert_array_equal(p_k, parent.numpy())
    np.testing.assert_allclose(lw_k, new.log_weights.numpy(), atol=1e-12)


def test_screw_kernel_equals_the_tensor_path():
    g = torch.Generator().manual_seed(6)
    axes = torch.randn(6, 3, generator=g, dtype=F64)
    axes = axes / axes.norm(dim=-1, keepdim=True)
    ang = torch.tensor([0.0, 1e-10, 0.3, 2.0, 3.05, math.pi - 1e-9], dtype=F64)
    r = rodrigues(axes, ang)
    t = torch.randn(6, 3, generator=g, dtype=F64)
    ref = torch.randn(6, 3, generator=g, dtype=F64)
    axis, _, pivot, _ = screw_from_rigid(r, t, ref)
    a_k, p_k = F.screw_kernel(r.numpy(), t.numpy(), ref.numpy())
    np.testing.assert_allclose(a_k, axis.numpy(), atol=1e-9)
    np.testing.assert_allclose(p_k, pivot.numpy(), atol=1e-6)


@pytest.mark.parametrize("opening_only", [True, False])
def test_proposal_density_kernel_equals_the_tensor_path(opening_only):
    g = torch.Generator().manual_seed(7)
    n, k = 2, 80
    types = torch.randint(0, 3, (n, k), generator=g)
    centre = torch.randn(n, 3, generator=g, dtype=F64)
    centre = centre / centre.norm(dim=-1, keepdim=True)
    axis = centre[:, None] + 0.05 * torch.randn(n, k, 3, generator=g, dtype=F64)
    axis = axis / axis.norm(dim=-1, keepdim=True)
    ref = torch.randn(n, 3, generator=g, dtype=F64) * 0.1
    pivot = ref[:, None] + 0.02 * torch.randn(n, k, 3, generator=g, dtype=F64)
    prop = Proposal(centre, ref + 0.01, -centre)
    cfg = BeliefConfig(opening_only=opening_only)
    ref_lq = data_log_q(types, axis, pivot, prop, ref[:, None], cfg)
    out = F.proposal_log_density_kernel(
        types.numpy(),
        axis.numpy(),
        pivot.numpy(),
        prop.rev_axis.numpy(),
        prop.rev_pivot.numpy(),
        prop.pri_axis.numpy(),
        ref.numpy(),
        np.array([kappa(d) for d in cfg.proposal_axis_deg]),
        np.array(cfg.proposal_pivot),
        cfg.proposal_wide,
        cfg.proposal_wide_pivot,
        opening_only,
    )
    np.testing.assert_allclose(out, ref_lq.numpy(), rtol=1e-9, atol=1e-8)


def _belief_after(steps, seed=0, n=3, m=300, k=150, backend="auto"):
    rng = np.random.default_rng(seed)
    frames, parts = [], []
    for i in range(n):
        pts, frame = random_panel(rng, m)
        jt = list(JointType)[i % 3]
        j = random_joint(rng, pts, frame, jt)
        frames.append(make_tracks(pts, j, np.linspace(0, 0.4, 9), TrackNoise(sigma=0.0015), rng))
        parts.append(pts)
    obs = PartObservation(torch.tensor(np.stack(parts), dtype=torch.float32))
    gen = torch.Generator().manual_seed(seed)
    state = init_belief(UniformPrior().sample(obs, k, gen))
    cfg = BeliefConfig(backend=backend)
    for f in np.stack(frames, 1)[: steps + 1]:
        state, _ = update_belief(state, torch.tensor(f, dtype=torch.float32), cfg, gen)
    return state


@pytest.mark.parametrize("steps", [0, 1, 4])
def test_entropy_kernel_equals_the_tensor_path(steps):
    h = _belief_after(steps).hypotheses
    for count in ("particles", "ess"):
        a = belief_entropy_terms(h, count=count, backend="fused")
        b = belief_entropy_terms(h, count=count, backend="torch")
        for name in ("type", "revolute", "prismatic", "total"):
            assert torch.allclose(a[name], b[name], atol=1e-4, rtol=1e-5), name
        p = h.type_probs()
        for jt in (JointType.REVOLUTE, JointType.PRISMATIC):
            sel = p[:, int(jt)] > 1e-6  # float32 weights underflow in nearly empty branches
            key = f"{jt.name.lower()}_branch"
            assert torch.allclose(a[key][sel], b[key][sel], atol=1e-4, rtol=1e-5)


def test_entropy_kernel_of_edge_cases():
    ref = torch.zeros(1, 3)
    one = Hypotheses.create(
        torch.tensor([[0]]), torch.tensor([[[0.0, 0, 1]]]), torch.zeros(1, 1, 3), ref
    )
    floor = 3 * math.log(2 * math.pi) + 6 * math.log(1e-4)
    assert float(belief_entropy(one, backend="fused")) == pytest.approx(floor, rel=1e-6)
    fixed = Hypotheses.create(
        torch.full((1, 4), 2), torch.randn(1, 4, 3), torch.zeros(1, 4, 3), ref
    )
    assert float(belief_entropy(fixed, backend="fused")) == 0.0
    nan = Hypotheses(
        torch.tensor([[0, 1]]),
        torch.tensor([[[0.0, 0, 1], [math.nan, 0, 1]]]),
        torch.zeros(1, 2, 3),
        torch.log(torch.tensor([[0.5, 0.5]])),
        ref,
    )
    with pytest.raises(ValueError, match="PRISMATIC"):
        belief_entropy(nan, backend="fused")


@pytest.mark.parametrize("steps", [0, 2, 6])
def test_flow_kernel_equals_the_tensor_path_and_the_materialised_fields(steps):
    state = _belief_after(steps)
    h = state.hypotheses
    g = torch.Generator().manual_seed(steps)
    points = h.reference[:, None] + 0.3 * torch.randn(3, 500, 3, generator=g)
    mask = torch.rand(3, 500, generator=g) < 0.6
    mask[2] = False  # an environment without part points: zero flow
    a = belief_flow(h, points, mask, backend="fused")
    b = belief_flow(h, points, mask, backend="torch")
    scale = float(b.abs().max())
    assert torch.allclose(a, b, atol=1e-4 * max(scale, 1.0))
    brute = (h.weights[..., None, None] * particle_flow(h, points, mask)).sum(1)
    assert torch.allclose(a, brute, atol=1e-4 * max(scale, 1.0))
    assert float(a[2].abs().max()) == 0.0
    bad = points.clone()
    bad[0, 0] = math.nan
    mask[0, 0] = True
    with pytest.raises(ValueError, match="finite"):
        belief_flow(h, bad, mask, backend="fused")


@pytest.mark.parametrize("backend", ["fused", "torch"])
def test_both_backends_find_each_joint(backend):
    state = _belief_after(8, seed=11, backend=backend)
    h = state.hypotheses
    probs = h.type_probs()
    assert probs.argmax(-1).tolist() == [0, 1, 2]
    assert float(probs.max(-1).values.min()) > 0.9


def test_fused_and_tensor_posteriors_agree():
    """Same data, both backends: the posteriors have the same type mass and nearly the same
    mean axis (their random streams differ, so the particles do)."""
    a = _belief_after(8, seed=12, backend="fused").hypotheses
    b = _belief_after(8, seed=12, backend="torch").hypotheses
    assert torch.allclose(a.type_probs(), b.type_probs(), atol=0.05)
    for env in range(2):  # the moving joints
        jt = int(a.type_probs()[env].argmax())
        mean = []
        for h in (a, b):
            sel = h.types[env] == jt
            u = (h.weights[env, sel, None] * h.axis[env, sel]).sum(0)
            mean.append(u / u.norm())
        err = axis_angle_error(mean[0][None].double(), mean[1][None].double())
        assert float(err) < 1.0  # degrees


def test_an_environment_does_not_depend_on_its_batch():
    rng = np.random.default_rng(13)
    pts, frame = random_panel(rng, 200)
    j = random_joint(rng, pts, frame, JointType.REVOLUTE)
    tracks = make_tracks(pts, j, np.linspace(0, 0.4, 6), TrackNoise(sigma=0.0015), rng)
    other = tracks[:, ::-1] * 1.1
    results = []
    for batch in (tracks[:, None], np.stack([tracks, other], 1)):
        n = batch.shape[1]
        gen = torch.Generator().manual_seed(0)
        obs = PartObservation(torch.tensor(batch[0, :1], dtype=torch.float32))
        h = UniformPrior().sample(obs, 100, gen)
        h = Hypotheses(
            *(
                t.expand(n, *t.shape[1:]).contiguous()
                for t in (h.types, h.axis, h.pivot, h.log_weights, h.reference)
            )
        )
        b = ArticulationBelief(h, BeliefConfig(backend="fused"), generator=gen)
        for f in batch:
            b.update(torch.tensor(f, dtype=torch.float32))
        results.append(b.hypotheses)
    assert torch.equal(results[0].axis[0], results[1].axis[0])
    assert torch.equal(results[0].log_weights[0], results[1].log_weights[0])


def test_backend_choice_is_validated():
    with pytest.raises(ValueError, match="backend"):
        BeliefConfig(backend="gpu")
    with pytest.raises(ValueError, match="backend"):
        use_fused("numpy", torch.zeros(1))
    assert not use_fused("torch", torch.zeros(1))
    assert use_fused("auto", torch.zeros(1))
    assert not use_fused("auto", torch.zeros(1, requires_grad=True))
    with pytest.raises(ValueError, match="CPU"):
        use_fused("fused", torch.zeros(1, requires_grad=True))


def test_warm_up_compiles_every_path():
    from hiddenkin.articulation.warmup import compile_kernels

    assert compile_kernels(verbose=False) > 0.0


def test_threads_do_not_change_the_result():
    rng = np.random.default_rng(14)
    frames, parts = [], []
    for jt in (JointType.REVOLUTE, JointType.PRISMATIC, JointType.FIXED, JointType.REVOLUTE):
        pts, frame = random_panel(rng, 150)
        j = random_joint(rng, pts, frame, jt)
        frames.append(make_tracks(pts, j, np.linspace(0, 0.3, 5), TrackNoise(sigma=0.0015), rng))
        parts.append(pts)
    tracks = torch.tensor(np.stack(frames, 1), dtype=torch.float32)
    obs = PartObservation(torch.tensor(np.stack(parts), dtype=torch.float32))
    results = []
    for threads in (1, 2):
        gen = torch.Generator().manual_seed(3)
        state = init_belief(UniformPrior().sample(obs, 80, gen))
        cfg = BeliefConfig(threads=threads)
        for f in tracks:
            state, info = update_belief(state, f, cfg, gen)
        results.append((state.hypotheses, info))
    (h1, i1), (h2, i2) = results
    assert torch.equal(h1.axis, h2.axis) and torch.equal(h1.log_weights, h2.log_weights)
    assert torch.equal(i1.accept_rw, i2.accept_rw)
    with pytest.raises(ValueError, match="threads"):
        BeliefConfig(threads=0)


def test_kernel_random_numbers_have_their_distributions():
    from numba import njit

    @njit
    def draw(n, seed):
        rs = np.empty(4, dtype=np.uint64)
        F.rng.rng_seed(rs, seed, 0)
        z = np.empty(n)
        u = np.empty(n)
        for i in range(n):
            z[i] = F.rng.normal(rs)
            u[i] = F.rng.uniform(rs)
        return z, u

    z, u = draw(400_000, 7)
    assert abs(z.mean()) < 0.01 and abs(z.var() - 1) < 0.01
    assert abs(((z - z.mean()) ** 4).mean() / z.var() ** 2 - 3) < 0.05
    # Kolmogorov-Smirnov against the normal CDF (1% critical value 1.63 / sqrt(n)).
    zs = np.sort(z)
    cdf = 0.5 * (1 + np.vectorize(math.erf)(zs / math.sqrt(2)))
    assert np.max(np.abs(cdf - np.arange(1, len(zs) + 1) / len(zs))) < 1.63 / math.sqrt(len(zs))
    tail = float((np.abs(z) > 3.5).mean())  # beyond the ziggurat's base strip
    assert tail == pytest.approx(4.65e-4, rel=0.15)
    assert 0 <= u.min() and u.max() < 1 and abs(u.mean() - 0.5) < 0.005
    assert not np.array_equal(draw(10, 8)[0], draw(10, 7)[0][:10])


def test_fused_backend_refuses_what_it_does_not_compile():
    # The compiled update runs the anchored mode only: asking for it by name with the
    # pairs recursion is an error (it used to run torch silently); "auto" runs torch.
    with pytest.raises(ValueError, match="anchored update only"):
        BeliefConfig(backend="fused", mode="pairs")
    BeliefConfig(backend="auto", mode="pairs")


def test_kernel_joint_codes_are_the_joint_types():
    from hiddenkin.articulation.fused.common import FIX, PRI, REV

    assert (REV, PRI, FIX) == (JointType.REVOLUTE, JointType.PRISMATIC, JointType.FIXED)
