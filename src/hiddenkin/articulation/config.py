"""Settings of the articulation belief's particle filter (:class:`BeliefConfig`).

What each field means is in its docstring; why a default has its value is in
``docs/measurements.md``. The algorithm is described in :mod:`hiddenkin.articulation.belief`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

from hiddenkin.articulation.backend import BACKENDS, Backend, check_update
from hiddenkin.articulation.fit import OccamMode
from hiddenkin.articulation.layout import TRIM_CHI2

__all__ = ["BeliefConfig", "StillPullConfig"]


@dataclass(frozen=True)
class StillPullConfig:
    """Settings of the evidence of a pull that moves nothing
    (:mod:`hiddenkin.articulation.pulls`; the formula and the reasons: its docstring and
    ``docs/still_pull.md``). Used only by updates that pass an
    :class:`~hiddenkin.articulation.pulls.Interaction`.

    Attributes:
        floor: ``eps``, the probability that the part is locked or jammed, so that no pull
            moves it whatever its joint: the still pulls of an episode together lower a
            moving hypothesis by at most ``log eps`` against ``fixed``.
        width: ``s``, how sharply a still pull speaks against a hypothesis as its motion
            at the grasp point turns towards the pull: ``exp(-n q^2 / (2 s^2))`` is the
            chance that a free joint stays still under ``n`` pulls whose share along its
            motion is ``q`` (the cosine between the pull and the motion).
        lever: a revolute hypothesis whose axis passes at a distance ``d`` below this (m)
            from the grasp point has its share scaled by ``d / lever``: a hand of limited
            force turns a hinge beside its grasp point slowly or not at all (a handle by
            the hinge barely moves while the door turns), so standing still says less
            against it.
        still_fraction: a pull moved nothing when the grasp point's achieved displacement
            is at most this share of the commanded one ...
        still_dist: ... and at most this long (m). The hand lags its target: a free part
            lets it cover 6-20% of the command per step at the start of a pull, and a door
            being followed a few millimetres against a 5 cm command; a stuck one 0.0-1.0 mm
            (measured on the Franka, ``docs/still_pull.md``).
        min_command: shortest commanded displacement (m) that counts as a pull.
        settle: still steps of a remembered pull that count for nothing: over the first
            step of a pull the hand's force builds up, and a part about to move lets the
            grasp point stand still that long.
        max_repeats: the count ``n`` of a pull saturates here (and ``n - settle`` is what
            the likelihood reads): repeating one pull at one point says nothing new once
            the hand's force has built up (it pulls no harder on the fifth step).
        part_still: median displacement (m) of the tracked points from the first frame
            below which, in an update with an interaction, the part has not moved: its
            tracks are then no evidence of their own (a still pull speaks for them, and a
            pull the hand did not transmit says nothing).
        slots: ``B``, distinct still pulls remembered per environment; a pull within
            ``merge_dist`` and ``merge_deg`` of a remembered one repeats it, and a new one
            that finds no free slot repeats the remembered pull nearest in direction.
        merge_dist: see ``slots`` (m).
        merge_deg: see ``slots`` (deg).
        tempering_ess: the ESS fraction that bounds each tempering level of an update that
            folds in a still pull (``BeliefConfig.tempering_ess`` for tracks): a type whose
            particles all predict motion along the pull is lowered in steps, with moves
            between them, rather than at once, so its particles can reach the hypotheses
            the pull leaves open before the type's mass is spent.
        girdle_deg: spread (deg) of the births' prismatic axes about the great circle
            orthogonal to a failed pull (a girdle on the sphere).
    """

    floor: float = 0.05
    width: float = 0.5
    lever: float = 0.1
    still_fraction: float = 0.05
    still_dist: float = 0.001
    min_command: float = 0.005
    settle: int = 1
    max_repeats: int = 4
    part_still: float = 0.005
    slots: int = 16
    merge_dist: float = 0.02
    merge_deg: float = 15.0
    tempering_ess: float = 0.8
    girdle_deg: float = 10.0

    def __post_init__(self) -> None:
        if not 0 < self.floor < 1:
            raise ValueError(f"StillPullConfig.floor must be in (0, 1), got {self.floor}")
        for f in (
            "width",
            "lever",
            "still_dist",
            "min_command",
            "part_still",
            "merge_dist",
            "merge_deg",
            "girdle_deg",
        ):
            v = getattr(self, f)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"StillPullConfig.{f} must be finite and > 0, got {v}")
        if not 0 <= self.still_fraction < 1:
            raise ValueError(
                f"StillPullConfig.still_fraction must be in [0, 1), got {self.still_fraction}"
            )
        if self.max_repeats < 1 or self.slots < 1:
            raise ValueError("StillPullConfig.max_repeats and slots must be >= 1")
        if not 0 <= self.settle < self.max_repeats:
            raise ValueError("StillPullConfig.settle must be in [0, max_repeats)")
        if not 0 < self.tempering_ess <= 1:
            raise ValueError(
                f"StillPullConfig.tempering_ess must be in (0, 1], got {self.tempering_ess}"
            )


@dataclass(frozen=True)
class BeliefConfig:
    """Settings of the particle filter.

    Attributes:
        mode: ``"anchored"`` (motion from the first observation) or ``"pairs"``
            (consecutive frames, as the paper writes the recursion).
        sigma: residual noise std per coordinate in metres; ``None`` estimates it robustly
            at every update from the rigid-fit residuals (floored at ``sigma_min``).
        sigma_min: floor of the estimated sigma (m): keeps noise-free data from making the
            likelihood infinitely sharp.
        shared_sigma: std (m, per coordinate) of an error shared by every point of a
            frame, as tracks from a registration carry it (one rigid transform moves them
            all, so its error moves them all). Residuals of the M scored points about the
            best rigid motion are independent; the part of a hypothesis' residual that a
            rigid motion explains is one error seen M times. To first order in the small
            rigid error, the hypotheses' sums of squares differ only in that part, so the
            likelihood is scored with ``sigma^2 + M shared_sigma^2``: motion smaller than
            what the registration vouches for is no evidence of a joint (a still part
            whose registrations carry a steady sub-millimetre bias stays ``fixed``).
            ``None`` or 0: independent errors only (point trackers).
        temperature: likelihood exponent tau in (0, 1]; below 1 it widens the posterior
            (finite particle sets and a few MH moves per step under-disperse an exact
            posterior). The default's calibration: ``docs/measurements.md``.
        occam: how the free displacement is integrated out ("laplace", "bic", "none").
        dq_range: widths (revolute rad, prismatic m) of the uniform displacement priors.
        opening_only: the first observation is the least-open state, so the displacement
            since then is >= 0 (revolute in [0, pi]); makes the axis sign identifiable.
        trim: drop tracks beyond a chi-square cut of a robust rigid fit before scoring.
        trim_chi2: the cut, in units of the robust scale squared (99.9% of chi2_3 = 16.27).
        trim_iterations: rigid refits on the kept points before the final cut.
        ess_threshold: resample when ESS < ess_threshold * K.
        min_type_fraction: share of K every surviving type keeps through resampling.
        mh_sweeps: Metropolis-Hastings sweeps per update (each: random walk + data-driven).
        mh_sweeps_resampled: sweeps in an update that resampled, to rejuvenate the copies
            (the default's calibration: ``docs/measurements.md``).
        max_tempering_levels: anchored mode: an update whose likelihood would collapse the
            weights (ESS below ``tempering_ess * K``) is split into up to this many tempered
            steps ``pi_t^(1-b) pi_{t+1}^b``, each taken as far as that ESS allows, with
            resampling and moves in between (adaptive tempering); 1 applies every update in
            one step.
        tempering_ess: the ESS fraction that triggers (and bounds) a tempering level.
        rw_axis_deg: random-walk axis step (deg); a second kernel uses 5x this.
        rw_pivot: random-walk pivot step (m); a second kernel uses 5x this.
        proposal_axis_deg: spreads (deg) of the data-driven axis proposal mixture.
        proposal_pivot: spreads (m) of the data-driven pivot proposal mixture.
        proposal_wide: share of the data-driven proposal mixture given to a wide component
            (axis uniform on the sphere, pivot spread ``proposal_wide_pivot``). An
            independence sampler accepts a jump in proportion to the proposal density of
            the particle it leaves; without this component a particle where the narrow
            components have no density (an axis of the wrong sign, a hinge on the other
            edge) could never be moved to the fitted screw axis.
        proposal_wide_pivot: pivot spread of the wide component (m).
        pivot_reach: scale (m) of the far-pivot prior on revolute hypotheses
            (:func:`hiddenkin.articulation.fit.far_pivot_log_prior`): flat while the axis
            line passes within the scored points' extent of their centroid, falling as
            ``-0.5 (excess / pivot_reach)^2`` beyond it. A hinge far beyond the part that
            turns it a little moves it almost as a translation, so without it an in-plane
            slide whose registration carries a degree of twist reads as a revolute joint
            pivoting metres away; with it the simpler prismatic joint wins. The anchored
            mode scores it as a prior (once); ``"pairs"`` does not apply it (its recursion
            would count it once per step). ``None`` or 0 disables it. Measured on 81
            synthetic 50 cm panels sliding 20 cm in their plane with a 2-5 deg twist
            (K = 200 / 2000, uniform and geometric priors): 19 called revolute without
            the prior, 0 at 0.1 m, 13 at 0.3 m, 18 at 1 m; ``hiddenkin bench accuracy``
            (hinges on the panels' edges) unchanged at 0.1 m.
        min_points: fewest valid correspondences an update needs.
        hold_fraction: anchored mode: once the part has moved at least ``hold_min`` (median
            point displacement from the anchor), a frame whose motion is below this fraction
            of the largest motion seen so far leaves the belief unchanged (reported as
            skipped). The anchored posterior scores the latest frame alone; a part that
            moved and came back (a door that swung shut, a drawer pushed in) would
            otherwise be scored on frames that look like no motion at all, and ``fixed``
            would win them outright. Its largest excursion holds the evidence instead.
            Measured: a riddle door opened to 0.77 rad by the student and swung shut ended
            ``fixed`` with probability 1.0 without it. 0 disables it.
        hold_min: motion (m) the part must have made before ``hold_fraction`` applies (well
            above tracker noise, so a still part's frames are all scored).
        backend: ``"auto"`` runs the trimming and the anchored update in compiled CPU
            kernels (:mod:`hiddenkin.articulation.fused`) for CPU tensors when Numba is
            installed, and in batched torch operations otherwise (CUDA); ``"torch"`` and
            ``"fused"`` force one (:mod:`hiddenkin.articulation.backend`; ``"fused"`` with
            ``mode="pairs"`` is refused: the kernels run the anchored mode). Both compute
            the same posterior; their random streams differ.
        threads: with the fused backend, update the environments of a batch on this many
            threads (Numba's, capped at its ``NUMBA_NUM_THREADS``); the result does not
            depend on it. 1 keeps the update on the calling thread.
        pull: the evidence of a pull that moves nothing (:class:`StillPullConfig`), read
            only by updates given an interaction (the anchored mode).
    """

    mode: Literal["anchored", "pairs"] = "anchored"
    sigma: float | None = None
    sigma_min: float = 1e-3
    shared_sigma: float | None = None
    temperature: float = 0.8
    occam: OccamMode = "laplace"
    dq_range: tuple[float, float] = (math.pi, 0.6)
    opening_only: bool = True
    trim: bool = True
    trim_chi2: float = TRIM_CHI2
    trim_iterations: int = 1
    ess_threshold: float = 0.5
    min_type_fraction: float = 0.05
    mh_sweeps: int = 1
    mh_sweeps_resampled: int = 5
    max_tempering_levels: int = 8
    tempering_ess: float = 0.2
    rw_axis_deg: float = 0.5
    rw_pivot: float = 0.002
    proposal_axis_deg: tuple[float, ...] = (1.0, 4.0)
    proposal_pivot: tuple[float, ...] = (0.005, 0.02)
    proposal_wide: float = 0.1
    proposal_wide_pivot: float = 0.2
    pivot_reach: float | None = 0.1
    min_points: int = 3
    hold_fraction: float = 0.5
    hold_min: float = 0.01
    backend: Backend = "auto"
    threads: int = 1
    pull: StillPullConfig = StillPullConfig()

    def __post_init__(self) -> None:
        if not isinstance(self.pull, StillPullConfig):
            raise ValueError("BeliefConfig.pull must be a StillPullConfig")
        if self.threads < 1:
            raise ValueError(f"threads must be >= 1, got {self.threads}")
        if self.backend not in BACKENDS:
            raise ValueError(f"backend must be 'auto', 'torch' or 'fused', got {self.backend!r}")
        if self.mode not in ("anchored", "pairs"):
            raise ValueError(f"mode must be 'anchored' or 'pairs', got {self.mode!r}")
        check_update(self.backend, self.mode)
        if self.sigma is not None and not (self.sigma > 0 and math.isfinite(self.sigma)):
            raise ValueError(f"sigma must be finite and > 0, or None, got {self.sigma}")
        if not self.sigma_min > 0:
            raise ValueError(f"sigma_min must be > 0, got {self.sigma_min}")
        if self.shared_sigma is not None and not (
            math.isfinite(self.shared_sigma) and self.shared_sigma >= 0
        ):
            raise ValueError(f"shared_sigma must be >= 0 or None, got {self.shared_sigma}")
        if not 0 < self.temperature <= 1:
            raise ValueError(f"temperature must be in (0, 1], got {self.temperature}")
        if self.occam not in ("laplace", "bic", "none"):
            raise ValueError(f"occam must be laplace|bic|none, got {self.occam!r}")
        if not (self.dq_range[0] > 0 and self.dq_range[1] > 0):
            raise ValueError(f"dq_range must be positive, got {self.dq_range}")
        if not 0 <= self.ess_threshold <= 1:
            raise ValueError(f"ess_threshold must be in [0, 1], got {self.ess_threshold}")
        if not 0 <= self.min_type_fraction <= 1 / 3:
            raise ValueError(f"min_type_fraction must be in [0, 1/3], got {self.min_type_fraction}")
        if self.mh_sweeps < 0 or self.mh_sweeps_resampled < 0:
            raise ValueError("mh_sweeps and mh_sweeps_resampled must be >= 0")
        if len(self.proposal_axis_deg) != len(self.proposal_pivot) or not self.proposal_pivot:
            raise ValueError("proposal_axis_deg and proposal_pivot need the same non-zero length")
        if min(self.proposal_axis_deg) <= 0 or min(self.proposal_pivot) <= 0:
            raise ValueError("proposal spreads must be positive")
        if not 0 <= self.proposal_wide < 1 or not self.proposal_wide_pivot > 0:
            raise ValueError("proposal_wide must be in [0, 1) and proposal_wide_pivot > 0")
        if not (self.rw_axis_deg > 0 and self.rw_pivot > 0):
            raise ValueError("random-walk steps must be positive")
        if not 0 < self.tempering_ess <= 1:
            raise ValueError(f"tempering_ess must be in (0, 1], got {self.tempering_ess}")
        if self.max_tempering_levels < 1:
            raise ValueError(f"max_tempering_levels must be >= 1, got {self.max_tempering_levels}")
        if self.trim_iterations < 0:
            raise ValueError(f"trim_iterations must be >= 0, got {self.trim_iterations}")
        if self.pivot_reach is not None and not (
            math.isfinite(self.pivot_reach) and self.pivot_reach >= 0
        ):
            raise ValueError(f"pivot_reach must be >= 0 or None (m), got {self.pivot_reach}")
        if not 0 <= self.hold_fraction < 1:
            raise ValueError(f"hold_fraction must be in [0, 1), got {self.hold_fraction}")
        if not (math.isfinite(self.hold_min) and self.hold_min > 0):
            raise ValueError(f"hold_min must be finite and > 0 (m), got {self.hold_min}")
        if self.min_points < 3:
            raise ValueError(f"min_points must be >= 3, got {self.min_points}")

    @property
    def limits(self) -> tuple[tuple[float, float], tuple[float, float]] | tuple[None, None]:
        """``(lower, upper)`` per-type displacement limits used by the fit."""
        if self.opening_only:
            return (0.0, 0.0), (math.pi, math.inf)
        return None, None
