"""Entropy of an articulation belief, its drop (the info reward) and a KL ablation.

The belief entropy is the paper's Eq. ``belief_entropy``: the exact entropy of the joint
type plus, for the revolute and prismatic branches, the branch mass times a weighted
Gaussian-KDE resubstitution estimate of the branch's differential entropy
(Eqs. ``kde``, ``scott``, ``resub``)::

    H[b] = H[P(c)] + sum_{c in {r, p}} P(c) * H_c
    H_c  = - sum_{k in c} wbar_k log f_c(d_k),
    f_c(d) = sum_{j in c} wbar_j N(d; d_j, B_c),   wbar_k = w_k / P(c)
    sqrt(B_c,ii) = max(n_c ** (-1 / (m_c + 4)) * sigma_c,i, min_bandwidth)

Branch parameters: prismatic ``d = u`` (``D = 3``, intrinsic ``m = 2``), revolute
``d = (u, p)`` (``D = 6``, ``m = 4``) with ``p`` the canonical pivot. Fixed particles only
enter the type term.

Choices the paper leaves open, fixed here:

* ``n_c`` is, as in the paper, the number of particles the branch holds (those with
  positive weight, so zero-weight particles change nothing), ``count="particles"``, the
  default. ``count="ess"`` uses the effective sample size ``1 / sum_k wbar_k^2`` instead;
  both agree when the in-branch weights are uniform. The count is the better choice for the
  info reward: resampling a weighted belief (multinomial, K = 200, one revolute branch,
  log-weights with std 0.5 / 1 / 2 / 4) lowers the entropy by +0.38 / +0.34 / +0.19 /
  +0.30 nats on average with the count but by +0.51 / +0.90 / +1.76 / +3.19 nats with the
  ESS, because the ESS jumps to K at resampling and shrinks the bandwidth. The remaining
  drop comes from the duplicates resampling creates (jittering survivors spreads them).
* ``sigma_c,i`` is the weighted (biased, ``1/sum w``) standard deviation.
* The bandwidth is floored at ``min_bandwidth`` (default ``1e-4``, axis units and metres)
  per coordinate. A branch of identical particles, or a single particle, then has the
  finite entropy ``-log K_B(0) = D/2 log(2 pi) + D log(min_bandwidth)`` (about -49.8 nats
  for a revolute branch and -24.9 nats for a prismatic one with the default floor).
* An empty branch has ``P(c) = 0`` and contributes exactly 0.

Cost: one ``(N, K_c, K_c)`` batched matmul per branch over all environments at once, with
``K_c <= K`` the largest branch count over the environments (each branch's particles are
gathered to the front, the rest of the block masked; nothing is split per environment).
Coordinates are centred on the branch mean and scaled by the bandwidth before the matmul,
which keeps the ``|a|^2 + |b|^2 - 2 a.b`` expansion well conditioned in float32.

Sizes: ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields
from typing import Literal

import torch
from torch import Tensor

from hiddenkin.articulation.backend import Backend, to_numpy, use_fused
from hiddenkin.articulation.joints import Hypotheses, JointType

__all__ = [
    "DEFAULT_MIN_BANDWIDTH",
    "INTRINSIC_DIM",
    "MAX_BLOCK_ELEMENTS",
    "BranchKDE",
    "branch_coordinates",
    "branch_kde",
    "branch_log_density",
    "type_entropy",
    "log_type_probs",
    "belief_entropy",
    "belief_entropy_terms",
    "info_gain",
    "belief_kl",
]

DEFAULT_MIN_BANDWIDTH = 1e-4
"""Bandwidth floor per coordinate (axis units and metres)."""

MAX_BLOCK_ELEMENTS = 1 << 24
"""Largest ``(n, K, K)`` kernel block formed at once (64 MB in float32); more environments
are processed in chunks."""

INTRINSIC_DIM = {JointType.REVOLUTE: 4, JointType.PRISMATIC: 2}
"""Intrinsic dimension ``m_c`` of each moving branch (a line; a direction on the sphere)."""
_MOVING = (JointType.REVOLUTE, JointType.PRISMATIC)

Count = Literal["ess", "particles"]


@dataclass(frozen=True)
class BranchKDE:
    """The weighted Gaussian KDE of one type branch, batched over environments.

    Attributes:
        coords: ``(N, K, D)`` branch coordinates (zero for particles outside the branch).
        mask: ``(N, K)`` bool, particle belongs to the branch.
        log_mass: ``(N,)`` ``log P(c)`` (``-inf`` for an empty branch).
        log_wbar: ``(N, K)`` in-branch renormalised log-weights (``-inf`` outside).
        mean: ``(N, D)`` weighted branch mean.
        bandwidth: ``(N, D)`` per-coordinate bandwidth ``sqrt(B_ii)`` (floored).
        n_eff: ``(N,)`` the ``n_c`` used in Scott's rule.
        valid: ``(N, K)`` bool, branch particle of positive weight.
        empty: ``(N,)`` bool, the branch holds no particle of positive weight.
        wbar: ``(N, K)`` in-branch renormalised weights (0 outside).
    """

    coords: Tensor
    mask: Tensor
    log_mass: Tensor
    log_wbar: Tensor
    mean: Tensor
    bandwidth: Tensor
    n_eff: Tensor
    valid: Tensor
    empty: Tensor
    wbar: Tensor

    def slice(self, start: int, stop: int) -> BranchKDE:
        """The KDE of environments ``start:stop``."""
        return BranchKDE(*(getattr(self, f.name)[start:stop] for f in fields(self)))


_EXP_FLOOR = -80.0
"""Shifted log-terms below this are clamped before ``exp``. Their relative contribution
(``< K e^-80``, about 1e-33 for K = 1000) is far below float32 and float64 resolution, and
``exp`` of very negative numbers or of ``-inf`` takes a slow (denormal) path on common CPUs,
tens of times slower. Kernels of particles outside the branch or of zero weight enter the
sums with a finite sentinel log-weight, so they add at most that much."""

_SENTINEL = -1e30


def _masked_exp(x: Tensor, valid: Tensor) -> Tensor:
    """``exp(x)`` where ``valid``, exactly 0 elsewhere, never evaluating ``exp(-inf)``."""
    invalid = ~valid
    return x.masked_fill(invalid, 0.0).exp_().masked_fill_(invalid, 0.0)


def _masked_logsumexp(x: Tensor, valid: Tensor) -> Tensor:
    """``logsumexp`` over the last axis of the ``valid`` entries (``-inf`` when none).

    Args:
        x: ``(..., K)`` log-terms (entries outside ``valid`` may be anything, even NaN).
        valid: ``(..., K)`` bool.

    Returns:
        ``(...)`` the log of the sum.
    """
    zero = torch.zeros((), dtype=x.dtype, device=x.device)
    x = torch.where(valid, x, zero)
    m = torch.where(valid, x, torch.full((), -math.inf, dtype=x.dtype, device=x.device))
    m = m.amax(-1, keepdim=True)
    any_valid = torch.isfinite(m)
    m = torch.where(any_valid, m, zero)
    s = ((x - m).clamp_min(_EXP_FLOOR).exp() * valid).sum(-1)
    out = s.log() + m.squeeze(-1)
    return torch.where(any_valid.squeeze(-1), out, -math.inf)


def _check(h: Hypotheses) -> None:
    if bool(torch.isnan(h.log_weights).any()):
        raise ValueError("log_weights contain NaN")
    if bool((h.log_weights == math.inf).any()):
        raise ValueError("log_weights contain +inf")


def branch_coordinates(h: Hypotheses, joint_type: JointType) -> tuple[Tensor, Tensor]:
    """Parameter vectors of one moving branch.

    Args:
        h: particle set.
        joint_type: ``REVOLUTE`` (``d = (u, p)``, ``D = 6``) or ``PRISMATIC``
            (``d = u``, ``D = 3``).

    Returns:
        ``coords (N, K, D)`` with zeros outside the branch, and ``mask (N, K)`` bool.

    Raises:
        ValueError: for the fixed type, or non-finite parameters inside the branch.
    """
    if joint_type == JointType.REVOLUTE:
        d = torch.cat([h.axis, h.pivot], dim=-1)
    elif joint_type == JointType.PRISMATIC:
        d = h.axis
    else:
        raise ValueError(f"branch coordinates exist for revolute and prismatic, not {joint_type!r}")
    mask = h.types == int(joint_type)
    d = d.masked_fill(~mask[..., None], 0.0)
    if not bool(torch.isfinite(d).all()):
        raise ValueError(f"non-finite axis or pivot in the {JointType(joint_type).name} branch")
    return d, mask


def _compact_branch(h: Hypotheses, joint_type: JointType) -> tuple[Tensor, Tensor, Tensor]:
    """Branch coordinates with the branch's positive-weight particles gathered to the front.

    The KDE and its resubstitution sum are invariant to particle order and ignore other
    particles, so only the first ``max_N (branch count)`` slots are kept: the ``K x K``
    kernel block shrinks to ``K_c x K_c`` (exact; padding slots stay masked).

    Returns:
        ``coords (N, K_c, D)``, ``mask (N, K_c)`` and ``log_weights (N, K_c)``.
    """
    coords, mask = branch_coordinates(h, joint_type)
    lw = h.log_weights
    valid = mask & (lw > -math.inf)
    k_c = max(1, int(valid.sum(-1).max()))
    if k_c == valid.shape[1]:
        return coords, mask, lw
    idx = torch.argsort((~valid).to(torch.int8), dim=-1, stable=True)[:, :k_c]
    take = torch.gather(coords, 1, idx[..., None].expand(-1, -1, coords.shape[-1]))
    return take, torch.gather(valid, 1, idx), torch.gather(lw, 1, idx)


def branch_kde(
    coords: Tensor,
    mask: Tensor,
    log_weights: Tensor,
    intrinsic_dim: int,
    min_bandwidth: float = DEFAULT_MIN_BANDWIDTH,
    count: Count = "particles",
) -> BranchKDE:
    """Weighted KDE of a branch with a floored diagonal Scott bandwidth.

    Args:
        coords: ``(N, K, D)`` parameter vectors (finite; entries outside ``mask`` ignored).
        mask: ``(N, K)`` bool, which particles belong to the branch.
        log_weights: ``(N, K)`` log-weights over all particles (need not be normalised).
        intrinsic_dim: ``m_c`` in Scott's rule ``n_c ** (-1 / (m_c + 4))``.
        min_bandwidth: floor on each ``sqrt(B_ii)``, > 0.
        count: ``"particles"`` (number of branch particles with positive weight) or
            ``"ess"`` (``n_c = 1 / sum wbar^2``).

    Returns:
        The branch KDE.
    """
    if not min_bandwidth > 0:
        raise ValueError(f"min_bandwidth must be > 0, got {min_bandwidth}")
    if count not in ("ess", "particles"):
        raise ValueError(f"count must be 'ess' or 'particles', got {count!r}")
    neg_inf = torch.tensor(-math.inf, dtype=log_weights.dtype, device=log_weights.device)
    valid = mask & (log_weights > -math.inf)
    log_mass = _masked_logsumexp(log_weights, valid)  # (N,)
    empty = ~torch.isfinite(log_mass)
    log_wbar = log_weights - torch.where(empty, torch.zeros_like(log_mass), log_mass)[:, None]
    log_wbar = torch.where(valid, log_wbar, neg_inf)
    wbar = _masked_exp(log_wbar, valid)  # (N, K)
    x = coords.masked_fill(~mask[..., None], 0.0)
    mean = torch.einsum("nk,nkd->nd", wbar, x)
    var = torch.einsum("nk,nkd->nd", wbar, (x - mean[:, None, :]).square())
    sigma = var.clamp_min(0).sqrt()
    if count == "ess":
        s2 = wbar.square().sum(-1)
        n_eff = torch.where(empty, torch.ones_like(s2), 1.0 / torch.where(empty, 1.0, s2))
    else:
        n_eff = (wbar > 0).sum(-1).clamp_min(1).to(wbar.dtype)
    factor = n_eff.pow(-1.0 / (intrinsic_dim + 4))
    bandwidth = (factor[:, None] * sigma).clamp_min(min_bandwidth)
    return BranchKDE(x, mask, log_mass, log_wbar, mean, bandwidth, n_eff, valid, empty, wbar)


def branch_log_density(
    kde: BranchKDE, query: Tensor, max_elements: int = MAX_BLOCK_ELEMENTS
) -> Tensor:
    """Log of the branch KDE ``log f_c`` at query points.

    With ``z`` the centred, bandwidth-scaled coordinates, the log-kernel term
    ``log wbar_j - |z_q - z_j|^2 / 2`` splits into ``b_j + z_q . z_j - |z_q|^2 / 2`` with
    ``b_j = log wbar_j - |z_j|^2 / 2``; the last part is constant along the sum, so the whole
    ``(N, Q, K)`` block is one ``baddbmm`` followed by an in-place log-sum-exp. Environments
    are processed in chunks so that a block holds at most ``max_elements`` entries.

    Args:
        kde: the branch KDE (``N`` environments, ``K`` kernels in ``D`` dimensions).
        query: ``(N, Q, D)`` query points.
        max_elements: memory bound on one ``(n, Q, K)`` block (at least one environment).

    Returns:
        ``(N, Q)`` log-densities (``-inf`` everywhere for an empty branch).
    """
    n, q, k = query.shape[0], query.shape[1], kde.coords.shape[1]
    step = max(1, max_elements // max(1, q * k))
    if step >= n:
        return _log_density_block(kde, query)
    return torch.cat(
        [_log_density_block(kde.slice(i, i + step), query[i : i + step]) for i in range(0, n, step)]
    )


def _log_density_block(kde: BranchKDE, query: Tensor) -> Tensor:
    h = kde.bandwidth[:, None, :]
    zs = (kde.coords - kde.mean[:, None, :]) / h  # (N, K, D)
    zq = (query - kde.mean[:, None, :]) / h  # (N, Q, D)
    b = torch.where(kde.valid, kde.log_wbar - 0.5 * zs.square().sum(-1), _SENTINEL)  # (N, K)
    a = torch.baddbmm(b[:, None, :], zq, zs.transpose(-1, -2))  # (N, Q, K)
    m = a.amax(-1, keepdim=True)
    s = a.sub_(m).clamp_min_(_EXP_FLOOR).exp_().sum(-1)  # >= 1 where any kernel is valid
    d = kde.coords.shape[-1]
    log_norm = 0.5 * d * math.log(2 * math.pi) + kde.bandwidth.log().sum(-1)  # (N,)
    out = s.log() + m.squeeze(-1) - 0.5 * zq.square().sum(-1) - log_norm[:, None]
    return torch.where(kde.empty[:, None], -math.inf, out)


def _weighted_mean_log(wbar: Tensor, logf: Tensor) -> Tensor:
    """``sum_k wbar_k logf_k`` with ``0 * (-inf) = 0``."""
    safe = torch.where(wbar > 0, logf, torch.zeros_like(logf))
    return (wbar * safe).sum(-1)


def type_entropy(type_probs: Tensor) -> Tensor:
    """Exact entropy of the type distribution, ``-sum_c P(c) log P(c)`` (nats).

    Args:
        type_probs: ``(N, 3)`` type masses.

    Returns:
        ``(N,)`` entropies with ``0 log 0 = 0``.
    """
    return -torch.special.xlogy(type_probs, type_probs).sum(-1)


def log_type_probs(h: Hypotheses) -> Tensor:
    """``(N, 3)`` log type masses ``log P(c)`` (``-inf`` for a type without mass).

    The masses are renormalised by their sum, so a single-type belief has exactly
    ``P = 1``, ``log P = 0`` and a type entropy of exactly 0.
    """
    p = _type_probs(h)
    return torch.where(p > 0, torch.where(p > 0, p, 1.0).log(), -math.inf)


def _type_probs(h: Hypotheses) -> Tensor:
    valid = h.log_weights > -math.inf
    w = _masked_exp(h.log_weights, valid)
    onehot = torch.nn.functional.one_hot(h.types, 3).to(w.dtype)
    p = (w[:, None, :] @ onehot).squeeze(1)  # (N, 3)
    return p / p.sum(-1, keepdim=True)


_TERMS = ("type", "revolute", "prismatic", "revolute_branch", "prismatic_branch", "total")


def _entropy_terms_fused(h: Hypotheses, min_bandwidth: float, count: Count) -> dict[str, Tensor]:
    from hiddenkin.articulation.fused import entropy_kernel

    out, err = entropy_kernel(
        to_numpy(h.types),
        to_numpy(h.log_weights),
        to_numpy(h.axis),
        to_numpy(h.pivot),
        float(min_bandwidth),
        count == "ess",
    )
    if err.any():
        jt = JointType(int(err[err > 0][0]) - 1)
        raise ValueError(f"non-finite axis or pivot in the {jt.name} branch")
    res = torch.from_numpy(out).to(h.log_weights.dtype)
    return {name: res[:, i] for i, name in enumerate(_TERMS)}


def belief_entropy_terms(
    h: Hypotheses,
    min_bandwidth: float = DEFAULT_MIN_BANDWIDTH,
    count: Count = "particles",
    backend: Backend = "auto",
) -> dict[str, Tensor]:
    """The terms of Eq. ``belief_entropy``, each ``(N,)``, in nats.

    Args:
        h: particle set.
        min_bandwidth: bandwidth floor (axis units and metres).
        count: how ``n_c`` is counted (see the module docstring).
        backend: ``"auto"`` (a compiled kernel for CPU tensors when Numba is installed:
            per environment and branch, each pair's kernel is evaluated once, in float64),
            ``"torch"`` (the batched matmul path) or ``"fused"``.

    Returns:
        ``type``: ``H[P(c)]``; ``revolute`` / ``prismatic``: the contributions
        ``P(c) * H_c``; ``revolute_branch`` / ``prismatic_branch``: the branch entropies
        ``H_c`` themselves (0 for an empty branch); ``total = type + revolute + prismatic``.
    """
    _check(h)
    if count not in ("ess", "particles"):
        raise ValueError(f"count must be 'ess' or 'particles', got {count!r}")
    if not min_bandwidth > 0:
        raise ValueError(f"min_bandwidth must be > 0, got {min_bandwidth}")
    if use_fused(backend, h.axis, h.pivot, h.log_weights):
        return _entropy_terms_fused(h, min_bandwidth, count)
    p = _type_probs(h)
    terms: dict[str, Tensor] = {"type": type_entropy(p)}
    total = terms["type"]
    for jt in _MOVING:
        coords, mask, lw = _compact_branch(h, jt)
        kde = branch_kde(coords, mask, lw, INTRINSIC_DIM[jt], min_bandwidth, count)
        wbar = kde.wbar
        hc = -_weighted_mean_log(wbar, branch_log_density(kde, coords))
        hc = torch.where(kde.empty, torch.zeros_like(hc), hc)
        contrib = torch.where(kde.empty, torch.zeros_like(hc), p[:, int(jt)] * hc)
        name = jt.name.lower()
        terms[name] = contrib
        terms[f"{name}_branch"] = hc
        total = total + contrib
    terms["total"] = total
    return terms


def belief_entropy(
    h: Hypotheses,
    min_bandwidth: float = DEFAULT_MIN_BANDWIDTH,
    count: Count = "particles",
    backend: Backend = "auto",
) -> Tensor:
    """Belief entropy ``H[b]`` of Eq. ``belief_entropy`` (nats).

    Args:
        h: particle set (``N`` environments, ``K`` particles).
        min_bandwidth: bandwidth floor (axis units and metres).
        count: how ``n_c`` is counted (see the module docstring).
        backend: as :func:`belief_entropy_terms`.

    Returns:
        ``(N,)`` entropies.
    """
    return belief_entropy_terms(h, min_bandwidth, count, backend)["total"]


def _same_belief(a: Hypotheses, b: Hypotheses) -> Tensor:
    """``(N,)`` bool, the two particle sets are identical element by element."""
    if a.types.shape != b.types.shape:
        return torch.zeros(a.num_envs, dtype=torch.bool, device=a.types.device)

    def eq(x: Tensor, y: Tensor) -> Tensor:
        return (x == y).reshape(x.shape[0], -1).all(-1)

    return (
        eq(a.types, b.types)
        & eq(a.axis, b.axis)
        & eq(a.pivot, b.pivot)
        & eq(a.log_weights, b.log_weights)
    )


def _check_pair(a: Hypotheses, b: Hypotheses) -> None:
    if a.num_envs != b.num_envs:
        raise ValueError(f"beliefs have {a.num_envs} and {b.num_envs} environments")
    if a.axis.dtype != b.axis.dtype:
        raise ValueError(f"beliefs have dtypes {a.axis.dtype} and {b.axis.dtype}")


def info_gain(
    h_before: Hypotheses,
    h_after: Hypotheses,
    min_bandwidth: float = DEFAULT_MIN_BANDWIDTH,
    count: Count = "particles",
) -> Tensor:
    """Info reward of Eq. ``info_reward``: ``H[b_t] - H[b_{t+1}]`` (nats).

    Environments whose particle sets are identical get exactly 0, whatever the
    floating-point reduction order.

    Args:
        h_before: belief ``b_t``.
        h_after: belief ``b_{t+1}`` (same ``N``; ``K`` may differ).
        min_bandwidth: bandwidth floor.
        count: how ``n_c`` is counted.

    Returns:
        ``(N,)`` entropy drops.
    """
    _check_pair(h_before, h_after)
    gain = belief_entropy(h_before, min_bandwidth, count) - belief_entropy(
        h_after, min_bandwidth, count
    )
    return torch.where(_same_belief(h_before, h_after), torch.zeros_like(gain), gain)


def belief_kl(
    h_before: Hypotheses,
    h_after: Hypotheses,
    min_bandwidth: float = DEFAULT_MIN_BANDWIDTH,
    count: Count = "particles",
    type_floor: float = 1e-6,
) -> Tensor:
    """KL divergence ``KL(b_{t+1} || b_t)`` between two particle beliefs (nats).

    Particle sets before and after an update generally have different supports
    (resampling duplicates particles, moves shift them), so the weights cannot be compared
    particle by particle. Both beliefs are instead turned into densities on the hybrid
    space with the same construction as the entropy (type masses times per-branch KDEs with
    each belief's own floored Scott bandwidth), and::

        KL = sum_c Pa(c) log(Pa(c) / Pb(c))
           + sum_{c in {r, p}} Pa(c) * sum_{k in c, after} wbar_k
                 [log fa_c(d_k) - log fb_c(d_k)]

    where ``a`` is after, ``b`` before, and the inner expectation under ``fa_c`` is
    estimated at the after-particles (resubstitution, as in the entropy). To keep the value
    finite the type masses are smoothed, ``P <- (P + type_floor) / (1 + 3 type_floor)``;
    a moving branch that is empty before but not after contributes only its (large) type
    term, since ``fb_c`` does not exist.

    Properties: the type term is an exact KL (>= 0); the branch term estimates a KL between
    two densities, so it is >= 0 up to estimation error (it can be slightly negative, e.g.
    when the after-set is a resample of the before-set); identical beliefs give exactly 0.

    Args:
        h_before: belief ``b_t``.
        h_after: belief ``b_{t+1}`` (same ``N``; ``K`` may differ).
        min_bandwidth: bandwidth floor.
        count: how ``n_c`` is counted.
        type_floor: smoothing of the type masses, in (0, 1).

    Returns:
        ``(N,)`` divergences.
    """
    _check_pair(h_before, h_after)
    _check(h_before)
    _check(h_after)
    if not 0 < type_floor < 1:
        raise ValueError(f"type_floor must be in (0, 1), got {type_floor}")

    def smooth(p: Tensor) -> Tensor:
        return (p + type_floor) / (1 + 3 * type_floor)

    pa, pb = smooth(h_after.type_probs()), smooth(h_before.type_probs())
    kl = (pa * (pa.log() - pb.log())).sum(-1)
    for jt in _MOVING:
        m = INTRINSIC_DIM[jt]
        ca, ma, lwa = _compact_branch(h_after, jt)
        cb, mb, lwb = _compact_branch(h_before, jt)
        ka = branch_kde(ca, ma, lwa, m, min_bandwidth, count)
        kb = branch_kde(cb, mb, lwb, m, min_bandwidth, count)
        wbar = ka.wbar
        diff = branch_log_density(ka, ca) - branch_log_density(kb, ca)
        term = _weighted_mean_log(wbar, torch.where(kb.empty[:, None], 0.0, diff))
        ok = ~ka.empty & ~kb.empty
        kl = kl + torch.where(ok, ka.log_mass.exp() * term, torch.zeros_like(term))
    return torch.where(_same_belief(h_before, h_after), torch.zeros_like(kl), kl)
