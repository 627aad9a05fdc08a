"""Compiled kernels (Numba): statistics, the trimmed rigid fit, the likelihood, the screw axis.

The torch twin is :mod:`hiddenkin.articulation.fit` (trimmed_stats, log_likelihood, kabsch,
screw_from_rigid); tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from hiddenkin.articulation.fused.common import FASTMATH, FIX, REV
from hiddenkin.articulation.layout import (
    CHI2_3_MEDIAN,
    LOG_2PI,
    ST_M,
    ST_ORIGIN,
    ST_SX,
    ST_SXX,
    ST_SXY,
    ST_SY,
    ST_SYY,
    ST_WXY,
    STATS_WIDTH,
)

__all__ = [
    "kabsch_kernel",
    "trim_env",
    "trim_outputs",
    "trimmed_stats_kernel",
    "loglik",
    "far_pivot_log_prior",
    "score",
    "log_likelihood_kernel",
    "screw",
    "screw_kernel",
]


@njit(cache=True, error_model="numpy", fastmath=FASTMATH)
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


@njit(cache=True, error_model="numpy", fastmath=FASTMATH)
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
def trim_env(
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
def trim_outputs(n, m):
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
    stats, rot, trans, residual, inliers, scale, count = trim_outputs(n, m)
    for i in range(n):
        wi = weights[i] if use_weights else weights[0]
        scale[i], count[i], _ = trim_env(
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


@njit(cache=True, error_model="numpy")
def loglik(st, tp, u, p, sig2, lik):
    """Tempered log-likelihood of one hypothesis (``fit.log_likelihood`` for one particle).

    ``u = (u0, u1, u2)`` axis, ``p = (p0, p1, p2)`` pivot, ``lik = (temperature, occam code,
    log dq_range revolute, log dq_range prismatic, opening_only, pivot_reach)``; a
    revolute hypothesis gets the far-pivot prior (:func:`far_pivot_log_prior`) added when
    ``pivot_reach > 0``."""
    u0, u1, u2 = u
    p0, p1, p2 = p
    temp, occam, log_w_rev, log_w_pri, opening, reach = lik
    m = st[ST_M]
    tr_sxy = st[ST_SXY] + st[ST_SXY + 4] + st[ST_SXY + 8]
    sdd = max(st[ST_SYY] - 2 * tr_sxy + st[ST_SXX], 0.0)
    if tp == FIX:
        return -temp * sdd / (2 * sig2)
    nu = math.sqrt(u0 * u0 + u1 * u1 + u2 * u2)
    u0, u1, u2 = u0 / nu, u1 / nu, u2 / nu
    usx = u0 * st[ST_SX] + u1 * st[ST_SX + 1] + u2 * st[ST_SX + 2]
    usy = u0 * st[ST_SY] + u1 * st[ST_SY + 1] + u2 * st[ST_SY + 2]
    if tp == REV:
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
    if tp == REV and reach > 0:
        ll += far_pivot_log_prior(st, (u0, u1, u2), p, reach)
    return ll


@njit(cache=True, error_model="numpy")
def far_pivot_log_prior(st, u, p, reach):
    """``fit.far_pivot_log_prior`` of one revolute hypothesis (unit axis ``u``)."""
    u0, u1, u2 = u
    m = max(st[ST_M], 1e-300)
    g0, g1, g2 = st[ST_SX] / m, st[ST_SX + 1] / m, st[ST_SX + 2] / m
    ext = math.sqrt(max(3 * (st[ST_SXX] / m - (g0 * g0 + g1 * g1 + g2 * g2)), 0.0))
    c0 = g0 + st[ST_ORIGIN] - p[0]
    c1 = g1 + st[ST_ORIGIN + 1] - p[1]
    c2 = g2 + st[ST_ORIGIN + 2] - p[2]
    uc = u0 * c0 + u1 * c1 + u2 * c2
    o0, o1, o2 = c0 - uc * u0, c1 - uc * u1, c2 - uc * u2
    excess = max(math.sqrt(o0 * o0 + o1 * o1 + o2 * o2) - ext, 0.0) / reach
    return -0.5 * excess * excess


@njit(cache=True, error_model="numpy")
def score(frames, beta, tp, u, p, sig2, lik):
    """A candidate's log-likelihoods of the previous and the new frame, and the tempered
    target ``(1 - beta) ll_prev + beta ll_new`` (``ll_prev = 0`` without ``with_prev``).

    ``frames = (st_new, st_prev, with_prev)``, ``sig2 = (new, prev)``; ``u``, ``p`` and
    ``lik`` as in :func:`loglik`."""
    st_new, st_prev, with_prev = frames
    sig2_new, sig2_prev = sig2
    ln = loglik(
        st_new,
        tp,
        u,
        p,
        sig2_new,
        lik,
    )
    lp = 0.0
    if with_prev:
        lp = loglik(
            st_prev,
            tp,
            u,
            p,
            sig2_prev,
            lik,
        )
    return lp, ln, (1 - beta) * lp + beta * ln


@njit(cache=True, error_model="numpy")
def log_likelihood_kernel(
    stats, types, axis, pivot, sigma, temp, occam, log_w_rev, log_w_pri, opening, reach
):
    """``(N, K)`` log-likelihoods of every particle (for tests against the tensor path;
    ``reach`` > 0 adds the far-pivot prior)."""
    n, k = types.shape
    out = np.empty((n, k))
    for i in range(n):
        sig2 = sigma[i] * sigma[i]
        for j in range(k):
            out[i, j] = loglik(
                stats[i],
                types[i, j],
                (axis[i, j, 0], axis[i, j, 1], axis[i, j, 2]),
                (pivot[i, j, 0], pivot[i, j, 1], pivot[i, j, 2]),
                sig2,
                (temp, occam, log_w_rev, log_w_pri, opening, reach),
            )
    return out


@njit(cache=True, error_model="numpy")
def screw(r, t, ref, axis_out, pivot_out):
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
        screw(rot[i], trans[i], ref[i], axis[i], pivot[i])
    return axis, pivot
