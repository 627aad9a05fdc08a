"""Compiled kernels (Numba): the data-driven proposal's density and constants.

The torch twin is :mod:`hiddenkin.articulation.moves` (data_log_q, data_proposal); tests
compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hiddenkin.articulation.fused.common import REV

__all__ = ["log_q", "proposal_constants", "proposal_log_density_kernel"]


@njit(cache=True, error_model="numpy")
def log_q(tp, a, q, centre, consts, opening_only):
    """log density of the data-driven independence proposal at one particle.

    Component ``c`` contributes ``qa + qb[c] (u . mu) - qc[c] |p - centre|^2`` (revolute:
    ``qa = qa_rev[c]``, with the pivot term; otherwise ``qa_pri[c]``); see
    :func:`proposal_constants`. ``a``, ``q``: the particle's axis and pivot (3-tuples);
    ``centre = (rev_axis, rev_pivot, pri_axis, reference)``, the fitted screw axis;
    ``consts = (qa_rev, qa_pri, qb, qc)``.
    """
    a0, a1, a2 = a
    q0, q1, q2 = q
    rev_axis, rev_pivot, pri_axis, ref = centre
    qa_rev, qa_pri, qb, qc = consts
    rev = tp == REV
    if rev:
        m0, m1, m2 = rev_axis[0], rev_axis[1], rev_axis[2]
    else:
        m0, m1, m2 = pri_axis[0], pri_axis[1], pri_axis[2]
    d2 = 0.0
    if rev:
        e0, e1, e2 = rev_pivot[0] - ref[0], rev_pivot[1] - ref[1], rev_pivot[2] - ref[2]
        de = e0 * a0 + e1 * a1 + e2 * a2
        f0 = q0 - (ref[0] + e0 - de * a0)
        f1 = q1 - (ref[1] + e1 - de * a1)
        f2 = q2 - (ref[2] + e2 - de * a2)
        d2 = f0 * f0 + f1 * f1 + f2 * f2
    dot = a0 * m0 + a1 * m1 + a2 * m2
    # Streaming log-sum-exp over the components; terms 700 below the running maximum
    # add nothing a float64 can hold and are skipped (exp would take a slow path).
    mx = -np.inf
    acc = 0.0
    for c in range(qb.shape[0]):
        lq = qa_rev[c] - qc[c] * d2 if rev else qa_pri[c]
        kd = qb[c] * dot
        if opening_only or qb[c] == 0.0:
            lq += kd
        else:  # the axis of either sign, equally likely
            hi = abs(kd)
            lq += hi + math.log1p(math.exp(-2.0 * hi)) - math.log(2.0)
        if lq > mx:
            acc = acc * math.exp(mx - lq) + 1.0 if mx > -np.inf else 1.0
            mx = lq
        elif lq - mx > -700.0:
            acc += math.exp(lq - mx)
    return mx + math.log(acc)


@njit(cache=True, error_model="numpy")
def proposal_constants(kap, sp, wide, wide_pivot):
    """Per-component constants of :func:`log_q`: the narrow von Mises-Fisher x planar
    Gaussian components sharing ``1 - wide``, then the wide one (uniform axis)."""
    n_comp = kap.shape[0]
    nc = n_comp + 1 if wide > 0 else n_comp
    qa_rev = np.empty(nc)
    qa_pri = np.empty(nc)
    qb = np.zeros(nc)
    qc = np.empty(nc)
    log_narrow = math.log((1 - wide) / n_comp)
    for c in range(n_comp):
        kc = kap[c]
        lck = math.log(kc) - math.log(2 * math.pi) - math.log1p(-math.exp(-2 * kc)) - kc
        qa_pri[c] = lck + log_narrow
        qa_rev[c] = qa_pri[c] - math.log(2 * math.pi * sp[c] * sp[c])
        qb[c] = kc
        qc[c] = 1.0 / (2 * sp[c] * sp[c])
    if wide > 0:
        qa_pri[n_comp] = math.log(wide) - math.log(4 * math.pi)
        qa_rev[n_comp] = qa_pri[n_comp] - math.log(2 * math.pi * wide_pivot * wide_pivot)
        qc[n_comp] = 1.0 / (2 * wide_pivot * wide_pivot)
    return qa_rev, qa_pri, qb, qc


@njit(cache=True, error_model="numpy")
def proposal_log_density_kernel(
    types, axis, pivot, rev_axis, rev_pivot, pri_axis, ref, kap, sp, wide, wide_pivot, opening_only
):
    """``(N, K)`` log density of the data-driven proposal (for tests against the tensor
    path); the centres are ``(N, 3)``."""
    n, k = types.shape
    qa_rev, qa_pri, qb, qc = proposal_constants(kap, sp, wide, wide_pivot)
    out = np.empty((n, k))
    for i in range(n):
        for j in range(k):
            out[i, j] = log_q(
                types[i, j],
                (axis[i, j, 0], axis[i, j, 1], axis[i, j, 2]),
                (pivot[i, j, 0], pivot[i, j, 1], pivot[i, j, 2]),
                (rev_axis[i], rev_pivot[i], pri_axis[i], ref[i]),
                (qa_rev, qa_pri, qb, qc),
                opening_only,
            )
    return out
