"""Whether the observed tracks can support a joint estimate: the belief's ``status``.

The particle filter answers "which rigid joint explains this motion best"; it cannot say
that no rigid joint explains it, or that there was nothing to explain. This module checks
the data the posterior is conditioned on (the first frame against the last usable one: in
``"anchored"`` mode exactly what the posterior scores) and names one outcome per
environment:

* ``"ok"``: the part moved and one rigid motion explains the tracks to tracker noise.
* ``"no_motion_observed"``: the points moved less than ``min_motion_sigmas`` times the
  noise. The type the belief reports (usually fixed) is what the data say; it means
  "fixed" only if something pushed the part.
* ``"insufficient_points"``: no update could be used (fewer than ``min_points`` points
  observed in both the first frame and a later one, or all at one point). Nothing was
  observed: the estimate is the prior's.
* ``"poor_fit"``: the best rigid motion leaves residuals far above what a tracker gives
  (the robust noise estimate above ``max_sigma``, or above ``sigma_factor`` times a
  configured sigma), keeps too few points (``min_inlier_fraction``), or leaves a group of
  points that follow a second rigid motion of their own. ``cause`` names the likely
  reason: several parts, not one rigid part, or units (coordinates spanning more than a
  few metres).

The checks only read the data; they do not change the filter. Thresholds are set so that
synthetic tracks with tracker-like noise (1.5 mm, 10% glitches of 5 cm, 20% missing) stay
``ok`` (``hiddenkin bench accuracy`` reports the false-alarm rate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from hiddenkin.articulation.fit import rigid_fit_numpy
from hiddenkin.articulation.layout import CHI2_3_MEDIAN, TRIM_CHI2
from hiddenkin.articulation.tracks import MAX_EXTENT_M

__all__ = [
    "STATUSES",
    "HARD_STATUSES",
    "EvidenceConfig",
    "Evidence",
    "assess_motion",
    "assess_batch",
]

STATUSES = ("ok", "no_motion_observed", "insufficient_points", "poor_fit")
HARD_STATUSES = ("insufficient_points", "poor_fit")
"""Outcomes for which ``hiddenkin estimate`` exits non-zero."""


@dataclass(frozen=True)
class EvidenceConfig:
    """Thresholds of the adequacy check.

    Attributes:
        max_sigma: robust residual std per coordinate (m) above which one rigid motion
            does not explain the tracks, when the noise is estimated (a tracker gives a
            few millimetres).
        sigma_factor: with a configured sigma: the same bound as a multiple of it.
        min_inlier_fraction: fewest share of the valid points the trimmed rigid fit may
            keep.
        second_motion_fraction: share of the valid points (and at least
            ``second_motion_min_points``) that, left out by the fit, follow a second rigid
            motion of their own: evidence of several parts. A smaller group (a few points
            tracked on the static frame around a door) is left to the trimming.
        second_motion_min_points: see ``second_motion_fraction``.
        second_motion_sigma: residual std (m) under which a group of points counts as
            moving rigidly (floored at three times the first fit's scale).
        min_motion_sigmas: rms displacement of the points under the fitted motion, in
            units of the noise, below which no motion was observed.
    """

    max_sigma: float = 0.015
    sigma_factor: float = 4.0
    min_inlier_fraction: float = 0.6
    second_motion_fraction: float = 0.15
    second_motion_min_points: int = 8
    second_motion_sigma: float = 0.004
    min_motion_sigmas: float = 2.0

    def __post_init__(self) -> None:
        for name in ("max_sigma", "sigma_factor", "second_motion_sigma", "min_motion_sigmas"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        for name in ("min_inlier_fraction", "second_motion_fraction"):
            if not 0 <= getattr(self, name) <= 1:
                raise ValueError(f"{name} must be in [0, 1], got {getattr(self, name)}")
        if self.second_motion_min_points < 3:
            raise ValueError("second_motion_min_points must be >= 3")


@dataclass(frozen=True)
class Evidence:
    """The adequacy outcome of one environment.

    Attributes:
        status: one of :data:`STATUSES`.
        cause: one line on why, empty for ``"ok"``.
        frames_used: updates that changed the belief.
        points_used: correspondences the last used update kept after trimming.
        points_valid: correspondences observed in both the first and the last used frame.
        sigma: robust noise estimate per coordinate (m) of that motion; NaN when none.
        inlier_fraction: ``points_used / points_valid``; NaN when none.
        motion: rms displacement (m) of the kept points under the fitted rigid motion.
    """

    status: str
    cause: str
    frames_used: int
    points_used: int
    points_valid: int
    sigma: float
    inlier_fraction: float
    motion: float

    @property
    def observed(self) -> bool:
        """Whether any frame could be used (otherwise the estimate is the prior)."""
        return self.status != "insufficient_points"

    def to_dict(self) -> dict:
        """JSON-ready fields (NaN as None)."""
        d = dict(self.__dict__)
        for k in ("sigma", "inlier_fraction", "motion"):
            d[k] = None if not math.isfinite(d[k]) else float(d[k])
        return d


def _nothing(cause: str, frames: int = 0) -> Evidence:
    nan = math.nan
    return Evidence("insufficient_points", cause, frames, 0, 0, nan, nan, nan)


def _rigid(x: np.ndarray, y: np.ndarray, cut: float, min_scale: float, iters: int):
    return rigid_fit_numpy(x, y, chi2_cut=cut, min_scale=min_scale, iterations=iters)


def _second_motion(
    x: np.ndarray, y: np.ndarray, rest: np.ndarray, scale: float, cfg: EvidenceConfig
) -> int:
    """Number of the ``rest`` points that follow one rigid motion of their own (0 if they
    do not, or are too few to say)."""
    n_valid = int((np.isfinite(x).all(1) & np.isfinite(y).all(1)).sum())
    need = max(cfg.second_motion_min_points, int(math.ceil(cfg.second_motion_fraction * n_valid)))
    if int(rest.sum()) < need:
        return 0
    _, _, keep2, scale2 = _rigid(x[rest], y[rest], TRIM_CHI2, 1e-4, 1)
    if keep2.sum() >= need and scale2 <= max(cfg.second_motion_sigma, 3 * scale):
        return int(keep2.sum())
    return 0


def _lts_split(
    x: np.ndarray, y: np.ndarray, valid: np.ndarray, rng: np.random.Generator, starts: int = 24
) -> tuple[np.ndarray, float]:
    """The points of the best-fitting rigid half (least trimmed squares, concentration
    steps from random 4-point starts) and its robust scale (m)."""
    idx = np.flatnonzero(valid)
    xs, ys = x[idx], y[idx]
    h = max(4, len(idx) // 2)
    best, best_cost = None, math.inf
    for _ in range(starts):
        sel = rng.choice(len(idx), size=min(4, len(idx)), replace=False)
        for _ in range(6):
            r, t = _kabsch(xs[sel], ys[sel])
            r2 = ((ys - xs @ r.T - t) ** 2).sum(1)
            sel = np.argpartition(r2, h - 1)[:h]
        cost = float(r2[sel].sum())
        if cost < best_cost:
            best, best_cost = r2, cost
    # The best half's own median understates the noise: reweight from it (fit the points
    # under the cut, rescale from their median, cut again) until the set settles.
    keep = (
        best <= TRIM_CHI2 * max(math.sqrt(np.median(np.sort(best)[:h]) / CHI2_3_MEDIAN), 1e-4) ** 2
    )
    scale = 0.0
    for _ in range(4):
        r, t = _kabsch(xs[keep], ys[keep])
        r2 = ((ys - xs @ r.T - t) ** 2).sum(1)
        scale = math.sqrt(float(np.median(r2[keep])) / CHI2_3_MEDIAN)
        new = r2 <= TRIM_CHI2 * max(scale, 1e-4) ** 2
        if new.sum() < 4 or np.array_equal(new, keep):
            break
        keep = new
    mask = np.zeros(len(x), bool)
    mask[idx] = keep
    return mask, scale


def _kabsch(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cx, cy = x.mean(0), y.mean(0)
    u, _, vh = np.linalg.svd((x - cx).T @ (y - cy))
    d = np.sign(np.linalg.det(vh.T @ u.T)) or 1.0
    r = vh.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cy - r @ cx


def _several_parts(
    x: np.ndarray, y: np.ndarray, valid: np.ndarray, bound: float, cfg: EvidenceConfig
) -> tuple[int, int]:
    """Sizes of two groups of points that each move rigidly (to ``second_motion_sigma``)
    but not together, found by the best-fitting rigid half; ``(0, 0)`` when there are not.
    """
    if int(valid.sum()) < 2 * cfg.second_motion_min_points:
        return 0, 0
    part_a, scale_a = _lts_split(x, y, valid, np.random.default_rng(0))
    if scale_a > max(cfg.second_motion_sigma, 0.25 * bound):
        return 0, 0
    n_b = _second_motion(x, y, valid & ~part_a, scale_a, cfg)
    return (int(part_a.sum()), n_b) if n_b else (0, 0)


def _not_rigid(scale: float, frac: float, bound: float) -> str:
    return (
        f"not one rigid part: the best rigid motion leaves {100 * scale:.2g} cm of residual "
        f"noise per coordinate (expected at most {100 * bound:.2g} cm) and keeps "
        f"{100 * frac:.0f}% of the points; tracks of a non-rigid or wrongly segmented part, "
        "or a tracker that lost its points"
    )


def assess_motion(
    anchor: np.ndarray,
    last: np.ndarray,
    frames_used: int,
    *,
    sigma: float | None = None,
    sigma_min: float = 1e-3,
    trim_chi2: float = TRIM_CHI2,
    trim_iterations: int = 1,
    min_points: int = 3,
    config: EvidenceConfig | None = None,
) -> Evidence:
    """The adequacy outcome of one environment's tracks.

    Args:
        anchor: ``(M, 3)`` the first observation (NaN where unobserved).
        last: ``(M, 3)`` the last observation the belief used.
        frames_used: updates that changed the belief (0: nothing was observed).
        sigma: the configured noise std (m), or None where the belief estimates it.
        sigma_min: floor of the estimated noise (the belief's ``sigma_min``).
        trim_chi2: the belief's trimming cut (``inf``: no trimming).
        trim_iterations: the belief's trimming refits.
        min_points: fewest correspondences an update needs.
        config: thresholds.

    Returns:
        The outcome with the figures it was decided on.
    """
    cfg = config or EvidenceConfig()
    x = np.asarray(anchor, np.float64)
    y = np.asarray(last, np.float64)
    n_anchor = int(np.isfinite(x).all(1).sum())
    if frames_used <= 0:
        if n_anchor < min_points:
            return _nothing(
                f"the first frame has {n_anchor} observed points (at least {min_points} needed)"
            )
        return _nothing(
            f"no later frame has {min_points} points observed in it and in the first frame "
            "(or they all lie at one point)"
        )
    valid = np.isfinite(x).all(1) & np.isfinite(y).all(1)
    n_valid = int(valid.sum())
    r, t, keep, scale = _rigid(x, y, trim_chi2, sigma_min / 4, trim_iterations)
    keep = keep & valid
    n_keep = int(keep.sum())
    frac = n_keep / max(n_valid, 1)
    disp = (x @ r.T + t - x)[keep]
    motion = float(np.sqrt((disp * disp).sum(1).mean())) if n_keep else 0.0
    noise = max(scale, sigma_min)
    figures = (frames_used, n_keep, n_valid, noise, frac, motion)
    q = x[valid]
    extent = float((q.max(0) - q.min(0)).max()) if n_valid else 0.0
    if extent > MAX_EXTENT_M:
        return Evidence(
            "poor_fit",
            f"units: the tracked points span {extent:.4g} m, implausible for metres "
            "(millimetres? convert, or pass --units mm)",
            *figures,
        )
    bound = cfg.sigma_factor * sigma if sigma is not None else cfg.max_sigma
    n_a, n_b = _several_parts(x, y, valid, bound, cfg)
    if not n_b:
        n_a, n_b = n_keep, _second_motion(x, y, valid & ~keep, scale, cfg)
    if n_b:
        return Evidence(
            "poor_fit",
            f"several parts: {n_a} of {n_valid} points follow one rigid motion and {n_b} "
            "another; track one part at a time",
            *figures,
        )
    if scale > bound or frac < cfg.min_inlier_fraction:
        return Evidence("poor_fit", _not_rigid(scale, frac, bound), *figures)
    if motion < cfg.min_motion_sigmas * noise:
        return Evidence(
            "no_motion_observed",
            f"the points moved {1000 * motion:.2g} mm (rms), under {cfg.min_motion_sigmas:g}x "
            f"the noise ({1000 * noise:.2g} mm): the part is fixed, or was not moved",
            *figures,
        )
    return Evidence("ok", "", *figures)


def assess_batch(
    anchor: np.ndarray | None,
    last: np.ndarray | None,
    frames_used: np.ndarray,
    belief_config,
    config: EvidenceConfig | None = None,
) -> list[Evidence]:
    """:func:`assess_motion` for every environment of a belief.

    Args:
        anchor: ``(N, M, 3)`` first observations, or None before any.
        last: ``(N, M, 3)`` last used observations, or None.
        frames_used: ``(N,)`` updates that changed each environment's belief.
        belief_config: the belief's :class:`~hiddenkin.articulation.config.BeliefConfig`.
        config: thresholds.

    Returns:
        One :class:`Evidence` per environment.
    """
    c = belief_config
    n = len(frames_used)
    if anchor is None:
        return [_nothing("no frame observed yet") for _ in range(n)]
    cut = c.trim_chi2 if c.trim else math.inf
    return [
        assess_motion(
            anchor[i],
            last[i],
            int(frames_used[i]),
            sigma=c.sigma,
            sigma_min=c.sigma_min,
            trim_chi2=cut,
            trim_iterations=c.trim_iterations,
            min_points=c.min_points,
            config=config,
        )
        for i in range(n)
    ]
