"""Articulation flow: the per-point motion the belief predicts (paper Sec. ``flow``).

Per particle ``k`` the field at a point ``x`` is ``u_k x (x - p_k)`` (revolute), ``u_k``
(prismatic) or ``0`` (fixed). Each particle's field is divided by its mean magnitude over
the target part's points, so a revolute field keeps a gradient that grows with distance
from its axis while a prismatic field is uniform and unit. The belief's flow is the
weighted vector sum ``sum_k w_k f_k(x) / s_k`` and is zero off the part.

Fast path. ``u x (x - p)`` is affine in ``x``, so once the normalisers ``s_k`` are known
the weighted sum collapses into one twist per environment::

    flow(x) = omega x (x - r) + v,
    omega = sum_{k rev} a_k u_k,   v = sum_{k pri} w_k u_k - sum_{k rev} a_k u_k x (p_k - r)

with ``a_k = w_k / s_k`` and ``r`` the reference point. The normalisers need the ``K x P``
distances to each axis, ``|u x (y - q)|^2 = y^T Q y - 2 (Q q) . y + q^T Q q`` with
``Q = I - u u^T``, ``y = x - r``, ``q = p - r``: a quadratic form in ``(y, 1)``, i.e. one
``(K, 10) @ (10, P)`` matmul against per-point monomials, then ``sqrt`` and a masked mean;
only revolute particles and the part's points enter it (both gathered to the front, up to
the largest count over the environments).
Nothing of size ``(N, K, P, 3)`` is formed. Working relative to ``r`` (the part centroid)
keeps the expansion well conditioned in float32.

Degenerate normalisers. A revolute axis through every point of the part has ``s_k = 0``.
The quadratic form has absolute rounding error ``~ eps * scale_k^2`` with
``scale_k^2 = mean_P |y|^2 + |q_k|^2``, so ``s_k`` is only resolved above
``~ sqrt(eps) * scale_k``; particles with ``s_k <= rel_tol * scale_k`` (default
``rel_tol = 10 sqrt(eps)``, 3.5e-3 in float32, 1.5e-7 in float64) contribute no flow.
An environment whose mask selects no point has zero flow everywhere.

Sizes: ``N`` environments, ``K`` particles, ``P`` points.
"""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

from hiddenkin.articulation.backend import Backend, to_numpy, use_fused
from hiddenkin.articulation.inputs import InputTypeError, as_mask_tensor, as_real_tensor
from hiddenkin.articulation.joints import Hypotheses, JointType

__all__ = ["belief_flow", "particle_flow", "particle_normalizers", "default_rel_tol"]

_R2_FLOOR = 1e-30

MAX_BLOCK_ELEMENTS = 1 << 24
"""Largest ``(n, K_rev, P)`` distance block formed at once (64 MB in float32); more
environments are processed in chunks."""


def default_rel_tol(dtype: torch.dtype) -> float:
    """Relative threshold below which a revolute normaliser counts as zero."""
    return 10.0 * float(torch.finfo(dtype).eps) ** 0.5


def _check_inputs(h: Hypotheses, points: Tensor, mask: Tensor | None) -> Tensor:
    """Validate the points and the mask; returns the mask (all points when omitted)."""
    n = h.num_envs
    if points.dim() != 3 or points.shape[0] != n or points.shape[-1] != 3:
        raise ValueError(f"points must be (N, P, 3) with N = {n}, got {tuple(points.shape)}")
    if points.dtype != h.axis.dtype:
        raise InputTypeError(
            f"points must have the belief's dtype {h.axis.dtype}, got {points.dtype}"
        )
    if mask is None:
        mask = torch.ones(points.shape[:2], dtype=torch.bool, device=points.device)
    if mask.shape != points.shape[:2] or mask.dtype != torch.bool:
        raise ValueError(f"mask must be bool (N, P) = {tuple(points.shape[:2])}")
    return mask


def _prepare(
    h: Hypotheses, points: Tensor, mask: Tensor | None
) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """Validate; return centred points ``y (N,P,3)`` (0 off the part), mask as dtype
    ``(N,P)``, the point count ``(N,)`` and centred pivots ``q (N,K,3)`` (0 unless
    revolute)."""
    mask = _check_inputs(h, points, mask)
    y = points - h.reference[:, None, :]
    if not bool(torch.isfinite(y).all()):
        y = torch.where(mask[..., None], y, torch.zeros((), dtype=y.dtype, device=y.device))
        if not bool(torch.isfinite(y).all()):
            raise ValueError("points on the part must be finite")
    else:
        y = y * mask[..., None].to(y.dtype)
    rev = h.types == int(JointType.REVOLUTE)
    q = torch.where(rev[..., None], h.pivot - h.reference[:, None, :], 0.0)
    moving = h.types != int(JointType.FIXED)
    if not bool(torch.isfinite(torch.where(moving[..., None], h.axis, 0.0)).all()):
        raise ValueError("axes of moving particles must be finite")
    if not bool(torch.isfinite(q).all()):
        raise ValueError("pivots of revolute particles must be finite")
    m = mask.to(points.dtype)
    return y, m, m.sum(-1), q


def _monomials(y: Tensor, m: Tensor) -> Tensor:
    """``(N, 10, P)`` features ``[y1^2, y2^2, y3^2, y1y2, y1y3, y2y3, y1, y2, y3, 1]``, zero
    off the part (so those points add nothing to the mean)."""
    y1, y2, y3 = y.unbind(-1)
    return torch.stack([y1 * y1, y2 * y2, y3 * y3, y1 * y2, y1 * y3, y2 * y3, y1, y2, y3, m], 1)


def _quadratic_coeffs(u: Tensor, q: Tensor) -> Tensor:
    """``(N, K, 10)`` coefficients of ``|u x (y - q)|^2`` in the monomials of ``_monomials``.

    With ``Q = |u|^2 I - u u^T`` (``I - u u^T`` for a unit axis):
    ``y^T Q y - 2 (Q q) . y + q^T Q q``.
    """
    u1, u2, u3 = u.unbind(-1)
    uu = (u * u).sum(-1)
    qq = uu[..., None] * q - u * (u * q).sum(-1, keepdim=True)  # Q q
    const = (q * qq).sum(-1, keepdim=True)
    quad = torch.stack(
        [uu - u1 * u1, uu - u2 * u2, uu - u3 * u3, -2 * u1 * u2, -2 * u1 * u3, -2 * u2 * u3], -1
    )
    return torch.cat([quad, -2 * qq, const], -1)


def _guard(
    types: Tensor, s: Tensor, y: Tensor, m: Tensor, count: Tensor, q: Tensor, rel_tol: float
) -> Tensor:
    """Bool ``(N, K)``: the particle has a usable normaliser (revolute: above
    ``rel_tol * scale_k``; prismatic: the part has points; fixed: never)."""
    mean_y2 = (y.square().sum(-1) * m).sum(-1) / count.clamp_min(1)  # (N,)
    scale = (mean_y2[:, None] + q.square().sum(-1)).sqrt()
    rev = types == int(JointType.REVOLUTE)
    return torch.where(rev, s > rel_tol * scale, s > 0)


def particle_normalizers(h: Hypotheses, points: Tensor, mask: Tensor | None = None) -> Tensor:
    """Mean field magnitude of every particle over the part (the fast moment path).

    Args:
        h: particle set.
        points: ``(N, P, 3)`` cloud points.
        mask: ``(N, P)`` bool, point on the target part (all points when omitted).

    Returns:
        ``(N, K)`` ``s_k``: mean distance to the axis for revolute particles, 1 (``|u|``) for
        prismatic, 0 for fixed particles (and 0 for every particle if the mask is empty).
    """
    y, m, count, q = _prepare(h, points, mask)
    return _normalizers(h, y, m, count, q)


def _mean_distance(coef: Tensor, mono: Tensor, m: Tensor) -> Tensor:
    """``(n, Kr)`` sum over the part of the distance to each axis."""
    r2 = coef @ mono  # (n, Kr, P)
    # sqrt of exact zeros (every off-part point) takes a slow path on common CPUs, ~40x
    # slower; a floor of 1e-30 m^2 costs at most 1e-15 m per point, and the masked sum below
    # (a matmul with the mask) drops off-part points exactly.
    r = r2.clamp_min_(_R2_FLOOR).sqrt_()
    return (r @ m[..., None]).squeeze(-1)


def _normalizers(h: Hypotheses, y: Tensor, m: Tensor, count: Tensor, q: Tensor) -> Tensor:
    t = h.types
    rev = t == int(JointType.REVOLUTE)
    norm = torch.linalg.vector_norm(h.axis, dim=-1) * (count > 0).to(y.dtype)[:, None]
    s = torch.where(t == int(JointType.PRISMATIC), norm, torch.zeros_like(h.log_weights))
    # Only revolute particles need the K x P distances: gather them to the front (stable
    # order), up to the largest revolute count over the environments.
    k_rev = int(rev.sum(-1).max())
    if k_rev == 0:
        return s
    idx = torch.argsort((~rev).to(torch.int8), dim=-1, stable=True)[:, :k_rev]  # (N, Kr)
    u = torch.gather(h.axis, 1, idx[..., None].expand(-1, -1, 3))
    qr = torch.gather(q, 1, idx[..., None].expand(-1, -1, 3))
    # Likewise only the part's points enter the mean: gather them to the front (a cumsum
    # gives each on-part point its slot; off-part points all go to a dropped extra slot).
    on = m > 0
    n, p = y.shape[0], y.shape[1]
    cnt = on.sum(-1)
    p_on = max(1, int(cnt.max()))
    if p_on < p:
        pos = torch.where(on, on.cumsum(-1) - 1, p_on)
        src = torch.arange(p, device=y.device).expand(n, p)
        pidx = torch.zeros(n, p_on + 1, dtype=torch.int64, device=y.device)
        pidx = pidx.scatter_(1, pos, src)[:, :p_on]
        m = (torch.arange(p_on, device=y.device) < cnt[:, None]).to(y.dtype)
        y = torch.gather(y, 1, pidx[..., None].expand(-1, -1, 3)) * m[..., None]
        p = p_on
    coef, mono = _quadratic_coeffs(u, qr), _monomials(y, m)
    step = max(1, MAX_BLOCK_ELEMENTS // max(1, k_rev * p))  # bound the (n, Kr, P) block
    if step >= n:
        total = _mean_distance(coef, mono, m)
    else:
        chunks = range(0, n, step)
        total = torch.cat(
            [
                _mean_distance(coef[i : i + step], mono[i : i + step], m[i : i + step])
                for i in chunks
            ]
        )
    s_rev = total / count.clamp_min(1)[:, None]
    keep = torch.where(torch.gather(rev, 1, idx), s_rev, torch.gather(s, 1, idx))
    return s.scatter(1, idx, keep)


_FLOW_ERRORS = {
    1: "points on the part must be finite",
    2: "axes of moving particles must be finite",
    3: "pivots of revolute particles must be finite",
}


def _belief_flow_fused(
    h: Hypotheses, points: Tensor, mask: Tensor | None, rel_tol: float | None
) -> Tensor:
    from hiddenkin.articulation.fused import flow_kernel

    mask = _check_inputs(h, points, mask)
    tol = default_rel_tol(points.dtype) if rel_tol is None else rel_tol

    out = torch.empty(points.shape, dtype=points.dtype)
    err = flow_kernel(
        to_numpy(h.types),
        to_numpy(h.log_weights),
        to_numpy(h.axis),
        to_numpy(h.pivot),
        to_numpy(h.reference, np.float64),
        to_numpy(points),
        to_numpy(mask),
        float(tol),
        out.numpy(),
    )
    if err.any():
        raise ValueError(_FLOW_ERRORS[int(err[err > 0][0])])
    return out


def belief_flow(
    h: Hypotheses,
    points: Tensor,
    mask: Tensor | None = None,
    rel_tol: float | None = None,
    backend: Backend = "auto",
) -> Tensor:
    """The belief's articulation flow at every point.

    Args:
        h: particle set (``N`` environments, ``K`` particles).
        points: ``(N, P, 3)`` cloud points.
        mask: ``(N, P)`` bool, point on the target part (all points when omitted).
        rel_tol: degenerate-normaliser threshold (``default_rel_tol(dtype)`` if None).
        backend: ``"auto"`` (a compiled kernel for CPU tensors when Numba is installed: the
            axis distances by direct cross products in float64, one pass over the part's
            points), ``"torch"`` (the moment path above) or ``"fused"``.

    Returns:
        ``(N, P, 3)`` ``sum_k w_k f_k(x) / s_k`` on the part, 0 off it.

    Raises:
        TypeError: ``points`` or ``mask`` is not a tensor / NumPy array of the right dtype
            (the belief's floating dtype; bool).
    """
    points = as_real_tensor("points", points, device=h.axis.device)
    if mask is not None:
        mask = as_mask_tensor("mask", mask, device=h.axis.device)
    if use_fused(backend, h.axis, points):
        return _belief_flow_fused(h, points, mask, rel_tol)
    y, m, count, q = _prepare(h, points, mask)
    tol = default_rel_tol(points.dtype) if rel_tol is None else rel_tol
    s = _normalizers(h, y, m, count, q)
    ok = _guard(h.types, s, y, m, count, q, tol)
    w = h.weights
    a = torch.where(ok, w / torch.where(ok, s, 1.0), 0.0)  # (N, K)
    rev = (h.types == int(JointType.REVOLUTE)).to(w.dtype) * a
    pri = (h.types == int(JointType.PRISMATIC)).to(w.dtype) * a
    coef = torch.stack([rev, pri], 1)  # (N, 2, K)
    u = h.axis.masked_fill((h.types == int(JointType.FIXED))[..., None], 0.0)  # may be NaN
    sums = coef @ torch.cat([u, torch.linalg.cross(u, q)], -1)  # (N, 2, 6)
    omega = sums[:, 0, :3]
    v = sums[:, 1, :3] - sums[:, 0, 3:]
    # omega x y = y @ skew(omega)^T, one batched matmul for all points.
    o1, o2, o3 = omega.unbind(-1)
    z = torch.zeros_like(o1)
    skew_t = torch.stack(
        [
            torch.stack([z, o3, -o2], -1),
            torch.stack([-o3, z, o1], -1),
            torch.stack([o2, -o1, z], -1),
        ],
        -2,
    )  # (N, 3, 3) = skew(omega)^T
    flow = torch.baddbmm(v[:, None, :], y, skew_t)
    return flow * m[..., None]


def particle_flow(
    h: Hypotheses,
    points: Tensor,
    mask: Tensor | None = None,
    rel_tol: float | None = None,
) -> Tensor:
    """Every particle's normalised field, materialised (tests, visualisation).

    Computed directly (cross products and norms), independently of the fast path.

    Args:
        h: particle set.
        points: ``(N, P, 3)`` cloud points.
        mask: ``(N, P)`` bool, point on the target part (all points when omitted).
        rel_tol: degenerate-normaliser threshold (``default_rel_tol(dtype)`` if None).

    Returns:
        ``(N, K, P, 3)`` ``f_k(x) / s_k`` on the part, 0 off it and for degenerate or
        fixed particles. ``belief_flow`` equals its weighted sum over ``K``.
    """
    y, m, count, q = _prepare(h, points, mask)
    tol = default_rel_tol(points.dtype) if rel_tol is None else rel_tol
    u = h.axis.masked_fill((h.types == int(JointType.FIXED))[..., None], 0.0)[:, :, None, :]
    t = h.types[:, :, None, None]
    rev = torch.linalg.cross(u.expand(-1, -1, y.shape[1], -1), y[:, None] - q[:, :, None])
    field = torch.where(
        t == int(JointType.REVOLUTE),
        rev,
        torch.where(t == int(JointType.PRISMATIC), u.expand_as(rev), 0.0),
    )
    field = field * m[:, None, :, None]
    s = torch.linalg.vector_norm(field, dim=-1).sum(-1) / count.clamp_min(1)[:, None]
    ok = _guard(h.types, s, y, m, count, q, tol)
    inv = torch.where(ok, 1.0 / torch.where(ok, s, 1.0), 0.0)
    return field * inv[:, :, None, None]
