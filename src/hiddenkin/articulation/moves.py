"""The particle moves (torch; the compiled twin is ``_anchored_env``'s sweeps in
:mod:`hiddenkin.articulation.fused`): a random walk (axis on the sphere, pivot in the plane
normal to the axis) and a data-driven independence proposal around the screw axis of a
robust rigid fit, accepted by Metropolis-Hastings; and the regularising jitter of the
``"pairs"`` mode. Sizes: ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.fit import MotionStats, RigidFit, screw_from_rigid
from hiddenkin.articulation.joints import Hypotheses, JointType, dot3
from hiddenkin.articulation.pulls import PullProposal, contradicted, orthogonal, pull_sample
from hiddenkin.articulation.scoring import TwoFrameScorer

__all__ = [
    "kappa",
    "Proposal",
    "data_proposal",
    "data_log_q",
    "mh_moves",
    "pull_mh_moves",
    "pull_births",
    "jitter",
]

_F64 = torch.float64


def kappa(deg: float) -> float:
    s = math.radians(deg)
    return 1.0 / (s * s)


def _vmf_log_density(u: Tensor, mu: Tensor, kappa: float) -> Tensor:
    """log density of the von Mises-Fisher distribution on S^2 (w.r.t. area)."""
    lc = math.log(kappa) - math.log(2 * math.pi) - math.log1p(-math.exp(-2 * kappa)) - kappa
    return lc + kappa * dot3(u, mu)


def _randn(shape, generator: torch.Generator, dtype: torch.dtype, device) -> Tensor:
    """Standard normal samples of ``dtype``; on the CPU drawn in float32 (torch's vectorised
    sampler covers float32 only: ~5x faster than float64) and widened. The MH ratios are
    evaluated at the widened values, so the chains stay exact."""
    if torch.device(device).type == "cpu" and dtype == _F64:
        return torch.randn(shape, generator=generator, dtype=torch.float32).to(_F64)
    return torch.randn(shape, generator=generator, dtype=dtype, device=device)


def _vmf_sample(mu: Tensor, kappa: Tensor, generator: torch.Generator) -> Tensor:
    """Samples around unit ``mu`` ``(..., 3)`` with concentrations ``kappa`` ``(...)``."""
    xi = torch.rand(mu.shape[:-1], generator=generator, dtype=mu.dtype, device=mu.device)
    w = 1 + torch.log(xi + (1 - xi) * torch.exp(-2 * kappa)) / kappa
    w = w.clamp(-1.0, 1.0)
    g = _randn(mu.shape, generator, mu.dtype, mu.device)
    v = g - dot3(g, mu)[..., None] * mu
    v = v / dot3(v, v).sqrt().clamp_min(1e-12)[..., None]
    out = w[..., None] * mu + torch.sqrt((1 - w * w).clamp_min(0))[..., None] * v
    return out / dot3(out, out).sqrt()[..., None]


def _plane_project(p: Tensor, u: Tensor, ref: Tensor) -> Tensor:
    """Point of the plane through ``ref`` normal to ``u`` below ``p`` (canonical pivot)."""
    d = p - ref
    return ref + d - dot3(d, u)[..., None] * u


def _plane_noise(u: Tensor, scale: Tensor, generator: torch.Generator) -> Tensor:
    g = _randn(u.shape, generator, u.dtype, u.device)
    g = g - dot3(g, u)[..., None] * u
    return g * scale[..., None]


def _log_n2(d: Tensor, s: float | Tensor) -> Tensor:
    """log density of an isotropic 2-D Gaussian in the plane, at in-plane offset ``d``."""
    if isinstance(s, Tensor):
        return -dot3(d, d) / (2 * s * s) - torch.log(2 * math.pi * s * s)
    return -dot3(d, d) / (2 * s * s) - math.log(2 * math.pi * s * s)


@dataclass(frozen=True)
class Proposal:
    """Centre of the data-driven proposal per environment."""

    rev_axis: Tensor  # (N, 3)
    rev_pivot: Tensor  # (N, 3)
    pri_axis: Tensor  # (N, 3)


def data_proposal(fit: RigidFit, stats: MotionStats, ref: Tensor) -> Proposal:
    """Proposal centres from the robust rigid fit of the observed motion: its screw axis and
    pivot for revolute particles, the mean displacement (the exact prismatic optimum)."""
    axis, _, pivot, _ = screw_from_rigid(fit.rotation, fit.translation, ref.to(_F64))
    sd = stats.sd
    n = sd.norm(dim=-1, keepdim=True)
    pri = torch.where(n > 1e-12, sd / n.clamp_min(1e-300), axis)
    return Proposal(axis, pivot, pri)


def _random_walk(
    types: Tensor,
    axis: Tensor,
    pivot: Tensor,
    ref: Tensor,
    cfg: BeliefConfig,
    gen: torch.Generator,
) -> tuple[Tensor, Tensor, Tensor]:
    """Random walk; returns the new axis, pivot and ``log q(old|new) - log q(new|old)``.

    The axis step ``normalize(u + s g)``, ``g ~ N(0, I)``, is isotropic about ``u``, so its
    density depends only on the angle between old and new axis and cancels in the ratio;
    the pivot step lives in the plane normal to the new axis, whose asymmetry the returned
    ratio corrects. Half the particles take steps five times larger (state-independent
    kernel choice keeps each kernel's detailed balance).
    """
    scale = torch.where(
        torch.rand(types.shape, generator=gen, dtype=_F64, device=types.device) < 0.5, 5.0, 1.0
    )
    s_axis = math.radians(cfg.rw_axis_deg) * scale
    step_p = cfg.rw_pivot * scale
    g = _randn(axis.shape, gen, _F64, axis.device)
    u_new = axis + s_axis[..., None] * g
    u_new = u_new / dot3(u_new, u_new).sqrt()[..., None]
    c_fwd = _plane_project(pivot, u_new, ref)
    p_new = c_fwd + _plane_noise(u_new, step_p, gen)
    c_bwd = _plane_project(p_new, axis, ref)
    d_b, d_f = pivot - c_bwd, p_new - c_fwd
    log_ratio = (dot3(d_f, d_f) - dot3(d_b, d_b)) / (2 * step_p * step_p)
    rev = types == JointType.REVOLUTE
    p_new = torch.where(rev[..., None], p_new, pivot)
    log_ratio = torch.where(rev, log_ratio, 0.0)
    return u_new, p_new, log_ratio


def data_log_q(
    types: Tensor, axis: Tensor, pivot: Tensor, prop: Proposal, ref: Tensor, cfg: BeliefConfig
) -> Tensor:
    """log density of the independence proposal at the given particles."""
    comps = []
    n_comp = len(cfg.proposal_axis_deg)
    wide = cfg.proposal_wide
    rev = types == JointType.REVOLUTE
    mu = torch.where(rev[..., None], prop.rev_axis[:, None], prop.pri_axis[:, None])
    centre = _plane_project(prop.rev_pivot[:, None].expand_as(pivot), axis, ref)
    log_narrow = math.log((1 - wide) / n_comp)
    for deg, sp in zip(cfg.proposal_axis_deg, cfg.proposal_pivot, strict=True):
        kap = kappa(deg)
        lq = _vmf_log_density(axis, mu, kap)
        if not cfg.opening_only:
            lq = torch.logaddexp(lq, _vmf_log_density(axis, -mu, kap)) - math.log(2)
        lq = lq + torch.where(rev, _log_n2(pivot - centre, sp), torch.zeros_like(lq))
        comps.append(lq + log_narrow)
    if wide > 0:
        lq = torch.where(rev, _log_n2(pivot - centre, cfg.proposal_wide_pivot), 0.0)
        comps.append(lq + (math.log(wide) - math.log(4 * math.pi)))
    return torch.logsumexp(torch.stack(comps, -1), -1)


def _data_sample(
    types: Tensor, prop: Proposal, ref: Tensor, cfg: BeliefConfig, gen: torch.Generator
) -> tuple[Tensor, Tensor]:
    n, k = types.shape
    dev = types.device
    n_comp = len(cfg.proposal_axis_deg)
    comp = torch.randint(n_comp, (n, k), generator=gen, device=dev)
    kap = torch.tensor([kappa(d) for d in cfg.proposal_axis_deg], dtype=_F64, device=dev)
    sp = torch.tensor([*cfg.proposal_pivot, cfg.proposal_wide_pivot], dtype=_F64, device=dev)
    rev = types == JointType.REVOLUTE
    mu = torch.where(rev[..., None], prop.rev_axis[:, None], prop.pri_axis[:, None])
    if not cfg.opening_only:
        flip = torch.rand(n, k, generator=gen, device=dev) < 0.5
        mu = torch.where(flip[..., None], -mu, mu)
    u = _vmf_sample(mu.expand(n, k, 3).contiguous(), kap[comp], gen)
    if cfg.proposal_wide > 0:  # the wide component: axis uniform on the sphere
        is_wide = torch.rand(n, k, generator=gen, dtype=_F64, device=dev) < cfg.proposal_wide
        g = _randn((n, k, 3), gen, _F64, dev)
        g = g / dot3(g, g).sqrt().clamp_min(1e-12)[..., None]
        u = torch.where(is_wide[..., None], g, u)
        comp = torch.where(is_wide, n_comp, comp)
    centre = _plane_project(prop.rev_pivot[:, None].expand(n, k, 3), u, ref)
    p = centre + _plane_noise(u, sp[comp], gen)
    p = torch.where(rev[..., None], p, ref.expand(n, k, 3))
    return u, p


def mh_moves(
    h: Hypotheses,
    comps: Tensor,
    score: TwoFrameScorer,
    beta: Tensor,
    prop: Proposal | None,
    cfg: BeliefConfig,
    gen: torch.Generator,
    sweeps: int,
) -> tuple[Hypotheses, Tensor, Tensor, Tensor]:
    """Metropolis-Hastings sweeps: a random-walk step, then a data-driven independence step.

    The target is ``(1 - beta) ll_prev + beta ll_new`` per environment (``beta = 1``: the
    posterior of the current frame); ``comps`` ``(N, K, 2)`` holds both log-likelihoods of
    the particles and is kept up to date. Both candidates of a sweep are drawn up front and
    scored in one call (the data-driven candidate does not depend on the current particle),
    which halves the per-call overhead without changing the chain: the second acceptance
    test uses the state after the first.
    """
    types = h.types
    k = types.shape[1]
    axis, pivot = h.axis.to(_F64), h.pivot.to(_F64)
    ref = h.reference.to(_F64)[:, None]
    moving = types != JointType.FIXED
    acc_rw = torch.zeros(types.shape, dtype=_F64, device=types.device)
    acc_dd = torch.zeros_like(acc_rw)
    types2, types3 = torch.cat([types, types], 1), torch.cat([types, types, types], 1)
    b = beta[:, None]

    def target(c: Tensor) -> Tensor:
        return (1 - b) * c[..., 0] + b * c[..., 1]

    ll = target(comps)
    for _ in range(sweeps):
        u_rw, p_rw, log_ratio = _random_walk(types, axis, pivot, ref, cfg, gen)
        if prop is not None:
            u_dd, p_dd = _data_sample(types, prop, ref, cfg, gen)
            c2 = score(types2, torch.cat([u_rw, u_dd], 1), torch.cat([p_rw, p_dd], 1))
            c_rw, c_dd = c2[:, :k], c2[:, k:]
            lq = data_log_q(
                types3,
                torch.cat([axis, u_rw, u_dd], 1),
                torch.cat([pivot, p_rw, p_dd], 1),
                prop,
                ref,
                cfg,
            )
            lq_cur, lq_rw, lq_dd = lq[:, :k], lq[:, k : 2 * k], lq[:, 2 * k :]
        else:
            c_rw = score(types, u_rw, p_rw)
        u = torch.rand((2, *ll.shape), generator=gen, dtype=_F64, device=ll.device).log()
        ll_rw = target(c_rw)
        acc = moving & (u[0] < ll_rw - ll + log_ratio)
        axis = torch.where(acc[..., None], u_rw, axis)
        pivot = torch.where(acc[..., None], p_rw, pivot)
        comps = torch.where(acc[..., None], c_rw, comps)
        ll = torch.where(acc, ll_rw, ll)
        acc_rw += acc
        if prop is not None:
            lq_cur = torch.where(acc, lq_rw, lq_cur)
            ll_dd = target(c_dd)
            acc = moving & (u[1] < ll_dd - ll + lq_cur - lq_dd)
            axis = torch.where(acc[..., None], u_dd, axis)
            pivot = torch.where(acc[..., None], p_dd, pivot)
            comps = torch.where(acc[..., None], c_dd, comps)
            ll = torch.where(acc, ll_dd, ll)
            acc_dd += acc
    nm = moving.sum(-1).clamp_min(1).to(_F64) * max(sweeps, 1)
    dt = h.axis.dtype
    new = h.replace(axis=axis.to(dt), pivot=pivot.to(dt))
    return new, comps, acc_rw.sum(-1) / nm, acc_dd.sum(-1) / nm


def _birth(types, axis, pivot, comps, ll, target, score, prop, gen, u_log):
    """One birth attempt per particle (:mod:`hiddenkin.articulation.pulls`): a prismatic
    particle the pulls contradict takes an axis orthogonal to every failed pull with
    probability ``min(1, pi(new) / pi(old))``; returns the new axis, ``comps``, target
    and the ``(N, K)`` births."""
    u_dd = pull_sample(types, axis, prop, gen)
    c_dd = score(types, u_dd, pivot)
    ll_dd = target(c_dd)
    ok = contradicted(types, axis, pivot, prop) & orthogonal(types, u_dd, pivot, prop)
    acc = ok & (u_log < ll_dd - ll)
    axis = torch.where(acc[..., None], u_dd, axis)
    comps = torch.where(acc[..., None], c_dd, comps)
    ll = torch.where(acc, ll_dd, ll)
    return axis, comps, ll, acc


def pull_births(
    h: Hypotheses,
    comps: Tensor,
    score: TwoFrameScorer,
    prop: PullProposal,
    gen: torch.Generator,
    sweeps: int,
) -> tuple[Hypotheses, Tensor]:
    """The births of a still-pull update before its re-weighting: under the target before
    the pull (``beta = 0``, ``comps[..., 0]``), ``sweeps`` birth attempts per contradicted
    prismatic particle (:mod:`hiddenkin.articulation.pulls`)."""
    axis, pivot = h.axis.to(_F64), h.pivot.to(_F64)
    need = score.need_prev
    score.need_prev = True

    def target(c: Tensor) -> Tensor:
        return c[..., 0]

    ll = target(comps)
    for _ in range(sweeps):
        u = torch.rand(ll.shape, generator=gen, dtype=_F64, device=ll.device).log()
        axis, comps, ll, _ = _birth(h.types, axis, pivot, comps, ll, target, score, prop, gen, u)
    score.need_prev = need
    return h.replace(axis=axis.to(h.axis.dtype)), comps


def pull_mh_moves(
    h: Hypotheses,
    comps: Tensor,
    score: TwoFrameScorer,
    beta: Tensor,
    prop: PullProposal,
    cfg: BeliefConfig,
    gen: torch.Generator,
    sweeps: int,
) -> tuple[Hypotheses, Tensor, Tensor, Tensor]:
    """The moves of a still-pull update (:mod:`hiddenkin.articulation.pulls`): the random
    walk where a frame has been scored (``prop.walk``), then a birth for every prismatic
    particle the pulls contradict. Target, ``comps`` and returns as :func:`mh_moves` (the
    second rate counts births)."""
    types = h.types
    axis, pivot = h.axis.to(_F64), h.pivot.to(_F64)
    ref = h.reference.to(_F64)[:, None]
    moving = types != JointType.FIXED
    walk = moving & prop.walk[:, None]
    acc_rw = torch.zeros(types.shape, dtype=_F64, device=types.device)
    acc_dd = torch.zeros_like(acc_rw)
    b = beta[:, None]

    def target(c: Tensor) -> Tensor:
        return (1 - b) * c[..., 0] + b * c[..., 1]

    ll = target(comps)
    for _ in range(sweeps):
        u = torch.rand((2, *ll.shape), generator=gen, dtype=_F64, device=ll.device).log()
        if bool(walk.any()):
            u_rw, p_rw, log_ratio = _random_walk(types, axis, pivot, ref, cfg, gen)
            c_rw = score(types, u_rw, p_rw)
            ll_rw = target(c_rw)
            acc = walk & (u[0] < ll_rw - ll + log_ratio)
            axis = torch.where(acc[..., None], u_rw, axis)
            pivot = torch.where(acc[..., None], p_rw, pivot)
            comps = torch.where(acc[..., None], c_rw, comps)
            ll = torch.where(acc, ll_rw, ll)
            acc_rw += acc
        axis, comps, ll, acc = _birth(types, axis, pivot, comps, ll, target, score, prop, gen, u[1])
        acc_dd += acc
    nm = moving.sum(-1).clamp_min(1).to(_F64) * max(sweeps, 1)
    dt = h.axis.dtype
    new = h.replace(axis=axis.to(dt), pivot=pivot.to(dt))
    return new, comps, acc_rw.sum(-1) / nm, acc_dd.sum(-1) / nm


def jitter(h: Hypotheses, cfg: BeliefConfig, gen: torch.Generator) -> Hypotheses:
    """Regularising jitter (pairs mode): random-walk moves accepted unconditionally."""
    ref = h.reference.to(_F64)[:, None]
    u_new, p_new, _ = _random_walk(h.types, h.axis.to(_F64), h.pivot.to(_F64), ref, cfg, gen)
    moving = (h.types != JointType.FIXED)[..., None]
    dt = h.axis.dtype
    return h.replace(
        axis=torch.where(moving, u_new, h.axis.to(_F64)).to(dt),
        pivot=torch.where(moving, p_new, h.pivot.to(_F64)).to(dt),
    )
