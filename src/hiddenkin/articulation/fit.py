"""Closed-form least-squares joint fits from one pass of sufficient statistics.

Given correspondences ``x_j -> y_j`` (j = 1..M, optional weights), every hypothesis's
optimal displacement ``dq`` and residual follow in O(1) per particle from a handful of
weighted sums (see DESIGN.md, "Closed-form least squares per particle"). The sums are taken
about an origin near the points and in float64, so the residual -- a small difference of
large sums -- keeps its precision whatever the dtype of the inputs.

This module also holds the robust rigid (Kabsch) fit used for trimming outlier tracks and
for data-driven proposals, and the marginal likelihood of a hypothesis with ``dq``
integrated out (the Occam factor that lets the fixed type win when nothing moves).

Sizes: ``N`` environments, ``K`` particles, ``M`` points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import torch
from torch import Tensor

from hiddenkin.articulation.joints import JointType

__all__ = [
    "MotionStats",
    "motion_stats",
    "fit_displacement",
    "log_likelihood",
    "RigidFit",
    "kabsch",
    "robust_rigid_fit",
    "screw_from_rigid",
    "CHI2_3_MEDIAN",
]

# Median of the chi-square distribution with 3 degrees of freedom: for isotropic Gaussian
# residuals of std s per coordinate, median(|r|^2) = 2.366 s^2.
CHI2_3_MEDIAN = 2.365974
_F64 = torch.float64


@dataclass(frozen=True)
class MotionStats:
    """Weighted sufficient statistics of correspondences ``x -> y``, about ``origin``.

    All sums use coordinates relative to ``origin`` and are float64.

    Attributes:
        m: ``(N,)`` sum of weights.
        sx: ``(N, 3)`` sum of w x.
        sy: ``(N, 3)`` sum of w y.
        sxy: ``(N, 3, 3)`` sum of w x y^T.
        wxy: ``(N, 3)`` sum of w (x cross y).
        sxx: ``(N,)`` sum of w |x|^2.
        syy: ``(N,)`` sum of w |y|^2.
        origin: ``(N, 3)`` the origin of the coordinates above (world frame).
        count: ``(N,)`` number of points with non-zero weight.
    """

    m: Tensor
    sx: Tensor
    sy: Tensor
    sxy: Tensor
    wxy: Tensor
    sxx: Tensor
    syy: Tensor
    origin: Tensor
    count: Tensor

    @property
    def sd(self) -> Tensor:
        """``(N, 3)`` sum of w (y - x)."""
        return self.sy - self.sx

    @property
    def sdd(self) -> Tensor:
        """``(N,)`` sum of w |y - x|^2 (clamped at 0 against round-off)."""
        tr = self.sxy.diagonal(dim1=-2, dim2=-1).sum(-1)
        return (self.syy - 2 * tr + self.sxx).clamp_min(0.0)


def _valid_weights(x: Tensor, y: Tensor, weights: Tensor | None) -> Tensor:
    valid = torch.isfinite(x).all(-1) & torch.isfinite(y).all(-1)
    w = valid.to(_F64)
    if weights is not None:
        if weights.shape != x.shape[:-1]:
            raise ValueError(
                f"weights must be (N, M) = {tuple(x.shape[:-1])}, got {tuple(weights.shape)}"
            )
        ww = weights.to(_F64)
        if bool(((ww < 0) | ~torch.isfinite(ww)).any()):
            raise ValueError("weights must be finite and >= 0")
        w = w * ww
    return w


def motion_stats(
    x: Tensor, y: Tensor, weights: Tensor | None = None, origin: Tensor | None = None
) -> MotionStats:
    """One pass over the points: the sums every hypothesis needs.

    Non-finite points (NaN where not observed) get weight zero.

    Args:
        x: ``(N, M, 3)`` positions before.
        y: ``(N, M, 3)`` positions after (same point order).
        weights: ``(N, M)`` optional non-negative weights (visibility, inlier mask).
        origin: ``(N, 3)`` origin of the sums; defaults to the weighted centroid of ``x``.

    Returns:
        The statistics, float64.
    """
    if x.ndim != 3 or x.shape[-1] != 3 or x.shape != y.shape:
        raise ValueError(
            f"x and y must both be (N, M, 3), got {tuple(x.shape)} and {tuple(y.shape)}"
        )
    w = _valid_weights(x, y, weights)
    x64 = torch.nan_to_num(x.to(_F64), nan=0.0, posinf=0.0, neginf=0.0)
    y64 = torch.nan_to_num(y.to(_F64), nan=0.0, posinf=0.0, neginf=0.0)
    m = w.sum(-1)
    if origin is None:
        origin = (w[..., None] * x64).sum(1) / m.clamp_min(1e-300)[:, None]
    origin = origin.to(_F64)
    xc = (x64 - origin[:, None]) * (w[..., None] > 0)
    yc = (y64 - origin[:, None]) * (w[..., None] > 0)
    wx = w[..., None] * xc
    return MotionStats(
        m=m,
        sx=wx.sum(1),
        sy=(w[..., None] * yc).sum(1),
        sxy=wx.transpose(1, 2) @ yc,
        wxy=torch.linalg.cross(wx, yc, dim=-1).sum(1),
        sxx=(wx * xc).sum((1, 2)),
        syy=(w * (yc * yc).sum(-1)).sum(1),
        origin=origin,
        count=(w > 0).sum(-1),
    )


def _bounds(
    types: Tensor, lower: tuple[float, float] | None, upper: tuple[float, float] | None
) -> tuple[Tensor, Tensor]:
    """Per-particle displacement bounds from per-type (revolute, prismatic) limits."""
    inf = math.inf
    lo_r, lo_p = lower if lower is not None else (-inf, -inf)
    hi_r, hi_p = upper if upper is not None else (inf, inf)
    rev = types == JointType.REVOLUTE
    lo = torch.where(rev, torch.tensor(lo_r, dtype=_F64), torch.tensor(lo_p, dtype=_F64))
    hi = torch.where(rev, torch.tensor(hi_r, dtype=_F64), torch.tensor(hi_p, dtype=_F64))
    return lo.to(types.device), hi.to(types.device)


def fit_displacement(
    stats: MotionStats,
    types: Tensor,
    axis: Tensor,
    pivot: Tensor,
    lower: tuple[float, float] | None = None,
    upper: tuple[float, float] | None = None,
) -> tuple[Tensor, Tensor, Tensor]:
    """Exact least-squares displacement of every hypothesis, O(1) per particle.

    Minimises ``sum_j w_j |y_j - f(x_j; theta, dq)|^2`` over ``dq`` (optionally within
    per-type limits), where ``f`` rotates about the hypothesis's line by ``dq`` radians,
    translates by ``dq`` metres along its axis, or is the identity (fixed).

    Args:
        stats: sufficient statistics of the correspondences.
        types: ``(N, K)`` joint types.
        axis: ``(N, K, 3)`` unit axes.
        pivot: ``(N, K, 3)`` points on the revolute axes (world frame).
        lower: optional ``(revolute, prismatic)`` lower limits of ``dq``.
        upper: optional ``(revolute, prismatic)`` upper limits of ``dq``.

    Returns:
        ``dq`` ``(N, K)``, the residual sum of squares ``sse`` ``(N, K)`` at ``dq``, and the
        curvature ``d^2 sse / d dq^2`` at ``dq`` ``(N, K)`` (0 for fixed), all float64.
    """
    u = axis.to(_F64)
    # Re-normalise in float64: the sums are large, so a float32 axis's 1e-7 deviation from
    # unit length would otherwise show up in the residual.
    u = u / u.norm(dim=-1, keepdim=True)
    c = pivot.to(_F64) - stats.origin[:, None]
    m = stats.m[:, None]
    sx, sy = stats.sx[:, None], stats.sy[:, None]
    # Revolute: S = Sxy - Sx c^T - c Sy^T + M c c^T, w = W - Sx x c - c x Sy.
    uc = (u * c).sum(-1)
    usx, usy = (u * sx).sum(-1), (u * sy).sum(-1)
    cc = (c * c).sum(-1)
    csx, csy = (c * sx).sum(-1), (c * sy).sum(-1)
    tr_sxy = stats.sxy.diagonal(dim1=-2, dim2=-1).sum(-1)[:, None]
    u_sxy_u = torch.einsum("nki,nij,nkj->nk", u, stats.sxy, u)
    tr_s = tr_sxy - csx - csy + m * cc
    usu = u_sxy_u - usx * uc - uc * usy + m * uc * uc
    uw = (
        (u * stats.wxy[:, None]).sum(-1)
        - (u * torch.linalg.cross(sx.expand_as(c), c, dim=-1)).sum(-1)
        - (u * torch.linalg.cross(c, sy.expand_as(c), dim=-1)).sum(-1)
    )
    spp = stats.sxx[:, None] - 2 * csx + m * cc
    sqq = stats.syy[:, None] - 2 * csy + m * cc
    a = tr_s - usu
    b = uw
    const_r = spp + sqq - 2 * usu
    # Prismatic: t* = u.(Sy - Sx) / M, E(t) = Sdd - 2 t u.Sd + M t^2.
    usd = usy - usx
    sdd = stats.sdd[:, None]

    lo, hi = _bounds(types, lower, upper)
    rev = types == JointType.REVOLUTE
    pri = types == JointType.PRISMATIC

    def e_rev(th: Tensor) -> Tensor:
        return const_r - 2 * (a * torch.cos(th) + b * torch.sin(th))

    def e_pri(t: Tensor) -> Tensor:
        return sdd - 2 * t * usd + m * t * t

    th_star = torch.atan2(b, a)
    t_star = usd / m.clamp_min(1e-300)
    q_star = torch.where(rev, th_star, t_star)
    inside = (q_star >= lo) & (q_star <= hi)
    # The residual is unimodal in dq (on the circle for revolute), so the constrained optimum
    # is the free optimum or the better of the two limits.
    cand = torch.stack([q_star, lo.expand_as(q_star), hi.expand_as(q_star)], -1)
    finite = torch.isfinite(cand)
    cand0 = torch.where(finite, cand, torch.zeros_like(cand))
    e_cand = torch.where(
        rev[..., None],
        const_r[..., None] - 2 * (a[..., None] * torch.cos(cand0) + b[..., None] * torch.sin(cand0)),
        sdd[..., None] - 2 * cand0 * usd[..., None] + m[..., None] * cand0 * cand0,
    )
    allowed = torch.stack([inside, ~inside, ~inside], -1) & finite
    e_cand = torch.where(allowed, e_cand, torch.full_like(e_cand, math.inf))
    best = e_cand.argmin(-1, keepdim=True)
    dq = cand0.gather(-1, best).squeeze(-1)
    curv_r = 2 * (a * torch.cos(dq) + b * torch.sin(dq))
    curv_p = 2 * m.expand_as(dq)
    fixed = ~(rev | pri)
    dq = torch.where(fixed, torch.zeros_like(dq), dq)
    sse = torch.where(rev, e_rev(dq), torch.where(pri, e_pri(dq), sdd.expand_as(dq)))
    curv = torch.where(rev, curv_r, torch.where(pri, curv_p, torch.zeros_like(dq)))
    return dq, sse.clamp_min(0.0), curv


OccamMode = Literal["laplace", "bic", "none"]


def log_likelihood(
    stats: MotionStats,
    types: Tensor,
    axis: Tensor,
    pivot: Tensor,
    sigma: Tensor | float,
    *,
    temperature: float = 1.0,
    occam: OccamMode = "laplace",
    dq_range: tuple[float, float] = (math.pi, 0.6),
    lower: tuple[float, float] | None = None,
    upper: tuple[float, float] | None = None,
) -> tuple[Tensor, Tensor]:
    """Tempered log-likelihood of each hypothesis with its free displacement accounted for.

    The Gaussian likelihood of the paper (Eq. likelihood) at the least-squares ``dq*`` is
    ``-tau * sse / (2 sigma^2)``. With ``dq`` maximised, a moving hypothesis at ``dq = 0``
    explains "no motion" exactly as well as a fixed one, so "fixed" could never win. We
    therefore integrate ``dq`` against a uniform prior over a range of width
    ``dq_range = (L_revolute [rad], L_prismatic [m])`` with a Laplace approximation:
    ``log int L^tau(dq) / L ddq ~= -tau sse*/(2 sigma^2) + 0.5 log(2 pi / lambda) - log L``,
    ``lambda = tau * curvature / (2 sigma^2)``; the Occam term is capped at 0 (the integral
    of a likelihood bounded by its maximum against a normalised prior). ``occam="bic"``
    subtracts ``0.5 log(3 M)`` for the one free parameter instead; ``"none"`` uses the
    maximised likelihood as the paper writes it.

    Args:
        stats: sufficient statistics.
        types, axis, pivot: the hypotheses, ``(N, K)``, ``(N, K, 3)``, ``(N, K, 3)``.
        sigma: residual noise std per coordinate (m), scalar or ``(N,)``.
        temperature: likelihood exponent ``tau`` in (0, 1] (tempering for calibration).
        occam: treatment of the free displacement.
        dq_range: widths of the uniform displacement priors (revolute rad, prismatic m).
        lower, upper: optional displacement limits passed to :func:`fit_displacement`.

    Returns:
        ``(N, K)`` float64 log-likelihoods and the ``(N, K)`` fitted displacements.
    """
    dq, sse, curv = fit_displacement(stats, types, axis, pivot, lower, upper)
    sig = torch.as_tensor(sigma, dtype=_F64, device=dq.device)
    sig2 = (sig * sig).reshape(-1, 1) if sig.ndim else sig * sig
    ll = -temperature * sse / (2 * sig2)
    moving = types != JointType.FIXED
    if occam == "laplace":
        lam = (temperature * curv / (2 * sig2)).clamp_min(1e-300)
        width = torch.where(
            types == JointType.REVOLUTE,
            torch.tensor(dq_range[0], dtype=_F64),
            torch.tensor(dq_range[1], dtype=_F64),
        ).to(dq.device)
        term = (0.5 * (math.log(2 * math.pi) - torch.log(lam)) - torch.log(width)).clamp_max(0)
        ll = ll + torch.where(moving, term, torch.zeros_like(term))
    elif occam == "bic":
        pen = 0.5 * torch.log((3 * stats.m).clamp_min(1.0))[:, None]
        ll = ll - torch.where(moving, pen.expand_as(ll), torch.zeros_like(ll))
    elif occam != "none":
        raise ValueError(f"occam must be 'laplace', 'bic' or 'none', got {occam!r}")
    return ll, dq


@dataclass(frozen=True)
class RigidFit:
    """A rigid motion ``y = R x + t`` per environment, with per-point residuals.

    Attributes:
        rotation: ``(N, 3, 3)``.
        translation: ``(N, 3)``.
        residual: ``(N, M)`` |y - (R x + t)| (NaN where a point is missing).
        inliers: ``(N, M)`` bool, points kept by the trimming.
        scale: ``(N,)`` robust residual std per coordinate (m).
    """

    rotation: Tensor
    translation: Tensor
    residual: Tensor
    inliers: Tensor
    scale: Tensor


def kabsch(x: Tensor, y: Tensor, weights: Tensor) -> tuple[Tensor, Tensor]:
    """Weighted least-squares rigid motion ``y ~ R x + t`` (Kabsch / Umeyama, no scale).

    Args:
        x, y: ``(N, M, 3)`` finite points (missing ones with weight 0).
        weights: ``(N, M)`` non-negative weights.

    Returns:
        ``R`` ``(N, 3, 3)`` and ``t`` ``(N, 3)``.
    """
    w = weights.to(_F64)
    x64, y64 = x.to(_F64), y.to(_F64)
    ws = w.sum(-1).clamp_min(1e-300)[:, None]
    cx = (w[..., None] * x64).sum(1) / ws
    cy = (w[..., None] * y64).sum(1) / ws
    h = (w[..., None] * (x64 - cx[:, None])).transpose(1, 2) @ (y64 - cy[:, None])
    uu, _, vh = torch.linalg.svd(h)
    d = torch.sign(torch.linalg.det(vh.transpose(1, 2) @ uu.transpose(1, 2)))
    d = torch.where(d == 0, torch.ones_like(d), d)
    diag = torch.ones(x.shape[0], 3, dtype=_F64, device=x.device)
    diag[:, 2] = d
    r = vh.transpose(1, 2) @ torch.diag_embed(diag) @ uu.transpose(1, 2)
    t = cy - (r @ cx[..., None]).squeeze(-1)
    return r, t


def robust_rigid_fit(
    x: Tensor,
    y: Tensor,
    weights: Tensor | None = None,
    *,
    chi2_cut: float = 16.27,
    min_scale: float = 2e-4,
    iterations: int = 2,
) -> RigidFit:
    """Rigid fit with trimming: drop points beyond a chi-square cut of the robust scale.

    Every joint motion is rigid, so residuals from the best rigid fit bound those of every
    hypothesis from below; points far off it are tracker glitches. The scale is
    ``sqrt(median |r|^2 / chi2_3 median)`` (robust to up to half outliers), floored at
    ``min_scale``; points with ``|r|^2 > chi2_cut * scale^2`` are dropped (16.27 is the
    99.9% quantile of chi-square with 3 dof) and the fit is repeated on the rest.

    Args:
        x, y: ``(N, M, 3)``; NaN where missing.
        weights: ``(N, M)`` optional weights.
        chi2_cut: the cut in units of the scale squared.
        min_scale: floor of the scale (m), so noise-free data keep their points.
        iterations: refits after the first.

    Returns:
        The fit on the inliers.
    """
    w = _valid_weights(x, y, weights)
    x0 = torch.nan_to_num(x.to(_F64), nan=0.0, posinf=0.0, neginf=0.0)
    y0 = torch.nan_to_num(y.to(_F64), nan=0.0, posinf=0.0, neginf=0.0)
    keep = w > 0
    for it in range(iterations + 1):
        r, t = kabsch(x0, y0, w * keep)
        res = y0 - (x0 @ r.transpose(1, 2) + t[:, None])
        r2 = (res * res).sum(-1)
        r2n = torch.where(w > 0, r2, torch.full_like(r2, math.nan))
        med = torch.nanmedian(r2n if it == 0 else torch.where(keep, r2n, math.nan), dim=-1)
        scale = (med.values.nan_to_num(0.0) / CHI2_3_MEDIAN).sqrt().clamp_min(min_scale)
        keep = (w > 0) & (r2 <= chi2_cut * scale[:, None] ** 2)
    residual = torch.where(w > 0, r2.sqrt(), torch.full_like(r2, math.nan))
    return RigidFit(r, t, residual, keep, scale)


def screw_from_rigid(
    rotation: Tensor, translation: Tensor, reference: Tensor
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Screw decomposition of a rigid motion: axis, angle, pivot, and slide.

    Args:
        rotation: ``(N, 3, 3)``.
        translation: ``(N, 3)``.
        reference: ``(N, 3)`` point the returned pivot is closest to.

    Returns:
        ``axis`` ``(N, 3)`` (rotation by +angle about it; arbitrary when the angle is ~0),
        ``angle`` ``(N,)`` in [0, pi], ``pivot`` ``(N, 3)`` (point on the screw axis closest
        to ``reference``), ``slide`` ``(N,)`` translation along the axis.
    """
    r = rotation.to(_F64)
    t = translation.to(_F64)
    ref = reference.to(_F64)
    skew = torch.stack(
        [r[:, 2, 1] - r[:, 1, 2], r[:, 0, 2] - r[:, 2, 0], r[:, 1, 0] - r[:, 0, 1]], -1
    )
    tr = r.diagonal(dim1=-2, dim2=-1).sum(-1)
    angle = torch.atan2(skew.norm(dim=-1) / 2, (tr - 1) / 2)
    n = skew.norm(dim=-1, keepdim=True)
    # Near pi the skew part vanishes; take the axis from the symmetric part instead.
    sym = (r + r.transpose(1, 2)) / 2 - ((tr - 1) / 2)[:, None, None] * torch.eye(
        3, dtype=_F64, device=r.device
    )
    col = sym.norm(dim=1).argmax(-1)
    axis_pi = sym.gather(2, col[:, None, None].expand(-1, 3, 1)).squeeze(-1)
    axis_pi = axis_pi / axis_pi.norm(dim=-1, keepdim=True).clamp_min(1e-300)
    axis_pi = axis_pi * torch.where((axis_pi * skew).sum(-1, keepdim=True) < 0, -1.0, 1.0)
    fallback = torch.tensor([0.0, 0.0, 1.0], dtype=_F64, device=r.device).expand_as(skew)
    axis = torch.where(n > 1e-12, skew / n.clamp_min(1e-300), fallback)
    axis = torch.where((angle > 3.0)[:, None], axis_pi, axis)
    slide = (t * axis).sum(-1)
    t_perp = t - slide[:, None] * axis
    # Points p on the axis satisfy (I - R) p = t_perp in the plane normal to the axis;
    # anchor the solution at the reference: p = ref + d with (I - R) d = t_perp - (I - R) ref.
    eye = torch.eye(3, dtype=_F64, device=r.device).expand_as(r)
    rhs = t_perp - ((eye - r) @ ref[..., None]).squeeze(-1)
    d = (torch.linalg.pinv(eye - r, rtol=1e-9) @ rhs[..., None]).squeeze(-1)
    d = d - (d * axis).sum(-1, keepdim=True) * axis
    pivot = ref + d
    return axis, angle, pivot, slide
