"""Glue between the torch update and the compiled kernel
(:func:`hiddenkin.articulation.fused.update_kernel`): the kernel's parameters from a
:class:`BeliefConfig` (``layout.P_*``) and its outputs (``layout.O_*``) back into a
:class:`BeliefState` and :class:`UpdateInfo`.
"""

from __future__ import annotations

import functools
import math

import numpy as np
import torch
from torch import Tensor

from hiddenkin.articulation import layout as L
from hiddenkin.articulation.backend import to_numpy
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.fit import RigidFit, pack_stats, unpack_stats
from hiddenkin.articulation.joints import Hypotheses
from hiddenkin.articulation.layout import (
    OCCAM_CODES,
    PARAMS_WIDTH,
    PULL_PARAMS_WIDTH,
    STATS_WIDTH,
)
from hiddenkin.articulation.moves import kappa
from hiddenkin.articulation.pulls import PullRecord
from hiddenkin.articulation.state import BeliefState, UpdateInfo, next_state

__all__ = ["fused_anchored_update", "fused_pull_update"]


@functools.lru_cache(maxsize=64)
def _fused_params(cfg: BeliefConfig):
    """The kernel's numeric parameters of a configuration (cached: configs are frozen)."""
    fparams = np.empty(PARAMS_WIDTH)
    fparams[L.P_TEMPERATURE] = cfg.temperature
    fparams[L.P_OCCAM] = OCCAM_CODES[cfg.occam]
    fparams[L.P_LOG_DQ_REV] = math.log(cfg.dq_range[0])
    fparams[L.P_LOG_DQ_PRI] = math.log(cfg.dq_range[1])
    fparams[L.P_OPENING_ONLY] = float(cfg.opening_only)
    fparams[L.P_ESS_THRESHOLD] = cfg.ess_threshold
    fparams[L.P_TEMPERING_ESS] = cfg.tempering_ess
    fparams[L.P_MIN_TYPE_FRACTION] = cfg.min_type_fraction
    fparams[L.P_RW_AXIS] = math.radians(cfg.rw_axis_deg)
    fparams[L.P_RW_PIVOT] = cfg.rw_pivot
    fparams[L.P_WIDE] = cfg.proposal_wide
    fparams[L.P_WIDE_PIVOT] = cfg.proposal_wide_pivot
    fparams[L.P_PIVOT_REACH] = cfg.pivot_reach or 0.0
    kap = np.array([kappa(d) for d in cfg.proposal_axis_deg])
    spread = np.array(cfg.proposal_pivot, dtype=np.float64)
    for a in (fparams, kap, spread):
        a.setflags(write=False)
    return fparams, kap, spread


@functools.lru_cache(maxsize=64)
def _pull_params(cfg: BeliefConfig):
    """The still-pull settings (``layout.PULL_*``) and the ``fparams`` of a pull update
    (its own tempering ESS)."""
    pc = cfg.pull
    pparams = np.empty(PULL_PARAMS_WIDTH)
    pparams[L.PULL_FLOOR] = pc.floor
    pparams[L.PULL_WIDTH] = pc.width
    pparams[L.PULL_GIRDLE] = math.radians(pc.girdle_deg)
    pparams[L.PULL_LEVER] = pc.lever
    fparams = _fused_params(cfg)[0].copy()
    fparams[L.P_TEMPERING_ESS] = pc.tempering_ess
    for a in (pparams, fparams):
        a.setflags(write=False)
    return pparams, fparams


def _record_arrays(record: PullRecord | None, n: int, settle: int):
    """A record as the kernels take it: points, directions and the counts the likelihood
    reads (``PullRecord.effective``); ``B = 0`` for none."""
    if record is None:
        z = np.zeros((n, 0, 3))
        return (z, z, np.zeros((n, 0)))
    w = to_numpy(record.effective(settle))
    return (to_numpy(record.points), to_numpy(record.directions), w)


def _scored_arrays(state: BeliefState, n: int):
    """The statistics, sigma and presence flag of the frame each environment scored last
    (zeros, ones and ``False`` before any), as the kernels read them."""
    if state.scored is None:
        return np.zeros((n, STATS_WIDTH)), np.ones(n), False
    p_stats, p_sigma, _ = state.scored
    return to_numpy(pack_stats(p_stats)), to_numpy(p_sigma, np.float64), True


def _belief_arrays(state: BeliefState):
    h = state.hypotheses
    f64 = np.float64
    return (
        to_numpy(h.types),
        to_numpy(h.axis, f64),
        to_numpy(h.pivot, f64),
        to_numpy(h.reference, f64),
        to_numpy(h.log_weights, f64),
        to_numpy(state.loglik, f64),
    )


def _hypotheses_out(h: Hypotheses, out) -> Hypotheses:
    dt = h.axis.numpy().dtype
    t = torch.from_numpy
    return Hypotheses(
        t(out[L.O_TYPES]),
        t(out[L.O_AXIS].astype(dt, copy=False)),
        t(out[L.O_PIVOT].astype(dt, copy=False)),
        t(out[L.O_LOG_WEIGHTS].astype(h.log_weights.numpy().dtype, copy=False)),
        h.reference,
    )


def fused_anchored_update(
    state: BeliefState,
    points: Tensor,
    cfg: BeliefConfig,
    gen: torch.Generator,
    strict: bool = False,
) -> tuple[BeliefState, UpdateInfo]:
    """The anchored update in one compiled kernel call (CPU): trimming and statistics, then
    re-weighting, tempering, resampling and moves. Same state and diagnostics as the tensor
    path; environments without usable data pass through unchanged. ``strict``: a frame
    scored last without points counts as no frame (updates with an interaction)."""
    from hiddenkin.articulation.fused import update_kernel

    h = state.hypotheses
    n = h.num_envs
    f64 = np.float64
    xn = to_numpy(state.anchor)
    if xn.dtype not in (np.float32, f64):
        xn = xn.astype(f64)
    prev = _scored_arrays(state, n)
    fparams, kap, spread = _fused_params(cfg)
    pulls = (*_record_arrays(state.pulls, n, cfg.pull.settle), _pull_params(cfg)[0], strict)
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
    kernel = update_kernel
    if cfg.threads > 1 and n > 1:
        import numba

        from hiddenkin.articulation.fused import update_kernel_parallel as kernel

        numba.set_num_threads(min(cfg.threads, numba.config.NUMBA_NUM_THREADS))
    out = kernel(
        xn,
        to_numpy(points, xn.dtype),
        (cfg.trim_chi2 if cfg.trim else math.inf, cfg.sigma_min / 4, cfg.trim_iterations),
        cfg.min_points,
        (cfg.sigma if cfg.sigma is not None else -1.0, cfg.sigma_min, cfg.shared_sigma or 0.0),
        _belief_arrays(state),
        prev,
        fparams,
        (kap, spread),
        (cfg.max_tempering_levels, cfg.mh_sweeps, cfg.mh_sweeps_resampled),
        seed,
        pulls,
    )
    usable_np = out[L.O_USABLE]
    dt = h.axis.numpy().dtype
    t = torch.from_numpy
    h_out = Hypotheses(
        t(out[L.O_TYPES]),
        t(out[L.O_AXIS].astype(dt, copy=False)),
        t(out[L.O_PIVOT].astype(dt, copy=False)),
        t(out[L.O_LOG_WEIGHTS].astype(h.log_weights.numpy().dtype, copy=False)),
        h.reference,
    )
    stats = unpack_stats(t(out[L.O_STATS]), t(out[L.O_COUNT]))
    inliers, sigma, usable = t(out[L.O_INLIERS]), t(out[L.O_SIGMA]), t(usable_np)
    rf = RigidFit(
        t(out[L.O_ROTATION]),
        t(out[L.O_TRANSLATION]),
        t(out[L.O_RESIDUAL]),
        inliers,
        t(out[L.O_SCALE]),
    )
    new_state, reason = next_state(
        state, points, usable, h_out, t(out[L.O_LOGLIK]), (stats, sigma, inliers), cfg
    )
    info = UpdateInfo(
        t(~usable_np),
        reason,
        t(out[L.O_FIRST_ESS]),
        t(out[L.O_RESAMPLED] & usable_np),
        sigma,
        t(out[L.O_INLIER_FRACTION]),
        t(out[L.O_ACCEPT_RW]),
        t(out[L.O_ACCEPT_DATA]),
        rf,
    )
    return new_state, info


def fused_pull_update(
    state: BeliefState,
    record: PullRecord,
    active: Tensor,
    cfg: BeliefConfig,
    gen: torch.Generator,
) -> tuple[BeliefState, UpdateInfo]:
    """Fold the still pulls of ``record`` (which replaces ``state.pulls``) into the
    environments ``active`` in one compiled kernel call (CPU): the twin of
    :func:`hiddenkin.articulation.update.pull_update`. The other environments pass through
    unchanged."""
    from hiddenkin.articulation.fused import pull_update_kernel

    h = state.hypotheses
    n = h.num_envs
    prev = _scored_arrays(state, n)
    _, kap, spread = _fused_params(cfg)
    pparams, fparams = _pull_params(cfg)
    seed = int(torch.randint(0, 2**31 - 1, (1,), generator=gen))
    act = to_numpy(active)
    out = pull_update_kernel(
        act,
        _belief_arrays(state),
        prev,
        fparams,
        (kap, spread),
        (cfg.max_tempering_levels, cfg.mh_sweeps, cfg.mh_sweeps_resampled),
        seed,
        (
            _record_arrays(record, n, cfg.pull.settle),
            _record_arrays(state.pulls, n, cfg.pull.settle),
            pparams,
        ),
    )
    t = torch.from_numpy
    new_state = BeliefState(
        hypotheses=_hypotheses_out(h, out),
        loglik=t(out[L.O_LOGLIK]),
        anchor=state.anchor,
        previous=state.previous,
        steps=state.steps + active.to(torch.int64),
        scored=state.scored,
        peak=state.peak,
        pulls=record,
    )
    zeros = torch.zeros(n, dtype=torch.float64)
    info = UpdateInfo(
        ~active,
        "" if bool(active.any()) else "no new still pull",
        t(out[L.O_FIRST_ESS]),
        t(out[L.O_RESAMPLED] & act),
        zeros,
        zeros,
        t(out[L.O_ACCEPT_RW]),
        t(out[L.O_ACCEPT_DATA]),
    )
    return new_state, info
