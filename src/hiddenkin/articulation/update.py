"""The belief update (torch), and the dispatch to its compiled twin
(:mod:`hiddenkin.articulation.update_fused`, through :mod:`hiddenkin.articulation.backend`).

The algorithm is described in :mod:`hiddenkin.articulation.belief`. Sizes: ``N``
environments, ``K`` particles, ``M`` points.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import torch
from torch import Tensor

from hiddenkin.articulation.backend import use_fused_update
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.fit import MotionStats, RigidFit, trimmed_stats
from hiddenkin.articulation.inputs import as_real_tensor
from hiddenkin.articulation.moves import data_proposal, jitter, mh_moves
from hiddenkin.articulation.resampling import (
    effective_sample_size,
    stratified_resample,
    tempering_step,
)
from hiddenkin.articulation.scoring import ClosedFormScorer, TwoFrameScorer
from hiddenkin.articulation.state import (
    BeliefState,
    UpdateInfo,
    hold_frames,
    next_state,
    where_env,
)
from hiddenkin.articulation.update_fused import fused_anchored_update

__all__ = ["update_belief"]

_F64 = torch.float64


def _check_points(points: Tensor, state: BeliefState) -> Tensor:
    points = as_real_tensor("points", points, device=state.hypotheses.types.device)
    n = state.hypotheses.num_envs
    if points.ndim != 3 or points.shape[0] != n or points.shape[-1] != 3:
        raise ValueError(f"points must be (N, M, 3) with N = {n}, got {tuple(points.shape)}")
    if state.anchor is not None and points.shape != state.anchor.shape:
        raise ValueError(
            f"points must keep the shape of the first observation {tuple(state.anchor.shape)}, "
            f"got {tuple(points.shape)}"
        )
    # Non-finite entries mark unobserved points; the fit gives them weight zero.
    return points


def update_belief(
    state: BeliefState,
    points: Tensor | np.ndarray,
    config: BeliefConfig,
    generator: torch.Generator,
    *,
    scorer: type = ClosedFormScorer,
) -> tuple[BeliefState, UpdateInfo]:
    """One Bayes-filter step from the current positions of the tracked points.

    The first call only records the anchor frame. Later calls score the motion (from the
    anchor, or from the previous frame in ``"pairs"`` mode), re-weight, resample if the ESS
    is low, and move the particles.

    Args:
        state: the belief.
        points: ``(N, M, 3)`` current positions of the M tracked points, same order every
            call; NaN (or any non-finite value) where a point is not observed. A tensor
            or NumPy array of float32 / float64.
        config: filter settings.
        generator: randomness (same seed, same result).
        scorer: the likelihood implementation (the closed form; a reference exists for
            testing and benchmarking).

    Returns:
        The new state and diagnostics.

    Raises:
        TypeError: ``points`` is not a tensor or array of a real floating dtype.
        ValueError: ``points`` has the wrong shape.
    """
    points = _check_points(points, state)
    new_state, info = _update(state, points, config, generator, scorer)
    new_state, info = hold_frames(state, new_state, info, points, config)
    used = ~info.skipped
    if info.rigid is not None:
        kept = torch.where(used, info.rigid.inliers.sum(-1), 0)
    else:
        kept = torch.zeros_like(new_state.steps)
    return new_state, replace(info, points_used=kept.to(torch.int64), frames_used=new_state.steps)


def _update(
    state: BeliefState,
    points: Tensor,
    config: BeliefConfig,
    generator: torch.Generator,
    scorer: type,
) -> tuple[BeliefState, UpdateInfo]:
    """:func:`update_belief` on checked points, without the usage counts."""
    h = state.hypotheses
    n, k = h.types.shape
    dev = h.types.device
    zeros = torch.zeros(n, dtype=_F64, device=dev)
    if state.anchor is None:
        info = UpdateInfo(
            torch.ones(n, dtype=torch.bool, device=dev),
            "first observation (anchor recorded)",
            effective_sample_size(h.log_weights).to(_F64),
            torch.zeros_like(zeros, dtype=torch.bool),
            zeros,
            zeros,
            zeros,
            zeros,
        )
        return replace(state, anchor=points, previous=points), info
    if use_fused_update(config.backend, config.mode, scorer is ClosedFormScorer, points, h.axis):
        return fused_anchored_update(state, points, config, generator)

    x = state.anchor if config.mode == "anchored" else state.previous
    y = points
    cut = config.trim_chi2 if config.trim else math.inf
    stats, rf = trimmed_stats(
        x,
        y,
        chi2_cut=cut,
        min_scale=config.sigma_min / 4,
        iterations=config.trim_iterations,
        backend="torch" if config.backend == "torch" else "auto",
    )
    inliers = rf.inliers
    valid = torch.isfinite(rf.residual)
    n_valid = valid.sum(-1)
    # Usable: enough kept correspondences that are not all at one point.
    spread2 = (
        stats.sxx / stats.m.clamp_min(1e-300)
        - (stats.sx * stats.sx).sum(-1) / stats.m.clamp_min(1e-300) ** 2
    )
    usable = (stats.count >= config.min_points) & (spread2 > 1e-12)
    sigma = (
        torch.full((n,), config.sigma, dtype=_F64, device=dev)
        if config.sigma is not None
        else rf.scale.clamp_min(config.sigma_min)
    )
    if config.shared_sigma:
        sigma = torch.sqrt(sigma * sigma + stats.m * config.shared_sigma**2)
    score = scorer(x, y, inliers, stats, sigma, config)
    if config.mode == "anchored":
        h3, ll3, ess, do_resample, acc_rw, acc_dd = _anchored_update(
            state, score, scorer, x, stats, rf, config, generator
        )
    else:
        ll_new = score(h.types, h.axis, h.pivot)
        lw = h.log_weights.to(_F64) + ll_new
        lw = lw - torch.logsumexp(lw, -1, keepdim=True)
        h1 = h.replace(log_weights=lw.to(h.log_weights.dtype))
        ess = effective_sample_size(lw)
        do_resample = ess < config.ess_threshold * k
        sel = do_resample[:, None]
        if bool(do_resample.any()):
            resampled_h, _ = stratified_resample(h1, generator, config.min_type_fraction)
            h1 = where_env(sel, resampled_h, h1)
        h3 = where_env(sel, jitter(h1, config, generator), h1)
        ll3, acc_rw, acc_dd = state.loglik, sel.squeeze(1).to(_F64), zeros

    keep = usable[:, None]
    h_out = where_env(keep, h3, h)
    ll_out = torch.where(keep, ll3, state.loglik)
    new_state, reason = next_state(
        state, points, usable, h_out, ll_out, (stats, sigma, inliers), config
    )
    frac = inliers.sum(-1).to(_F64) / n_valid.clamp_min(1).to(_F64)
    info = UpdateInfo(
        ~usable,
        reason,
        ess,
        do_resample & usable,
        sigma,
        frac,
        torch.where(usable, acc_rw, zeros),
        torch.where(usable, acc_dd, zeros),
        rf,
    )
    return new_state, info


def _anchored_update(
    state: BeliefState,
    score_new,
    scorer_cls,
    x: Tensor,
    stats: MotionStats,
    rf: RigidFit,
    cfg: BeliefConfig,
    gen: torch.Generator,
):
    """Re-weight from the last scored frame to the new one, tempering adaptively when the
    step would collapse the weights, with resampling and MH moves at every level."""
    h = state.hypotheses
    n, k = h.types.shape
    if state.scored is None:
        # No frame scored yet: every particle's previous log-likelihood is exactly 0.
        def score_prev(types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
            return torch.zeros(types.shape, dtype=_F64, device=types.device)
    else:
        p_stats, p_sigma, p_in = state.scored
        score_prev = scorer_cls(x, state.previous, p_in, p_stats, p_sigma, cfg)
    score = TwoFrameScorer(score_prev, score_new)
    comps = torch.stack([state.loglik, score_new(h.types, h.axis, h.pivot)], -1)
    prop = data_proposal(rf, stats, h.reference)
    beta = torch.zeros(n, dtype=_F64, device=h.types.device)
    lw = h.log_weights.to(_F64)
    target_ess = cfg.ess_threshold * k
    temper_ess = cfg.tempering_ess * k
    first_ess = None
    resampled = torch.zeros(n, dtype=torch.bool, device=beta.device)
    acc_rw = torch.zeros_like(beta)
    acc_dd = torch.zeros_like(beta)
    for level in range(cfg.max_tempering_levels):
        room = 1 - beta
        incr = comps[..., 1] - comps[..., 0]
        last = level == cfg.max_tempering_levels - 1
        delta = room if last else tempering_step(lw, incr, room, temper_ess)
        lw = lw + delta[:, None] * incr
        lw = lw - torch.logsumexp(lw, -1, keepdim=True)
        beta = torch.where(room - delta <= 1e-12, torch.ones_like(beta), beta + delta)
        ess = effective_sample_size(lw)
        if first_ess is None:
            first_ess = effective_sample_size(h.log_weights.to(_F64) + incr)
        # An intermediate level stopped the step where the ESS reached the threshold:
        # resample there (as adaptive tempering does), otherwise only when the ESS is low.
        do_res = (ess < target_ess) | (beta < 1)
        h = h.replace(log_weights=lw.to(h.log_weights.dtype))
        if bool(do_res.any()):
            res_h, parent = stratified_resample(h, gen, cfg.min_type_fraction)
            sel = do_res[:, None]
            h = where_env(sel, res_h, h)
            comps = torch.where(
                sel[..., None], comps.gather(1, parent[..., None].expand(-1, -1, 2)), comps
            )
            lw = h.log_weights.to(_F64)
            resampled |= do_res
        score.need_prev = bool((beta < 1).any())
        sweeps = cfg.mh_sweeps_resampled if bool(do_res.any()) else cfg.mh_sweeps
        h, comps, a_rw, a_dd = mh_moves(h, comps, score, beta, prop, cfg, gen, sweeps)
        acc_rw, acc_dd = a_rw, a_dd
        if bool((beta >= 1).all()):
            break
    return h, comps[..., 1], first_ess, resampled, acc_rw, acc_dd
