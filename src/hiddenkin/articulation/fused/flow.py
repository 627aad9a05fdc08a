"""Compiled kernels (Numba): the articulation flow.

The torch twin is :mod:`hiddenkin.articulation.flow` (belief_flow); tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hiddenkin.articulation.fused.common import FASTMATH, FIX, PRI, REV

__all__ = ["flow_kernel"]


@njit(cache=True, error_model="numpy", fastmath=FASTMATH)
def _axis_distance_sums(y, u, uq, s, tiny):
    """``s_k += sum_j |u_k x y_j - uq_k|`` over the ``(3, P)`` points ``y`` and the
    ``(3, K)`` axes ``u`` and moments ``uq = u x q``, in the points' dtype (float32 points
    give float32 arithmetic, twice the vector width); ``tiny`` keeps sqrt off exact zeros."""
    nk = u.shape[1]
    for j in range(y.shape[1]):
        y0, y1, y2 = y[0, j], y[1, j], y[2, j]
        for k in range(nk):
            c0 = u[1, k] * y2 - u[2, k] * y1 - uq[0, k]
            c1 = u[2, k] * y0 - u[0, k] * y2 - uq[1, k]
            c2 = u[0, k] * y1 - u[1, k] * y0 - uq[2, k]
            s[k] += np.sqrt(c0 * c0 + c1 * c1 + c2 * c2 + tiny)


@njit(cache=True, error_model="numpy")
def flow_kernel(types, lw, axis, pivot, ref, points, mask, rel_tol, out):
    """The belief's flow at every point into ``out`` ``(N, P, 3)``; returns ``(N,)`` error
    codes (1: a point on the part is not finite, 2: a moving axis is not finite, 3: a
    revolute pivot is not finite)."""
    n, k = types.shape
    p_all = points.shape[1]
    err = np.zeros(n, dtype=np.int64)
    y = np.empty((3, p_all), dtype=points.dtype)
    tiny_arr = np.empty(1, dtype=points.dtype)
    tiny_arr[0] = 1e-30
    tiny = tiny_arr[0]
    for i in range(n):
        r0, r1, r2 = ref[i, 0], ref[i, 1], ref[i, 2]
        cnt = 0
        mean_y2 = 0.0
        for j in range(p_all):
            if mask[i, j]:
                a0 = points[i, j, 0] - r0
                a1 = points[i, j, 1] - r1
                a2 = points[i, j, 2] - r2
                if not (math.isfinite(a0) and math.isfinite(a1) and math.isfinite(a2)):
                    err[i] = 1
                y[0, cnt], y[1, cnt], y[2, cnt] = a0, a1, a2
                mean_y2 += a0 * a0 + a1 * a1 + a2 * a2
                cnt += 1
        if err[i] != 0:
            continue
        mean_y2 /= max(cnt, 1)
        nr = 0
        for j in range(k):
            if types[i, j] != FIX:
                for c in range(3):
                    if not math.isfinite(axis[i, j, c]):
                        err[i] = 2
            if types[i, j] == REV:
                nr += 1
                for c in range(3):
                    if not math.isfinite(pivot[i, j, c]):
                        err[i] = 3
        if err[i] != 0:
            continue
        u = np.empty((3, nr), dtype=points.dtype)
        uq = np.empty((3, nr), dtype=points.dtype)
        qn2 = np.empty(nr)
        ridx = np.empty(nr, dtype=np.int64)
        a = 0
        for j in range(k):
            if types[i, j] == REV:
                u0, u1, u2 = axis[i, j, 0], axis[i, j, 1], axis[i, j, 2]
                q0, q1, q2 = pivot[i, j, 0] - r0, pivot[i, j, 1] - r1, pivot[i, j, 2] - r2
                u[0, a], u[1, a], u[2, a] = u0, u1, u2
                uq[0, a] = u1 * q2 - u2 * q1
                uq[1, a] = u2 * q0 - u0 * q2
                uq[2, a] = u0 * q1 - u1 * q0
                qn2[a] = q0 * q0 + q1 * q1 + q2 * q2
                ridx[a] = j
                a += 1
        s = np.zeros(nr, dtype=points.dtype)
        if cnt > 0 and nr > 0:
            _axis_distance_sums(y[:, :cnt], u, uq, s, tiny)
        w0 = w1 = w2 = 0.0  # omega
        v0 = v1 = v2 = 0.0
        for a in range(nr):
            sk = s[a] / max(cnt, 1)
            if cnt > 0 and sk > rel_tol * math.sqrt(mean_y2 + qn2[a]):
                ak = math.exp(lw[i, ridx[a]]) / sk
                w0 += ak * u[0, a]
                w1 += ak * u[1, a]
                w2 += ak * u[2, a]
                v0 -= ak * uq[0, a]
                v1 -= ak * uq[1, a]
                v2 -= ak * uq[2, a]
        if cnt > 0:
            for j in range(k):
                if types[i, j] == PRI:
                    u0, u1, u2 = axis[i, j, 0], axis[i, j, 1], axis[i, j, 2]
                    sk = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
                    if sk > 0:
                        ak = math.exp(lw[i, j]) / sk
                        v0 += ak * u0
                        v1 += ak * u1
                        v2 += ak * u2
        for j in range(p_all):
            if mask[i, j]:
                a0 = points[i, j, 0] - r0
                a1 = points[i, j, 1] - r1
                a2 = points[i, j, 2] - r2
                out[i, j, 0] = w1 * a2 - w2 * a1 + v0
                out[i, j, 1] = w2 * a0 - w0 * a2 + v1
                out[i, j, 2] = w0 * a1 - w1 * a0 + v2
            else:
                out[i, j, 0] = 0.0
                out[i, j, 1] = 0.0
                out[i, j, 2] = 0.0
    return err
