"""Compiled kernels (Numba): weights, stratified resampling, tempering.

The torch twin is :mod:`hiddenkin.articulation.resampling` (effective_sample_size,
stratified_resample, tempering_step); tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = [
    "normalise",
    "ess_shifted",
    "tempering_step",
    "resample_env",
    "stratified_resample_kernel",
]


@njit(cache=True, error_model="numpy")
def normalise(lw):
    mx = -np.inf
    for v in lw:
        mx = max(mx, v)
    s = 0.0
    for v in lw:
        s += math.exp(v - mx)
    lse = mx + math.log(s)
    for j in range(lw.shape[0]):
        lw[j] -= lse


@njit(cache=True, error_model="numpy")
def ess_shifted(lw, incr, delta):
    mx = -np.inf
    for j in range(lw.shape[0]):
        mx = max(mx, lw[j] + delta * incr[j])
    s1 = 0.0
    s2 = 0.0
    for j in range(lw.shape[0]):
        e = math.exp(lw[j] + delta * incr[j] - mx)
        s1 += e
        s2 += e * e
    return s1 * s1 / s2


@njit(cache=True, error_model="numpy")
def tempering_step(lw, incr, room, target_ess):
    if ess_shifted(lw, incr, room) >= target_ess:
        return room
    lo, hi = 0.0, room
    for _ in range(12):
        mid = (lo + hi) / 2
        if ess_shifted(lw, incr, mid) >= target_ess:
            lo = mid
        else:
            hi = mid
    return max(lo, room * 1e-3)


@njit(cache=True, error_model="numpy")
def resample_env(types, lw, u0, min_type_fraction):
    """Stratified systematic resampling of one environment; returns (parent, new_lw)."""
    k = types.shape[0]
    log_mass = np.full(3, -np.inf)
    for c in range(3):
        mx = -np.inf
        for j in range(k):
            if types[j] == c:
                mx = max(mx, lw[j])
        if mx > -np.inf:
            s = 0.0
            for j in range(k):
                if types[j] == c:
                    s += math.exp(lw[j] - mx)
            log_mass[c] = mx + math.log(s)
    n_min = 0
    if min_type_fraction > 0:
        n_min = max(1, int(math.floor(min_type_fraction * k)))
    counts = np.zeros(3, dtype=np.int64)
    top = 0
    for c in range(3):
        if math.isfinite(log_mass[c]):
            counts[c] = max(int(math.floor(k * math.exp(log_mass[c]))), n_min)
        if math.exp(log_mass[c]) > math.exp(log_mass[top]):
            top = c
    others = 0
    for c in range(3):
        if c != top:
            others += counts[c]
    counts[top] = k - others
    # Particles sorted by type (stable), each branch's weights normalised within it.
    order = np.argsort(types, kind="mergesort")
    parent = np.empty(k, dtype=np.int64)
    new_lw = np.empty(k)
    start = 0
    slot = 0
    for c in range(3):
        nb = 0
        for j in range(k):
            if types[j] == c:
                nb += 1
        cnt = counts[c]
        if cnt > 0:
            cum = 0.0
            idx = start
            norm_c = log_mass[c]
            for s in range(cnt):
                pos = (s + u0) / cnt
                while idx < start + nb - 1:
                    cum_next = cum + math.exp(lw[order[idx]] - norm_c)
                    if cum_next > pos:
                        break
                    cum = cum_next
                    idx += 1
                parent[slot] = order[idx]
                new_lw[slot] = log_mass[c] - math.log(cnt)
                slot += 1
        start += nb
    return parent, new_lw


@njit(cache=True, error_model="numpy")
def stratified_resample_kernel(types, lw, u0, min_type_fraction):
    """``(N, K)`` parents and new log-weights (for tests against the tensor path)."""
    n, k = types.shape
    parent = np.empty((n, k), dtype=np.int64)
    new_lw = np.empty((n, k))
    for i in range(n):
        p, w = resample_env(types[i], lw[i], u0[i], min_type_fraction)
        parent[i] = p
        new_lw[i] = w
    return parent, new_lw
