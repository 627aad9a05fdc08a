"""Resampling and tempering of the particle weights (torch; the compiled twin is
``_resample_env`` / ``_tempering_step`` in :mod:`hiddenkin.articulation.fused`).

Resampling is systematic and stratified by joint type (every type with mass keeps at least
``min_type_fraction * K`` particles carrying exactly its mass). Sizes: ``N`` environments,
``K`` particles.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from hiddenkin.articulation.joints import Hypotheses

__all__ = ["effective_sample_size", "stratified_resample", "tempering_step"]

_F64 = torch.float64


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


def tempering_step(lw: Tensor, incr: Tensor, room: Tensor, target_ess: float) -> Tensor:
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
