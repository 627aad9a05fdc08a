"""Estimation metrics: axis and pivot errors, point estimates, ASR, credible-set coverage.

Conventions (``docs/design.md``, "Conventions"): the axis error is the angle between
LINES (``min`` over ``+-u``), in ``[0, 90]`` degrees, reported beside a separate
opening-direction check; the pivot error of a revolute joint is the distance between the
two axis lines (parallel lines handled).
``ASR_x`` counts a revolute estimate right when the type is right, the axis error is below
``x`` degrees and the pivot error below ``x`` centimetres; a prismatic one when the type is
right and the axis error is below ``x`` degrees; a fixed truth when the type is right; a
wrong type always fails.

Credible sets (calibration of the belief): particles are ranked by the kernel-smoothed
posterior mass the other particles put at them (the entropy's KDE, in kernel units times
the branch mass, so branches of different dimension compare); the smallest top-ranked set
holding ``level`` of the weight is the credible set, and the truth is inside when its own
smoothed mass reaches that of the last particle admitted. For particles and truth drawn
from one Gaussian this covers the truth at the nominal rate (tests).

Sizes: ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hiddenkin.articulation.entropy import (
    DEFAULT_MIN_BANDWIDTH,
    INTRINSIC_DIM,
    branch_coordinates,
    branch_kde,
    branch_log_density,
    log_type_probs,
)
from hiddenkin.articulation.joints import Hypotheses, JointType, canonical_pivot

__all__ = [
    "JointEstimate",
    "axis_angle_error",
    "opening_direction_ok",
    "pivot_line_distance",
    "point_estimate",
    "credible_set",
    "credible_set_contains",
    "asr",
    "type_correct",
    "type_accuracy",
]

_R, _P, _F = int(JointType.REVOLUTE), int(JointType.PRISMATIC), int(JointType.FIXED)


def _unit(u: Tensor, name: str) -> Tensor:
    n = torch.linalg.vector_norm(u, dim=-1, keepdim=True)
    if not bool(torch.isfinite(u).all()) or bool((n <= 1e-12).any()):
        raise ValueError(f"{name} must be finite and non-zero")
    return u / n


def axis_angle_error(u_est: Tensor, u_true: Tensor) -> Tensor:
    """Angle between the lines spanned by two axes, in degrees, in ``[0, 90]``.

    Computed as ``atan2(|u1 x u2|, |u1 . u2|)``, accurate near 0 and 90 degrees.

    Args:
        u_est: ``(..., 3)`` axes (any non-zero length).
        u_true: ``(..., 3)`` axes (broadcastable).

    Returns:
        ``(...)`` angles in degrees; invariant to the sign of either axis.
    """
    a, b = _unit(u_est, "u_est"), _unit(u_true, "u_true")
    a, b = torch.broadcast_tensors(a, b)
    sin = torch.linalg.vector_norm(torch.linalg.cross(a, b), dim=-1)
    cos = (a * b).sum(-1).abs()
    return torch.rad2deg(torch.atan2(sin, cos))


def opening_direction_ok(u_est: Tensor, u_true: Tensor) -> Tensor:
    """Whether the signed axes agree on the opening direction (``u_est . u_true > 0``).

    Args:
        u_est: ``(..., 3)`` axes.
        u_true: ``(..., 3)`` axes.

    Returns:
        ``(...)`` bool.
    """
    return (u_est * u_true).sum(-1) > 0


def pivot_line_distance(u1: Tensor, p1: Tensor, u2: Tensor, p2: Tensor) -> Tensor:
    """Distance between the lines ``p1 + s u1`` and ``p2 + t u2`` (metres).

    Skew or intersecting lines: ``|(p2 - p1) . n| / |n|`` with ``n = u1 x u2``. When
    ``|sin angle| <= sqrt(eps)`` the lines are treated as parallel and the distance is that
    of ``p2`` to the first line, ``|(p2 - p1) x u1|``; at that switch the two formulas agree
    to ``~ sqrt(eps) |p2 - p1|``.

    Args:
        u1, p1: ``(..., 3)`` direction (any non-zero length) and a point of line 1.
        u2, p2: ``(..., 3)`` direction and a point of line 2 (broadcastable).

    Returns:
        ``(...)`` distances, >= 0.
    """
    if not bool(torch.isfinite(p1).all()) or not bool(torch.isfinite(p2).all()):
        raise ValueError("line points must be finite")
    a, b = _unit(u1, "u1"), _unit(u2, "u2")
    a, b, p1, p2 = torch.broadcast_tensors(a, b, p1, p2)
    d = p2 - p1
    n = torch.linalg.cross(a, b)
    sin = torch.linalg.vector_norm(n, dim=-1)
    tol = float(torch.finfo(a.dtype).eps) ** 0.5
    skew = (d * n).sum(-1).abs() / torch.where(sin > tol, sin, 1.0)
    parallel = torch.linalg.vector_norm(torch.linalg.cross(d, a), dim=-1)
    return torch.where(sin > tol, skew, parallel)


@dataclass(frozen=True)
class JointEstimate:
    """A point estimate of the joint per environment.

    Attributes:
        type: ``(N,)`` int64 MAP joint type.
        type_probs: ``(N, 3)`` posterior type masses.
        axis: ``(N, 3)`` unit signed axis of the MAP branch.
        pivot: ``(N, 3)`` canonical pivot (revolute); the reference point otherwise.
    """

    type: Tensor
    type_probs: Tensor
    axis: Tensor
    pivot: Tensor

    def __post_init__(self) -> None:
        n = self.type.shape[0]
        if self.type.shape != (n,) or self.type_probs.shape != (n, 3):
            raise ValueError("type must be (N,) and type_probs (N, 3)")
        if self.axis.shape != (n, 3) or self.pivot.shape != (n, 3):
            raise ValueError("axis and pivot must be (N, 3)")


def point_estimate(h: Hypotheses, min_resultant: float = 1e-2) -> JointEstimate:
    """MAP type, and within its branch the weighted mean axis and pivot.

    The axes are signed, so they are averaged as vectors and normalised. When the mean
    resultant length ``|sum wbar_k u_k|`` is below ``min_resultant`` (opposite axes
    cancelling), or the MAP type is fixed (fixed particles carry arbitrary axes), the axis of
    the branch's highest-weight particle is used instead. The revolute pivot is the weighted
    mean of the canonical pivots, projected back to the canonical point of the estimated
    line (closest to the reference). Ties in the type mass go to the lower enum value.

    Args:
        h: particle set.
        min_resultant: cancellation threshold in ``(0, 1)``.

    Returns:
        The estimate.
    """
    if not 0 < min_resultant < 1:
        raise ValueError(f"min_resultant must be in (0, 1), got {min_resultant}")
    log_p = log_type_probs(h)
    probs = log_p.exp()
    map_type = probs.argmax(-1)
    in_branch = h.types == map_type[:, None]
    lw = torch.where(in_branch, h.log_weights, -math.inf)
    best = lw.argmax(-1)
    w = torch.where(in_branch, h.weights, 0.0)
    wbar = w / w.sum(-1, keepdim=True).clamp_min(torch.finfo(w.dtype).tiny)
    take = lambda x: torch.gather(x, 1, best[:, None, None].expand(-1, 1, 3)).squeeze(1)  # noqa: E731
    mean_u = torch.einsum("nk,nkd->nd", wbar, h.axis.masked_fill(~in_branch[..., None], 0.0))
    r = torch.linalg.vector_norm(mean_u, dim=-1, keepdim=True)
    use_mean = (r >= min_resultant) & (map_type != _F)[:, None]
    axis = torch.where(use_mean, mean_u / torch.where(use_mean, r, 1.0), take(h.axis))
    ez = torch.zeros_like(axis)
    ez[:, 2] = 1.0
    fine = torch.isfinite(axis).all(-1, keepdim=True)  # fixed particles may carry no axis
    axis = torch.where(fine, axis, ez)
    axis = axis / torch.linalg.vector_norm(axis, dim=-1, keepdim=True)
    rev = (map_type == _R)[:, None]
    piv_src = torch.where((h.types == _R)[..., None], h.pivot, 0.0)
    mean_p = torch.einsum("nk,nkd->nd", wbar, piv_src)
    pivot = torch.where(rev, canonical_pivot(axis, mean_p, h.reference), h.reference)
    return JointEstimate(map_type, probs, axis, pivot)


def _smoothed_mass(h: Hypotheses, min_bandwidth: float) -> tuple[Tensor, dict]:
    """Kernel-smoothed posterior mass at every particle, and the branch KDEs.

    ``g_k = sum_{j: c_j = c_k} w_j exp(-|B_c^{-1/2} (d_k - d_j)|^2 / 2)`` (the branch KDE in
    kernel units times the branch mass); fixed particles score ``P(fixed)``.

    Returns:
        ``(N, K)`` scores ``g`` and ``{type: (kde, log_norm (N,))}``.
    """
    p = log_type_probs(h).exp()
    g = torch.where(h.types == _F, p[:, _F, None], 0.0)
    kdes = {}
    for jt in (JointType.REVOLUTE, JointType.PRISMATIC):
        coords, mask = branch_coordinates(h, jt)
        kde = branch_kde(coords, mask, h.log_weights, INTRINSIC_DIM[jt], min_bandwidth)
        log_norm = 0.5 * coords.shape[-1] * math.log(2 * math.pi) + kde.bandwidth.log().sum(-1)
        lg = branch_log_density(kde, coords) + log_norm[:, None]
        g = torch.where(mask, p[:, int(jt), None] * lg.exp(), g)
        kdes[int(jt)] = (kde, log_norm, p[:, int(jt)])
    return g, kdes


def _hpd(h: Hypotheses, level: float, min_bandwidth: float) -> tuple[Tensor, Tensor, dict]:
    if not 0 < level <= 1:
        raise ValueError(f"level must be in (0, 1], got {level}")
    g, kdes = _smoothed_mass(h, min_bandwidth)
    w = h.weights
    loo = torch.where(w > 0, (g - w).clamp_min(0), -1.0)  # leave-one-out score
    order = torch.argsort(loo, dim=-1, descending=True, stable=True)
    ws = torch.gather(w, 1, order)
    before = torch.cumsum(ws, -1) - ws
    inside_sorted = (before < level) & (ws > 0)
    inside = torch.zeros_like(inside_sorted).scatter(1, order, inside_sorted)
    threshold = torch.where(inside, loo, math.inf).amin(-1)
    return inside, threshold, kdes


def credible_set(
    h: Hypotheses, level: float = 0.9, min_bandwidth: float = DEFAULT_MIN_BANDWIDTH
) -> Tensor:
    """Particles of the ``level`` highest-density credible set.

    Each particle is scored by the kernel-smoothed posterior mass the OTHER particles put at
    it (leave-one-out), ``g_k = sum_{j != k, c_j = c_k} w_j exp(-|B_c^{-1/2}(d_k - d_j)|^2/2)``,
    with the branch bandwidths of the entropy (floored Scott). In kernel units times the
    branch mass the score is dimensionless and comparable across branches of different
    dimension; all fixed particles sit at one point, ``g_k = P(fixed) - w_k``. Particles
    are ranked by ``g`` and the smallest prefix whose weights reach ``level`` is the set.
    Leaving the particle itself out makes its score the same estimate as that of a new
    point (the truth) in ``credible_set_contains``. Zero-weight particles are never in it.

    Args:
        h: particle set.
        level: credible level in ``(0, 1]``.
        min_bandwidth: bandwidth floor, as in the entropy.

    Returns:
        ``(N, K)`` bool membership.
    """
    return _hpd(h, level, min_bandwidth)[0]


def credible_set_contains(
    h: Hypotheses,
    true_type: Tensor,
    true_axis: Tensor,
    true_pivot: Tensor,
    level: float = 0.9,
    min_bandwidth: float = DEFAULT_MIN_BANDWIDTH,
) -> Tensor:
    """Whether the true joint lies in the ``level`` highest-density credible region.

    The region is the set of hypotheses whose kernel-smoothed mass ``g`` (see
    ``credible_set``) is at least that of the last particle admitted to the ``level``
    credible set. The truth's ``g`` is computed from the particles of its type; a revolute
    truth uses the pivot on its line closest to the belief's reference (the canonical form
    of the particles). The axis sign is not identified by motion (a flipped axis with the
    opposite displacement explains the same tracks), so the truth is scored at both ``+u``
    and ``-u`` and the larger value counts: coverage is of the line and, for prismatic, of
    the direction up to sign. A truth of a type without posterior mass is never inside.
    Calibration check: for particles and truth drawn from one Gaussian, the measured
    coverage is close to ``level`` (see the tests).

    Args:
        h: particle set.
        true_type: ``(N,)`` true types.
        true_axis: ``(N, 3)`` true axes (unused for a fixed truth; may be NaN there).
        true_pivot: ``(N, 3)`` a point on the true axis line (revolute only).
        level: credible level in ``(0, 1]``.
        min_bandwidth: bandwidth floor.

    Returns:
        ``(N,)`` bool.
    """
    _, threshold, kdes = _hpd(h, level, min_bandwidth)
    tt = true_type.to(torch.int64)
    dt = h.axis.dtype
    p_fixed = log_type_probs(h).exp()[:, _F]
    g_true = torch.where(tt == _F, p_fixed, 0.0)
    moving = (tt != _F)[:, None]
    ez = torch.tensor([0.0, 0.0, 1.0], dtype=dt, device=h.axis.device)
    ua = torch.where(moving, true_axis.to(dt), ez)
    ua = _unit(ua, "true_axis")
    rev = (tt == _R)[:, None]
    tp = torch.where(rev, true_pivot.to(dt), h.reference)
    if not bool(torch.isfinite(tp).all()):
        raise ValueError("true_pivot of a revolute truth must be finite")
    tp = canonical_pivot(ua, tp, h.reference)
    for jt, (kde, log_norm, mass) in kdes.items():
        signs = torch.stack([ua, -ua], 1)  # (N, 2, 3)
        q = torch.cat([signs, tp[:, None, :].expand(-1, 2, -1)], -1) if jt == _R else signs
        lg = branch_log_density(kde, q).amax(-1) + log_norm
        g_true = torch.where(tt == jt, mass * lg.exp(), g_true)
    return (g_true > 0) & (g_true >= threshold)


def type_correct(est: JointEstimate, true_type: Tensor) -> Tensor:
    """``(N,)`` bool, the MAP type equals the truth."""
    return est.type == true_type.to(est.type.dtype)


def type_accuracy(est: JointEstimate, true_type: Tensor) -> Tensor:
    """Fraction of environments with the right MAP type (0-dim float tensor)."""
    return type_correct(est, true_type).to(est.type_probs.dtype).mean()


def asr(
    est: JointEstimate, true_type: Tensor, true_axis: Tensor, true_pivot: Tensor, x: float
) -> Tensor:
    """``ASR_x`` success per environment.

    Revolute truth: type right, axis line error < ``x`` degrees and pivot line distance
    < ``x`` centimetres. Prismatic truth: type right and axis error < ``x`` degrees. Fixed
    truth: type right. A wrong type fails. The true axis and pivot of a fixed truth, and the
    true pivot of a prismatic one, are never read (they may be NaN).

    Args:
        est: point estimates.
        true_type: ``(N,)`` true types.
        true_axis: ``(N, 3)`` true axes.
        true_pivot: ``(N, 3)`` a point on the true axis line (revolute).
        x: threshold, degrees and centimetres.

    Returns:
        ``(N,)`` bool.
    """
    if not x > 0:
        raise ValueError(f"x must be > 0, got {x}")
    tt = true_type.to(torch.int64)
    dt = est.axis.dtype
    moving = (tt != _F)[:, None]
    ta = torch.where(moving, true_axis.to(dt), est.axis)
    rev = tt == _R
    tp = torch.where(rev[:, None], true_pivot.to(dt), est.pivot)
    ang = axis_angle_error(est.axis, ta)
    piv_cm = 100.0 * pivot_line_distance(est.axis, est.pivot, ta, tp)
    ok_axis = ang < x
    ok = torch.where(rev, ok_axis & (piv_cm < x), torch.where(tt == _P, ok_axis, True))
    return type_correct(est, tt) & ok
