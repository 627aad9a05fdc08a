"""Compiled kernels (Numba): the evidence of a pull that moves nothing and its births.

The torch twin is :mod:`hiddenkin.articulation.pulls` (pull_log_likelihood, pull_sample;
the formulas are in its docstring); tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hiddenkin.articulation.fused.common import PRI, REV
from hiddenkin.articulation.fused.rng import normal, rng_seed, uniform

__all__ = [
    "pull_loglik",
    "pull_sample",
    "pull_log_likelihood_kernel",
    "pull_sample_kernel",
]

_REACH_EPS = 1e-9


@njit(cache=True, error_model="numpy")
def pull_loglik(pts, dirs, w, tp, u, p, shape, opening):
    """``log L_pull`` of one hypothesis (type ``tp``, axis ``u``, pivot ``p``: 3-tuples)
    under the still pulls ``pts`` ``(B, 3)``, ``dirs`` ``(B, 3)``, counts ``w`` ``(B,)``;
    ``shape = (floor, width, lever)``."""
    floor, width, lever = shape
    u0, u1, u2 = u
    p0, p1, p2 = p
    if tp != REV and tp != PRI:
        return 0.0
    nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / nu, u1 / nu, u2 / nu
    big_q = 0.0
    for b in range(w.shape[0]):
        wb = w[b]
        if wb <= 0.0:
            continue
        c0, c1, c2 = dirs[b, 0], dirs[b, 1], dirs[b, 2]
        if tp == REV:
            r0, r1, r2 = pts[b, 0] - p0, pts[b, 1] - p1, pts[b, 2] - p2
            v0 = u1 * r2 - u2 * r1
            v1 = u2 * r0 - u0 * r2
            v2 = u0 * r1 - u1 * r0
            vn = math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            if vn <= _REACH_EPS:
                continue
            cv = (c0 * v0 + c1 * v1 + c2 * v2) / vn * min(vn / lever, 1.0)
        else:
            cv = c0 * u0 + c1 * u1 + c2 * u2
        q = max(cv, 0.0) if opening else abs(cv)
        big_q += wb * q * q
    big_q /= 2 * width * width
    return math.log1p(-(1 - floor) * -math.expm1(-big_q))


@njit(cache=True, error_model="numpy")
def pull_sample(rs, dirs, shares, sigma, out):
    """Draw a birth axis into ``out`` ``(3,)`` (random stream ``rs``): a remembered pull
    ``dirs[b]`` picked by ``shares``, ``t = c . u`` a normal of spread ``sigma`` truncated
    to ``[-1, 1]`` (by rejection), the azimuth uniform."""
    x = uniform(rs)
    b = -1
    cum = 0.0
    for j in range(shares.shape[0]):
        if shares[j] > 0.0:
            b = j  # the last used slot takes what round-off leaves above the sum
            cum += shares[j]
            if x < cum:
                break
    c0, c1, c2 = dirs[b, 0], dirs[b, 1], dirs[b, 2]
    t = 2.0
    while abs(t) > 1.0:
        t = sigma * normal(rs)
    h0 = normal(rs)
    h1 = normal(rs)
    h2 = normal(rs)
    dh = h0 * c0 + h1 * c1 + h2 * c2
    h0, h1, h2 = h0 - dh * c0, h1 - dh * c1, h2 - dh * c2
    hn = max(math.sqrt(h0 * h0 + h1 * h1 + h2 * h2), 1e-12)
    sw = math.sqrt(max(1 - t * t, 0.0))
    o0 = t * c0 + sw * h0 / hn
    o1 = t * c1 + sw * h1 / hn
    o2 = t * c2 + sw * h2 / hn
    on = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
    out[0], out[1], out[2] = o0 / on, o1 / on, o2 / on


@njit(cache=True, error_model="numpy")
def pull_log_likelihood_kernel(pts, dirs, w, types, axis, pivot, floor, width, lever, opening):
    """``(N, K)`` :func:`pull_loglik` of every particle (for tests against the tensor
    path)."""
    n, k = types.shape
    out = np.empty((n, k))
    for i in range(n):
        for j in range(k):
            out[i, j] = pull_loglik(
                pts[i],
                dirs[i],
                w[i],
                types[i, j],
                (axis[i, j, 0], axis[i, j, 1], axis[i, j, 2]),
                (pivot[i, j, 0], pivot[i, j, 1], pivot[i, j, 2]),
                (floor, width, lever),
                opening,
            )
    return out


@njit(cache=True, error_model="numpy")
def pull_sample_kernel(dirs, shares, sigma, count, seed):
    """``(N, count, 3)`` draws of the pull proposal (for tests of its distribution)."""
    n = dirs.shape[0]
    out = np.empty((n, count, 3))
    rs = np.empty(4, dtype=np.uint64)
    for i in range(n):
        rng_seed(rs, seed, i)
        for j in range(count):
            pull_sample(rs, dirs[i], shares[i], sigma, out[i, j])
    return out
