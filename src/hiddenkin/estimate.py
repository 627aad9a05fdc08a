"""Offline articulation estimation from recorded tracks (a real robot's first use): what
``hiddenkin estimate`` runs.

It combines a prior (:mod:`hiddenkin.priors`) with the belief
(:mod:`hiddenkin.articulation`), so it sits in the layer above both. The tracks file
format and its loading live in :mod:`hiddenkin.articulation.tracks`.
:func:`estimate_from_tracks` runs the belief over every frame and
reports, beside the estimate, whether the data could support one
(:mod:`hiddenkin.articulation.evidence`): ``status`` is ``"ok"``, ``"no_motion_observed"``,
``"insufficient_points"`` (``type`` is then None: nothing was observed) or ``"poor_fit"``
(``cause`` names why), with the frames and points used, the noise estimate and the inlier
fraction.

Nothing here imports MuJoCo or a learning library.
"""

from __future__ import annotations

import json
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import torch

from hiddenkin.articulation.belief import ArticulationBelief
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.evidence import Evidence, EvidenceConfig
from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.metrics import point_estimate
from hiddenkin.articulation.tracks import Tracks, check_units
from hiddenkin.priors import PartObservation, get_prior

__all__ = [
    "EstimateResult",
    "estimate_from_tracks",
    "MAX_PARTICLES",
]

MAX_PARTICLES = 20_000
"""Most particles :func:`estimate_from_tracks` runs: the entropy readout is O(K^2) per
step (over 20 frames on a shared 2-core CPU: K = 5000 took 30 s, K = 20000 3 min and
0.5 GB)."""


@dataclass(frozen=True)
class EstimateResult:
    """What ``hiddenkin estimate`` prints (one JSON object).

    Attributes:
        status: the evidence outcome (:data:`hiddenkin.articulation.evidence.STATUSES`).
        cause: why, in one line (empty for ``"ok"``).
        type: MAP joint type name; None when nothing was observed.
        type_probs: posterior mass per type name.
        axis: ``(3,)`` unit axis, None for fixed (or nothing observed).
        pivot: ``(3,)`` canonical pivot, revolute only.
        entropy: belief entropy per step, the prior first.
        steps: frames after the first in the file.
        frames_used: updates that changed the belief.
        points_used: correspondences the last used update kept.
        points_valid: correspondences observed in the first and the last used frame.
        sigma: robust noise estimate per coordinate (m) of the observed motion.
        inlier_fraction: ``points_used / points_valid``.
        motion: rms displacement (m) of the kept points from the first frame.
        type_probs_history: ``(steps + 1, 3)`` type masses per step (not printed).
    """

    status: str
    cause: str
    type: str | None
    type_probs: dict[str, float]
    axis: list[float] | None
    pivot: list[float] | None
    entropy: list[float]
    steps: int
    frames_used: int
    points_used: int
    points_valid: int
    sigma: float | None
    inlier_fraction: float | None
    motion: float | None
    type_probs_history: list[list[float]] = field(default_factory=list)

    def to_json(self) -> str:
        d = dict(self.__dict__)
        d.pop("type_probs_history")
        return json.dumps(d)


def _check_run(particles: int, seed: int, sigma: float | None) -> None:
    if isinstance(particles, bool) or not isinstance(particles, int | np.integer):
        raise TypeError(f"particles must be an int, got {type(particles).__name__}")
    if not 3 <= particles <= MAX_PARTICLES:
        raise ValueError(
            f"particles must be in [3, {MAX_PARTICLES}], got {particles} (the entropy is "
            "O(K^2) per step: more would not fit a machine's time)"
        )
    if isinstance(seed, bool) or not isinstance(seed, int | np.integer):
        raise TypeError(f"seed must be an int, got {type(seed).__name__}")
    if not 0 <= seed < 2**63:
        raise ValueError(f"seed must be in [0, 2**63 - 1], got {seed}")
    if sigma is not None and not (math.isfinite(sigma) and sigma > 0):
        raise ValueError(f"sigma must be finite and > 0 (metres), got {sigma}")


def estimate_from_tracks(
    tracks: Tracks,
    *,
    particles: int = 200,
    sigma: float | None = None,
    prior: str = "uniform",
    seed: int = 0,
    config: BeliefConfig | None = None,
    evidence: EvidenceConfig | None = None,
    progress: Callable[[int, int, float], None] | None = None,
    on_step: Callable[[int, ArticulationBelief, float], None] | None = None,
) -> EstimateResult:
    """Run the belief over every frame of ``tracks``.

    Args:
        tracks: the recorded tracks, in metres (checked for plausibility).
        particles: K, in ``[3, MAX_PARTICLES]``.
        sigma: noise std per coordinate (m); None estimates it from the data.
        prior: prior name.
        seed: randomness, in ``[0, 2**63)``.
        config: filter settings (``sigma`` overrides its ``sigma`` when given).
        evidence: thresholds of the adequacy check.
        progress: called after every frame with ``(frames done, frames, seconds)``.
        on_step: called after every frame's update with ``(frame index, the belief, its
            entropy)`` (a recording reads the belief there; it must not change it).

    Returns:
        The final point estimate, the per-step entropy and the evidence outcome.

    Raises:
        hiddenkin.articulation.tracks.TracksError: coordinates implausible for metres (the
            message names ``--units``).
        ValueError: ``particles``, ``seed`` or ``sigma`` out of range.
    """
    _check_run(particles, seed, sigma)
    check_units(tracks)
    cfg = config or BeliefConfig()
    if sigma is not None:
        cfg = BeliefConfig(**{**cfg.__dict__, "sigma": sigma})
    if tracks.registration_sigma and cfg.shared_sigma is None:
        cfg = BeliefConfig(**{**cfg.__dict__, "shared_sigma": tracks.registration_sigma})
    gen = torch.Generator().manual_seed(int(seed))

    def batch(a: np.ndarray | None) -> torch.Tensor | None:
        return None if a is None else torch.tensor(a[None], dtype=torch.float32)

    obs = PartObservation(
        batch(tracks.part_points),
        batch(tracks.object_points),
        batch(tracks.handle_pos),
        batch(tracks.handle_dir),
    )
    hyps = get_prior(prior).sample(obs, particles, gen)
    belief = ArticulationBelief(hyps, cfg, generator=gen)
    entropy = [float(belief.entropy()[0])]
    history = [belief.type_probs()[0].tolist()]
    t0 = time.perf_counter()
    for i, frame in enumerate(tracks.points):
        info = belief.update(torch.tensor(frame[None], dtype=torch.float32))
        if progress is not None:
            progress(i + 1, len(tracks.points), time.perf_counter() - t0)
        if info.reason.startswith("first"):
            if on_step is not None:
                on_step(i, belief, entropy[0])
            continue
        entropy.append(float(belief.entropy()[0]))
        history.append(belief.type_probs()[0].tolist())
        if on_step is not None:
            on_step(i, belief, entropy[-1])
    ev = belief.evidence(evidence)[0]
    return _result(point_estimate(belief.hypotheses), ev, entropy, history, len(tracks.points) - 1)


def _result(est, ev: Evidence, entropy: list[float], history: list, steps: int) -> EstimateResult:
    """The printed result of a point estimate and its evidence."""
    t = JointType(int(est.type[0]))
    names = [jt.name.lower() for jt in JointType]
    probs = {nm: float(p) for nm, p in zip(names, est.type_probs[0].tolist(), strict=True)}
    seen = ev.observed
    e = ev.to_dict()
    return EstimateResult(
        status=ev.status,
        cause=ev.cause,
        type=t.name.lower() if seen else None,
        type_probs=probs,
        axis=[float(v) for v in est.axis[0]] if seen and t != JointType.FIXED else None,
        pivot=[float(v) for v in est.pivot[0]] if seen and t == JointType.REVOLUTE else None,
        entropy=entropy,
        steps=steps,
        frames_used=ev.frames_used,
        points_used=ev.points_used,
        points_valid=ev.points_valid,
        sigma=e["sigma"],
        inlier_fraction=e["inlier_fraction"],
        motion=e["motion"],
        type_probs_history=history,
    )


def plot_estimate(result: EstimateResult, path: str | Path) -> None:
    """Entropy and type probabilities against the step, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    steps = np.arange(len(result.entropy))
    hist = np.array(result.type_probs_history)
    fig, (ax1, ax2) = plt.subplots(2, 1, figsize=(6, 5), sharex=True)
    ax1.plot(steps, result.entropy, color="k")
    ax1.set_ylabel("belief entropy [nats]")
    ax1.set_title(f"estimate: {result.type}")
    for i, jt in enumerate(JointType):
        ax2.plot(steps, hist[:, i], label=jt.name.lower())
    ax2.set_ylim(-0.02, 1.02)
    ax2.set_xlabel("step")
    ax2.set_ylabel("type probability")
    ax2.legend(loc="center right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
