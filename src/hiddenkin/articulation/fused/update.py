"""Compiled kernels (Numba): the anchored update of every environment, start to end.

The torch twin is :mod:`hiddenkin.articulation.update` (update_belief in the anchored mode);
tests compare the two.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from hiddenkin.articulation.fused.common import FIX, PRI, REV
from hiddenkin.articulation.fused.fit import loglik, score, screw, trim_env, trim_outputs
from hiddenkin.articulation.fused.moves import log_q, proposal_constants
from hiddenkin.articulation.fused.pulls import pull_loglik, pull_sample
from hiddenkin.articulation.fused.resampling import (
    ess_shifted,
    normalise,
    resample_env,
    tempering_step,
)
from hiddenkin.articulation.fused.rng import normal, plane_noise, rng_seed, uniform, unit_normal3
from hiddenkin.articulation.layout import (
    BIRTH_LOGLIK,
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
    P_PIVOT_REACH,
    P_RW_AXIS,
    P_RW_PIVOT,
    P_TEMPERATURE,
    P_TEMPERING_ESS,
    P_WIDE,
    P_WIDE_PIVOT,
    PULL_FLOOR,
    PULL_GIRDLE,
    PULL_LEVER,
    PULL_WIDTH,
    ST_M,
    ST_SX,
    ST_SXX,
    ST_SY,
    TRIM_OUTPUTS,
)

__all__ = ["update_kernel", "update_kernel_parallel", "pull_update_kernel"]


@njit(cache=True, error_model="numpy")
def _score(frames, beta, tp, u, p, sig2, lik, pulls):
    """:func:`score` with the still pulls (:mod:`hiddenkin.articulation.fused.pulls`):
    a candidate's log-likelihoods of the previous and the new scored state and the
    tempered target.

    ``frames = (st_new, st_prev, with_new, has_prev, need_prev)``: the tracks' new and
    previous frames, whether there is a new frame and a previous one, and whether the
    previous column is needed (tempering); ``pulls = (new, prev, shape)`` (``shape =
    (floor, width, lever)``, :func:`pull_loglik`) with
    ``new``/``prev`` = ``(points, directions, weights, on)`` of one environment's records
    (``on`` False: no still pull remembered, the term is left out)."""
    st_new, st_prev, with_new, has_prev, need_prev = frames
    rec_new, rec_prev, shape = pulls
    if with_new:
        lp, ln, ll = score((st_new, st_prev, need_prev and has_prev), beta, tp, u, p, sig2, lik)
    else:
        lp, ln, ll = 0.0, 0.0, 0.0
    on_new, on_prev = rec_new[3], rec_prev[3]
    if on_new or (on_prev and need_prev):
        opening = lik[4]
        if on_new:
            ln += pull_loglik(rec_new[0], rec_new[1], rec_new[2], tp, u, p, shape, opening)
        if on_prev and need_prev:
            lp += pull_loglik(rec_prev[0], rec_prev[1], rec_prev[2], tp, u, p, shape, opening)
        ll = (1 - beta) * lp + beta * ln
    return lp, ln, ll


@njit(cache=True, error_model="numpy")
def _birth(rs, t_j, a, q, ll, beta, frames, sig2, lik, pulls, shares, girdle, cand):
    """One birth attempt (:mod:`hiddenkin.articulation.pulls`): a prismatic particle (axis
    ``a``, pivot ``q``, target ``ll``) that the remembered pulls contradict takes an axis
    from the girdles orthogonal to them, if that axis is orthogonal to every pull (the
    symmetric share) and with probability ``min(1, pi(new) / pi(old))``. Returns
    ``(born, axis, c_prev, c_new, target)`` (the target columns only when born)."""
    rec, shape = pulls[0], pulls[2]
    cur = pull_loglik(rec[0], rec[1], rec[2], t_j, a, q, shape, lik[4])
    if cur > BIRTH_LOGLIK:
        return False, a, 0.0, 0.0, ll
    pull_sample(rs, rec[1], shares, girdle, cand)
    b3 = (cand[0], cand[1], cand[2])
    if pull_loglik(rec[0], rec[1], rec[2], t_j, b3, q, shape, False) <= BIRTH_LOGLIK:
        return False, a, 0.0, 0.0, ll
    p0_, n0, ll_new = _score(frames, beta, t_j, b3, q, sig2, lik, pulls)
    if math.log(uniform(rs)) < ll_new - ll:
        return True, b3, p0_, n0, ll_new
    return False, a, 0.0, 0.0, ll


@njit(cache=True, error_model="numpy")
def _anchored_env(
    i, active, belief, scored, prev, motion, fparams, consts, proposal, levels, seed, out, pulls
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
        consts: ``(qa_rev, qa_pri, qb, qc)``, :func:`proposal_constants`.
        proposal: ``(kap, sp)``, the data-driven proposal's concentrations and spreads.
        levels: ``(max_levels, sweeps_plain, sweeps_resampled)``.
        seed: the random stream's seed (this environment draws from stream ``i``).
        out: the update kernel's outputs (``layout.O_*``); row ``i`` of types, axis, pivot,
            log-weights, the new frame's log-likelihood per particle, the ESS of the
            untempered re-weighting, whether the environment resampled, and the
            random-walk and data-driven acceptance rates of its last level is written.
        pulls: ``(new, prev, pparams, pull_mode, strict)``: the still pulls remembered
            after and before this update (``(points (N, B, 3), directions (N, B, 3),
            counts (N, B))`` each; ``B`` may be 0), ``layout.PULL_*`` settings, whether
            this is a still-pull update (the frame is the one scored last: no new tracks;
            births of prismatic axes orthogonal to the pulls, and the random walk only
            where a frame was scored), and ``strict``: a previous frame without points
            counts as none (an update with an interaction; without one the tracks-only
            update is left exactly as it was).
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
    reach = fparams[P_PIVOT_REACH]
    ess_threshold, tempering_ess = fparams[P_ESS_THRESHOLD], fparams[P_TEMPERING_ESS]
    min_frac = fparams[P_MIN_TYPE_FRACTION]
    rw_axis, rw_pivot = fparams[P_RW_AXIS], fparams[P_RW_PIVOT]
    wide, wide_pivot = fparams[P_WIDE], fparams[P_WIDE_PIVOT]
    n_comp = qb.shape[0] - (1 if wide > 0 else 0)
    rec_new, rec_prev, pparams, pull_mode, strict = pulls
    shape = (pparams[PULL_FLOOR], pparams[PULL_WIDTH], pparams[PULL_LEVER])
    girdle = pparams[PULL_GIRDLE]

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
        first_ess[i] = ess_shifted(lw, incr, 0.0)
        for j in range(k):
            types_out[i, j] = tp[j]
            lw_out[i, j] = lw[j]
            ll_out[i, j] = loglik_in[i, j]
            for d in range(3):
                axis_out[i, j, d] = ax[j, d]
                pivot_out[i, j, d] = pv[j, d]
        return
    rng_seed(rs, seed, i)
    sn = st_new[i]
    sgn2 = sig_new[i] * sig_new[i]
    sp_row = st_prev[i]
    sgp2 = sig_prev[i] * sig_prev[i]
    if strict and sp_row[ST_M] <= 0:
        # the frame scored last is a placeholder without points: nothing was scored (its
        # far-pivot prior would read the empty statistics as points at the origin)
        has_prev = False
    r_i = ref[i]
    w_new_i, w_prev_i = rec_new[2][i], rec_prev[2][i]
    on_new = False
    on_prev = False
    for b in range(w_new_i.shape[0]):
        on_new = on_new or w_new_i[b] > 0.0
    for b in range(w_prev_i.shape[0]):
        on_prev = on_prev or w_prev_i[b] > 0.0
    pull_i = (
        (rec_new[0][i], rec_new[1][i], w_new_i, on_new),
        (rec_prev[0][i], rec_prev[1][i], w_prev_i, on_prev),
        shape,
    )
    # A still-pull update scores the frame scored last (if any) again; a tracks update its
    # new frame. The random walk runs where a frame gives the target a shape.
    with_new = has_prev if pull_mode else True
    walk = with_new
    shares = np.zeros(w_new_i.shape[0])
    if pull_mode:
        tot = 0.0
        for b in range(w_new_i.shape[0]):
            tot += max(w_new_i[b], 0.0)
        for b in range(w_new_i.shape[0]):
            shares[b] = max(w_new_i[b], 0.0) / max(tot, 1e-300)
    for j in range(k):
        c0[j] = loglik_in[i, j]
        if with_new:
            c1[j] = loglik(
                sn,
                tp[j],
                (ax[j, 0], ax[j, 1], ax[j, 2]),
                (pv[j, 0], pv[j, 1], pv[j, 2]),
                sgn2,
                (temp, occam, lw_rev, lw_pri, opening, reach),
            )
        else:
            c1[j] = 0.0
        if on_new:
            c1[j] += pull_loglik(
                rec_new[0][i],
                rec_new[1][i],
                w_new_i,
                tp[j],
                (ax[j, 0], ax[j, 1], ax[j, 2]),
                (pv[j, 0], pv[j, 1], pv[j, 2]),
                shape,
                opening,
            )
        incr[j] = c1[j] - c0[j]
    if pull_mode:
        # Births before any re-weighting, under the target before the pull (beta = 0).
        frames0 = (sn, sp_row, with_new, has_prev, True)
        lik0 = (temp, occam, lw_rev, lw_pri, opening, reach)
        for j in range(k):
            if tp[j] != PRI:
                continue
            for _ in range(sweeps_resampled):
                born, a3, p0_, n0, _ll = _birth(
                    rs, tp[j], (ax[j, 0], ax[j, 1], ax[j, 2]), (pv[j, 0], pv[j, 1], pv[j, 2]),
                    c0[j], 0.0, frames0, (sgn2, sgp2), lik0, pull_i, shares, girdle, cand,
                )  # fmt: skip
                if born:
                    ax[j, 0], ax[j, 1], ax[j, 2] = a3
                    c0[j], c1[j] = p0_, n0
            incr[j] = c1[j] - c0[j]
    first_ess[i] = ess_shifted(lw, incr, 1.0)
    # Proposal centres: the screw axis of the rigid fit, the mean displacement.
    screw(rot[i], trans[i], r_i, rev_axis, rev_pivot)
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
            delta = tempering_step(lw, incr, room, temper_ess)
        for j in range(k):
            lw[j] += delta * incr[j]
        normalise(lw)
        beta = 1.0 if room - delta <= 1e-12 else beta + delta
        for j in range(k):
            incr[j] = 0.0
        ess = ess_shifted(lw, incr, 0.0)
        do_res = ess < target_ess or beta < 1.0
        if do_res:
            u0 = uniform(rs)
            parent, new_lw = resample_env(tp, lw, u0, min_frac)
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
            if t_j == FIX:
                continue
            n_moving += 1
            a0, a1, a2 = ax[j, 0], ax[j, 1], ax[j, 2]
            q0, q1, q2 = pv[j, 0], pv[j, 1], pv[j, 2]
            cur_c0, cur_c1 = c0[j], c1[j]
            ll = (1 - b) * cur_c0 + b * cur_c1
            lq_c = log_q(
                t_j,
                (a0, a1, a2),
                (q0, q1, q2),
                (rev_axis, rev_pivot, pri_axis, r_i),
                (qa_rev, qa_pri, qb, qc),
                opening,
            )
            is_rev = t_j == REV
            for _ in range(sweeps):
                if walk:
                    # Random walk: axis on the sphere, pivot in the plane normal to it.
                    sc = 5.0 if uniform(rs) < 0.5 else 1.0
                    s_ax = rw_axis * sc
                    s_pv = rw_pivot * sc
                    b0 = a0 + s_ax * normal(rs)
                    b1 = a1 + s_ax * normal(rs)
                    b2 = a2 + s_ax * normal(rs)
                    bn = math.sqrt(b0 * b0 + b1 * b1 + b2 * b2)
                    b0, b1, b2 = b0 / bn, b1 / bn, b2 / bn
                    if is_rev:
                        e0, e1, e2 = q0 - r_i[0], q1 - r_i[1], q2 - r_i[2]
                        de = e0 * b0 + e1 * b1 + e2 * b2
                        f0 = r_i[0] + e0 - de * b0
                        f1 = r_i[1] + e1 - de * b1
                        f2 = r_i[2] + e2 - de * b2
                        plane_noise(rs, b0, b1, b2, s_pv, noise)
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
                        (sn, sp_row, True, has_prev, need_prev),
                        b,
                        t_j,
                        (b0, b1, b2),
                        (r0, r1, r2_),
                        (sgn2, sgp2),
                        (temp, occam, lw_rev, lw_pri, opening, reach),
                        pull_i,
                    )
                    if math.log(uniform(rs)) < ll_new - ll + log_ratio:
                        a0, a1, a2, q0, q1, q2 = b0, b1, b2, r0, r1, r2_
                        cur_c0, cur_c1, ll = p0_, n0, ll_new
                        lq_c = log_q(
                            t_j,
                            (a0, a1, a2),
                            (q0, q1, q2),
                            (rev_axis, rev_pivot, pri_axis, r_i),
                            (qa_rev, qa_pri, qb, qc),
                            opening,
                        )
                        n_rw += 1.0
                if pull_mode:
                    if t_j != PRI:
                        continue
                    # Birth: a prismatic particle the pulls contradict is redrawn with
                    # an axis orthogonal to the failed pulls (a rejuvenation, not MH).
                    born, a3, p0_, n0, ll = _birth(
                        rs, t_j, (a0, a1, a2), (q0, q1, q2), ll, b,
                        (sn, sp_row, with_new, has_prev, need_prev), (sgn2, sgp2),
                        (temp, occam, lw_rev, lw_pri, opening, reach), pull_i, shares, girdle,
                        cand,
                    )  # fmt: skip
                    if born:
                        a0, a1, a2 = a3
                        cur_c0, cur_c1 = p0_, n0
                        n_dd += 1.0
                    continue
                # Data-driven independence proposal around the fitted screw axis.
                comp = min(int(uniform(rs) * n_comp), n_comp - 1)
                if is_rev:
                    m0, m1, m2 = rev_axis[0], rev_axis[1], rev_axis[2]
                else:
                    m0, m1, m2 = pri_axis[0], pri_axis[1], pri_axis[2]
                if not opening and uniform(rs) < 0.5:
                    m0, m1, m2 = -m0, -m1, -m2
                if wide > 0 and uniform(rs) < wide:
                    unit_normal3(rs, cand)
                    s_p = wide_pivot
                else:
                    kc = kap[comp]
                    xi = uniform(rs)
                    wv = 1 + math.log(xi + (1 - xi) * math.exp(-2 * kc)) / kc
                    wv = min(max(wv, -1.0), 1.0)
                    h0 = normal(rs)
                    h1 = normal(rs)
                    h2 = normal(rs)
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
                    plane_noise(rs, b0, b1, b2, s_p, noise)
                    r0 = r_i[0] + e0 - de * b0 + noise[0]
                    r1 = r_i[1] + e1 - de * b1 + noise[1]
                    r2_ = r_i[2] + e2 - de * b2 + noise[2]
                else:
                    r0, r1, r2_ = r_i[0], r_i[1], r_i[2]
                p0_, n0, ll_new = _score(
                    (sn, sp_row, True, has_prev, need_prev),
                    b,
                    t_j,
                    (b0, b1, b2),
                    (r0, r1, r2_),
                    (sgn2, sgp2),
                    (temp, occam, lw_rev, lw_pri, opening, reach),
                    pull_i,
                )
                lq_new = log_q(
                    t_j,
                    (b0, b1, b2),
                    (r0, r1, r2_),
                    (rev_axis, rev_pivot, pri_axis, r_i),
                    (qa_rev, qa_pri, qb, qc),
                    opening,
                )
                if math.log(uniform(rs)) < ll_new - ll + lq_c - lq_new:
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


@njit(cache=True, error_model="numpy")
def _update_outputs(n, m, k):
    return trim_outputs(n, m) + (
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
    i, tracks, trim, min_points, noise, belief, prev, fparams, consts, proposal, levels, seed, out,
    pulls,
):  # fmt: skip
    """Environment ``i`` of :func:`update_kernel`: trimming and statistics, the usability
    test and sigma, then the anchored update."""
    chi2_cut, min_scale, iterations = trim
    x, y = tracks
    sigma_fixed, floor, shared = noise
    stats, rot, trans, residual, inliers, scale, count = out[:TRIM_OUTPUTS]
    usable, sigma, frac = out[O_USABLE], out[O_SIGMA], out[O_INLIER_FRACTION]
    scale[i], count[i], n_valid = trim_env(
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
        seed, out, ((pulls[0], pulls[1], pulls[2]), (pulls[0], pulls[1], pulls[2]), pulls[3],
                    False, pulls[4]),
    )  # fmt: skip


@njit(cache=True, error_model="numpy")
def update_kernel(
    x, y, trim, min_points, noise, belief, prev, fparams, proposal, levels, seed, pulls
):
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
        proposal: ``(kap, sp)``, see :func:`proposal_constants`.
        levels: ``(max_levels, sweeps, sweeps_resampled)``.
        seed: environment ``i`` draws from stream ``i`` of this seed.
        pulls: ``(points (N, B, 3), directions (N, B, 3), counts (N, B), pparams,
            strict)``: the still pulls remembered (``B = 0`` for none), added to every
            particle's target, the ``layout.PULL_*`` settings, and whether a previous frame
            without points counts as none (an update with an interaction); a flat tuple:
            the threaded kernel's loop takes no nested tuples of arrays.

    Returns:
        A tuple indexed by ``layout.O_*``: the outputs of :func:`trimmed_stats_kernel`,
        then ``usable``, ``sigma`` and the inlier fraction of the valid tracks, then
        types, axis, pivot, log-weights and the new frame's log-likelihood per particle,
        the ESS of the untempered re-weighting, ``resampled`` and the two acceptance rates.
    """
    n, m, k = x.shape[0], x.shape[1], belief[0].shape[1]
    out = _update_outputs(n, m, k)
    kap, sp = proposal
    consts = proposal_constants(kap, sp, fparams[P_WIDE], fparams[P_WIDE_PIVOT])
    for i in range(n):
        _update_env(
            i, (x, y), trim, min_points, noise, belief, prev, fparams, consts, proposal, levels,
            seed, out, pulls,
        )  # fmt: skip
    return out


@njit(cache=True, error_model="numpy", parallel=True)
def update_kernel_parallel(
    x, y, trim, min_points, noise, belief, prev, fparams, proposal, levels, seed, pulls
):
    """:func:`update_kernel` with the environments spread over Numba's threads (the same
    result: every environment has its own scratch space and random stream)."""
    n, m, k = x.shape[0], x.shape[1], belief[0].shape[1]
    out = _update_outputs(n, m, k)
    kap, sp = proposal
    consts = proposal_constants(kap, sp, fparams[P_WIDE], fparams[P_WIDE_PIVOT])
    for i in prange(n):
        _update_env(
            i, (x, y), trim, min_points, noise, belief, prev, fparams, consts, proposal, levels,
            seed, out, pulls,
        )  # fmt: skip
    return out


@njit(cache=True, error_model="numpy")
def pull_update_kernel(active, belief, prev, fparams, proposal, levels, seed, pulls):
    """A still-pull update of the environments ``active``: re-weighting from the old to
    the new record of still pulls with tempering, resampling and moves
    (:func:`_anchored_env` in its pull mode), the tracks' frame the one scored last.

    Args:
        active: ``(N,)`` bool, the environments whose record changed (the others pass
            through unchanged).
        belief: as :func:`update_kernel`'s (``loglik`` the stored per-particle total).
        prev: packed statistics ``(N, STATS_WIDTH)``, sigma ``(N,)`` and ``has_prev`` of
            the frame scored last.
        fparams, proposal, levels, seed: as :func:`update_kernel`'s (``fparams`` carries
            the pull update's tempering ESS).
        pulls: ``(new, old, pparams)``: the records after and before (``(points,
            directions, weights)`` each) and the ``layout.PULL_*`` settings.

    Returns:
        The tuple of :func:`update_kernel` (``layout.O_*``); its trimming and usability
        slots are empty.
    """
    n, k = belief[0].shape
    out = _update_outputs(n, 0, k)
    kap, sp = proposal
    consts = proposal_constants(kap, sp, fparams[P_WIDE], fparams[P_WIDE_PIVOT])
    st, sig, _ = prev
    rot = np.zeros((n, 3, 3))  # no new frame: the motion is the identity (unused)
    for i in range(n):
        for d in range(3):
            rot[i, d, d] = 1.0
    motion = (rot, np.zeros((n, 3)))
    mode = (pulls[0], pulls[1], pulls[2], True, True)
    for i in range(n):
        _anchored_env(
            i, active, belief, (st, sig), prev, motion, fparams, consts, proposal, levels, seed,
            out, mode,
        )  # fmt: skip
    return out
