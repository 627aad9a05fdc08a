"""Estimation metrics: axis and pivot errors, point estimates, ASR, credible-set coverage.

Conventions (DESIGN.md): the axis error is the angle between LINES (``min`` over ``+-u``),
in ``[0, 90]`` degrees, reported beside a separate opening-direction check; the pivot error
of a revolute joint is the distance between the two axis lines (parallel lines handled).
``ASR_x`` counts a revolute estimate right when the type is right, the axis error is below
``x`` degrees and the pivot error below ``x`` centimetres; a prismatic one when the type is
right and the axis error is below ``x`` degrees; a fixed truth when the type is right; a
wrong type always fails.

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
    "hypothesis_distance",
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
    mean_u = torch.einsum("nk,nkd->nd", wbar, h.axis)
    r = torch.linalg.vector_norm(mean_u, dim=-1, keepdim=True)
    use_mean = (r >= min_resultant) & (map_type != _F)[:, None]
    axis = torch.where(use_mean, mean_u / torch.where(use_mean, r, 1.0), take(h.axis))
    axis = axis / torch.linalg.vector_norm(axis, dim=-1, keepdim=True)
    rev = (map_type == _R)[:, None]
    piv_src = torch.where((h.types == _R)[..., None], h.pivot, 0.0)
    mean_p = torch.einsum("nk,nkd->nd", wbar, piv_src)
    pivot = torch.where(rev, canonical_pivot(axis, mean_p, h.reference), h.reference)
    return JointEstimate(map_type, probs, axis, pivot)


def hypothesis_distance(
    types: Tensor,
    axis: Tensor,
    pivot: Tensor,
    true_type: Tensor,
    true_axis: Tensor,
    true_pivot: Tensor,
    length_scale: float = 0.1,
) -> Tensor:
    """Distance from each particle to a true joint of the same type.

    ``angle between the axis lines (radians) + [revolute] line distance / length_scale``
    (0.1 m counts as 1 rad by default). Particles of another type are at ``inf``; fixed
    particles are at 0 from a fixed truth.

    Args:
        types: ``(N, K)`` particle types.
        axis: ``(N, K, 3)`` particle axes.
        pivot: ``(N, K, 3)`` particle pivots.
        true_type: ``(N,)`` true types.
        true_axis: ``(N, 3)`` true axes (unused for a fixed truth).
        true_pivot: ``(N, 3)`` a point on the true axis line (used for revolute only).
        length_scale: metres per radian, > 0.

    Returns:
        ``(N, K)`` distances.
    """
    if not length_scale > 0:
        raise ValueError(f"length_scale must be > 0, got {length_scale}")
    moving = (true_type != _F)[:, None]
    ez = torch.tensor([0.0, 0.0, 1.0], dtype=axis.dtype, device=axis.device)
    ta = torch.where(moving, true_axis.to(axis.dtype), ez)
    tp = torch.where((true_type == _R)[:, None], true_pivot.to(axis.dtype), 0.0)
    ax = torch.where((types == _F)[..., None], ez, axis)  # fixed axes are arbitrary
    ang = torch.deg2rad(axis_angle_error(ax, ta[:, None, :]))
    rev_p = torch.where((types == _R)[..., None], pivot, 0.0)
    line = pivot_line_distance(ax, rev_p, ta[:, None, :], tp[:, None, :])
    d = torch.where((true_type == _R)[:, None], ang + line / length_scale, ang)
    d = torch.where((true_type == _F)[:, None], torch.zeros_like(d), d)
    return torch.where(types == true_type[:, None], d, math.inf)


def credible_set(
    h: Hypotheses, level: float = 0.9, min_bandwidth: float = DEFAULT_MIN_BANDWIDTH
) -> Tensor:
    """Particles of the ``level`` highest-density credible set.

    Each particle is scored by its kernel-smoothed posterior mass
    ``g_k = sum_{j: c_j = c_k} w_j exp(-|B_c^{-1/2} (d_k - d_j)|^2 / 2)``, the branch KDE of
    the entropy (same floored Scott bandwidth) scaled to kernel units and multiplied by the
    branch mass, so it is dimensionless and comparable across branches of different
    dimension; fixed particles all score ``P(fixed)``. Particles are ranked by ``g`` and the
    smallest prefix whose weights reach ``level`` is the set. For importance-weighted
    particles ``g`` follows the weights; for resampled (uniform) particles it follows the
    local particle density. Zero-weight particles are never in the set.

    Args:
        h: particle set.
        level: credible level in ``(0, 1]``.
        min_bandwidth: bandwidth floor, as in the entropy.

    Returns:
        ``(N, K)`` bool membership.
    """
    if not 0 < level <= 1:
        raise ValueError(f"level must be in (0, 1], got {level}")
    log_p = log_type_probs(h)
    score = torch.where(h.types == _F, log_p[:, _F, None], -math.inf)
    for jt in (JointType.REVOLUTE, JointType.PRISMATIC):
        coords, mask = branch_coordinates(h, jt)
        kde = branch_kde(coords, mask, h.log_weights, INTRINSIC_DIM[jt], min_bandwidth)
        log_norm = 0.5 * coords.shape[-1] * math.log(2 * math.pi) + kde.bandwidth.log().sum(-1)
        lg = branch_log_density(kde, coords) + (log_norm + log_p[:, int(jt)])[:, None]
        score = torch.where(mask, lg, score)
    w = h.weights
    score = torch.where(w > 0, score, -math.inf)
    order = torch.argsort(score, dim=-1, descending=True, stable=True)
    ws = torch.gather(w, 1, order)
    before = torch.cumsum(ws, -1) - ws
    inside_sorted = (before < level) & (ws > 0)
    return torch.zeros_like(inside_sorted).scatter(1, order, inside_sorted)


def credible_set_contains(
    h: Hypotheses,
    true_type: Tensor,
    true_axis: Tensor,
    true_pivot: Tensor,
    level: float = 0.9,
    length_scale: float = 0.1,
    radius: float | None = None,
    min_bandwidth: float = DEFAULT_MIN_BANDWIDTH,
) -> Tensor:
    """Whether the true joint lies in the ``level`` credible set of the belief.

    The set is ``credible_set(h, level)``. A fixed truth is inside when the set holds a
    fixed particle. A moving truth is inside when the set holds particles of its type and
    the nearest of them (``hypothesis_distance``: line angle in radians plus, for revolute,
    line distance / ``length_scale``) is within ``radius``. By default the radius is the
    resolution of the branch's density estimate, the length of its bandwidth box in the same
    metric: ``|h_u|`` (+ ``|h_p| / length_scale`` for revolute), with ``h_u``, ``h_p`` the
    per-coordinate Scott bandwidths of axis and pivot used by the entropy. A collapsed
    (overconfident) belief therefore only covers a truth within ``~ sqrt(3) min_bandwidth``.

    Args:
        h: particle set.
        true_type: ``(N,)`` true types.
        true_axis: ``(N, 3)`` true axes.
        true_pivot: ``(N, 3)`` a point on the true axis line (revolute).
        level: credible level in ``(0, 1]``.
        length_scale: metres per radian in the distance.
        radius: fixed containment radius in the distance's units (overrides the bandwidth).
        min_bandwidth: bandwidth floor.

    Returns:
        ``(N,)`` bool.
    """
    inside = credible_set(h, level, min_bandwidth)
    tt = true_type.to(torch.int64)
    dist = hypothesis_distance(h.types, h.axis, h.pivot, tt, true_axis, true_pivot, length_scale)
    nearest = torch.where(inside, dist, math.inf).amin(-1)
    if radius is None:
        rad = torch.zeros_like(nearest)
        for jt in (JointType.REVOLUTE, JointType.PRISMATIC):
            coords, mask = branch_coordinates(h, jt)
            kde = branch_kde(coords, mask, h.log_weights, INTRINSIC_DIM[jt], min_bandwidth)
            bw = kde.bandwidth
            r = torch.linalg.vector_norm(bw[:, :3], dim=-1)
            if jt == JointType.REVOLUTE:
                r = r + torch.linalg.vector_norm(bw[:, 3:], dim=-1) / length_scale
            rad = torch.where(tt == int(jt), r, rad)
    else:
        rad = torch.full_like(nearest, float(radius))
    return nearest <= rad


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
