"""Fused CPU kernels of the belief update (Numba), one pass of compiled code per environment.

The tensor implementation in :mod:`hiddenkin.articulation.belief` and
:mod:`hiddenkin.articulation.fit` is written as batched torch operations, which on a CPU
costs a few microseconds of dispatch per operation: an anchored update issues about a
thousand of them, so at K = 200 it is bound by overhead, not arithmetic. The kernels here
compute the same quantities with the same formulas, particle by particle in compiled
loops:

* :func:`trimmed_stats_kernel`: the trimmed rigid fit and the inliers' sufficient
  statistics (:func:`hiddenkin.articulation.fit.trimmed_stats`). The rotation comes from
  Horn's quaternion method (the top eigenvector of a symmetric 4x4 matrix, by Jacobi
  sweeps), which gives the same optimal proper rotation as the SVD with the reflection
  fix, without needing LAPACK.
* :func:`update_kernel` (and :func:`update_kernel_parallel`, the environments spread over
  threads): the trimming, then the re-weighting with adaptive tempering, stratified
  resampling, and the Metropolis-Hastings sweeps of the anchored mode (``_anchored_update``
  in :mod:`hiddenkin.articulation.belief`).
* :func:`entropy_kernel` and :func:`flow_kernel`: the belief entropy (each pair's kernel
  evaluated once) and the flow (axis distances by direct cross products).

What differs from the tensor path, by design:

* Random numbers come from a xoshiro256+ generator per environment (normals by the
  ziggurat), seeded from one integer the caller draws from its ``torch.Generator``: the
  same seed gives the same result, on any number of threads, and an environment's update
  does not depend on which other environments share the batch.
* Each environment runs its own number of tempering levels and sweeps (the tensor path
  takes the batch's largest); for ``N = 1`` the two are the same algorithm.
* Trimming residuals are float64 (the tensor path uses float32), which can only move points
  that lie within round-off of the cut.

The kernels are compiled on first use and cached on disk (``cache=True``), so later
processes load them in well under a second. Sizes: ``N`` environments, ``K`` particles,
``M`` points.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from hiddenkin.articulation.layout import (
    CHI2_3_MEDIAN,
    LOG_2PI,
    O_ACCEPT_DATA,
    O_ACCEPT_RW,
    O_AXIS,
    O_FIRST_ESS,
    O_INLIER_FRACTION,
    O_LOG_WEIGHTS,
    O_LOGLIK,
    O_PIVOT,
    O_RESAMPLED,
    O_SIGMA,
    O_TYPES,
    O_USABLE,
    P_ESS_THRESHOLD,
    P_LOG_DQ_PRI,
    P_LOG_DQ_REV,
    P_MIN_TYPE_FRACTION,
    P_OCCAM,
    P_OPENING_ONLY,
    P_RW_AXIS,
    P_RW_PIVOT,
    P_TEMPERATURE,
    P_TEMPERING_ESS,
    P_WIDE,
    P_WIDE_PIVOT,
    ST_M,
    ST_ORIGIN,
    ST_SX,
    ST_SXX,
    ST_SXY,
    ST_SY,
    ST_SYY,
    ST_WXY,
    STATS_WIDTH,
    TRIM_OUTPUTS,
)

__all__ = [
    "trimmed_stats_kernel",
    "update_kernel_parallel",
    "log_likelihood_kernel",
    "stratified_resample_kernel",
    "kabsch_kernel",
    "screw_kernel",
    "entropy_kernel",
    "flow_kernel",
    "update_kernel",
    "proposal_log_density_kernel",
]

_REV, _PRI, _FIX = 0, 1, 2  # hiddenkin.articulation.joints.JointType (no torch import here)


# --- statistics and the rigid fit ---------------------------------------------------------


_FAST = {"reassoc", "contract", "nsz"}  # reorderable sums; NaN and inf keep their meaning


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _accumulate(xc, yc, w, origin, out):
    """Weighted sums of centred correspondences (``(3, M)`` each, zero where missing) into
    a packed stats row ``out``."""
    m = s0 = s1 = s2 = t0 = t1 = t2 = 0.0
    a00 = a01 = a02 = a10 = a11 = a12 = a20 = a21 = a22 = 0.0
    sxx = syy = 0.0
    for j in range(xc.shape[1]):
        wj = w[j]
        x0, x1, x2 = xc[0, j], xc[1, j], xc[2, j]
        y0, y1, y2 = yc[0, j], yc[1, j], yc[2, j]
        wx0, wx1, wx2 = wj * x0, wj * x1, wj * x2
        m += wj
        s0 += wx0
        s1 += wx1
        s2 += wx2
        t0 += wj * y0
        t1 += wj * y1
        t2 += wj * y2
        a00 += wx0 * y0
        a01 += wx0 * y1
        a02 += wx0 * y2
        a10 += wx1 * y0
        a11 += wx1 * y1
        a12 += wx1 * y2
        a20 += wx2 * y0
        a21 += wx2 * y1
        a22 += wx2 * y2
        sxx += wx0 * x0 + wx1 * x1 + wx2 * x2
        syy += wj * (y0 * y0 + y1 * y1 + y2 * y2)
    out[ST_M] = m
    out[ST_SX], out[ST_SX + 1], out[ST_SX + 2] = s0, s1, s2
    out[ST_SY], out[ST_SY + 1], out[ST_SY + 2] = t0, t1, t2
    out[ST_SXY], out[ST_SXY + 1], out[ST_SXY + 2] = a00, a01, a02
    out[ST_SXY + 3], out[ST_SXY + 4], out[ST_SXY + 5] = a10, a11, a12
    out[ST_SXY + 6], out[ST_SXY + 7], out[ST_SXY + 8] = a20, a21, a22
    out[ST_WXY] = a12 - a21
    out[ST_WXY + 1] = a20 - a02
    out[ST_WXY + 2] = a01 - a10
    out[ST_SXX] = sxx
    out[ST_SYY] = syy
    out[ST_ORIGIN] = origin[0]
    out[ST_ORIGIN + 1] = origin[1]
    out[ST_ORIGIN + 2] = origin[2]


@njit(cache=True, error_model="numpy", fastmath=_FAST)
def _residuals(xc, yc, r, t, r2):
    for j in range(xc.shape[1]):
        x0, x1, x2 = xc[0, j], xc[1, j], xc[2, j]
        e0 = yc[0, j] - (r[0, 0] * x0 + r[0, 1] * x1 + r[0, 2] * x2) - t[0]
        e1 = yc[1, j] - (r[1, 0] * x0 + r[1, 1] * x1 + r[1, 2] * x2) - t[1]
        e2 = yc[2, j] - (r[2, 0] * x0 + r[2, 1] * x1 + r[2, 2] * x2) - t[2]
        r2[j] = e0 * e0 + e1 * e1 + e2 * e2


@njit(cache=True, error_model="numpy")
def _top_eigvec4(a):
    """Eigenvector of the largest eigenvalue of a symmetric 4x4 matrix (cyclic Jacobi)."""
    a = a.copy()
    v = np.eye(4)
    scale = 0.0
    for i in range(4):
        for j in range(4):
            scale += a[i, j] * a[i, j]
    for _ in range(50):
        off = 0.0
        for p in range(3):
            for q in range(p + 1, 4):
                off += a[p, q] * a[p, q]
        if off <= 1e-32 * scale or off == 0.0:
            break
        for p in range(3):
            for q in range(p + 1, 4):
                apq = a[p, q]
                if apq == 0.0:
                    continue
                theta = (a[q, q] - a[p, p]) / (2.0 * apq)
                t = 1.0 / (abs(theta) + math.sqrt(theta * theta + 1.0))
                if theta < 0:
                    t = -t
                c = 1.0 / math.sqrt(t * t + 1.0)
                s = t * c
                for k in range(4):
                    akp, akq = a[k, p], a[k, q]
                    a[k, p] = c * akp - s * akq
                    a[k, q] = s * akp + c * akq
                for k in range(4):
                    apk, aqk = a[p, k], a[q, k]
                    a[p, k] = c * apk - s * aqk
                    a[q, k] = s * apk + c * aqk
                for k in range(4):
                    vkp, vkq = v[k, p], v[k, q]
                    v[k, p] = c * vkp - s * vkq
                    v[k, q] = s * vkp + c * vkq
    best = 0
    for i in range(1, 4):
        if a[i, i] > a[best, best]:
            best = i
    return v[:, best].copy()


@njit(cache=True, error_model="numpy")
def _kabsch_row(st, r, t):
    """Rigid motion ``y ~ R x + t`` about the stats' origin, from a packed stats row.

    Horn's method: with ``H = sum (x - cx)(y - cy)^T``, the rotation maximising
    ``tr(R H)`` is the unit quaternion of the largest eigenvalue of a symmetric 4x4 matrix
    of ``H``. The optimum is the same proper rotation as Kabsch's SVD with its reflection
    correction.
    """
    m = max(st[ST_M], 1e-300)
    cx0, cx1, cx2 = st[ST_SX] / m, st[ST_SX + 1] / m, st[ST_SX + 2] / m
    cy0, cy1, cy2 = st[ST_SY] / m, st[ST_SY + 1] / m, st[ST_SY + 2] / m
    h = np.empty((3, 3))
    for i in range(3):
        for j in range(3):
            h[i, j] = st[ST_SXY + 3 * i + j] - st[ST_SX + i] * st[ST_SY + j] / m
    sxx, sxy, sxz = h[0, 0], h[0, 1], h[0, 2]
    syx, syy, syz = h[1, 0], h[1, 1], h[1, 2]
    szx, szy, szz = h[2, 0], h[2, 1], h[2, 2]
    nmat = np.empty((4, 4))
    nmat[0, 0] = sxx + syy + szz
    nmat[0, 1] = syz - szy
    nmat[0, 2] = szx - sxz
    nmat[0, 3] = sxy - syx
    nmat[1, 1] = sxx - syy - szz
    nmat[1, 2] = sxy + syx
    nmat[1, 3] = szx + sxz
    nmat[2, 2] = -sxx + syy - szz
    nmat[2, 3] = syz + szy
    nmat[3, 3] = -sxx - syy + szz
    for i in range(4):
        for j in range(i):
            nmat[i, j] = nmat[j, i]
    q = _top_eigvec4(nmat)
    qn = math.sqrt(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3])
    w, x, y, z = q[0] / qn, q[1] / qn, q[2] / qn, q[3] / qn
    r[0, 0] = 1 - 2 * (y * y + z * z)
    r[0, 1] = 2 * (x * y - z * w)
    r[0, 2] = 2 * (x * z + y * w)
    r[1, 0] = 2 * (x * y + z * w)
    r[1, 1] = 1 - 2 * (x * x + z * z)
    r[1, 2] = 2 * (y * z - x * w)
    r[2, 0] = 2 * (x * z - y * w)
    r[2, 1] = 2 * (y * z + x * w)
    r[2, 2] = 1 - 2 * (x * x + y * y)
    t[0] = cy0 - (r[0, 0] * cx0 + r[0, 1] * cx1 + r[0, 2] * cx2)
    t[1] = cy1 - (r[1, 0] * cx0 + r[1, 1] * cx1 + r[1, 2] * cx2)
    t[2] = cy2 - (r[2, 0] * cx0 + r[2, 1] * cx1 + r[2, 2] * cx2)


@njit(cache=True, error_model="numpy")
def kabsch_kernel(stats):
    """``(N, 24)`` packed stats -> ``R`` ``(N, 3, 3)``, ``t`` ``(N, 3)`` about each origin."""
    n = stats.shape[0]
    r = np.empty((n, 3, 3))
    t = np.empty((n, 3))
    for i in range(n):
        _kabsch_row(stats[i], r[i], t[i])
    return r, t


@njit(cache=True, error_model="numpy")
def _trim_env(
    x, y, weights, use_weights, chi2_cut, min_scale, iterations, st, r, trans, residual, inliers
):
    """:func:`trimmed_stats_kernel` for one environment: ``x``, ``y`` ``(M, 3)``; writes the
    packed stats ``st``, rotation ``r``, world translation ``trans``, the residuals and the
    inlier mask; returns ``(scale, count, valid)``: the kept and the valid points."""
    m = x.shape[0]
    stride = max(1, -(-m // 1024))
    xc = np.empty((3, m))
    yc = np.empty((3, m))
    w = np.empty(m)
    wk = np.empty(m)
    r2 = np.empty(m)
    valid = np.empty(m, dtype=np.bool_)
    keep = np.empty(m, dtype=np.bool_)
    buf = np.empty(m // stride + 1)
    origin = np.zeros(3)
    t = np.zeros(3)
    cnt = 0
    for j in range(m):
        ok = True
        for d in range(3):
            if not (math.isfinite(x[j, d]) and math.isfinite(y[j, d])):
                ok = False
        wj = 1.0 if ok else 0.0
        if use_weights:
            wj *= weights[j]
        w[j] = wj
        valid[j] = wj > 0
        if valid[j]:
            cnt += 1
            for d in range(3):
                origin[d] += x[j, d]
    for d in range(3):
        origin[d] /= max(cnt, 1)
    for j in range(m):
        for d in range(3):
            if valid[j]:
                xc[d, j] = x[j, d] - origin[d]
                yc[d, j] = y[j, d] - origin[d]
            else:
                xc[d, j] = 0.0
                yc[d, j] = 0.0
        keep[j] = valid[j]
        wk[j] = w[j]
    scale = min_scale
    converged = False
    for _ in range(iterations + 1):
        _accumulate(xc, yc, wk, origin, st)
        _kabsch_row(st, r, t)
        _residuals(xc, yc, r, t, r2)
        nb = 0
        for j in range(0, m, stride):
            if keep[j]:
                buf[nb] = r2[j]
                nb += 1
        med = 0.0
        if nb > 0:
            kth = (nb - 1) // 2  # the lower median, as torch.nanmedian
            med = np.partition(buf[:nb], kth)[kth]
        scale = max(math.sqrt(med / CHI2_3_MEDIAN), min_scale)
        if math.isinf(chi2_cut):
            converged = True
            break
        lim = chi2_cut * scale * scale
        same = True
        for j in range(m):
            nk = valid[j] and r2[j] <= lim
            if nk != keep[j]:
                same = False
            keep[j] = nk
            wk[j] = w[j] if nk else 0.0
        if same:
            converged = True
            break
    if not converged:
        _accumulate(xc, yc, wk, origin, st)
    c = 0
    for j in range(m):
        residual[j] = math.sqrt(r2[j]) if valid[j] else np.nan
        inliers[j] = keep[j]
        if keep[j] and w[j] > 0:
            c += 1
    for a in range(3):
        trans[a] = (
            t[a] + origin[a] - (r[a, 0] * origin[0] + r[a, 1] * origin[1] + r[a, 2] * origin[2])
        )
    return scale, c, cnt


@njit(cache=True, error_model="numpy")
def _trim_outputs(n, m):
    return (
        np.zeros((n, STATS_WIDTH)),
        np.empty((n, 3, 3)),
        np.empty((n, 3)),
        np.empty((n, m), dtype=np.float32),
        np.zeros((n, m), dtype=np.bool_),
        np.empty(n),
        np.zeros(n, dtype=np.int64),
    )


@njit(cache=True, error_model="numpy")
def trimmed_stats_kernel(x, y, weights, use_weights, chi2_cut, min_scale, iterations):
    """Trimmed rigid fit and inlier statistics, per environment.

    Args:
        x, y: ``(N, M, 3)`` float arrays; non-finite where a point is missing.
        weights: ``(N, M)`` float64 non-negative weights (read only if ``use_weights``).
        chi2_cut, min_scale, iterations: as :func:`hiddenkin.articulation.fit.trimmed_stats`.

    Returns:
        packed stats ``(N, 24)``, rotation ``(N, 3, 3)``, world translation ``(N, 3)``,
        residual ``(N, M)`` float32 (NaN where invalid), inliers ``(N, M)`` bool, scale
        ``(N,)``, count ``(N,)`` int64.
    """
    n, m = x.shape[0], x.shape[1]
    stats, rot, trans, residual, inliers, scale, count = _trim_outputs(n, m)
    for i in range(n):
        wi = weights[i] if use_weights else weights[0]
        scale[i], count[i], _ = _trim_env(
            x[i],
            y[i],
            wi,
            use_weights,
            chi2_cut,
            min_scale,
            iterations,
            stats[i],
            rot[i],
            trans[i],
            residual[i],
            inliers[i],
        )
    return stats, rot, trans, residual, inliers, scale, count


# --- the likelihood -------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _loglik(st, tp, u0, u1, u2, p0, p1, p2, sig2, temp, occam, log_w_rev, log_w_pri, opening):
    """Tempered log-likelihood of one hypothesis (``fit.log_likelihood`` for one particle)."""
    m = st[ST_M]
    tr_sxy = st[ST_SXY] + st[ST_SXY + 4] + st[ST_SXY + 8]
    sdd = max(st[ST_SYY] - 2 * tr_sxy + st[ST_SXX], 0.0)
    if tp == _FIX:
        return -temp * sdd / (2 * sig2)
    nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / nu, u1 / nu, u2 / nu
    usx = u0 * st[ST_SX] + u1 * st[ST_SX + 1] + u2 * st[ST_SX + 2]
    usy = u0 * st[ST_SY] + u1 * st[ST_SY + 1] + u2 * st[ST_SY + 2]
    if tp == _REV:
        c0, c1, c2 = p0 - st[ST_ORIGIN], p1 - st[ST_ORIGIN + 1], p2 - st[ST_ORIGIN + 2]
        uwx = u0 * st[ST_WXY] + u1 * st[ST_WXY + 1] + u2 * st[ST_WXY + 2]
        csx = c0 * st[ST_SX] + c1 * st[ST_SX + 1] + c2 * st[ST_SX + 2]
        csy = c0 * st[ST_SY] + c1 * st[ST_SY + 1] + c2 * st[ST_SY + 2]
        uc = u0 * c0 + u1 * c1 + u2 * c2
        cc = c0 * c0 + c1 * c1 + c2 * c2
        s = st[ST_SXY : ST_SXY + 9]
        v0 = u0 * s[0] + u1 * s[3] + u2 * s[6]
        v1 = u0 * s[1] + u1 * s[4] + u2 * s[7]
        v2 = u0 * s[2] + u1 * s[5] + u2 * s[8]
        u_sxy_u = v0 * u0 + v1 * u1 + v2 * u2
        x0 = u1 * c2 - u2 * c1
        x1 = u2 * c0 - u0 * c2
        x2 = u0 * c1 - u1 * c0
        v_sd = (
            x0 * (st[ST_SY] - st[ST_SX])
            + x1 * (st[ST_SY + 1] - st[ST_SX + 1])
            + x2 * (st[ST_SY + 2] - st[ST_SX + 2])
        )
        mcc = m * cc
        tr_s = tr_sxy - csx - csy + mcc
        usu = u_sxy_u - uc * (usx + usy) + m * uc * uc
        a = tr_s - usu
        b = uwx - v_sd
        const_r = st[ST_SXX] + st[ST_SYY] - 2 * (csx + csy) + 2 * mcc - 2 * usu
        # At th* = atan2(b, a), a cos th* + b sin th* = sqrt(a^2 + b^2); when the opening
        # constraint cuts th* < 0 (b < 0) the optimum is th = 0 (a > 0) or pi: |a|.
        if opening and b < 0:
            ab = abs(a)
        else:
            ab = math.sqrt(a * a + b * b)
        sse = max(const_r - 2 * ab, 0.0)
        curv = 2 * ab
        log_width = log_w_rev
    else:
        usd = usy - usx
        t = usd / max(m, 1e-300)
        if opening and t < 0:
            t = 0.0
        sse = max(sdd - 2 * t * usd + m * t * t, 0.0)
        curv = 2 * m
        log_width = log_w_pri
    ll = -temp * sse / (2 * sig2)
    if occam == 1:
        lam = max(temp * curv / (2 * sig2), 1e-300)
        ll += min(0.5 * (LOG_2PI - math.log(lam)) - log_width, 0.0)
    elif occam == 2:
        ll -= 0.5 * math.log(max(3 * m, 1.0))
    return ll


@njit(cache=True, error_model="numpy")
def _score(
    st_new,
    st_prev,
    with_prev,
    beta,
    tp,
    u0,
    u1,
    u2,
    p0,
    p1,
    p2,
    sig2_new,
    sig2_prev,
    temp,
    occam,
    log_w_rev,
    log_w_pri,
    opening,
):
    """A candidate's log-likelihoods of the previous and the new frame, and the tempered
    target ``(1 - beta) ll_prev + beta ll_new`` (``ll_prev = 0`` without ``with_prev``)."""
    ln = _loglik(
        st_new, tp, u0, u1, u2, p0, p1, p2, sig2_new, temp, occam, log_w_rev, log_w_pri, opening
    )
    lp = 0.0
    if with_prev:
        lp = _loglik(
            st_prev,
            tp,
            u0,
            u1,
            u2,
            p0,
            p1,
            p2,
            sig2_prev,
            temp,
            occam,
            log_w_rev,
            log_w_pri,
            opening,
        )
    return lp, ln, (1 - beta) * lp + beta * ln


@njit(cache=True, error_model="numpy")
def log_likelihood_kernel(
    stats, types, axis, pivot, sigma, temp, occam, log_w_rev, log_w_pri, opening
):
    """``(N, K)`` log-likelihoods of every particle (for tests against the tensor path)."""
    n, k = types.shape
    out = np.empty((n, k))
    for i in range(n):
        sig2 = sigma[i] * sigma[i]
        for j in range(k):
            out[i, j] = _loglik(
                stats[i],
                types[i, j],
                axis[i, j, 0],
                axis[i, j, 1],
                axis[i, j, 2],
                pivot[i, j, 0],
                pivot[i, j, 1],
                pivot[i, j, 2],
                sig2,
                temp,
                occam,
                log_w_rev,
                log_w_pri,
                opening,
            )
    return out


# --- weights, resampling, tempering -------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _normalise(lw):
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
def _ess_shifted(lw, incr, delta):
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
def _tempering_step(lw, incr, room, target_ess):
    if _ess_shifted(lw, incr, room) >= target_ess:
        return room
    lo, hi = 0.0, room
    for _ in range(12):
        mid = (lo + hi) / 2
        if _ess_shifted(lw, incr, mid) >= target_ess:
            lo = mid
        else:
            hi = mid
    return max(lo, room * 1e-3)


@njit(cache=True, error_model="numpy")
def _resample_env(types, lw, u0, min_type_fraction):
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
        p, w = _resample_env(types[i], lw[i], u0[i], min_type_fraction)
        parent[i] = p
        new_lw[i] = w
    return parent, new_lw


# --- screw axis of the rigid fit (the data-driven proposal's centre) ----------------------


@njit(cache=True, error_model="numpy")
def _screw(r, t, ref, axis_out, pivot_out):
    s0 = r[2, 1] - r[1, 2]
    s1 = r[0, 2] - r[2, 0]
    s2 = r[1, 0] - r[0, 1]
    tr = r[0, 0] + r[1, 1] + r[2, 2]
    nrm = math.sqrt(s0 * s0 + s1 * s1 + s2 * s2)
    angle = math.atan2(nrm / 2, (tr - 1) / 2)
    if angle > 3.0:
        # Near pi the skew part vanishes: the axis from the symmetric part.
        best, best_n = 0, -1.0
        for j in range(3):
            cn = 0.0
            for i in range(3):
                v = (r[i, j] + r[j, i]) / 2 - ((tr - 1) / 2 if i == j else 0.0)
                cn += v * v
            if cn > best_n:
                best, best_n = j, cn
        a = np.empty(3)
        for i in range(3):
            a[i] = (r[i, best] + r[best, i]) / 2 - ((tr - 1) / 2 if i == best else 0.0)
        an = max(math.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2]), 1e-300)
        sgn = -1.0 if (a[0] * s0 + a[1] * s1 + a[2] * s2) < 0 else 1.0
        ax0, ax1, ax2 = sgn * a[0] / an, sgn * a[1] / an, sgn * a[2] / an
    elif nrm > 1e-12:
        ax0, ax1, ax2 = s0 / nrm, s1 / nrm, s2 / nrm
    else:
        ax0, ax1, ax2 = 0.0, 0.0, 1.0
    slide = t[0] * ax0 + t[1] * ax1 + t[2] * ax2
    tp0, tp1, tp2 = t[0] - slide * ax0, t[1] - slide * ax1, t[2] - slide * ax2
    if angle > 1e-9:
        half = angle / 2
        cot = math.cos(half) / max(math.sin(half), 1e-12)
        q0 = 0.5 * (tp0 + cot * (ax1 * tp2 - ax2 * tp1))
        q1 = 0.5 * (tp1 + cot * (ax2 * tp0 - ax0 * tp2))
        q2 = 0.5 * (tp2 + cot * (ax0 * tp1 - ax1 * tp0))
    else:
        q0, q1, q2 = ref[0], ref[1], ref[2]
    s = (ref[0] - q0) * ax0 + (ref[1] - q1) * ax1 + (ref[2] - q2) * ax2
    axis_out[0], axis_out[1], axis_out[2] = ax0, ax1, ax2
    pivot_out[0], pivot_out[1], pivot_out[2] = q0 + s * ax0, q1 + s * ax1, q2 + s * ax2


@njit(cache=True, error_model="numpy")
def screw_kernel(rot, trans, ref):
    """Screw axis ``(N, 3)`` and pivot ``(N, 3)`` (closest to ``ref``) of rigid motions."""
    n = rot.shape[0]
    axis = np.empty((n, 3))
    pivot = np.empty((n, 3))
    for i in range(n):
        _screw(rot[i], trans[i], ref[i], axis[i], pivot[i])
    return axis, pivot


# --- random numbers -------------------------------------------------------------------------
# xoshiro256+ (Blackman & Vigna) for uniforms, Marsaglia and Tsang's ziggurat for normals:
# several times faster than Numba's np.random here, and the state is per environment.

_U64 = np.uint64


@njit(cache=True, error_model="numpy")
def _splitmix(x):
    x = x + _U64(0x9E3779B97F4A7C15)
    z = x
    z = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> _U64(27))) * _U64(0x94D049BB133111EB)
    return x, z ^ (z >> _U64(31))


@njit(cache=True, error_model="numpy")
def _rng_seed(state, seed, stream):
    x = _U64(seed) * _U64(0x100000001B3) + _U64(stream)
    for i in range(4):
        x, z = _splitmix(x)
        state[i] = z


@njit(cache=True, error_model="numpy")
def _next64(s):
    """Next 64 bits of the xoshiro256+ state ``s[:4]``."""
    result = s[0] + s[3]
    t = s[1] << _U64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = (s[3] << _U64(45)) | (s[3] >> _U64(19))
    return result


@njit(cache=True, error_model="numpy")
def _uniform(s):
    """Uniform on [0, 1) (53 bits)."""
    return float(_next64(s) >> _U64(11)) * (1.0 / 9007199254740992.0)


def _ziggurat_tables():
    """Marsaglia & Tsang's 128-layer ziggurat for the standard normal (2000)."""
    dn, vn, m1 = 3.442619855899, 9.91256303526217e-3, 2147483648.0
    kn, wn, fn = np.zeros(128), np.zeros(128), np.zeros(128)
    q = vn / math.exp(-0.5 * dn * dn)
    kn[0] = (dn / q) * m1
    wn[0], wn[127] = q / m1, dn / m1
    fn[0], fn[127] = 1.0, math.exp(-0.5 * dn * dn)
    tn = dn
    for i in range(126, 0, -1):
        dn = math.sqrt(-2.0 * math.log(vn / dn + math.exp(-0.5 * dn * dn)))
        kn[i + 1] = (dn / tn) * m1
        tn = dn
        fn[i] = math.exp(-0.5 * dn * dn)
        wn[i] = dn / m1
    return kn, wn, fn


_ZIG_K, _ZIG_W, _ZIG_F = _ziggurat_tables()
_ZIG_R = 3.442619855899


@njit(cache=True, error_model="numpy")
def _normal(s):
    """Standard normal by the ziggurat: one 64-bit draw gives the layer (low 7 bits) and a
    signed 32-bit abscissa (high bits), so the two are independent; the rare draws outside
    a layer's rectangle take the exact wedge or tail test."""
    kn, wn, fn = _ZIG_K, _ZIG_W, _ZIG_F
    while True:
        bits = _next64(s)
        iz = int(bits & _U64(127))
        hz = float(np.int64(bits >> _U64(32))) - 2147483648.0
        if abs(hz) < kn[iz]:
            return hz * wn[iz]
        x = hz * wn[iz]
        if iz == 0:  # the tail beyond r
            while True:
                xt = -math.log(1.0 - _uniform(s)) / _ZIG_R
                yt = -math.log(1.0 - _uniform(s))
                if yt + yt >= xt * xt:
                    break
            return _ZIG_R + xt if hz > 0 else -_ZIG_R - xt
        if fn[iz] + _uniform(s) * (fn[iz - 1] - fn[iz]) < math.exp(-0.5 * x * x):
            return x


# --- proposals ------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _unit_normal3(rs, out):
    while True:
        g0 = _normal(rs)
        g1 = _normal(rs)
        g2 = _normal(rs)
        n = math.sqrt(g0 * g0 + g1 * g1 + g2 * g2)
        if n > 1e-12:
            out[0], out[1], out[2] = g0 / n, g1 / n, g2 / n
            return


@njit(cache=True, error_model="numpy")
def _plane_noise(rs, u0, u1, u2, s, out):
    g0 = _normal(rs)
    g1 = _normal(rs)
    g2 = _normal(rs)
    d = g0 * u0 + g1 * u1 + g2 * u2
    out[0], out[1], out[2] = (g0 - d * u0) * s, (g1 - d * u1) * s, (g2 - d * u2) * s


@njit(cache=True, error_model="numpy")
def _log_q(
    tp,
    a0,
    a1,
    a2,
    q0,
    q1,
    q2,
    rev_axis,
    rev_pivot,
    pri_axis,
    ref,
    qa_rev,
    qa_pri,
    qb,
    qc,
    opening_only,
):
    """log density of the data-driven independence proposal at one particle.

    Component ``c`` contributes ``qa + qb[c] (u . mu) - qc[c] |p - centre|^2`` (revolute:
    ``qa = qa_rev[c]``, with the pivot term; otherwise ``qa_pri[c]``); see
    :func:`_proposal_constants`.
    """
    rev = tp == _REV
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
def _proposal_constants(kap, sp, wide, wide_pivot):
    """Per-component constants of :func:`_log_q`: the narrow von Mises-Fisher x planar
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


# --- the anchored update --------------------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _anchored_env(
    i, active, belief, scored, prev, motion, fparams, consts, proposal, levels, seed, out
):
    """Re-weight, temper, resample and move the particles of environment ``i`` (if active),
    writing row ``i`` of the outputs; its random numbers come from stream ``i`` of ``seed``.

    Args (tuples are unpacked below, in the order given):
        i: the environment's row.
        active: ``(N,)`` bool, environments with usable data (the others pass through).
        belief: ``(types, axis, pivot, reference, log_weights, loglik)`` inputs.
        scored: ``(stats, sigma)`` of the new frame (packed rows, ``layout.ST_*``).
        prev: ``(stats, sigma, has_prev)`` of the frame ``loglik`` refers to.
        motion: ``(rotation, translation)`` of the trimmed rigid fit, anchor to now.
        fparams: ``(PARAMS_WIDTH,)`` numeric settings, indexed by ``layout.P_*``.
        consts: ``(qa_rev, qa_pri, qb, qc)``, :func:`_proposal_constants`.
        proposal: ``(kap, sp)``, the data-driven proposal's concentrations and spreads.
        levels: ``(max_levels, sweeps_plain, sweeps_resampled)``.
        seed: the random stream's seed (this environment draws from stream ``i``).
        out: the update kernel's outputs (``layout.O_*``); row ``i`` of types, axis, pivot,
            log-weights, the new frame's log-likelihood per particle, the ESS of the
            untempered re-weighting, whether the environment resampled, and the
            random-walk and data-driven acceptance rates of its last level is written.
    """
    types_in, axis_in, pivot_in, ref, lw_in, loglik_in = belief
    st_new, sig_new = scored
    st_prev, sig_prev, has_prev = prev
    rot, trans = motion
    qa_rev, qa_pri, qb, qc = consts
    kap, sp = proposal
    max_levels, sweeps_plain, sweeps_resampled = levels
    types_out, axis_out, pivot_out = out[O_TYPES], out[O_AXIS], out[O_PIVOT]
    lw_out, ll_out, first_ess = out[O_LOG_WEIGHTS], out[O_LOGLIK], out[O_FIRST_ESS]
    resampled, acc_rw_out, acc_dd_out = out[O_RESAMPLED], out[O_ACCEPT_RW], out[O_ACCEPT_DATA]
    k = types_in.shape[1]
    temp, occam = fparams[P_TEMPERATURE], int(fparams[P_OCCAM])
    lw_rev, lw_pri = fparams[P_LOG_DQ_REV], fparams[P_LOG_DQ_PRI]
    opening = fparams[P_OPENING_ONLY] != 0.0
    ess_threshold, tempering_ess = fparams[P_ESS_THRESHOLD], fparams[P_TEMPERING_ESS]
    min_frac = fparams[P_MIN_TYPE_FRACTION]
    rw_axis, rw_pivot = fparams[P_RW_AXIS], fparams[P_RW_PIVOT]
    wide, wide_pivot = fparams[P_WIDE], fparams[P_WIDE_PIVOT]
    n_comp = qb.shape[0] - (1 if wide > 0 else 0)

    tp = np.empty(k, dtype=np.int64)
    ax = np.empty((k, 3))
    pv = np.empty((k, 3))
    lw = np.empty(k)
    c0 = np.empty(k)
    c1 = np.empty(k)
    incr = np.empty(k)
    rev_axis = np.empty(3)
    rev_pivot = np.empty(3)
    pri_axis = np.empty(3)
    cand = np.empty(3)
    noise = np.empty(3)
    tmp_tp = np.empty(k, dtype=np.int64)
    tmp_ax = np.empty((k, 3))
    tmp_pv = np.empty((k, 3))
    tmp_c0 = np.empty(k)
    tmp_c1 = np.empty(k)
    rs = np.empty(4, dtype=np.uint64)

    for j in range(k):
        tp[j] = types_in[i, j]
        lw[j] = lw_in[i, j]
        for d in range(3):
            ax[j, d] = axis_in[i, j, d]
            pv[j, d] = pivot_in[i, j, d]
    if not active[i]:
        for j in range(k):
            incr[j] = 0.0
        first_ess[i] = _ess_shifted(lw, incr, 0.0)
        for j in range(k):
            types_out[i, j] = tp[j]
            lw_out[i, j] = lw[j]
            ll_out[i, j] = loglik_in[i, j]
            for d in range(3):
                axis_out[i, j, d] = ax[j, d]
                pivot_out[i, j, d] = pv[j, d]
        return
    _rng_seed(rs, seed, i)
    sn = st_new[i]
    sgn2 = sig_new[i] * sig_new[i]
    sp_row = st_prev[i]
    sgp2 = sig_prev[i] * sig_prev[i]
    r_i = ref[i]
    for j in range(k):
        c0[j] = loglik_in[i, j]
        c1[j] = _loglik(
            sn,
            tp[j],
            ax[j, 0],
            ax[j, 1],
            ax[j, 2],
            pv[j, 0],
            pv[j, 1],
            pv[j, 2],
            sgn2,
            temp,
            occam,
            lw_rev,
            lw_pri,
            opening,
        )
        incr[j] = c1[j] - c0[j]
    first_ess[i] = _ess_shifted(lw, incr, 1.0)
    # Proposal centres: the screw axis of the rigid fit, the mean displacement.
    _screw(rot[i], trans[i], r_i, rev_axis, rev_pivot)
    sd0 = sn[ST_SY] - sn[ST_SX]
    sd1 = sn[ST_SY + 1] - sn[ST_SX + 1]
    sd2 = sn[ST_SY + 2] - sn[ST_SX + 2]
    sdn = math.sqrt(sd0 * sd0 + sd1 * sd1 + sd2 * sd2)
    if sdn > 1e-12:
        pri_axis[0], pri_axis[1], pri_axis[2] = sd0 / sdn, sd1 / sdn, sd2 / sdn
    else:
        pri_axis[0], pri_axis[1], pri_axis[2] = rev_axis[0], rev_axis[1], rev_axis[2]
    beta = 0.0
    target_ess = ess_threshold * k
    temper_ess = tempering_ess * k
    n_rw = 0.0
    n_dd = 0.0
    for level in range(max_levels):
        room = 1.0 - beta
        for j in range(k):
            incr[j] = c1[j] - c0[j]
        if level == max_levels - 1:
            delta = room
        else:
            delta = _tempering_step(lw, incr, room, temper_ess)
        for j in range(k):
            lw[j] += delta * incr[j]
        _normalise(lw)
        beta = 1.0 if room - delta <= 1e-12 else beta + delta
        for j in range(k):
            incr[j] = 0.0
        ess = _ess_shifted(lw, incr, 0.0)
        do_res = ess < target_ess or beta < 1.0
        if do_res:
            u0 = _uniform(rs)
            parent, new_lw = _resample_env(tp, lw, u0, min_frac)
            for j in range(k):
                p = parent[j]
                tmp_tp[j] = tp[p]
                tmp_c0[j] = c0[p]
                tmp_c1[j] = c1[p]
                for d in range(3):
                    tmp_ax[j, d] = ax[p, d]
                    tmp_pv[j, d] = pv[p, d]
            for j in range(k):
                tp[j] = tmp_tp[j]
                c0[j] = tmp_c0[j]
                c1[j] = tmp_c1[j]
                lw[j] = new_lw[j]
                for d in range(3):
                    ax[j, d] = tmp_ax[j, d]
                    pv[j, d] = tmp_pv[j, d]
            resampled[i] = True
        need_prev = beta < 1.0
        sweeps = sweeps_resampled if do_res else sweeps_plain
        b = beta
        n_moving = 0
        n_rw = 0.0
        n_dd = 0.0
        for j in range(k):
            t_j = tp[j]
            if t_j == _FIX:
                continue
            n_moving += 1
            a0, a1, a2 = ax[j, 0], ax[j, 1], ax[j, 2]
            q0, q1, q2 = pv[j, 0], pv[j, 1], pv[j, 2]
            cur_c0, cur_c1 = c0[j], c1[j]
            ll = (1 - b) * cur_c0 + b * cur_c1
            lq_c = _log_q(
                t_j,
                a0,
                a1,
                a2,
                q0,
                q1,
                q2,
                rev_axis,
                rev_pivot,
                pri_axis,
                r_i,
                qa_rev,
                qa_pri,
                qb,
                qc,
                opening,
            )
            is_rev = t_j == _REV
            for _ in range(sweeps):
                # Random walk: axis on the sphere, pivot in the plane normal to it.
                sc = 5.0 if _uniform(rs) < 0.5 else 1.0
                s_ax = rw_axis * sc
                s_pv = rw_pivot * sc
                b0 = a0 + s_ax * _normal(rs)
                b1 = a1 + s_ax * _normal(rs)
                b2 = a2 + s_ax * _normal(rs)
                bn = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
                b0, b1, b2 = b0 / bn, b1 / bn, b2 / bn
                if is_rev:
                    e0, e1, e2 = q0 - r_i[0], q1 - r_i[1], q2 - r_i[2]
                    de = e0 * b0 + e1 * b1 + e2 * b2
                    f0 = r_i[0] + e0 - de * b0
                    f1 = r_i[1] + e1 - de * b1
                    f2 = r_i[2] + e2 - de * b2
                    _plane_noise(rs, b0, b1, b2, s_pv, noise)
                    r0, r1, r2_ = f0 + noise[0], f1 + noise[1], f2 + noise[2]
                    e0, e1, e2 = r0 - r_i[0], r1 - r_i[1], r2_ - r_i[2]
                    de = e0 * a0 + e1 * a1 + e2 * a2
                    g0 = q0 - (r_i[0] + e0 - de * a0)
                    g1 = q1 - (r_i[1] + e1 - de * a1)
                    g2 = q2 - (r_i[2] + e2 - de * a2)
                    log_ratio = (
                        noise[0] * noise[0]
                        + noise[1] * noise[1]
                        + noise[2] * noise[2]
                        - (g0 * g0 + g1 * g1 + g2 * g2)
                    ) / (2 * s_pv * s_pv)
                else:
                    r0, r1, r2_ = q0, q1, q2
                    log_ratio = 0.0
                p0_, n0, ll_new = _score(
                    sn,
                    sp_row,
                    need_prev and has_prev,
                    b,
                    t_j,
                    b0,
                    b1,
                    b2,
                    r0,
                    r1,
                    r2_,
                    sgn2,
                    sgp2,
                    temp,
                    occam,
                    lw_rev,
                    lw_pri,
                    opening,
                )
                if math.log(_uniform(rs)) < ll_new - ll + log_ratio:
                    a0, a1, a2, q0, q1, q2 = b0, b1, b2, r0, r1, r2_
                    cur_c0, cur_c1, ll = p0_, n0, ll_new
                    lq_c = _log_q(
                        t_j,
                        a0,
                        a1,
                        a2,
                        q0,
                        q1,
                        q2,
                        rev_axis,
                        rev_pivot,
                        pri_axis,
                        r_i,
                        qa_rev,
                        qa_pri,
                        qb,
                        qc,
                        opening,
                    )
                    n_rw += 1.0
                # Data-driven independence proposal around the fitted screw axis.
                comp = min(int(_uniform(rs) * n_comp), n_comp - 1)
                if is_rev:
                    m0, m1, m2 = rev_axis[0], rev_axis[1], rev_axis[2]
                else:
                    m0, m1, m2 = pri_axis[0], pri_axis[1], pri_axis[2]
                if not opening and _uniform(rs) < 0.5:
                    m0, m1, m2 = -m0, -m1, -m2
                if wide > 0 and _uniform(rs) < wide:
                    _unit_normal3(rs, cand)
                    s_p = wide_pivot
                else:
                    kc = kap[comp]
                    xi = _uniform(rs)
                    wv = 1 + math.log(xi + (1 - xi) * math.exp(-2 * kc)) / kc
                    wv = min(max(wv, -1.0), 1.0)
                    h0 = _normal(rs)
                    h1 = _normal(rs)
                    h2 = _normal(rs)
                    dh = h0 * m0 + h1 * m1 + h2 * m2
                    h0, h1, h2 = h0 - dh * m0, h1 - dh * m1, h2 - dh * m2
                    hn = max(math.sqrt(h0 * h0 + h1 * h1 + h2 * h2), 1e-12)
                    sw = math.sqrt(max(1 - wv * wv, 0.0))
                    o0 = wv * m0 + sw * h0 / hn
                    o1 = wv * m1 + sw * h1 / hn
                    o2 = wv * m2 + sw * h2 / hn
                    on = math.sqrt(o0 * o0 + o1 * o1 + o2 * o2)
                    cand[0], cand[1], cand[2] = o0 / on, o1 / on, o2 / on
                    s_p = sp[comp]
                b0, b1, b2 = cand[0], cand[1], cand[2]
                if is_rev:
                    e0 = rev_pivot[0] - r_i[0]
                    e1 = rev_pivot[1] - r_i[1]
                    e2 = rev_pivot[2] - r_i[2]
                    de = e0 * b0 + e1 * b1 + e2 * b2
                    _plane_noise(rs, b0, b1, b2, s_p, noise)
                    r0 = r_i[0] + e0 - de * b0 + noise[0]
                    r1 = r_i[1] + e1 - de * b1 + noise[1]
                    r2_ = r_i[2] + e2 - de * b2 + noise[2]
                else:
                    r0, r1, r2_ = r_i[0], r_i[1], r_i[2]
                p0_, n0, ll_new = _score(
                    sn,
                    sp_row,
                    need_prev and has_prev,
                    b,
                    t_j,
                    b0,
                    b1,
                    b2,
                    r0,
                    r1,
                    r2_,
                    sgn2,
                    sgp2,
                    temp,
                    occam,
                    lw_rev,
                    lw_pri,
                    opening,
                )
                lq_new = _log_q(
                    t_j,
                    b0,
                    b1,
                    b2,
                    r0,
                    r1,
                    r2_,
                    rev_axis,
                    rev_pivot,
                    pri_axis,
                    r_i,
                    qa_rev,
                    qa_pri,
                    qb,
                    qc,
                    opening,
                )
                if math.log(_uniform(rs)) < ll_new - ll + lq_c - lq_new:
                    a0, a1, a2, q0, q1, q2 = b0, b1, b2, r0, r1, r2_
                    cur_c0, cur_c1, ll, lq_c = p0_, n0, ll_new, lq_new
                    n_dd += 1.0
            ax[j, 0], ax[j, 1], ax[j, 2] = a0, a1, a2
            pv[j, 0], pv[j, 1], pv[j, 2] = q0, q1, q2
            c0[j], c1[j] = cur_c0, cur_c1
        nm = max(n_moving, 1) * max(sweeps, 1)
        n_rw /= nm
        n_dd /= nm
        if beta >= 1.0:
            break
    acc_rw_out[i] = n_rw
    acc_dd_out[i] = n_dd
    for j in range(k):
        types_out[i, j] = tp[j]
        lw_out[i, j] = lw[j]
        ll_out[i, j] = c1[j]
        for d in range(3):
            axis_out[i, j, d] = ax[j, d]
            pivot_out[i, j, d] = pv[j, d]


# --- entropy ----------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", fastmath=_FAST)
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
            dim = 6 if branch == _REV else 3
            intrinsic = 4 if branch == _REV else 2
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


# --- flow -------------------------------------------------------------------------------------


@njit(cache=True, error_model="numpy", fastmath=_FAST)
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
            if types[i, j] != _FIX:
                for c in range(3):
                    if not math.isfinite(axis[i, j, c]):
                        err[i] = 2
            if types[i, j] == _REV:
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
            if types[i, j] == _REV:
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
                if types[i, j] == _PRI:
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


# --- one anchored update, start to end ------------------------------------------------------


@njit(cache=True, error_model="numpy")
def _update_outputs(n, m, k):
    return _trim_outputs(n, m) + (
        np.empty(n, dtype=np.bool_),  # usable
        np.empty(n),  # sigma
        np.empty(n),  # inlier fraction
        np.empty((n, k), dtype=np.int64),  # types
        np.empty((n, k, 3)),  # axis
        np.empty((n, k, 3)),  # pivot
        np.empty((n, k)),  # log-weights
        np.empty((n, k)),  # log-likelihood
        np.empty(n),  # first ESS
        np.zeros(n, dtype=np.bool_),  # resampled
        np.zeros(n),  # random-walk acceptance
        np.zeros(n),  # data-driven acceptance
    )


@njit(cache=True, error_model="numpy")
def _update_env(
    i, tracks, trim, min_points, noise, belief, prev, fparams, consts, proposal, levels, seed, out
):
    """Environment ``i`` of :func:`update_kernel`: trimming and statistics, the usability
    test and sigma, then the anchored update."""
    chi2_cut, min_scale, iterations = trim
    x, y = tracks
    sigma_fixed, floor, shared = noise
    stats, rot, trans, residual, inliers, scale, count = out[:TRIM_OUTPUTS]
    usable, sigma, frac = out[O_USABLE], out[O_SIGMA], out[O_INLIER_FRACTION]
    scale[i], count[i], n_valid = _trim_env(
        x[i],
        y[i],
        np.empty(0),
        False,
        chi2_cut,
        min_scale,
        iterations,
        stats[i],
        rot[i],
        trans[i],
        residual[i],
        inliers[i],
    )
    w = max(stats[i, ST_M], 1e-300)
    spread2 = stats[i, ST_SXX] / w - (
        stats[i, ST_SX] ** 2 + stats[i, ST_SX + 1] ** 2 + stats[i, ST_SX + 2] ** 2
    ) / (w * w)
    usable[i] = count[i] >= min_points and spread2 > 1e-12
    sigma[i] = sigma_fixed if sigma_fixed > 0 else max(scale[i], floor)
    if shared > 0:  # an error shared by every point (BeliefConfig.shared_sigma)
        sigma[i] = np.sqrt(sigma[i] * sigma[i] + stats[i, ST_M] * shared * shared)
    frac[i] = count[i] / max(n_valid, 1)  # every kept point is valid
    _anchored_env(
        i, usable, belief, (stats, sigma), prev, (rot, trans), fparams, consts, proposal, levels,
        seed, out,
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def update_kernel(x, y, trim, min_points, noise, belief, prev, fparams, proposal, levels, seed):
    """One anchored update of every environment: :func:`trimmed_stats_kernel`, then the
    re-weighting, tempering, resampling and moves of :func:`_anchored_env`.

    Args:
        x, y: ``(N, M, 3)`` anchor and current positions (NaN where missing).
        trim: ``(chi2_cut, min_scale, iterations)``.
        min_points: an environment is usable with at least this many kept correspondences
            that are not all at one point; the others pass through unchanged.
        noise: ``(sigma_fixed, floor, shared)``: the noise std (``<= 0``: estimate it), the
            floor of the estimated std, and the std of an error shared by every point
            (``BeliefConfig.shared_sigma``, 0 for none).
        belief: ``(types, axis, pivot, reference, log_weights, loglik)`` float64 arrays.
        prev: packed statistics ``(N, STATS_WIDTH)``, sigma ``(N,)`` and ``has_prev`` of the
            frame ``loglik`` refers to (``has_prev`` False when no frame was scored yet).
        fparams: ``(PARAMS_WIDTH,)`` numeric settings, indexed by ``layout.P_*``.
        proposal: ``(kap, sp)``, see :func:`_proposal_constants`.
        levels: ``(max_levels, sweeps, sweeps_resampled)``.
        seed: environment ``i`` draws from stream ``i`` of this seed.

    Returns:
        A tuple indexed by ``layout.O_*``: the outputs of :func:`trimmed_stats_kernel`,
        then ``usable``, ``sigma`` and the inlier fraction of the valid tracks, then
        types, axis, pivot, log-weights and the new frame's log-likelihood per particle,
        the ESS of the untempered re-weighting, ``resampled`` and the two acceptance rates.
    """
    n, m, k = x.shape[0], x.shape[1], belief[0].shape[1]
    out = _update_outputs(n, m, k)
    kap, sp = proposal
    consts = _proposal_constants(kap, sp, fparams[P_WIDE], fparams[P_WIDE_PIVOT])
    for i in range(n):
        _update_env(
            i, (x, y), trim, min_points, noise, belief, prev, fparams, consts, proposal, levels,
            seed, out,
        )  # fmt: skip
    return out


@njit(cache=True, error_model="numpy", parallel=True)
def update_kernel_parallel(
    x, y, trim, min_points, noise, belief, prev, fparams, proposal, levels, seed
):
    """:func:`update_kernel` with the environments spread over Numba's threads (the same
    result: every environment has its own scratch space and random stream)."""
    n, m, k = x.shape[0], x.shape[1], belief[0].shape[1]
    out = _update_outputs(n, m, k)
    kap, sp = proposal
    consts = _proposal_constants(kap, sp, fparams[P_WIDE], fparams[P_WIDE_PIVOT])
    for i in prange(n):
        _update_env(
            i, (x, y), trim, min_points, noise, belief, prev, fparams, consts, proposal, levels,
            seed, out,
        )  # fmt: skip
    return out


@njit(cache=True, error_model="numpy")
def proposal_log_density_kernel(
    types, axis, pivot, rev_axis, rev_pivot, pri_axis, ref, kap, sp, wide, wide_pivot, opening_only
):
    """``(N, K)`` log density of the data-driven proposal (for tests against the tensor
    path); the centres are ``(N, 3)``."""
    n, k = types.shape
    qa_rev, qa_pri, qb, qc = _proposal_constants(kap, sp, wide, wide_pivot)
    out = np.empty((n, k))
    for i in range(n):
        for j in range(k):
            out[i, j] = _log_q(
                types[i, j],
                axis[i, j, 0],
                axis[i, j, 1],
                axis[i, j, 2],
                pivot[i, j, 0],
                pivot[i, j, 1],
                pivot[i, j, 2],
                rev_axis[i],
                rev_pivot[i],
                pri_axis[i],
                ref[i],
                qa_rev,
                qa_pri,
                qb,
                qc,
                opening_only,
            )
    return out
