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

from hiddenkin.articulation.backend import use_fused, use_fused_update
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.fit import MotionStats, RigidFit, trimmed_stats
from hiddenkin.articulation.inputs import as_real_tensor
from hiddenkin.articulation.moves import (
    data_proposal,
    jitter,
    mh_moves,
    pull_births,
    pull_mh_moves,
)
from hiddenkin.articulation.pulls import (
    Interaction,
    PullRecord,
    as_interaction,
    pull_frames,
    pull_proposal,
    record_pulls,
)
from hiddenkin.articulation.resampling import (
    effective_sample_size,
    stratified_resample,
    tempering_step,
)
from hiddenkin.articulation.scoring import (
    ClosedFormScorer,
    PullScorer,
    ScoredRows,
    TwoFrameScorer,
    zero_scorer,
)
from hiddenkin.articulation.state import (
    BeliefState,
    UpdateInfo,
    hold_frames,
    next_state,
    where_env,
)
from hiddenkin.articulation.update_fused import fused_anchored_update, fused_pull_update

__all__ = ["update_belief", "pull_update"]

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
    interaction: Interaction | tuple | None = None,
) -> tuple[BeliefState, UpdateInfo]:
    """One Bayes-filter step from the current positions of the tracked points.

    The first call only records the anchor frame. Later calls score the motion (from the
    anchor, or from the previous frame in ``"pairs"`` mode), re-weight, resample if the ESS
    is low, and move the particles. With an ``interaction`` (what the hand did in the step
    that led to this frame), a pull the hand transmitted that moved nothing is evidence
    too, and a still part under no transmitted pull is none
    (:mod:`hiddenkin.articulation.pulls`); without one, exactly the tracks are scored.

    Args:
        state: the belief.
        points: ``(N, M, 3)`` current positions of the M tracked points, same order every
            call; NaN (or any non-finite value) where a point is not observed. A tensor
            or NumPy array of float32 / float64.
        config: filter settings.
        generator: randomness (same seed, same result).
        scorer: the likelihood implementation (the closed form; a reference exists for
            testing and benchmarking).
        interaction: an :class:`~hiddenkin.articulation.pulls.Interaction` (or the tuple
            ``(grasp (N, 3), commanded (N, 3), achieved (N, 3), holding (N,))``, NumPy or
            torch), anchored mode only; ``None`` scores the tracks alone.

    Returns:
        The new state and diagnostics.

    Raises:
        TypeError: ``points`` is not a tensor or array of a real floating dtype.
        ValueError: ``points`` or ``interaction`` has the wrong shape, or an interaction
            is given in ``"pairs"`` mode.
    """
    points = _check_points(points, state)
    if interaction is not None:
        return _update_interaction(state, points, config, generator, scorer, interaction)
    return _tracks_update(state, points, config, generator, scorer)


def _tracks_update(
    state: BeliefState,
    points: Tensor,
    config: BeliefConfig,
    generator: torch.Generator,
    scorer: type,
    strict: bool = False,
) -> tuple[BeliefState, UpdateInfo]:
    """The tracks' update of checked points, with the held frames and the usage counts
    (``strict``: :func:`_update`)."""
    new_state, info = _update(state, points, config, generator, scorer, strict)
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
    strict: bool = False,
) -> tuple[BeliefState, UpdateInfo]:
    """:func:`update_belief` on checked points, without the usage counts. ``strict`` (the
    updates given an interaction): an environment whose frame scored last is a placeholder
    without points (``state._no_motion``: rows NaN'd while others were scored) counts as
    having no scored frame, so its previous log-likelihood is exactly 0 for every
    candidate (the far-pivot prior would read the empty statistics as points at the
    origin); without it the tracks-only update is left exactly as it was."""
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
        return fused_anchored_update(state, points, config, generator, strict)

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
            state, score, scorer, x, stats, rf, config, generator, strict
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
    strict: bool = False,
):
    """Re-weight from the last scored frame to the new one, tempering adaptively when the
    step would collapse the weights, with resampling and MH moves at every level."""
    h = state.hypotheses
    k = h.types.shape[1]
    if state.scored is None:
        # No frame scored yet: every particle's previous log-likelihood is exactly 0.
        score_prev = zero_scorer
    else:
        p_stats, p_sigma, p_in = state.scored
        score_prev = scorer_cls(x, state.previous, p_in, p_stats, p_sigma, cfg)
        if strict and not bool((p_stats.m > 0).all()):
            score_prev = ScoredRows(score_prev, p_stats.m > 0)
    if state.pulls is not None:  # remembered still pulls are part of both targets
        score_prev = PullScorer(score_prev, state.pulls, cfg)
        score_new = PullScorer(score_new, state.pulls, cfg)
    score = TwoFrameScorer(score_prev, score_new)
    comps = torch.stack([state.loglik, score_new(h.types, h.axis, h.pivot)], -1)
    prop = data_proposal(rf, stats, h.reference)
    return _tempered(h, comps, score, prop, cfg, gen, cfg.tempering_ess * k, mh_moves)


def _tempered(h, comps, score, prop, cfg: BeliefConfig, gen, temper_ess: float, moves):
    """The tempering loop of an anchored update: ``comps`` ``(N, K, 2)`` holds each
    particle's target before and after; levels as far as ``temper_ess`` allows, resampling
    and ``moves`` (:func:`mh_moves` or :func:`pull_mh_moves`) between them."""
    n, k = h.types.shape
    beta = torch.zeros(n, dtype=_F64, device=h.types.device)
    lw = h.log_weights.to(_F64)
    target_ess = cfg.ess_threshold * k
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
        h, comps, a_rw, a_dd = moves(h, comps, score, beta, prop, cfg, gen, sweeps)
        acc_rw, acc_dd = a_rw, a_dd
        if bool((beta >= 1).all()):
            break
    return h, comps[..., 1], first_ess, resampled, acc_rw, acc_dd


def pull_update(
    state: BeliefState,
    record: PullRecord,
    active: Tensor,
    cfg: BeliefConfig,
    gen: torch.Generator,
    scorer: type = ClosedFormScorer,
) -> tuple[BeliefState, UpdateInfo]:
    """Fold the still pulls of ``record`` (which replaces ``state.pulls``) into the
    environments ``active`` ``(N,)`` (:mod:`hiddenkin.articulation.pulls`): re-weight by
    the change of their log-likelihood in tempered steps, resample and move (the random
    walk where a frame was scored, prismatic axes orthogonal to the pulls). The tracks'
    part of the target is the frame scored last. The other environments pass through.

    Returns:
        The new state (its ``pulls`` is ``record``) and diagnostics.
    """
    h = state.hypotheses
    n, k = h.types.shape
    dev = h.types.device
    if use_fused(cfg.backend, h.axis) and scorer is ClosedFormScorer:
        return fused_pull_update(state, record, active, cfg, gen)
    if state.scored is None:
        base = zero_scorer
        walk = torch.zeros(n, dtype=torch.bool, device=dev)
    else:
        p_stats, p_sigma, p_in = state.scored
        walk = p_stats.m > 0  # rows whose frame scored last has points
        base = ScoredRows(scorer(state.anchor, state.previous, p_in, p_stats, p_sigma, cfg), walk)
    score_prev = PullScorer(base, state.pulls, cfg) if state.pulls is not None else base
    score_new = PullScorer(base, record, cfg)
    score = TwoFrameScorer(score_prev, score_new)
    comps = torch.stack([state.loglik, score_new(h.types, h.axis, h.pivot)], -1)
    prop = pull_proposal(record, walk, cfg.pull, cfg.opening_only)
    h1, comps = pull_births(h, comps, score, prop, gen, cfg.mh_sweeps_resampled)
    temper = cfg.pull.tempering_ess * k
    h2, ll2, ess, resampled, acc_rw, acc_dd = _tempered(
        h1, comps, score, prop, cfg, gen, temper, pull_mh_moves
    )
    sel = active[:, None]
    new_state = replace(
        state,
        hypotheses=where_env(sel, h2, h),
        loglik=torch.where(sel, ll2, state.loglik),
        steps=state.steps + active.to(torch.int64),
        pulls=record,
    )
    zeros = torch.zeros(n, dtype=_F64, device=dev)
    info = UpdateInfo(
        ~active,
        "" if bool(active.any()) else "no new still pull",
        ess,
        resampled & active,
        zeros,
        zeros,
        torch.where(active, acc_rw, zeros),
        torch.where(active, acc_dd, zeros),
    )
    return new_state, info


def _median_motion(points: Tensor, anchor: Tensor) -> Tensor:
    """``(N,)`` median displacement of the tracked points from the anchor (NaN where no
    point is seen)."""
    d = torch.linalg.vector_norm(points.to(_F64) - anchor.to(_F64), dim=-1)
    return torch.nanmedian(torch.where(torch.isfinite(d), d, torch.nan), dim=-1).values


def _update_interaction(
    state: BeliefState,
    points: Tensor,
    config: BeliefConfig,
    generator: torch.Generator,
    scorer: type,
    interaction,
) -> tuple[BeliefState, UpdateInfo]:
    """:func:`update_belief` with an interaction (:mod:`hiddenkin.articulation.pulls`):
    the tracks where they are evidence, then the still pulls."""
    if config.mode != "anchored":
        raise ValueError("an interaction is folded in by the anchored mode only")
    h = state.hypotheses
    n = h.num_envs
    inter = as_interaction(interaction, n, h.types.device)
    if state.anchor is None:  # the anchor frame: nothing moved or was pulled before it
        new_state, info = update_belief(state, points, config, generator, scorer=scorer)
        return new_state, replace(info, still_pull=torch.zeros_like(info.skipped))
    pc = config.pull
    dev = h.types.device
    peak = state.peak if state.peak.numel() == n else torch.zeros(n, dtype=_F64, device=dev)
    moved = (_median_motion(points, state.anchor) >= pc.part_still) | (peak >= pc.part_still)
    if not bool(moved.all()):  # a part that has not moved: its tracks say nothing
        points = torch.where(moved[:, None, None], points, torch.nan)
    new_state, info = _tracks_update(state, points, config, generator, scorer, strict=True)
    record, changed = record_pulls(state.pulls, inter, pc)
    if bool(changed.any()):
        # a repeat within StillPullConfig.settle changes the counts, not the likelihood
        old = state.pulls if state.pulls is not None else PullRecord.empty(n, pc.slots, dev)
        changed = changed & (record.effective(pc.settle) != old.effective(pc.settle)).any(-1)
    if bool(changed.any()):
        new_state, p_info = pull_update(new_state, record, changed, config, generator, scorer)
        info = _merge_info(info, p_info, changed, new_state.steps)
    elif record is not state.pulls:
        new_state = replace(new_state, pulls=record)
    if bool(info.skipped.all()) and not bool(moved.any()):
        _, still = pull_frames(inter, pc)
        why = (
            "its still pull adds nothing new (the first step of a pull settles the hand; "
            "a repeat past StillPullConfig.max_repeats says nothing new)"
            if bool(still.any())
            else "no pull the hand transmitted failed to move it"
        )
        info = replace(info, reason=f"the part has not moved and {why}: no new evidence")
    return new_state, replace(info, still_pull=changed)


def _merge_info(info: UpdateInfo, p: UpdateInfo, sel: Tensor, steps: Tensor) -> UpdateInfo:
    """The diagnostics of a tracks update and a still-pull update of the same step: the
    pull update's where it ran (``sel``)."""
    skipped = info.skipped & ~sel
    return replace(
        info,
        skipped=skipped,
        reason=info.reason if bool(skipped.all()) else "",
        ess=torch.where(sel & info.skipped, p.ess, info.ess),
        resampled=info.resampled | p.resampled,
        accept_rw=torch.where(sel & info.skipped, p.accept_rw, info.accept_rw),
        accept_data=torch.where(sel & info.skipped, p.accept_data, info.accept_data),
        frames_used=steps,
    )
