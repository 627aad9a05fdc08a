"""Likelihood scorers of the update: the closed form (:class:`ClosedFormScorer`) and the
two-frame view the Metropolis-Hastings test reads (:class:`TwoFrameScorer`).
"""

from __future__ import annotations

import torch
from torch import Tensor

from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.fit import MotionStats, log_likelihood
from hiddenkin.articulation.pulls import PullRecord, pull_log_likelihood

__all__ = ["ClosedFormScorer", "TwoFrameScorer", "PullScorer", "ScoredRows", "zero_scorer"]


class ClosedFormScorer:
    """Evaluates the MH target (tempered log-likelihood, plus the far-pivot prior in the
    anchored mode: ``BeliefConfig.pivot_reach``) of candidate particles from the
    sufficient statistics of one update, O(1) per particle.

    A scorer is built once per update as ``Scorer(x, y, inliers, stats, sigma, config)``
    and called as ``scorer(types, axis, pivot) -> (N, K)`` float64; a reference scorer with
    the same interface (explicit per-point residuals) lives in
    :mod:`hiddenkin.articulation.reference`.
    """

    def __init__(
        self,
        x: Tensor,
        y: Tensor,
        inliers: Tensor,
        stats: MotionStats,
        sigma: Tensor,
        cfg: BeliefConfig,
    ) -> None:
        self.stats, self.sigma, self.cfg = stats, sigma, cfg
        self.lower, self.upper = cfg.limits
        self.reach = cfg.pivot_reach if cfg.mode == "anchored" else None

    def __call__(self, types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
        ll, _ = log_likelihood(
            self.stats,
            types,
            axis,
            pivot,
            self.sigma,
            temperature=self.cfg.temperature,
            occam=self.cfg.occam,
            dq_range=self.cfg.dq_range,
            lower=self.lower,
            upper=self.upper,
            pivot_reach=self.reach,
        )
        return ll


class TwoFrameScorer:
    """Scores particles against the previous scored frame and the new one: ``(N, K, 2)``.

    The previous frame's likelihood is only needed while an update is tempered
    (``beta < 1`` somewhere); otherwise its column is left at 0.
    """

    def __init__(self, prev, new) -> None:
        self.prev, self.new = prev, new
        self.need_prev = True

    def __call__(self, types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
        ln = self.new(types, axis, pivot)
        lp = self.prev(types, axis, pivot) if self.need_prev else torch.zeros_like(ln)
        return torch.stack([lp, ln], -1)


def zero_scorer(types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
    """The tracks' log-likelihood before any frame was scored: exactly 0 for every
    particle."""
    return torch.zeros(types.shape, dtype=torch.float64, device=types.device)


class ScoredRows:
    """A scorer read only in the environments ``rows`` ``(N,)`` and exactly 0 elsewhere: a
    still-pull update scores the frame scored last, and an environment whose placeholder
    frame has no points (``state._no_motion``) has none (its far-pivot prior would read
    the empty statistics as points at the origin)."""

    def __init__(self, base, rows: Tensor) -> None:
        self.base, self.rows = base, rows

    def __call__(self, types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
        ll = self.base(types, axis, pivot)
        return torch.where(self.rows[:, None], ll, torch.zeros_like(ll))


class PullScorer:
    """A scorer plus the log-likelihood of a record of still pulls
    (:func:`hiddenkin.articulation.pulls.pull_log_likelihood`): the whole target of an
    update once a pull that moved nothing is remembered."""

    def __init__(self, base, record: PullRecord, cfg: BeliefConfig) -> None:
        self.base, self.record, self.cfg = base, record, cfg

    def __call__(self, types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
        ll = pull_log_likelihood(
            self.record, types, axis, pivot, self.cfg.pull, self.cfg.opening_only
        )
        return self.base(types, axis, pivot) + ll
