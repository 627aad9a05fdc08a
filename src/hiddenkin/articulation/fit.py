"""Closed-form least-squares joint fits from one pass of sufficient statistics.

Given correspondences ``x_j -> y_j`` (j = 1..M, optional weights), every hypothesis's
optimal displacement ``dq`` and residual follow in O(1) per particle from a handful of
weighted sums (``docs/design.md``, "Closed-form least squares per particle"). The sums
are taken about an origin near the points and in float64, so the residual -- a small
difference of large sums -- keeps its precision whatever the dtype of the inputs.

This module also holds the robust rigid (Kabsch) fit used for trimming outlier tracks and
for data-driven proposals, and the marginal likelihood of a hypothesis with ``dq``
integrated out (the Occam factor that lets the fixed type win when nothing moves).

Sizes: ``N`` environments, ``K`` particles, ``M`` points.

Length (about 700 lines): the sufficient statistics, the closed-form fits, the likelihood
and the trimmed rigid fit all read :class:`MotionStats` and its float64 centring; they are
split, if at all, together with their compiled twin ``fused/fit.py``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
import torch
from torch import Tensor

from hiddenkin.articulation.backend import Backend, to_numpy, use_fused
from hiddenkin.articulation.joints import JointType, dot3
from hiddenkin.articulation.layout import CHI2_3_MEDIAN, TRIM_CHI2

__all__ = [
    "MotionStats",
    "motion_stats",
    "fit_displacement",
    "log_likelihood",
    "far_pivot_log_prior",
    "RigidFit",
    "kabsch",
    "robust_rigid_fit",
    "rigid_fit_numpy",
    "trimmed_stats",
    "screw_from_rigid",
    "pack_stats",
    "unpack_stats",
]

_F64 = torch.float64
# Plain ints (not the enum) so that torch.compile traces the type comparisons.
_REV, _PRI, _FIX = int(JointType.REVOLUTE), int(JointType.PRISMATIC), int(JointType.FIXED)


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
        packed: the same sums as one ``(N, 24)`` tensor when they were computed that way
            (:func:`pack_stats`), else None.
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
    packed: Tensor | None = field(default=None, repr=False, compare=False)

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
    """``(N, M)`` float64 weights, zero where a point is non-finite in ``x`` or ``y``."""
    one = torch.ones(3, 1, dtype=x.dtype, device=x.device)
    # NaN and inf propagate through the sum (inf - inf is NaN): one matvec per array is much
    # cheaper than a reduction over the size-3 axis.
    valid = torch.isfinite((x @ one + y.to(x.dtype) @ one).squeeze(-1))
    w = valid.to(_F64)
    if weights is not None:
        w = w * _checked_weights(x, weights)
    return w


def _checked_weights(x: Tensor, weights: Tensor) -> Tensor:
    """``weights`` as float64 after checking they are ``(N, M)``, finite and >= 0."""
    if weights.shape != x.shape[:-1]:
        raise ValueError(
            f"weights must be (N, M) = {tuple(x.shape[:-1])}, got {tuple(weights.shape)}"
        )
    ww = weights.detach().to(_F64)
    if bool(((ww < 0) | ~torch.isfinite(ww)).any()):
        raise ValueError("weights must be finite and >= 0")
    return ww


def _check_xy(x: Tensor, y: Tensor) -> None:
    if x.ndim != 3 or x.shape[-1] != 3 or x.shape != y.shape:
        raise ValueError(
            f"x and y must both be (N, M, 3), got {tuple(x.shape)} and {tuple(y.shape)}"
        )


def _centred_points(
    x: Tensor, y: Tensor, weights: Tensor | None, origin: Tensor | None = None
) -> tuple[Tensor, Tensor, Tensor]:
    """``[x, y]`` relative to an origin near the points, zeroed where the weight is 0.

    Returns:
        ``zc`` ``(N, M, 6)`` in the input dtype (centring a float32 input in float32 moves a
        point by at most ~1e-8 m), the ``(N, M)`` float64 weights, and the ``(N, 3)``
        float64 origin (the centroid of the valid ``x`` unless given).
    """
    _check_xy(x, y)
    w = _valid_weights(x, y, weights)
    valid = (w > 0)[..., None]
    z = torch.cat([x, y.to(x.dtype)], -1)
    if origin is None:
        cnt = valid.sum(1).clamp_min(1).to(x.dtype)
        origin = (torch.where(valid, x, 0.0).sum(1) / cnt).to(_F64)
    oo = torch.cat([origin, origin], -1).to(z.dtype)[:, None]
    # Missing points are NaN/inf: zero them (their weight is 0, but 0 * NaN would be NaN).
    zc = torch.nan_to_num(z - oo, nan=0.0, posinf=0.0, neginf=0.0)
    if weights is not None:
        zc = zc * valid
    return zc, w, origin.to(_F64)


def _stats_from_centred(zc: Tensor, w: Tensor, origin: Tensor) -> MotionStats:
    """Sufficient statistics as one weighted second-moment matrix of ``[x, y]``.

    ``sum w x y^T`` is a block of the 6x6 moment matrix, ``sum w |x|^2`` and ``sum w |y|^2``
    are traces of its diagonal blocks, and ``sum w x cross y`` is the antisymmetric part of
    ``sum w x y^T`` -- so one matmul over the points gives everything. The sums are float64.

    Args:
        zc: ``(N, M, 6)`` points relative to ``origin``, zero where missing.
        w: ``(N, M)`` float64 weights.
        origin: ``(N, 3)``.
    """
    z64 = zc.to(_F64)
    first = (w[:, None, :] @ z64).squeeze(1)
    second = (z64 * w[..., None]).transpose(1, 2) @ z64
    sxy = second[:, :3, 3:]
    wxy = torch.stack(
        [sxy[:, 1, 2] - sxy[:, 2, 1], sxy[:, 2, 0] - sxy[:, 0, 2], sxy[:, 0, 1] - sxy[:, 1, 0]], -1
    )
    diag = second.diagonal(dim1=-2, dim2=-1)
    return MotionStats(
        m=w.sum(-1),
        sx=first[:, :3],
        sy=first[:, 3:],
        sxy=sxy,
        wxy=wxy,
        sxx=diag[:, :3].sum(-1),
        syy=diag[:, 3:].sum(-1),
        origin=origin,
        count=(w > 0).sum(-1),
    )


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
    if origin is not None:
        x, y = x.to(_F64), y.to(_F64)
    zc, w, origin = _centred_points(x, y, weights, origin)
    return _stats_from_centred(zc, w, origin)


def _bounds(
    types: Tensor, lower: tuple[float, float] | None, upper: tuple[float, float] | None
) -> tuple[Tensor, Tensor]:
    """Per-particle displacement bounds from per-type (revolute, prismatic) limits."""
    inf = math.inf
    lo_r, lo_p = lower if lower is not None else (-inf, -inf)
    hi_r, hi_p = upper if upper is not None else (inf, inf)
    rev = types == _REV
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
    u = u / dot3(u, u).sqrt()[..., None]
    c = pivot.to(_F64) - stats.origin[:, None]
    m = stats.m[:, None]
    # Linear and quadratic forms of (u, c) with the sums; with p = x - c, q = y - c:
    #   S = Sxy - Sx c^T - c Sy^T + M c c^T,  w = W - Sx x c - c x Sy = W - (u x c)-terms.
    lin = stats.sx.new_empty(stats.m.shape[0], 3, 3)
    lin[:, :, 0], lin[:, :, 1], lin[:, :, 2] = stats.sx, stats.sy, stats.wxy
    u_lin = u @ lin  # u.Sx, u.Sy, u.W
    c_lin = c @ lin[:, :, :2]  # c.Sx, c.Sy
    usx, usy, uwx = u_lin.unbind(-1)
    csx, csy = c_lin.unbind(-1)
    uc = dot3(u, c)
    cc = dot3(c, c)
    u_sxy_u = dot3(u @ stats.sxy, u)
    v_sd = dot3(torch.linalg.cross(u, c, dim=-1), stats.sd[:, None])
    tr_sxy = stats.sxy.diagonal(dim1=-2, dim2=-1).sum(-1)[:, None]
    mcc = m * cc
    tr_s = tr_sxy - csx - csy + mcc
    usu = u_sxy_u - uc * (usx + usy) + m * uc * uc
    a = tr_s - usu  # coefficient of cos(th)
    b = uwx - v_sd  # coefficient of sin(th): u . w
    const_r = stats.sxx[:, None] + stats.syy[:, None] - 2 * (csx + csy) + 2 * mcc - 2 * usu
    usd = usy - usx
    sdd = stats.sdd[:, None]
    rev = types == _REV
    pri = types == _PRI
    th = torch.atan2(b, a)
    t = usd / m.clamp_min(1e-300)

    opening = (
        lower is not None
        and upper is not None
        and tuple(lower) == (0.0, 0.0)
        and upper[0] == math.pi
        and upper[1] == math.inf
    )
    if lower is None and upper is None:
        th_q, t_q = th, t
    elif opening:
        # On [0, pi] the optimum is th* when th* >= 0, else the better end: 0 if A > 0.
        # (Tensors, not Python scalars: torch.where of two scalars is float32, and a
        # float32 pi is 9e-8 off, which a large residual sum amplifies.)
        end = torch.where(a > 0, torch.zeros_like(a), torch.full_like(a, math.pi))
        th_q = torch.where(th >= 0, th, end)
        t_q = t.clamp_min(0.0)
    else:
        lo, hi = _bounds(types, lower, upper)
        th_q = _clamp_revolute(th, a, b, lo, hi)
        t_q = torch.minimum(torch.maximum(t, lo), hi)
    cos_q, sin_q = torch.cos(th_q), torch.sin(th_q)
    ab = a * cos_q + b * sin_q
    e_rev = const_r - 2 * ab
    e_pri = sdd - 2 * t_q * usd + m * t_q * t_q
    zero = torch.zeros((), dtype=_F64, device=u.device)
    dq = torch.where(rev, th_q, torch.where(pri, t_q, zero))
    sse = torch.where(rev, e_rev, torch.where(pri, e_pri, sdd))
    curv = torch.where(rev, 2 * ab, torch.where(pri, 2 * m, zero))
    return dq, sse.clamp_min(0.0), curv


def _clamp_revolute(th: Tensor, a: Tensor, b: Tensor, lo: Tensor, hi: Tensor) -> Tensor:
    """Constrained optimum of ``-(a cos + b sin)`` on ``[lo, hi]``: th* or the better end.

    The objective is unimodal on the circle, so when no copy of th* (mod 2 pi) lies in the
    interval the optimum is at one of its ends.
    """
    two_pi = 2 * math.pi
    lo_fin = torch.isfinite(lo)
    # The copy of th* at or above a finite lo; with lo = -inf, the copy at or below hi.
    th_up = th + two_pi * torch.ceil((lo - th) / two_pi).nan_to_num(0.0, posinf=0.0, neginf=0.0)
    th_dn = th - two_pi * torch.ceil((th - hi) / two_pi).clamp_min(0).nan_to_num(0.0, posinf=0.0)
    th_in = torch.where(lo_fin, th_up, th_dn)
    inside = ~lo_fin | (th_up <= hi)
    lo0 = torch.where(torch.isfinite(lo), lo, th)
    hi0 = torch.where(torch.isfinite(hi), hi, th)
    e_lo = -(a * torch.cos(lo0) + b * torch.sin(lo0))
    e_hi = -(a * torch.cos(hi0) + b * torch.sin(hi0))
    end = torch.where(e_lo <= e_hi, lo0, hi0)
    return torch.where(inside, th_in, end)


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
    pivot_reach: float | None = None,
) -> tuple[Tensor, Tensor]:
    """Tempered log-likelihood of each hypothesis with its free displacement accounted for
    (and, with ``pivot_reach``, the far-pivot prior added: :func:`far_pivot_log_prior`).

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
        pivot_reach: the far-pivot prior's length (m); None or 0 adds nothing.

    Returns:
        ``(N, K)`` float64 log-likelihoods and the ``(N, K)`` fitted displacements.
    """
    dq, sse, curv = fit_displacement(stats, types, axis, pivot, lower, upper)
    sig = torch.as_tensor(sigma, dtype=_F64, device=dq.device)
    sig2 = (sig * sig).reshape(-1, 1) if sig.ndim else sig * sig
    ll = -temperature * sse / (2 * sig2)
    moving = types != _FIX
    if occam == "laplace":
        lam = (temperature * curv / (2 * sig2)).clamp_min(1e-300)
        log_width = torch.where(types == _REV, math.log(dq_range[0]), math.log(dq_range[1]))
        term = (0.5 * (math.log(2 * math.pi) - torch.log(lam)) - log_width).clamp_max(0)
        ll = ll + torch.where(moving, term, 0.0)
    elif occam == "bic":
        pen = 0.5 * torch.log((3 * stats.m).clamp_min(1.0))[:, None]
        ll = ll - torch.where(moving, pen.expand_as(ll), torch.zeros_like(ll))
    elif occam != "none":
        raise ValueError(f"occam must be 'laplace', 'bic' or 'none', got {occam!r}")
    if pivot_reach:
        ll = ll + far_pivot_log_prior(stats, types, axis, pivot, pivot_reach)
    return ll, dq


def far_pivot_log_prior(
    stats: MotionStats, types: Tensor, axis: Tensor, pivot: Tensor, reach: float
) -> Tensor:
    """Log prior of a revolute hypothesis' axis line given the extent of the scored points.

    A hinge lies on or near the part it carries. A revolute joint whose line passes at a
    distance ``R`` from the part and turns it by a small angle ``th`` moves it almost as a
    translation by ``R th``: far beyond the part the revolute fits any slide plus whatever
    spurious rotation the tracks carry (an in-plane slide registered with a fraction of a
    degree of twist), and the likelihood alone prefers it. The prior is flat while the
    line passes within the part's extent ``e`` of the points' centroid and falls as a
    half-Gaussian of scale ``reach`` beyond it:
    ``log p = -0.5 (max(0, d - e) / reach)^2``, with ``d`` the distance of the line from
    the centroid of the scored points (``stats.sx / stats.m``, the first frame's points
    in the anchored mode) and ``e = sqrt(3) * r_rms`` their RMS radius scaled to a
    rectangle's half-diagonal (exact for points spread uniformly over a rectangle or a
    box). Prismatic and fixed hypotheses get 0.

    Args:
        stats: sufficient statistics (only ``m``, ``sx``, ``sxx`` and ``origin`` are read).
        types, axis, pivot: the hypotheses, ``(N, K)``, ``(N, K, 3)``, ``(N, K, 3)``.
        reach: the half-Gaussian's scale (m), > 0.

    Returns:
        ``(N, K)`` float64 log prior (unnormalised: 0 inside the extent).
    """
    m = stats.m.clamp_min(1e-300)
    cen = stats.sx / m[:, None]  # relative to stats.origin
    ext = torch.sqrt((3 * (stats.sxx / m - (cen * cen).sum(-1))).clamp_min(0.0))
    u = axis.to(_F64)
    u = u / dot3(u, u).sqrt().clamp_min(1e-300)[..., None]
    c = (cen + stats.origin)[:, None] - pivot.to(_F64)
    off = c - dot3(c, u)[..., None] * u
    d = dot3(off, off).sqrt()
    excess = (d - ext[:, None]).clamp_min(0.0) / reach
    return torch.where(types == _REV, -0.5 * excess * excess, 0.0)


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


def _kabsch_from_stats(st: MotionStats) -> tuple[Tensor, Tensor]:
    """Rigid motion ``y ~ R x + t`` (about the stats' origin) from the sufficient statistics."""
    m = st.m.clamp_min(1e-300)[:, None]
    cx, cy = st.sx / m, st.sy / m
    h = st.sxy - st.sx[:, :, None] * st.sy[:, None, :] / m[..., None]
    uu, _, vh = torch.linalg.svd(h)
    v = vh.transpose(1, 2)
    d = torch.sign(torch.linalg.det(v @ uu.transpose(1, 2)))
    d = torch.where(d == 0, torch.ones_like(d), d)
    v = torch.cat([v[:, :, :2], v[:, :, 2:] * d[:, None, None]], -1)
    r = v @ uu.transpose(1, 2)
    t = cy - (r @ cx[..., None]).squeeze(-1)
    return r, t


def _to_world(r: Tensor, t_local: Tensor, origin: Tensor) -> Tensor:
    """Translation of ``y = R x + t`` in the world from the one about ``origin``."""
    return t_local + origin - (r @ origin[..., None]).squeeze(-1)


def kabsch(x: Tensor, y: Tensor, weights: Tensor) -> tuple[Tensor, Tensor]:
    """Weighted least-squares rigid motion ``y ~ R x + t`` (Kabsch / Umeyama, no scale).

    Args:
        x, y: ``(N, M, 3)`` points (non-finite ones are ignored).
        weights: ``(N, M)`` non-negative weights.

    Returns:
        ``R`` ``(N, 3, 3)`` and ``t`` ``(N, 3)``, float64.
    """
    zc, w, origin = _centred_points(x, y, weights)
    st = _stats_from_centred(zc, w, origin)
    r, t = _kabsch_from_stats(st)
    return r, _to_world(r, t, st.origin)


def pack_stats(st: MotionStats) -> Tensor:
    """``(N, 24)`` float64 row per environment: m, sx, sy, sxy (row-major), wxy, sxx, syy,
    origin (the layout of :mod:`hiddenkin.articulation.fused`)."""
    if st.packed is not None:
        return st.packed
    return (
        torch.cat(
            [
                st.m[:, None],
                st.sx,
                st.sy,
                st.sxy.reshape(-1, 9),
                st.wxy,
                st.sxx[:, None],
                st.syy[:, None],
                st.origin,
            ],
            1,
        )
        .to(_F64)
        .contiguous()
    )


def unpack_stats(packed: Tensor, count: Tensor) -> MotionStats:
    """Inverse of :func:`pack_stats` (views into ``packed``, a CPU tensor)."""
    a = packed.numpy()
    f = torch.from_numpy
    return MotionStats(
        m=f(a[:, 0]),
        sx=f(a[:, 1:4]),
        sy=f(a[:, 4:7]),
        sxy=f(a[:, 7:16].reshape(-1, 3, 3)),
        wxy=f(a[:, 16:19]),
        sxx=f(a[:, 19]),
        syy=f(a[:, 20]),
        origin=f(a[:, 21:24]),
        count=count,
        packed=packed,
    )


def _trimmed_stats_fused(
    x: Tensor,
    y: Tensor,
    weights: Tensor | None,
    chi2_cut: float,
    min_scale: float,
    iterations: int,
) -> tuple[MotionStats, RigidFit]:
    from hiddenkin.articulation.fused import trimmed_stats_kernel

    _check_xy(x, y)
    if weights is not None:
        w_np, use_w = to_numpy(_checked_weights(x, weights)), True
    else:
        w_np, use_w = np.zeros((1, 1)), False
    if x.dtype not in (torch.float32, _F64):
        x = x.to(_F64)
    xn = to_numpy(x)
    yn = to_numpy(y, xn.dtype)
    packed, rot, trans, res, keep, scale, count = trimmed_stats_kernel(
        xn, yn, w_np, use_w, float(chi2_cut), float(min_scale), int(iterations)
    )
    stats = unpack_stats(torch.from_numpy(packed), torch.from_numpy(count))
    fit = RigidFit(
        torch.from_numpy(rot),
        torch.from_numpy(trans),
        torch.from_numpy(res),
        torch.from_numpy(keep),
        torch.from_numpy(scale),
    )
    return stats, fit


def trimmed_stats(
    x: Tensor,
    y: Tensor,
    weights: Tensor | None = None,
    *,
    chi2_cut: float = TRIM_CHI2,
    min_scale: float = 2e-4,
    iterations: int = 1,
    backend: Backend = "auto",
) -> tuple[MotionStats, RigidFit]:
    """Rigid fit with trimming, and the sufficient statistics of the kept points.

    Every joint motion is rigid, so residuals from the best rigid fit bound those of every
    hypothesis from below; points far off it are tracker glitches. The scale is
    ``sqrt(median |r|^2 / chi2_3 median)`` (robust to up to half outliers), floored at
    ``min_scale``; points with ``|r|^2 > chi2_cut * scale^2`` are dropped (16.27 is the
    99.9% quantile of chi-square with 3 dof) and the fit is repeated on the rest.
    ``chi2_cut = inf`` keeps every point (the scale is still estimated).

    Args:
        x, y: ``(N, M, 3)``; NaN where missing.
        weights: ``(N, M)`` optional weights.
        chi2_cut: the cut in units of the scale squared.
        min_scale: floor of the scale (m), so noise-free data keep their points.
        iterations: refits after the first.
        backend: ``"auto"`` (the compiled kernel for CPU tensors when Numba is installed),
            ``"torch"`` or ``"fused"``. The kernel takes the residuals in float64 and the
            rotation by Horn's method; the results agree to round-off.

    Returns:
        The statistics of the inliers (about the centroid of the valid ``x``) and the fit.
    """
    if use_fused(backend, x, y):
        return _trimmed_stats_fused(x, y, weights, chi2_cut, min_scale, iterations)
    zc, w, origin = _centred_points(x, y, weights)
    valid = w > 0
    zc64 = zc.to(_F64)
    # Residuals only decide who is trimmed: float32 (relative to the centroid) is plenty,
    # and the robust scale comes from a strided subsample of at most ~1024 points.
    zc32 = zc.to(torch.float32)
    xc, yc = zc32[..., :3], zc32[..., 3:]
    one = torch.ones(3, 1, dtype=torch.float32, device=zc.device)
    stride = max(1, -(-zc.shape[1] // 1024))
    keep = valid
    nan = torch.full((), math.nan, dtype=torch.float32, device=zc.device)
    for _ in range(iterations + 1):
        st = _stats_from_centred(zc64, w * keep, origin)
        r, t = _kabsch_from_stats(st)
        r32 = r.transpose(1, 2).to(torch.float32)
        res = torch.baddbmm(yc - t[:, None].to(torch.float32), xc, r32, alpha=-1)
        r2 = ((res * res) @ one).squeeze(-1)
        sub = torch.where(keep[:, ::stride], r2[:, ::stride], nan)
        med = torch.nanmedian(sub, dim=-1).values.nan_to_num(0.0).to(_F64)
        scale = (med / CHI2_3_MEDIAN).sqrt().clamp_min(min_scale)
        if math.isinf(chi2_cut):
            break
        new_keep = valid & (r2 <= (chi2_cut * scale[:, None] ** 2).to(torch.float32))
        if torch.equal(new_keep, keep):
            break  # converged: ``st`` already holds the kept points' statistics
        keep = new_keep
    else:
        st = _stats_from_centred(zc64, w * keep, origin)
    residual = torch.where(valid, r2.sqrt(), nan)
    fit = RigidFit(r, _to_world(r, t, origin), residual, keep, scale)
    return st, fit


def robust_rigid_fit(
    x: Tensor,
    y: Tensor,
    weights: Tensor | None = None,
    *,
    chi2_cut: float = TRIM_CHI2,
    min_scale: float = 2e-4,
    iterations: int = 1,
) -> RigidFit:
    """The rigid fit of :func:`trimmed_stats` alone."""
    return trimmed_stats(
        x, y, weights, chi2_cut=chi2_cut, min_scale=min_scale, iterations=iterations
    )[1]


def rigid_fit_numpy(
    x: np.ndarray,
    y: np.ndarray,
    *,
    chi2_cut: float = TRIM_CHI2,
    min_scale: float = 2e-4,
    iterations: int = 1,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """:func:`robust_rigid_fit` for one set of correspondences, in NumPy.

    The same trimming rule (robust scale from the median squared residual of the valid
    points, strided to at most ~1024, floored at ``min_scale``; cut at
    ``chi2_cut * scale^2``; refit), for callers that fit one small track set per control
    step, where the tensor version's per-operation overhead dominates.

    Args:
        x, y: ``(M, 3)`` points before and after; NaN where missing.

    Returns:
        ``R`` ``(3, 3)``, ``t`` ``(3,)`` (``y = R x + t``), the ``(M,)`` inlier mask and the
        scale (m). With fewer than 3 valid points: the identity, no inliers, ``min_scale``.
    """
    x = np.asarray(x, np.float64)
    y = np.asarray(y, np.float64)
    if x.ndim != 2 or x.shape[1] != 3 or x.shape != y.shape:
        raise ValueError(f"x and y must both be (M, 3), got {x.shape} and {y.shape}")
    valid = np.isfinite(x).all(1) & np.isfinite(y).all(1)
    if valid.sum() < 3:
        return np.eye(3), np.zeros(3), np.zeros(len(x), bool), float(min_scale)
    origin = x[valid].mean(0)
    xc = np.where(valid[:, None], x - origin, 0.0)
    yc = np.where(valid[:, None], y - origin, 0.0)
    stride = max(1, -(-len(x) // 1024))
    keep = valid
    for _ in range(iterations + 1):
        xk, yk = xc[keep], yc[keep]
        cx, cy = xk.mean(0), yk.mean(0)
        u, _, vh = np.linalg.svd((xk - cx).T @ (yk - cy))
        d = np.sign(np.linalg.det(vh.T @ u.T)) or 1.0
        r = vh.T @ np.diag([1.0, 1.0, d]) @ u.T
        t = cy - r @ cx
        res = yc - xc @ r.T - t
        r2 = (res * res).sum(1)
        sub = r2[::stride][keep[::stride]]
        lower_median = (
            np.partition(sub, (len(sub) - 1) // 2)[(len(sub) - 1) // 2] if len(sub) else 0.0
        )  # torch.nanmedian's convention
        scale = max(math.sqrt(float(lower_median) / CHI2_3_MEDIAN), min_scale)
        if math.isinf(chi2_cut):
            break
        new_keep = valid & (r2 <= chi2_cut * scale * scale)
        if np.array_equal(new_keep, keep) or new_keep.sum() < 3:
            break
        keep = new_keep
    return r, t + origin - r @ origin, keep, scale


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
    # In the plane normal to the axis, (I - R) p = t_perp has the closed-form solution
    # p = (t_perp + cot(angle / 2) axis x t_perp) / 2; then slide it to the reference.
    half = angle / 2
    cot = torch.cos(half) / torch.sin(half).clamp_min(1e-12)
    p0 = 0.5 * (t_perp + cot[:, None] * torch.linalg.cross(axis, t_perp, dim=-1))
    p0 = torch.where((angle > 1e-9)[:, None], p0, ref)
    pivot = p0 + ((ref - p0) * axis).sum(-1, keepdim=True) * axis
    return axis, angle, pivot, slide
