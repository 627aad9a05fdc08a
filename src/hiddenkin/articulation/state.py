"""The belief's state between updates and what an update reports.

:class:`BeliefState` (particles, last log-likelihood, the anchor frame), :class:`UpdateInfo`
(diagnostics per environment), the state after an update (:func:`next_state`) and the
per-row reset a vector env needs (:func:`reset_rows`). Sizes: ``N`` environments, ``K``
particles, ``M`` points.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import torch
from torch import Tensor

from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.fit import MotionStats, RigidFit
from hiddenkin.articulation.joints import Hypotheses
from hiddenkin.articulation.pulls import PullRecord

__all__ = [
    "BeliefState",
    "UpdateInfo",
    "init_belief",
    "next_state",
    "reset_rows",
    "where_env",
    "hold_frames",
]

_F64 = torch.float64


@dataclass(frozen=True)
class BeliefState:
    """Everything an update needs: particles, their last log-likelihood, the anchor frame.

    Attributes:
        hypotheses: the weighted particles.
        loglik: ``(N, K)`` float64 tempered log-likelihood of each particle for the frame
            last scored (anchored mode; zeros before the first motion).
        anchor: ``(N, M, 3)`` the first observation (None before it).
        previous: ``(N, M, 3)`` the last observation (None before it).
        steps: ``(N,)`` number of updates that changed the belief.
        scored: ``(stats, sigma, inliers)`` of the frame ``loglik`` refers to (anchored
            mode), so that particles moved later can be scored against it; None before
            the first motion (``loglik`` is then 0 everywhere).
        peak: ``(N,)`` float64 largest motion from the anchor of a frame the belief has
            used (median point displacement, m; ``BeliefConfig.hold_fraction``).
        pulls: the still pulls remembered (a ``PullRecord`` of
            :mod:`hiddenkin.articulation.pulls`), whose log-likelihood ``loglik``
            includes; None before the first (and always for updates without an
            interaction).
    """

    hypotheses: Hypotheses
    loglik: Tensor
    anchor: Tensor | None = None
    previous: Tensor | None = None
    steps: Tensor = field(default_factory=lambda: torch.zeros(0, dtype=torch.int64))
    scored: tuple[MotionStats, Tensor, Tensor] | None = None
    peak: Tensor = field(default_factory=lambda: torch.zeros(0, dtype=_F64))
    pulls: PullRecord | None = None


@dataclass(frozen=True)
class UpdateInfo:
    """Diagnostics of one update, per environment.

    Attributes:
        skipped: ``(N,)`` bool, the belief was left unchanged (no usable data).
        reason: a human-readable reason when every environment was skipped, else "".
        ess: ``(N,)`` effective sample size after re-weighting (before resampling).
        resampled: ``(N,)`` bool.
        sigma: ``(N,)`` noise std used (m).
        inlier_fraction: ``(N,)`` share of valid tracks kept by trimming.
        accept_rw: ``(N,)`` acceptance rate of random-walk moves.
        accept_data: ``(N,)`` acceptance rate of data-driven moves.
        rigid: the trimmed rigid fit of the scored motion (anchor to now in ``"anchored"``
            mode, previous frame to now in ``"pairs"`` mode); ``None`` for the anchor frame.
        points_used: ``(N,)`` int64 correspondences this update scored (0 where skipped).
        frames_used: ``(N,)`` int64 updates that have changed the belief so far, this one
            included (0: the belief is still the prior).
        still_pull: ``(N,)`` bool, a pull that moved nothing was folded in (None for an
            update without an interaction).
    """

    skipped: Tensor
    reason: str
    ess: Tensor
    resampled: Tensor
    sigma: Tensor
    inlier_fraction: Tensor
    accept_rw: Tensor
    accept_data: Tensor
    rigid: RigidFit | None = None
    points_used: Tensor | None = None
    frames_used: Tensor | None = None
    still_pull: Tensor | None = None


def init_belief(hypotheses: Hypotheses) -> BeliefState:
    """A belief at its prior, before any observation."""
    n, k = hypotheses.types.shape
    dev = hypotheses.types.device
    return BeliefState(
        hypotheses=hypotheses,
        loglik=torch.zeros(n, k, dtype=_F64, device=dev),
        steps=torch.zeros(n, dtype=torch.int64, device=dev),
        peak=torch.zeros(n, dtype=_F64, device=dev),
    )


def next_state(
    state: BeliefState,
    points: Tensor,
    usable: Tensor,
    hypotheses: Hypotheses,
    loglik: Tensor,
    scored: tuple[MotionStats, Tensor, Tensor],
    cfg: BeliefConfig,
) -> tuple[BeliefState, str]:
    """The state after an update and the reason when no environment could use it.

    ``hypotheses`` and ``loglik`` already hold the old values where ``usable`` is False;
    here the previous frame, the step count and (anchored mode) the scored frame's
    statistics, sigma and inliers are kept for those environments too."""
    if bool(usable.all()):
        prev = points
    else:
        prev = torch.where(usable[:, None, None], points, state.previous)
    if cfg.mode != "anchored":
        scored = state.scored
    elif not bool(usable.all()):
        scored = _where_scored(usable, scored, state.scored or _no_motion(state.anchor))
    new_state = BeliefState(
        hypotheses=hypotheses,
        loglik=loglik,
        anchor=state.anchor,
        previous=prev,
        steps=state.steps + usable.to(torch.int64),
        scored=scored,
        peak=state.peak,
        pulls=state.pulls,
    )
    reason = ""
    if not bool(usable.any()):
        reason = f"fewer than {cfg.min_points} usable correspondences or coincident points"
    return new_state, reason


def _no_motion(anchor: Tensor) -> tuple[MotionStats, Tensor, Tensor]:
    """Scoring context under which every particle's log-likelihood is 0 (no points)."""
    n, m = anchor.shape[:2]
    dev = anchor.device
    z = torch.zeros(n, dtype=_F64, device=dev)
    z3 = torch.zeros(n, 3, dtype=_F64, device=dev)
    stats = MotionStats(
        z,
        z3,
        z3,
        torch.zeros(n, 3, 3, dtype=_F64, device=dev),
        z3,
        z,
        z,
        z3,
        torch.zeros(n, dtype=torch.int64, device=dev),
    )
    return (
        stats,
        torch.ones(n, dtype=_F64, device=dev),
        torch.zeros(n, m, dtype=torch.bool, device=dev),
    )


def _where_scored(sel: Tensor, a: tuple, b: tuple) -> tuple[MotionStats, Tensor, Tensor]:
    """Per-environment choice between two scored-frame contexts ``(stats, sigma,
    inliers)``; ``sel`` is ``(N,)``."""
    return (
        _where_stats(sel, a[0], b[0]),
        torch.where(sel, a[1], b[1]),
        torch.where(sel[:, None], a[2], b[2]),
    )


def _where_stats(sel: Tensor, a: MotionStats, b: MotionStats) -> MotionStats:
    """Per-environment choice between two sets of statistics; ``sel`` is ``(N,)``."""
    if bool(sel.all()):
        return a
    out = {}
    for f in a.__dataclass_fields__:
        if f == "packed":
            continue
        ta, tb = getattr(a, f), getattr(b, f)
        out[f] = torch.where(sel.reshape(-1, *([1] * (ta.ndim - 1))), ta, tb)
    return MotionStats(**out)


def reset_rows(
    state: BeliefState, rows: Tensor, hypotheses: Hypotheses, anchor: Tensor | None = None
) -> BeliefState:
    """Start new episodes in some environments of a batched belief.

    The rows in ``rows`` take their particles from ``hypotheses`` (a fresh prior sample),
    forget their likelihood and step count, and, when ``anchor`` is given, record it as
    their first observation (the next update scores the motion from it). The other rows
    are left exactly as they are. A vector env that resets ended episodes in the same
    step calls this with the new episodes' first tracks.

    Args:
        state: the batched belief, ``N`` environments.
        rows: ``(N,)`` bool, the environments that start over.
        hypotheses: ``(N, K)`` particles; only the rows in ``rows`` are read.
        anchor: ``(N, M, 3)`` first observation of the new episodes (only those rows are
            read); ``None`` leaves the rows without an anchor, which is allowed only
            while no environment has one (the next update then records every row's).

    Returns:
        The new state.
    """
    h = state.hypotheses
    n, k = h.types.shape
    rows = torch.as_tensor(rows, dtype=torch.bool, device=h.types.device).reshape(-1)
    if rows.shape != (n,):
        raise ValueError(f"rows must be (N,) = ({n},) bool, got {tuple(rows.shape)}")
    if hypotheses.types.shape != (n, k):
        raise ValueError(
            f"hypotheses must be (N, K) = ({n}, {k}), got {tuple(hypotheses.types.shape)}"
        )
    if not bool(rows.any()):
        return state
    if anchor is None and state.anchor is not None:
        raise ValueError("an anchor is needed: the other environments already have theirs")
    sel = rows[:, None]
    new_h = Hypotheses(
        types=torch.where(sel, hypotheses.types, h.types),
        axis=torch.where(sel[..., None], hypotheses.axis.to(h.axis.dtype), h.axis),
        pivot=torch.where(sel[..., None], hypotheses.pivot.to(h.pivot.dtype), h.pivot),
        log_weights=torch.where(sel, hypotheses.log_weights.to(h.log_weights.dtype), h.log_weights),
        reference=torch.where(sel, hypotheses.reference.to(h.reference.dtype), h.reference),
    )
    loglik = torch.where(sel, torch.zeros_like(state.loglik), state.loglik)
    steps = state.steps
    if steps.numel() == n:
        steps = torch.where(rows, torch.zeros_like(steps), steps)
    peak = state.peak
    if peak.numel() == n:
        peak = torch.where(rows, torch.zeros_like(peak), peak)
    pulls = state.pulls
    if pulls is not None:  # the new episodes remember no pull
        pulls = PullRecord.empty(n, pulls.weights.shape[1], pulls.weights.device).where(rows, pulls)
    if state.anchor is None:
        return replace(state, hypotheses=new_h, loglik=loglik, steps=steps, peak=peak, pulls=pulls)
    if anchor.shape != state.anchor.shape:
        raise ValueError(
            f"anchor must be {tuple(state.anchor.shape)} like the first observation, "
            f"got {tuple(anchor.shape)}"
        )
    anchor = anchor.to(state.anchor.dtype)
    sel3 = rows[:, None, None]
    new_anchor = torch.where(sel3, anchor, state.anchor)
    new_prev = torch.where(sel3, anchor, state.previous)
    scored = state.scored
    if scored is not None:
        scored = _where_scored(rows, _no_motion(new_anchor), scored)
    return BeliefState(new_h, loglik, new_anchor, new_prev, steps, scored, peak, pulls)


def where_env(sel: Tensor, a: Hypotheses, b: Hypotheses) -> Hypotheses:
    """Per-environment choice between two particle sets; ``sel`` is ``(N, 1)``."""
    if bool(sel.all()):
        return a
    if not bool(sel.any()):
        return b
    return Hypotheses(
        types=torch.where(sel, a.types, b.types),
        axis=torch.where(sel[..., None], a.axis, b.axis),
        pivot=torch.where(sel[..., None], a.pivot, b.pivot),
        log_weights=torch.where(sel, a.log_weights, b.log_weights),
        reference=b.reference,
    )


def _where_state(sel: Tensor, a: BeliefState, b: BeliefState) -> BeliefState:
    """Per-environment choice between two states of the same belief (same anchor and
    reference points: an update changes neither); ``sel`` is ``(N,)``."""
    s1 = sel[:, None]
    scored = None
    if a.scored is not None or b.scored is not None:  # a frame scored on one side at least
        no = _no_motion(b.anchor)
        scored = _where_scored(sel, a.scored or no, b.scored or no)
    pulls = None
    if a.pulls is not None or b.pulls is not None:
        ref = a.pulls if a.pulls is not None else b.pulls
        none = PullRecord.empty(sel.shape[0], ref.weights.shape[1], ref.weights.device)
        pa = a.pulls if a.pulls is not None else none
        pulls = pa.where(sel, b.pulls if b.pulls is not None else none)
    return BeliefState(
        hypotheses=where_env(s1, a.hypotheses, b.hypotheses),
        loglik=torch.where(s1, a.loglik, b.loglik),
        anchor=b.anchor,
        previous=torch.where(sel[:, None, None], a.previous, b.previous),
        steps=torch.where(sel, a.steps, b.steps),
        scored=scored,
        peak=torch.where(sel, a.peak, b.peak),
        pulls=pulls,
    )


def hold_frames(
    old: BeliefState, new: BeliefState, info: UpdateInfo, points: Tensor, cfg: BeliefConfig
) -> tuple[BeliefState, UpdateInfo]:
    """Apply ``BeliefConfig.hold_fraction`` to an anchored update: where the part has moved
    back below that fraction of its largest motion so far, the environment keeps its old
    state (and the update reports it as skipped); elsewhere the largest motion is updated."""
    # no points: nothing moved that anyone saw
    if cfg.mode != "anchored" or old.anchor is None or points.shape[1] == 0:
        return new, info
    n = old.hypotheses.num_envs
    peak = old.peak if old.peak.numel() == n else torch.zeros(n, dtype=_F64, device=points.device)
    d = torch.linalg.vector_norm(points.to(_F64) - old.anchor.to(_F64), dim=-1)
    motion = torch.nanmedian(torch.where(torch.isfinite(d), d, torch.nan), dim=-1).values
    seen = torch.isfinite(motion)
    # hold_fraction = 0: no motion is below 0, nothing is held
    held = seen & (peak >= cfg.hold_min) & (motion < cfg.hold_fraction * peak)
    used = seen & ~info.skipped & ~held
    new = replace(new, peak=torch.where(used, torch.maximum(peak, motion), peak))
    if not bool(held.any()):
        return new, info
    old = replace(old, peak=peak)
    new = _where_state(held, old, new)
    skipped = info.skipped | held
    reason = info.reason
    if bool(skipped.all()):
        reason = (
            f"the part moved back below {cfg.hold_fraction:g} of its largest motion "
            "(the belief keeps the evidence of that excursion)"
            if bool(held.all())
            else reason or "no usable data"
        )
    return new, replace(info, skipped=skipped, reason=reason)
