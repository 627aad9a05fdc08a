"""The articulation belief: a batched particle filter over the target part's joint.

A belief over N environments holds K weighted hypotheses each (:class:`Hypotheses`). An
update takes the current positions of M tracked points on the target part, scores every
hypothesis by how well its closed-form least-squares motion explains the observed motion
(:mod:`hiddenkin.articulation.fit`), re-weights in log space (paper Eq. posterior),
resamples when the effective sample size falls, and moves the particles so that a coarse
prior still converges to a precise estimate.

Two observation modes:

* ``"anchored"`` (default): the motion is scored from the first observation to the current
  one, as a tracker that registers every frame to the first (ICP, as in the paper) gives
  it. The posterior after frame t is ``prior(theta) * L(D_{0->t} | theta)^tau``; it is
  reached with incremental weights ``log L_t - log L_{t-1}`` per particle, and the moves
  are Metropolis-Hastings steps that leave exactly this posterior invariant: a random walk
  (axis on the sphere, pivot in the plane normal to the axis) and a data-driven
  independence proposal around the screw axis of a robust rigid fit of the observed
  motion. Independent per-frame noise is paid once, not per pair, and small motions
  accumulate instead of drowning in noise. An update that would collapse the weights (the
  first real motion seen from a broad prior) is tempered adaptively: taken in steps
  ``pi_t^(1-b) pi_{t+1}^b`` with resampling and moves between them, so that a joint type
  whose particles start far from the truth is not written off before its particles have
  been moved to where the data are (without this, a 6-degree hinge swing from the uniform
  prior was sometimes called a slide for good).
* ``"pairs"``: the paper's recursion over consecutive frames, ``w_k <- w_k L(D_t | theta_k)``,
  with regularising jitter after resampling (the posterior then has no closed form to
  anchor an acceptance test to).

Resampling is systematic and stratified by joint type: every type that still has mass keeps
at least ``min_type_fraction * K`` particles carrying exactly that mass, so a type that is
unlikely now (a door that has not moved yet looks fixed) can win later, and the type
probabilities pass through resampling unchanged.

Bad input: non-finite points count as not observed; an update with fewer than
``min_points`` correspondences, or with all points coincident, leaves that environment's
belief unchanged and says so in :class:`UpdateInfo`. Zero motion is evidence (for "fixed")
and is scored like any other motion: a caller that knows no force acted on the part (the
hand is still reaching for the handle) should not feed those frames, since the likelihood
does not see the action.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field, replace
from typing import Literal

import numpy as np
import torch
from torch import Tensor

from hiddenkin.articulation import layout as L
from hiddenkin.articulation.backend import (
    BACKENDS,
    Backend,
    check_update,
    to_numpy,
    use_fused_update,
)
from hiddenkin.articulation.fit import (
    MotionStats,
    OccamMode,
    RigidFit,
    log_likelihood,
    pack_stats,
    screw_from_rigid,
    trimmed_stats,
    unpack_stats,
)
from hiddenkin.articulation.inputs import as_real_tensor
from hiddenkin.articulation.joints import Hypotheses, JointType, dot3
from hiddenkin.articulation.layout import OCCAM_CODES, PARAMS_WIDTH, STATS_WIDTH, TRIM_CHI2

__all__ = [
    "BeliefConfig",
    "BeliefState",
    "UpdateInfo",
    "init_belief",
    "update_belief",
    "reset_rows",
    "stratified_resample",
    "effective_sample_size",
    "ArticulationBelief",
    "ClosedFormScorer",
]

_F64 = torch.float64


@dataclass(frozen=True)
class BeliefConfig:
    """Settings of the particle filter.

    Attributes:
        mode: ``"anchored"`` (motion from the first observation) or ``"pairs"``
            (consecutive frames, as the paper writes the recursion).
        sigma: residual noise std per coordinate in metres; ``None`` estimates it robustly
            at every update from the rigid-fit residuals (floored at ``sigma_min``).
        sigma_min: floor of the estimated sigma (m): keeps noise-free data from making the
            likelihood infinitely sharp.
        shared_sigma: std (m, per coordinate) of an error shared by every point of a
            frame, as tracks from a registration carry it (one rigid transform moves them
            all, so its error moves them all). Residuals of the M scored points about the
            best rigid motion are independent; the part of a hypothesis' residual that a
            rigid motion explains is one error seen M times. To first order in the small
            rigid error, the hypotheses' sums of squares differ only in that part, so the
            likelihood is scored with ``sigma^2 + M shared_sigma^2``: motion smaller than
            what the registration vouches for is no evidence of a joint (a still part
            whose registrations carry a steady sub-millimetre bias stays ``fixed``).
            ``None`` or 0: independent errors only (point trackers).
        temperature: likelihood exponent tau in (0, 1]; below 1 it widens the posterior
            (finite particle sets and a few MH moves per step under-disperse an exact
            posterior). The default's calibration: ``docs/measurements.md``.
        occam: how the free displacement is integrated out ("laplace", "bic", "none").
        dq_range: widths (revolute rad, prismatic m) of the uniform displacement priors.
        opening_only: the first observation is the least-open state, so the displacement
            since then is >= 0 (revolute in [0, pi]); makes the axis sign identifiable.
        trim: drop tracks beyond a chi-square cut of a robust rigid fit before scoring.
        trim_chi2: the cut, in units of the robust scale squared (99.9% of chi2_3 = 16.27).
        trim_iterations: rigid refits on the kept points before the final cut.
        ess_threshold: resample when ESS < ess_threshold * K.
        min_type_fraction: share of K every surviving type keeps through resampling.
        mh_sweeps: Metropolis-Hastings sweeps per update (each: random walk + data-driven).
        mh_sweeps_resampled: sweeps in an update that resampled, to rejuvenate the copies
            (the default's calibration: ``docs/measurements.md``).
        max_tempering_levels: anchored mode: an update whose likelihood would collapse the
            weights (ESS below ``tempering_ess * K``) is split into up to this many tempered
            steps ``pi_t^(1-b) pi_{t+1}^b``, each taken as far as that ESS allows, with
            resampling and moves in between (adaptive tempering); 1 applies every update in
            one step.
        tempering_ess: the ESS fraction that triggers (and bounds) a tempering level.
        rw_axis_deg: random-walk axis step (deg); a second kernel uses 5x this.
        rw_pivot: random-walk pivot step (m); a second kernel uses 5x this.
        proposal_axis_deg: spreads (deg) of the data-driven axis proposal mixture.
        proposal_pivot: spreads (m) of the data-driven pivot proposal mixture.
        proposal_wide: share of the data-driven proposal mixture given to a wide component
            (axis uniform on the sphere, pivot spread ``proposal_wide_pivot``). An
            independence sampler accepts a jump in proportion to the proposal density of
            the particle it leaves; without this component a particle where the narrow
            components have no density (an axis of the wrong sign, a hinge on the other
            edge) could never be moved to the fitted screw axis.
        proposal_wide_pivot: pivot spread of the wide component (m).
        min_points: fewest valid correspondences an update needs.
        backend: ``"auto"`` runs the trimming and the anchored update in compiled CPU
            kernels (:mod:`hiddenkin.articulation.fused`) for CPU tensors when Numba is
            installed, and in batched torch operations otherwise (CUDA); ``"torch"`` and
            ``"fused"`` force one (:mod:`hiddenkin.articulation.backend`; ``"fused"`` with
            ``mode="pairs"`` is refused: the kernels run the anchored mode). Both compute
            the same posterior; their random streams differ.
        threads: with the fused backend, update the environments of a batch on this many
            threads (Numba's, capped at its ``NUMBA_NUM_THREADS``); the result does not
            depend on it. 1 keeps the update on the calling thread.
    """

    mode: Literal["anchored", "pairs"] = "anchored"
    sigma: float | None = None
    sigma_min: float = 1e-3
    shared_sigma: float | None = None
    temperature: float = 0.8
    occam: OccamMode = "laplace"
    dq_range: tuple[float, float] = (math.pi, 0.6)
    opening_only: bool = True
    trim: bool = True
    trim_chi2: float = TRIM_CHI2
    trim_iterations: int = 1
    ess_threshold: float = 0.5
    min_type_fraction: float = 0.05
    mh_sweeps: int = 1
    mh_sweeps_resampled: int = 5
    max_tempering_levels: int = 8
    tempering_ess: float = 0.2
    rw_axis_deg: float = 0.5
    rw_pivot: float = 0.002
    proposal_axis_deg: tuple[float, ...] = (1.0, 4.0)
    proposal_pivot: tuple[float, ...] = (0.005, 0.02)
    proposal_wide: float = 0.1
    proposal_wide_pivot: float = 0.2
    min_points: int = 3
    backend: Backend = "auto"
    threads: int = 1

    def __post_init__(self) -> None:
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be 'auto', 'torch' or 'fused', got {self.backend!r}")
        if self.mode not in ("anchored", "pairs"):
            raise ValueError(f"mode must be 'anchored' or 'pairs', got {self.mode!r}")
        check_update(self.backend, self.mode)
        if self.sigma is not None and not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise ValueError(f"sigma must be finite and > 0, or None, got {self.sigma}")
        if not self.sigma_min > 0:
            raise ValueError(f"sigma_min must be > 0, got {self.sigma_min}")
        if self.shared_sigma is not None and not (
            math.isfinite(self.shared_sigma) and self.shared_sigma >= 0
        ):
            raise ValueError(f"shared_sigma must be >= 0 or None, got {self.shared_sigma}")
        if not 0 < self.temperature <= 1:
            raise ValueError(f"temperature must be in (0, 1], got {self.temperature}")
        if self.occam not in ("laplace", "bic", "none"):
            raise ValueError(f"occam must be laplace|bic|none, got {self.occam!r}")
        if not (self.dq_range[0] > 0 and self.dq_range[1] > 0):
            raise ValueError(f"dq_range must be positive, got {self.dq_range}")
        if not 0 <= self.ess_threshold <= 1:
            raise ValueError(f"ess_threshold must be in [0, 1], got {self.ess_threshold}")
        if not 0 <= self.min_type_fraction <= 1 / 3:
            raise ValueError(f"min_type_fraction must be in [0, 1/3], got {self.min_type_fraction}")
        if self.mh_sweeps < 0 or self.mh_sweeps_resampled < 0:
            raise ValueError("mh_sweeps and mh_sweeps_resampled must be >= 0")
        if len(self.proposal_axis_deg) != len(self.proposal_pivot) or not self.proposal_pivot:
            raise ValueError("proposal_axis_deg and proposal_pivot need the same non-zero length")
        if min(self.proposal_axis_deg) <= 0 or min(self.proposal_pivot) <= 0:
            raise ValueError("proposal spreads must be positive")
        if not 0 <= self.proposal_wide < 1 or not self.proposal_wide_pivot > 0:
            raise ValueError("proposal_wide must be in [0, 1) and proposal_wide_pivot > 0")
        if not (self.rw_axis_deg > 0 and self.rw_pivot > 0):
            raise ValueError("random-walk steps must be positive")
        if not 0 < self.tempering_ess <= 1:
            raise ValueError(f"tempering_ess must be in (0, 1], got {self.tempering_ess}")
        if self.max_tempering_levels < 1:
            raise ValueError(f"max_tempering_levels must be >= 1, got {self.max_tempering_levels}")
        if self.trim_iterations < 0:
            raise ValueError(f"trim_iterations must be >= 0, got {self.trim_iterations}")
        if self.min_points < 3:
            raise ValueError(f"min_points must be >= 3, got {self.min_points}")

    @property
    def limits(self) -> tuple[tuple[float, float], tuple[float, float]] | tuple[None, None]:
        """``(lower, upper)`` per-type displacement limits used by the fit."""
        if self.opening_only:
            return (0.0, 0.0), (math.pi, math.inf)
        return None, None


@dataclass(frozen=True)
class BeliefState:
    """Everything an update needs: particles, their last log-likelihood, the anchor frame.

    Attributes:
        hypotheses: the weighted particles.
        loglik: ``(N, K)`` float64 tempered log-likelihood of each particle for the frame
            last scored (anchored mode; zeros before the first motion).
        anchor: ``(N, M, 3)`` the first observation (None before it).
        previous: ``(N, M, 3)`` the last observation (None before it).
        steps: ``(N,)`` number of updates that changed the belief.
        scored: ``(stats, sigma, inliers)`` of the frame ``loglik`` refers to (anchored
            mode), so that particles moved later can be scored against it; None before
            the first motion (``loglik`` is then 0 everywhere).
    """

    hypotheses: Hypotheses
    loglik: Tensor
    anchor: Tensor | None = None
    previous: Tensor | None = None
    steps: Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.int64))
    scored: tuple[MotionStats, Tensor, Tensor] | None = None


@dataclass(frozen=True)
class UpdateInfo:
    """Diagnostics of one update, per environment.

    Attributes:
        skipped: ``(N,)`` bool, the belief was left unchanged (no usable data).
        reason: a human-readable reason when every environment was skipped, else "".
        ess: ``(N,)`` effective sample size after re-weighting (before resampling).
        resampled: ``(N,)`` bool.
        sigma: ``(N,)`` noise std used (m).
        inlier_fraction: ``(N,)`` share of valid tracks kept by trimming.
        accept_rw: ``(N,)`` acceptance rate of random-walk moves.
        accept_data: ``(N,)`` acceptance rate of data-driven moves.
        rigid: the trimmed rigid fit of the scored motion (anchor to now in ``"anchored"``
            mode, previous frame to now in ``"pairs"`` mode); ``None`` for the anchor frame.
        points_used: ``(N,)`` int64 correspondences this update scored (0 where skipped).
        frames_used: ``(N,)`` int64 updates that have changed the belief so far, this one
            included (0: the belief is still the prior).
    """

    skipped: Tensor
    reason: str
    ess: Tensor
    resampled: Tensor
    sigma: Tensor
    inlier_fraction: Tensor
    accept_rw: Tensor
    accept_data: Tensor
    rigid: RigidFit | None = None
    points_used: Tensor | None = None
    frames_used: Tensor | None = None


def init_belief(hypotheses: Hypotheses) -> BeliefState:
    """A belief at its prior, before any observation."""
    n, k = hypotheses.types.shape
    dev = hypotheses.types.device
    return BeliefState(
        hypotheses=hypotheses,
        loglik=torch.zeros(n, k, dtype=_F64, device=dev),
        steps=torch.zeros(n, dtype=torch.int64, device=dev),
    )


def effective_sample_size(log_weights: Tensor) -> Tensor:
    """``(N,)`` ESS = 1 / sum w^2 of normalised weights given as ``(N, K)`` log-weights."""
    w = torch.softmax(log_weights, -1)
    return 1.0 / (w * w).sum(-1)


def stratified_resample(
    h: Hypotheses, generator: torch.Generator, min_type_fraction: float = 0.05
) -> tuple[Hypotheses, Tensor]:
    """Systematic resampling within each joint-type branch.

    Type ``c`` with mass ``P(c) > 0`` receives ``max(n_min, floor(K P(c)))`` slots (the most
    probable type absorbs the rounding), filled by systematic resampling of its own
    particles; each new particle carries ``P(c) / n_c``. Type probabilities are therefore
    preserved exactly.

    Args:
        h: the particles.
        generator: randomness.
        min_type_fraction: ``n_min / K``.

    Returns:
        The resampled particles and the ``(N, K)`` index of each new particle's parent.
    """
    n, k = h.types.shape
    dev = h.types.device
    lw = h.log_weights.to(_F64)
    onehot = torch.nn.functional.one_hot(h.types, 3).to(torch.bool)  # (N, K, 3)
    # In log space: a type whose mass is 1e-400 of the leader's must survive (exp would
    # underflow to 0 and drop it for good).
    log_onehot = torch.where(onehot, 0.0, -math.inf).to(_F64)
    log_mass = torch.logsumexp(lw[..., None] + log_onehot, dim=1)  # (N, 3), -inf if empty
    alive = torch.isfinite(log_mass)
    mass = log_mass.exp()
    n_min = max(1, int(math.floor(min_type_fraction * k))) if min_type_fraction > 0 else 0
    counts = torch.where(alive, torch.floor(k * mass).to(torch.int64).clamp_min(n_min), 0)
    top = mass.argmax(-1)
    others = counts.sum(-1) - counts.gather(1, top[:, None]).squeeze(1)
    counts = counts.scatter(1, top[:, None], (k - others)[:, None])
    # Slot j of env n belongs to branch c_j; its systematic position within the branch.
    starts = torch.cumsum(counts, -1) - counts  # (N, 3)
    slots = torch.arange(k, device=dev).expand(n, k)
    branch = (slots[..., None] >= torch.cumsum(counts, -1)[:, None, :]).sum(-1).clamp_max(2)
    within = slots - starts.gather(1, branch)
    u0 = torch.rand(n, 1, generator=generator, dtype=_F64, device=dev)
    pos = (within.to(_F64) + u0) / counts.gather(1, branch).clamp_min(1).to(_F64)
    # Global cumulative over particles sorted by type; live branch b occupies [B_b, B_b + 1].
    order = torch.argsort(h.types, dim=-1, stable=True)
    t_sorted = h.types.gather(1, order)
    lw_sorted = lw.gather(1, order)
    norm = (lw_sorted - log_mass.gather(1, t_sorted)).exp()
    norm = torch.where(alive.gather(1, t_sorted), norm, torch.zeros_like(norm))
    cum = torch.cumsum(norm, -1)
    base = torch.cumsum(alive.to(_F64), -1) - alive.to(_F64)  # live branches before c
    target = base.gather(1, branch) + pos
    idx_sorted = torch.searchsorted(cum.contiguous(), target.contiguous(), right=True)
    # Keep every index inside its branch despite round-off at the branch ends.
    first = torch.searchsorted(t_sorted.contiguous(), branch.contiguous(), right=False)
    last = torch.searchsorted(t_sorted.contiguous(), branch.contiguous(), right=True) - 1
    idx_sorted = torch.minimum(torch.maximum(idx_sorted, first), last)
    parent = order.gather(1, idx_sorted)
    new_lw = log_mass.gather(1, branch) - torch.log(counts.gather(1, branch).to(_F64))
    new = h.replace(
        types=h.types.gather(1, parent),
        axis=h.axis.gather(1, parent[..., None].expand(-1, -1, 3)),
        pivot=h.pivot.gather(1, parent[..., None].expand(-1, -1, 3)),
        log_weights=new_lw.to(h.log_weights.dtype),
    )
    return new, parent


# --- sampling on the sphere and in the plane normal to an axis --------------------------


def _kappa(deg: float) -> float:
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


# --- moves ----------------------------------------------------------------------------


@dataclass(frozen=True)
class _Proposal:
    """Centre of the data-driven proposal per environment."""

    rev_axis: Tensor  # (N, 3)
    rev_pivot: Tensor  # (N, 3)
    pri_axis: Tensor  # (N, 3)


def _data_proposal(fit: RigidFit, stats: MotionStats, ref: Tensor) -> _Proposal:
    """Proposal centres from the robust rigid fit of the observed motion: its screw axis and
    pivot for revolute particles, the mean displacement (the exact prismatic optimum)."""
    axis, _, pivot, _ = screw_from_rigid(fit.rotation, fit.translation, ref.to(_F64))
    sd = stats.sd
    n = sd.norm(dim=-1, keepdim=True)
    pri = torch.where(n > 1e-12, sd / n.clamp_min(1e-300), axis)
    return _Proposal(axis, pivot, pri)


class ClosedFormScorer:
    """Evaluates the MH target (tempered log-likelihood) of candidate particles from the
    sufficient statistics of one update, O(1) per particle.

    A scorer is built once per update as ``Scorer(x, y, inliers, stats, sigma, config)``
    and called as ``scorer(types, axis, pivot) -> (N, K)`` float64; a reference scorer with
    the same interface (explicit per-point residuals) lives in
    :mod:`hiddenkin.articulation.reference`.
    """

    def __init__(
        self,
        x: Tensor,
        y: Tensor,
        inliers: Tensor,
        stats: MotionStats,
        sigma: Tensor,
        cfg: BeliefConfig,
    ) -> None:
        self.stats, self.sigma, self.cfg = stats, sigma, cfg
        self.lower, self.upper = cfg.limits

    def __call__(self, types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
        ll, _ = log_likelihood(
            self.stats,
            types,
            axis,
            pivot,
            self.sigma,
            temperature=self.cfg.temperature,
            occam=self.cfg.occam,
            dq_range=self.cfg.dq_range,
            lower=self.lower,
            upper=self.upper,
        )
        return ll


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


def _data_log_q(
    types: Tensor, axis: Tensor, pivot: Tensor, prop: _Proposal, ref: Tensor, cfg: BeliefConfig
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
        kap = _kappa(deg)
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
    types: Tensor, prop: _Proposal, ref: Tensor, cfg: BeliefConfig, gen: torch.Generator
) -> tuple[Tensor, Tensor]:
    n, k = types.shape
    dev = types.device
    n_comp = len(cfg.proposal_axis_deg)
    comp = torch.randint(n_comp, (n, k), generator=gen, device=dev)
    kap = torch.tensor([_kappa(d) for d in cfg.proposal_axis_deg], dtype=_F64, device=dev)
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


def _mh_moves(
    h: Hypotheses,
    comps: Tensor,
    score: _TwoFrameScorer,
    beta: Tensor,
    prop: _Proposal | None,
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
            lq = _data_log_q(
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


class _TwoFrameScorer:
    """Scores particles against the previous scored frame and the new one: ``(N, K, 2)``.

    The previous frame's likelihood is only needed while an update is tempered
    (``beta < 1`` somewhere); otherwise its column is left at 0.
    """

    def __init__(self, prev, new) -> None:
        self.prev, self.new = prev, new
        self.need_prev = True

    def __call__(self, types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
        ln = self.new(types, axis, pivot)
        lp = self.prev(types, axis, pivot) if self.need_prev else torch.zeros_like(ln)
        return torch.stack([lp, ln], -1)


def _tempering_step(lw: Tensor, incr: Tensor, room: Tensor, target_ess: float) -> Tensor:
    """Largest ``delta`` in ``(0, room]`` per environment with ESS(lw + delta incr) >= target.

    ``room`` is ``1 - beta``; when the whole step keeps the ESS, ``delta = room``. Bisection
    (the ESS falls monotonically with the step for all practical purposes), 12 rounds.
    """

    def ess(delta: Tensor) -> Tensor:
        return effective_sample_size(lw + delta[:, None] * incr)

    full_ok = ess(room) >= target_ess
    if bool(full_ok.all()):
        return room
    lo = torch.zeros_like(room)
    hi = room.clone()
    for _ in range(12):
        mid = (lo + hi) / 2
        ok = ess(mid) >= target_ess
        lo = torch.where(ok, mid, lo)
        hi = torch.where(ok, hi, mid)
    # Always make progress, even when one particle dominates from the start.
    step = torch.maximum(lo, room * 1e-3)
    return torch.where(full_ok, room, step)


def _jitter(h: Hypotheses, cfg: BeliefConfig, gen: torch.Generator) -> Hypotheses:
    """Regularising jitter (pairs mode): random-walk moves accepted unconditionally."""
    ref = h.reference.to(_F64)[:, None]
    u_new, p_new, _ = _random_walk(h.types, h.axis.to(_F64), h.pivot.to(_F64), ref, cfg, gen)
    moving = (h.types != JointType.FIXED)[..., None]
    dt = h.axis.dtype
    return h.replace(
        axis=torch.where(moving, u_new, h.axis.to(_F64)).to(dt),
        pivot=torch.where(moving, p_new, h.pivot.to(_F64)).to(dt),
    )


# --- the update -------------------------------------------------------------------------


def _check_points(points: Tensor, state: BeliefState) -> Tensor:
    points = as_real_tensor("points", points, device=state.hypotheses.types.device)
    n = state.hypotheses.num_envs
    if points.ndim != 3 or points.shape[0] != n or points.shape[-1] != 3:
        raise ValueError(f"points must be (N, M, 3) with N = {n}, got {tuple(points.shape)}")
    if state.anchor is not None and points.shape != state.anchor.shape:
        raise ValueError(
            f"points must keep the shape of the first observation {tuple(state.anchor.shape)}, "
            f"got {tuple(points.shape)}"
        )
    # Non-finite entries mark unobserved points; the fit gives them weight zero.
    return points


def update_belief(
    state: BeliefState,
    points: Tensor | np.ndarray,
    config: BeliefConfig,
    generator: torch.Generator,
    *,
    scorer: type = ClosedFormScorer,
) -> tuple[BeliefState, UpdateInfo]:
    """One Bayes-filter step from the current positions of the tracked points.

    The first call only records the anchor frame. Later calls score the motion (from the
    anchor, or from the previous frame in ``"pairs"`` mode), re-weight, resample if the ESS
    is low, and move the particles.

    Args:
        state: the belief.
        points: ``(N, M, 3)`` current positions of the M tracked points, same order every
            call; NaN (or any non-finite value) where a point is not observed. A tensor
            or NumPy array of float32 / float64.
        config: filter settings.
        generator: randomness (same seed, same result).
        scorer: the likelihood implementation (the closed form; a reference exists for
            testing and benchmarking).

    Returns:
        The new state and diagnostics.

    Raises:
        TypeError: ``points`` is not a tensor or array of a real floating dtype.
        ValueError: ``points`` has the wrong shape.
    """
    points = _check_points(points, state)
    new_state, info = _update(state, points, config, generator, scorer)
    used = ~info.skipped
    if info.rigid is not None:
        kept = torch.where(used, info.rigid.inliers.sum(-1), 0)
    else:
        kept = torch.zeros_like(new_state.steps)
    return new_state, replace(info, points_used=kept.to(torch.int64), frames_used=new_state.steps)


def _update(
    state: BeliefState,
    points: Tensor,
    config: BeliefConfig,
    generator: torch.Generator,
    scorer: type,
) -> tuple[BeliefState, UpdateInfo]:
    """:func:`update_belief` on checked points, without the usage counts."""
    h = state.hypotheses
    n, k = h.types.shape
    dev = h.types.device
    zeros = torch.zeros(n, dtype=_F64, device=dev)
    if state.anchor is None:
        info = UpdateInfo(
            torch.ones(n, dtype=torch.bool, device=dev),
            "first observation (anchor recorded)",
            effective_sample_size(h.log_weights).to(_F64),
            torch.zeros_like(zeros, dtype=torch.bool),
            zeros,
            zeros,
            zeros,
            zeros,
        )
        return replace(state, anchor=points, previous=points), info
    if use_fused_update(config.backend, config.mode, scorer is ClosedFormScorer, points, h.axis):
        return _update_fused(state, points, config, generator)

    x = state.anchor if config.mode == "anchored" else state.previous
    y = points
    cut = config.trim_chi2 if config.trim else math.inf
    stats, rf = trimmed_stats(
        x,
        y,
        chi2_cut=cut,
        min_scale=config.sigma_min / 4,
        iterations=config.trim_iterations,
        backend="torch" if config.backend == "torch" else "auto",
    )
    inliers = rf.inliers
    valid = torch.isfinite(rf.residual)
    n_valid = valid.sum(-1)
    # Usable: enough kept correspondences that are not all at one point.
    spread2 = (
        stats.sxx / stats.m.clamp_min(1e-300)
        - (stats.sx * stats.sx).sum(-1) / stats.m.clamp_min(1e-300) ** 2
    )
    usable = (stats.count >= config.min_points) & (spread2 > 1e-12)
    sigma = (
        torch.full((n,), config.sigma, dtype=_F64, device=dev)
        if config.sigma is not None
        else rf.scale.clamp_min(config.sigma_min)
    )
    if config.shared_sigma:
        sigma = torch.sqrt(sigma * sigma + stats.m * config.shared_sigma**2)
    score = scorer(x, y, inliers, stats, sigma, config)
    if config.mode == "anchored":
        h3, ll3, ess, do_resample, acc_rw, acc_dd = _anchored_update(
            state, score, scorer, x, stats, rf, config, generator
        )
    else:
        ll_new = score(h.types, h.axis, h.pivot)
        lw = h.log_weights.to(_F64) + ll_new
        lw = lw - torch.logsumexp(lw, -1, keepdim=True)
        h1 = h.replace(log_weights=lw.to(h.log_weights.dtype))
        ess = effective_sample_size(lw)
        do_resample = ess < config.ess_threshold * k
        sel = do_resample[:, None]
        if bool(do_resample.any()):
            resampled_h, _ = stratified_resample(h1, generator, config.min_type_fraction)
            h1 = _where_env(sel, resampled_h, h1)
        h3 = _where_env(sel, _jitter(h1, config, generator), h1)
        ll3, acc_rw, acc_dd = state.loglik, sel.squeeze(1).to(_F64), zeros

    keep = usable[:, None]
    h_out = _where_env(keep, h3, h)
    ll_out = torch.where(keep, ll3, state.loglik)
    new_state, reason = _next_state(
        state, points, usable, h_out, ll_out, (stats, sigma, inliers), config
    )
    frac = inliers.sum(-1).to(_F64) / n_valid.clamp_min(1).to(_F64)
    info = UpdateInfo(
        ~usable,
        reason,
        ess,
        do_resample & usable,
        sigma,
        frac,
        torch.where(usable, acc_rw, zeros),
        torch.where(usable, acc_dd, zeros),
        rf,
    )
    return new_state, info


def _next_state(
    state: BeliefState,
    points: Tensor,
    usable: Tensor,
    hypotheses: Hypotheses,
    loglik: Tensor,
    scored: tuple[MotionStats, Tensor, Tensor],
    cfg: BeliefConfig,
) -> tuple[BeliefState, str]:
    """The state after an update and the reason when no environment could use it.

    ``hypotheses`` and ``loglik`` already hold the old values where ``usable`` is False;
    here the previous frame, the step count and (anchored mode) the scored frame's
    statistics, sigma and inliers are kept for those environments too."""
    if bool(usable.all()):
        prev = points
    else:
        prev = torch.where(usable[:, None, None], points, state.previous)
    if cfg.mode != "anchored":
        scored = state.scored
    elif not bool(usable.all()):
        stats, sigma, inliers = scored
        old_stats, old_sigma, old_in = state.scored or _no_motion(state.anchor)
        scored = (
            _where_stats(usable, stats, old_stats),
            torch.where(usable, sigma, old_sigma),
            torch.where(usable[:, None], inliers, old_in),
        )
    new_state = BeliefState(
        hypotheses=hypotheses,
        loglik=loglik,
        anchor=state.anchor,
        previous=prev,
        steps=state.steps + usable.to(torch.int64),
        scored=scored,
    )
    reason = ""
    if not bool(usable.any()):
        reason = f"fewer than {cfg.min_points} usable correspondences or coincident points"
    return new_state, reason


def _no_motion(anchor: Tensor) -> tuple[MotionStats, Tensor, Tensor]:
    """Scoring context under which every particle's log-likelihood is 0 (no points)."""
    n, m = anchor.shape[:2]
    dev = anchor.device
    z = torch.zeros(n, dtype=_F64, device=dev)
    z3 = torch.zeros(n, 3, dtype=_F64, device=dev)
    stats = MotionStats(
        z,
        z3,
        z3,
        torch.zeros(n, 3, 3, dtype=_F64, device=dev),
        z3,
        z,
        z,
        z3,
        torch.zeros(n, dtype=torch.int64, device=dev),
    )
    return (
        stats,
        torch.ones(n, dtype=_F64, device=dev),
        torch.zeros(n, m, dtype=torch.bool, device=dev),
    )


def _where_stats(sel: Tensor, a: MotionStats, b: MotionStats) -> MotionStats:
    """Per-environment choice between two sets of statistics; ``sel`` is ``(N,)``."""
    if bool(sel.all()):
        return a
    out = {}
    for f in a.__dataclass_fields__:
        if f == "packed":
            continue
        ta, tb = getattr(a, f), getattr(b, f)
        out[f] = torch.where(sel.reshape(-1, *([1] * (ta.ndim - 1))), ta, tb)
    return MotionStats(**out)


def _anchored_update(
    state: BeliefState,
    score_new,
    scorer_cls,
    x: Tensor,
    stats: MotionStats,
    rf: RigidFit,
    cfg: BeliefConfig,
    gen: torch.Generator,
):
    """Re-weight from the last scored frame to the new one, tempering adaptively when the
    step would collapse the weights, with resampling and MH moves at every level."""
    h = state.hypotheses
    n, k = h.types.shape
    if state.scored is None:
        # No frame scored yet: every particle's previous log-likelihood is exactly 0.
        def score_prev(types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
            return torch.zeros(types.shape, dtype=_F64, device=types.device)
    else:
        p_stats, p_sigma, p_in = state.scored
        score_prev = scorer_cls(x, state.previous, p_in, p_stats, p_sigma, cfg)
    score = _TwoFrameScorer(score_prev, score_new)
    comps = torch.stack([state.loglik, score_new(h.types, h.axis, h.pivot)], -1)
    prop = _data_proposal(rf, stats, h.reference)
    beta = torch.zeros(n, dtype=_F64, device=h.types.device)
    lw = h.log_weights.to(_F64)
    target_ess = cfg.ess_threshold * k
    temper_ess = cfg.tempering_ess * k
    first_ess = None
    resampled = torch.zeros(n, dtype=torch.bool, device=beta.device)
    acc_rw = torch.zeros_like(beta)
    acc_dd = torch.zeros_like(beta)
    for level in range(cfg.max_tempering_levels):
        room = 1 - beta
        incr = comps[..., 1] - comps[..., 0]
        last = level == cfg.max_tempering_levels - 1
        delta = room if last else _tempering_step(lw, incr, room, temper_ess)
        lw = lw + delta[:, None] * incr
        lw = lw - torch.logsumexp(lw, -1, keepdim=True)
        beta = torch.where(room - delta <= 1e-12, torch.ones_like(beta), beta + delta)
        ess = effective_sample_size(lw)
        if first_ess is None:
            first_ess = effective_sample_size(h.log_weights.to(_F64) + incr)
        # An intermediate level stopped the step where the ESS reached the threshold:
        # resample there (as adaptive tempering does), otherwise only when the ESS is low.
        do_res = (ess < target_ess) | (beta < 1)
        h = h.replace(log_weights=lw.to(h.log_weights.dtype))
        if bool(do_res.any()):
            res_h, parent = stratified_resample(h, gen, cfg.min_type_fraction)
            sel = do_res[:, None]
            h = _where_env(sel, res_h, h)
            comps = torch.where(
                sel[..., None], comps.gather(1, parent[..., None].expand(-1, -1, 2)), comps
            )
            lw = h.log_weights.to(_F64)
            resampled |= do_res
        score.need_prev = bool((beta < 1).any())
        sweeps = cfg.mh_sweeps_resampled if bool(do_res.any()) else cfg.mh_sweeps
        h, comps, a_rw, a_dd = _mh_moves(h, comps, score, beta, prop, cfg, gen, sweeps)
        acc_rw, acc_dd = a_rw, a_dd
        if bool((beta >= 1).all()):
            break
    return h, comps[..., 1], first_ess, resampled, acc_rw, acc_dd


@functools.lru_cache(maxsize=64)
def _fused_params(cfg: BeliefConfig):
    """The kernel's numeric parameters of a configuration (cached: configs are frozen)."""
    fparams = np.empty(PARAMS_WIDTH)
    fparams[L.P_TEMPERATURE] = cfg.temperature
    fparams[L.P_OCCAM] = OCCAM_CODES[cfg.occam]
    fparams[L.P_LOG_DQ_REV] = math.log(cfg.dq_range[0])
    fparams[L.P_LOG_DQ_PRI] = math.log(cfg.dq_range[1])
    fparams[L.P_OPENING_ONLY] = float(cfg.opening_only)
    fparams[L.P_ESS_THRESHOLD] = cfg.ess_threshold
    fparams[L.P_TEMPERING_ESS] = cfg.tempering_ess
    fparams[L.P_MIN_TYPE_FRACTION] = cfg.min_type_fraction
    fparams[L.P_RW_AXIS] = math.radians(cfg.rw_axis_deg)
    fparams[L.P_RW_PIVOT] = cfg.rw_pivot
    fparams[L.P_WIDE] = cfg.proposal_wide
    fparams[L.P_WIDE_PIVOT] = cfg.proposal_wide_pivot
    kap = np.array([_kappa(d) for d in cfg.proposal_axis_deg])
    spread = np.array(cfg.proposal_pivot, dtype=np.float64)
    for a in (fparams, kap, spread):
        a.setflags(write=False)
    return fparams, kap, spread


def _update_fused(
    state: BeliefState, points: Tensor, cfg: BeliefConfig, gen: torch.Generator
) -> tuple[BeliefState, UpdateInfo]:
    """The anchored update in one compiled kernel call (CPU): trimming and statistics, then
    re-weighting, tempering, resampling and moves. Same state and diagnostics as the tensor
    path; environments without usable data pass through unchanged."""
    from hiddenkin.articulation.fused import update_kernel

    h = state.hypotheses
    n = h.num_envs
    f64 = np.float64
    xn = to_numpy(state.anchor)
    if xn.dtype not in (np.float32, f64):
        xn = xn.astype(f64)
    if state.scored is not None:
        p_stats, p_sigma, _ = state.scored
        prev = (to_numpy(pack_stats(p_stats)), to_numpy(p_sigma, f64), True)
    else:
        prev = (np.zeros((n, STATS_WIDTH)), np.ones(n), False)
    fparams, kap, spread = _fused_params(cfg)
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
    kernel = update_kernel
    if cfg.threads > 1 and n > 1:
        import numba

        from hiddenkin.articulation.fused import update_kernel_parallel as kernel

        numba.set_num_threads(min(cfg.threads, numba.config.NUMBA_NUM_THREADS))
    out = kernel(
        xn,
        to_numpy(points, xn.dtype),
        (cfg.trim_chi2 if cfg.trim else math.inf, cfg.sigma_min / 4, cfg.trim_iterations),
        cfg.min_points,
        (cfg.sigma if cfg.sigma is not None else -1.0, cfg.sigma_min, cfg.shared_sigma or 0.0),
        (
            to_numpy(h.types),
            to_numpy(h.axis, f64),
            to_numpy(h.pivot, f64),
            to_numpy(h.reference, f64),
            to_numpy(h.log_weights, f64),
            to_numpy(state.loglik, f64),
        ),
        prev,
        fparams,
        (kap, spread),
        (cfg.max_tempering_levels, cfg.mh_sweeps, cfg.mh_sweeps_resampled),
        seed,
    )
    usable_np = out[L.O_USABLE]
    dt = h.axis.numpy().dtype
    t = torch.from_numpy
    h_out = Hypotheses(
        t(out[L.O_TYPES]),
        t(out[L.O_AXIS].astype(dt, copy=False)),
        t(out[L.O_PIVOT].astype(dt, copy=False)),
        t(out[L.O_LOG_WEIGHTS].astype(h.log_weights.numpy().dtype, copy=False)),
        h.reference,
    )
    stats = unpack_stats(t(out[L.O_STATS]), t(out[L.O_COUNT]))
    inliers, sigma, usable = t(out[L.O_INLIERS]), t(out[L.O_SIGMA]), t(usable_np)
    rf = RigidFit(
        t(out[L.O_ROTATION]),
        t(out[L.O_TRANSLATION]),
        t(out[L.O_RESIDUAL]),
        inliers,
        t(out[L.O_SCALE]),
    )
    new_state, reason = _next_state(
        state, points, usable, h_out, t(out[L.O_LOGLIK]), (stats, sigma, inliers), cfg
    )
    info = UpdateInfo(
        t(~usable_np),
        reason,
        t(out[L.O_FIRST_ESS]),
        t(out[L.O_RESAMPLED] & usable_np),
        sigma,
        t(out[L.O_INLIER_FRACTION]),
        t(out[L.O_ACCEPT_RW]),
        t(out[L.O_ACCEPT_DATA]),
        rf,
    )
    return new_state, info


def reset_rows(
    state: BeliefState, rows: Tensor, hypotheses: Hypotheses, anchor: Tensor | None = None
) -> BeliefState:
    """Start new episodes in some environments of a batched belief.

    The rows in ``rows`` take their particles from ``hypotheses`` (a fresh prior sample),
    forget their likelihood and step count, and, when ``anchor`` is given, record it as
    their first observation (the next update scores the motion from it). The other rows
    are left exactly as they are. A vector env that resets ended episodes in the same
    step calls this with the new episodes' first tracks.

    Args:
        state: the batched belief, ``N`` environments.
        rows: ``(N,)`` bool, the environments that start over.
        hypotheses: ``(N, K)`` particles; only the rows in ``rows`` are read.
        anchor: ``(N, M, 3)`` first observation of the new episodes (only those rows are
            read); ``None`` leaves the rows without an anchor, which is allowed only
            while no environment has one (the next update then records every row's).

    Returns:
        The new state.
    """
    h = state.hypotheses
    n, k = h.types.shape
    rows = torch.as_tensor(rows, dtype=torch.bool, device=h.types.device).reshape(-1)
    if rows.shape != (n,):
        raise ValueError(f"rows must be (N,) = ({n},) bool, got {tuple(rows.shape)}")
    if hypotheses.types.shape != (n, k):
        raise ValueError(
            f"hypotheses must be (N, K) = ({n}, {k}), got {tuple(hypotheses.types.shape)}"
        )
    if not bool(rows.any()):
        return state
    if anchor is None and state.anchor is not None:
        raise ValueError("an anchor is needed: the other environments already have theirs")
    sel = rows[:, None]
    new_h = Hypotheses(
        types=torch.where(sel, hypotheses.types, h.types),
        axis=torch.where(sel[..., None], hypotheses.axis.to(h.axis.dtype), h.axis),
        pivot=torch.where(sel[..., None], hypotheses.pivot.to(h.pivot.dtype), h.pivot),
        log_weights=torch.where(sel, hypotheses.log_weights.to(h.log_weights.dtype), h.log_weights),
        reference=torch.where(sel, hypotheses.reference.to(h.reference.dtype), h.reference),
    )
    loglik = torch.where(sel, torch.zeros_like(state.loglik), state.loglik)
    steps = state.steps
    if steps.numel() == n:
        steps = torch.where(rows, torch.zeros_like(steps), steps)
    if state.anchor is None:
        return replace(state, hypotheses=new_h, loglik=loglik, steps=steps)
    if anchor.shape != state.anchor.shape:
        raise ValueError(
            f"anchor must be {tuple(state.anchor.shape)} like the first observation, "
            f"got {tuple(anchor.shape)}"
        )
    anchor = anchor.to(state.anchor.dtype)
    sel3 = rows[:, None, None]
    new_anchor = torch.where(sel3, anchor, state.anchor)
    new_prev = torch.where(sel3, anchor, state.previous)
    scored = state.scored
    if scored is not None:
        stats, sigma, inliers = scored
        z_stats, z_sigma, z_in = _no_motion(new_anchor)
        scored = (
            _where_stats(rows, z_stats, stats),
            torch.where(rows, z_sigma, sigma),
            torch.where(sel, z_in, inliers),
        )
    return BeliefState(new_h, loglik, new_anchor, new_prev, steps, scored)


def _where_env(sel: Tensor, a: Hypotheses, b: Hypotheses) -> Hypotheses:
    """Per-environment choice between two particle sets; ``sel`` is ``(N, 1)``."""
    if bool(sel.all()):
        return a
    if not bool(sel.any()):
        return b
    return Hypotheses(
        types=torch.where(sel, a.types, b.types),
        axis=torch.where(sel[..., None], a.axis, b.axis),
        pivot=torch.where(sel[..., None], a.pivot, b.pivot),
        log_weights=torch.where(sel, a.log_weights, b.log_weights),
        reference=b.reference,
    )


class ArticulationBelief:
    """A stateful convenience wrapper over :func:`update_belief` and the belief readouts.

    Example:
        >>> belief = ArticulationBelief(prior_hypotheses, BeliefConfig(), seed=0)
        >>> for frame in tracks:            # (N, M, 3) per step, NaN where unobserved
        ...     belief.update(frame)
        >>> belief.estimate().type, belief.entropy()
    """

    def __init__(
        self,
        hypotheses: Hypotheses,
        config: BeliefConfig | None = None,
        *,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        self.config = config or BeliefConfig()
        if generator is None:
            generator = torch.Generator(device=hypotheses.types.device)
            generator.manual_seed(0 if seed is None else seed)
        self.generator = generator
        self._state = init_belief(hypotheses)
        self._cache: dict[str, object] = {}

    @property
    def state(self) -> BeliefState:
        return self._state

    @state.setter
    def state(self, value: BeliefState) -> None:
        self._state = value
        self._cache = {}  # the readouts below are recomputed for the new state

    @property
    def hypotheses(self) -> Hypotheses:
        return self._state.hypotheses

    def update(self, points: Tensor | np.ndarray) -> UpdateInfo:
        """Fold in the current tracked-point positions ``(N, M, 3)`` (a tensor or NumPy array
        of float32 / float64; NaN where unobserved)."""
        new_state, info = update_belief(self._state, points, self.config, self.generator)
        if new_state.hypotheses is not self._state.hypotheses:
            self.state = new_state
        else:  # nothing usable: the particles are unchanged, the readouts stay valid
            self._state = new_state
        return info

    def reset_rows(
        self, rows: Tensor, hypotheses: Hypotheses, anchor: Tensor | None = None
    ) -> None:
        """Start new episodes in the environments ``rows`` (see :func:`reset_rows`)."""
        self.state = reset_rows(self._state, rows, hypotheses, anchor)

    def entropy(self) -> Tensor:
        """``(N,)`` belief entropy (paper Eq. belief_entropy); computed once per state."""
        from hiddenkin.articulation.entropy import belief_entropy

        if "entropy" not in self._cache:
            self._cache["entropy"] = belief_entropy(self._state.hypotheses)
        return self._cache["entropy"].clone()

    def flow(self, points: Tensor | np.ndarray, mask: Tensor | np.ndarray | None = None) -> Tensor:
        """``(N, P, 3)`` articulation flow of the belief at ``points`` (zero off ``mask``);
        NumPy input is cast to the belief's dtype."""
        from hiddenkin.articulation.flow import belief_flow
        from hiddenkin.articulation.inputs import as_mask_tensor

        h = self.state.hypotheses
        dt = h.axis.dtype if isinstance(points, np.ndarray) else None
        points = as_real_tensor("points", points, device=h.axis.device, dtype=dt)
        if mask is not None:
            mask = as_mask_tensor("mask", mask, device=h.axis.device)
        return belief_flow(h, points, mask)

    def evidence(self, config=None) -> list:
        """Whether the observed tracks support an estimate, per environment
        (:mod:`hiddenkin.articulation.evidence`): ``status``, ``cause``, frames and points
        used, the noise estimate, the inlier fraction and the observed motion.

        Args:
            config: :class:`~hiddenkin.articulation.evidence.EvidenceConfig` thresholds.

        Returns:
            One :class:`~hiddenkin.articulation.evidence.Evidence` per environment.
        """
        from hiddenkin.articulation.evidence import assess_batch

        def host(t: Tensor | None) -> np.ndarray | None:
            return None if t is None else t.detach().cpu().numpy().astype(np.float64)

        s = self._state
        steps = s.steps.cpu().numpy()
        return assess_batch(host(s.anchor), host(s.previous), steps, self.config, config)

    def type_probs(self) -> Tensor:
        """``(N, 3)`` posterior mass of revolute, prismatic, fixed."""
        return self.state.hypotheses.type_probs()

    def estimate(self):
        """The point estimate (:class:`hiddenkin.articulation.metrics.JointEstimate`);
        computed once per state."""
        from hiddenkin.articulation.metrics import point_estimate

        if "estimate" not in self._cache:
            self._cache["estimate"] = point_estimate(self._state.hypotheses)
        e = self._cache["estimate"]
        return replace(
            e,
            type=e.type.clone(),
            type_probs=e.type_probs.clone(),
            axis=e.axis.clone(),
            pivot=e.pivot.clone(),
        )
