"""Compiled kernels (Numba): the belief entropy.

The torch twin is :mod:`hiddenkin.articulation.entropy` (belief_entropy); tests compare the
two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hiddenkin.articulation.fused.common import FASTMATH, REV
from hiddenkin.articulation.layout import LOG_2PI

__all__ = ["entropy_kernel"]


@njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def _kde_sums(z, wbar, f):
    """``f_a = sum_b wbar_b exp(-|z_a - z_b|^2 / 2)`` over the ``(D, n)`` coordinates ``z``
    (each pair's kernel evaluated once)."""
    d, n = z.shape
    for a in range(n):
        f[a] = wbar[a]
    for a in range(n):
        fa = 0.0
        wa = wbar[a]
        for b in range(a + 1, n):
            d2 = 0.0
            for c in range(d):
                diff = z[c, a] - z[c, b]
                d2 += diff * diff
            e = math.exp(-0.5 * min(d2, 1400.0))
            fa += wbar[b] * e
            f[b] += wa * e
        f[a] += fa


@njit(cache=True, error_model="numpy")
def _branch_entropy(types, lw, axis, pivot, branch, dim, intrinsic, min_bw, count_ess):
    """``(log P(c), H_c, empty, bad)`` of one moving branch of one environment."""
    k = types.shape[0]
    idx = np.empty(k, dtype=np.int64)
    nv = 0
    bad = False
    mx = -np.inf
    for j in range(k):
        if types[j] != branch:
            continue
        for c in range(3):
            if not math.isfinite(axis[j, c]):
                bad = True
            if dim == 6 and not math.isfinite(pivot[j, c]):
                bad = True
        if lw[j] > -np.inf:
            idx[nv] = j
            nv += 1
            mx = max(mx, lw[j])
    if nv == 0 or bad:
        return -np.inf, 0.0, True, bad
    s = 0.0
    for a in range(nv):
        s += math.exp(lw[idx[a]] - mx)
    log_mass = mx + math.log(s)
    wbar = np.empty(nv)
    x = np.empty((dim, nv))
    for a in range(nv):
        j = idx[a]
        wbar[a] = math.exp(lw[j] - log_mass)
        for c in range(3):
            x[c, a] = axis[j, c]
            if dim == 6:
                x[3 + c, a] = pivot[j, c]
    n_pos = 0
    s2 = 0.0
    for a in range(nv):
        if wbar[a] > 0:
            n_pos += 1
        s2 += wbar[a] * wbar[a]
    n_eff = 1.0 / s2 if count_ess else float(max(n_pos, 1))
    factor = n_eff ** (-1.0 / (intrinsic + 4))
    z = np.empty((dim, nv))
    log_norm = 0.5 * dim * LOG_2PI
    for c in range(dim):
        mean = 0.0
        for a in range(nv):
            mean += wbar[a] * x[c, a]
        var = 0.0
        for a in range(nv):
            dv = x[c, a] - mean
            var += wbar[a] * dv * dv
        h = max(factor * math.sqrt(max(var, 0.0)), min_bw)
        log_norm += math.log(h)
        for a in range(nv):
            z[c, a] = (x[c, a] - mean) / h
    f = np.empty(nv)
    _kde_sums(z, wbar, f)
    hc = 0.0
    for a in range(nv):
        if wbar[a] > 0:
            hc -= wbar[a] * (math.log(f[a]) - log_norm)
    return log_mass, hc, False, False


@njit(cache=True, error_model="numpy")
def entropy_kernel(types, lw, axis, pivot, min_bw, count_ess):
    """Terms of the belief entropy per environment: ``(N, 6)`` columns type, revolute
    contribution, prismatic contribution, revolute branch entropy, prismatic branch
    entropy, total; and ``(N,)`` error codes (1: non-finite revolute coordinates, 2:
    non-finite prismatic axis)."""
    n, k = types.shape
    out = np.zeros((n, 6))
    err = np.zeros(n, dtype=np.int64)
    for i in range(n):
        p = np.zeros(3)
        for j in range(k):
            if lw[i, j] > -np.inf:
                p[types[i, j]] += math.exp(lw[i, j])
        tot = p[0] + p[1] + p[2]
        h_type = 0.0
        for c in range(3):
            p[c] /= tot
            if p[c] > 0:
                h_type -= p[c] * math.log(p[c])
        out[i, 0] = h_type
        total = h_type
        for branch in range(2):
            dim = 6 if branch == REV else 3
            intrinsic = 4 if branch == REV else 2
            _, hc, empty, bad = _branch_entropy(
                types[i], lw[i], axis[i], pivot[i], branch, dim, intrinsic, min_bw, count_ess
            )
            if bad:
                err[i] = branch + 1
            if not empty:
                out[i, 1 + branch] = p[branch] * hc
                out[i, 3 + branch] = hc
                total += p[branch] * hc
        out[i, 5] = total
    return out, err
