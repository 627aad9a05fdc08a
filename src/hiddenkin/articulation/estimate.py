"""Offline articulation estimation from recorded tracks (a real robot's first use).

``TRACKS.npz`` format:

* ``points``: float ``(T+1, M, 3)``, world frame, metres: the positions of M tracked points
  on the target part in each of T+1 frames, the same point in the same row every frame
  (as a tracker registering every frame to the first gives them); NaN where a point is not
  observed in a frame. The first frame should be the least-open state (``opening_only``).
* ``part_points`` (optional): float ``(P, 3)`` points of the target part at the first frame,
  for the prior's reference and extent; defaults to the finite points of the first frame.
* ``object_points`` (optional): float ``(Q, 3)`` the rest of the object at the first frame;
  tells the geometric and learned priors which side of the part faces outward.
* ``handle_pos`` / ``handle_dir`` (optional): float ``(3,)`` the grasp point and the long
  direction of the handle, an appearance cue for the priors.

This module imports neither MuJoCo nor a learning library.
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import torch

from hiddenkin.articulation.belief import ArticulationBelief, BeliefConfig
from hiddenkin.articulation.joints import JointType

__all__ = ["Tracks", "load_tracks", "save_tracks", "EstimateResult", "estimate_from_tracks"]


@dataclass(frozen=True)
class Tracks:
    """Recorded tracks: ``points`` ``(T+1, M, 3)`` and ``part_points`` ``(P, 3)``."""

    points: np.ndarray
    part_points: np.ndarray
    object_points: np.ndarray | None = None
    handle_pos: np.ndarray | None = None
    handle_dir: np.ndarray | None = None

    def __post_init__(self) -> None:
        p = self.points
        if p.ndim != 3 or p.shape[-1] != 3:
            raise ValueError(f"points must have shape (T+1, M, 3), got {p.shape}")
        if p.shape[0] < 2:
            raise ValueError(f"points needs at least 2 frames, got {p.shape[0]}")
        if np.isinf(p).any():
            raise ValueError("points holds inf values; mark unobserved points with NaN")
        pp = self.part_points
        if pp.ndim != 2 or pp.shape[-1] != 3:
            raise ValueError(f"part_points must have shape (P, 3), got {pp.shape}")
        if np.isfinite(pp).all(-1).sum() < 3:
            raise ValueError("part_points needs at least 3 finite points")
        op = self.object_points
        if op is not None and (op.ndim != 2 or op.shape[-1] != 3):
            raise ValueError(f"object_points must have shape (Q, 3), got {op.shape}")
        for name in ("handle_pos", "handle_dir"):
            v = getattr(self, name)
            if v is not None and (v.shape != (3,) or not np.isfinite(v).all()):
                raise ValueError(f"{name} must be 3 finite numbers, got {v!r}")


def load_tracks(path: str | Path) -> Tracks:
    """Read a ``TRACKS.npz`` file (see the module docstring)."""
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no tracks file at {path}")
    with np.load(path, allow_pickle=False) as z:
        if "points" not in z:
            raise ValueError(f"{path} has no 'points' array (found {sorted(z.files)})")
        points = np.asarray(z["points"], dtype=np.float64)
        if "part_points" in z:
            part = np.asarray(z["part_points"], dtype=np.float64)
        else:
            if points.ndim != 3:
                raise ValueError(f"points must have shape (T+1, M, 3), got {points.shape}")
            part = points[0][np.isfinite(points[0]).all(-1)]
        extra = {
            key: np.asarray(z[key], dtype=np.float64)
            for key in ("object_points", "handle_pos", "handle_dir")
            if key in z
        }
    return Tracks(points, part, **extra)


def save_tracks(path: str | Path, points: np.ndarray, part_points: np.ndarray | None = None):
    """Write a ``TRACKS.npz`` file."""
    arrays = {"points": np.asarray(points, dtype=np.float32)}
    if part_points is not None:
        arrays["part_points"] = np.asarray(part_points, dtype=np.float32)
    np.savez_compressed(path, **arrays)


@dataclass(frozen=True)
class EstimateResult:
    """What ``hiddenkin estimate`` prints (one JSON object)."""

    type: str
    type_probs: dict[str, float]
    axis: list[float] | None
    pivot: list[float] | None
    entropy: list[float]
    steps: int
    type_probs_history: list[list[float]]

    def to_json(self) -> str:
        d = dict(self.__dict__)
        d.pop("type_probs_history")
        return json.dumps(d)


def make_prior(name: str, **kw):
    """The prior named ``name`` (``uniform`` always; others when their package provides)."""
    try:
        from hiddenkin.priors import get_prior
    except ImportError:
        get_prior = None
    if get_prior is not None:
        return get_prior(name, **kw)
    if name != "uniform":
        raise ValueError(f"unknown prior {name!r}; available: uniform")
    from hiddenkin.priors.uniform import UniformPrior

    return UniformPrior(**kw)


def estimate_from_tracks(
    tracks: Tracks,
    *,
    particles: int = 200,
    sigma: float | None = None,
    prior: str = "uniform",
    seed: int = 0,
    config: BeliefConfig | None = None,
) -> EstimateResult:
    """Run the belief over every frame of ``tracks``.

    Args:
        tracks: the recorded tracks.
        particles: K.
        sigma: noise std per coordinate (m); None estimates it from the data.
        prior: prior name.
        seed: randomness.
        config: filter settings (``sigma`` overrides its ``sigma`` when given).

    Returns:
        The final point estimate and the per-step entropy.
    """
    from hiddenkin.articulation.metrics import point_estimate
    from hiddenkin.priors.base import PartObservation

    cfg = config or BeliefConfig()
    if sigma is not None:
        cfg = BeliefConfig(**{**cfg.__dict__, "sigma": sigma})
    gen = torch.Generator().manual_seed(seed)
    def batch(a: np.ndarray | None) -> torch.Tensor | None:
        return None if a is None else torch.tensor(a[None], dtype=torch.float32)

    obs = PartObservation(
        batch(tracks.part_points), batch(tracks.object_points), batch(tracks.handle_pos),
        batch(tracks.handle_dir),
    )
    hyps = make_prior(prior).sample(obs, particles, gen)
    belief = ArticulationBelief(hyps, cfg, generator=gen)
    entropy = [float(belief.entropy()[0])]
    history = [belief.type_probs()[0].tolist()]
    for frame in tracks.points:
        info = belief.update(torch.tensor(frame[None], dtype=torch.float32))
        if info.reason.startswith("first"):
            continue
        entropy.append(float(belief.entropy()[0]))
        history.append(belief.type_probs()[0].tolist())
    est = point_estimate(belief.hypotheses)
    t = JointType(int(est.type[0]))
    names = [jt.name.lower() for jt in JointType]
    probs = {nm: float(p) for nm, p in zip(names, est.type_probs[0].tolist(), strict=True)}
    return EstimateResult(
        type=t.name.lower(),
        type_probs=probs,
        axis=[float(v) for v in est.axis[0]] if t != JointType.FIXED else None,
        pivot=[float(v) for v in est.pivot[0]] if t == JointType.REVOLUTE else None,
        entropy=entropy,
        steps=len(tracks.points) - 1,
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
