"""Synthetic articulated motions and tracker-like tracks, for tests, demos and benchmarks.

A part is a thin box panel; its joint is a hinge along one of the panel's edges, a slide
along its outward normal, or fixed. Tracks imitate a real tracker registering to the first
frame: millimetre noise on every frame, occasional glitches of centimetres, and points
missing in some frames (NaN).

Two generators break the one-rigid-part assumption on purpose, to test the adequacy check
(:mod:`hiddenkin.articulation.evidence`): points that each wander on their own
(:func:`random_walk_tracks`) and two panels moving on joints of their own
(:func:`two_part_tracks`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiddenkin.articulation.joints import JointType

__all__ = [
    "SyntheticJoint",
    "TrackNoise",
    "random_panel",
    "random_joint",
    "move_points",
    "make_tracks",
    "random_walk_tracks",
    "two_part_tracks",
]


@dataclass(frozen=True)
class SyntheticJoint:
    """A ground-truth joint (world frame)."""

    type: JointType
    axis: np.ndarray
    pivot: np.ndarray


@dataclass(frozen=True)
class TrackNoise:
    """Tracker imperfections.

    Attributes:
        sigma: per-coordinate Gaussian noise of every observed point, every frame (m).
        glitch_prob: probability that a point is off by a glitch in a frame.
        glitch_scale: std of a glitch offset per coordinate (m).
        missing_prob: probability that a point is not observed in a frame.
    """

    sigma: float = 0.0015
    glitch_prob: float = 0.0
    glitch_scale: float = 0.05
    missing_prob: float = 0.0

    def __post_init__(self) -> None:
        if self.sigma < 0 or self.glitch_scale < 0:
            raise ValueError("noise scales must be >= 0")
        for name in ("glitch_prob", "missing_prob"):
            p = getattr(self, name)
            if not 0 <= p < 1:
                raise ValueError(f"{name} must be in [0, 1), got {p}")


def _rot(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def random_panel(
    rng: np.random.Generator, num_points: int = 200, random_pose: bool = True
) -> tuple[np.ndarray, np.ndarray]:
    """Points on the front of a door/drawer panel, and the panel's frame.

    Returns:
        ``points`` ``(M, 3)`` and ``frame`` ``(3, 3)`` whose columns are the panel's width,
        height and outward normal directions.
    """
    w, hgt, thick = rng.uniform(0.25, 0.6), rng.uniform(0.2, 0.8), 0.02
    uv = rng.uniform(-0.5, 0.5, size=(num_points, 2)) * np.array([w, hgt])
    local = np.column_stack([uv, np.full(num_points, thick / 2)])
    frame = _rot(rng) if random_pose else np.eye(3)
    centre = rng.uniform(-0.5, 0.5, size=3) if random_pose else np.zeros(3)
    pts = local @ frame.T + centre
    return pts, np.column_stack([frame[:, 0] * w, frame[:, 1] * hgt, frame[:, 2]])


def random_joint(
    rng: np.random.Generator,
    points: np.ndarray,
    frame: np.ndarray,
    joint_type: JointType | None = None,
) -> SyntheticJoint:
    """A plausible joint for a panel: a hinge on one of its edges, a slide, or fixed."""
    jt = JointType(int(rng.integers(3))) if joint_type is None else JointType(joint_type)
    centre = points.mean(0)
    normal = frame[:, 2]
    if jt == JointType.PRISMATIC:
        return SyntheticJoint(jt, normal.copy(), centre.copy())
    if jt == JointType.FIXED:
        return SyntheticJoint(jt, normal.copy(), centre.copy())
    edge = int(rng.integers(4))  # left, right, bottom, top
    half_w, half_h = frame[:, 0] / 2, frame[:, 1] / 2
    if edge < 2:
        sgn = -1 if edge == 0 else 1
        pivot = centre + sgn * half_w
        along = frame[:, 1] / np.linalg.norm(frame[:, 1])
    else:
        sgn = -1 if edge == 2 else 1
        pivot = centre + sgn * half_h
        along = frame[:, 0] / np.linalg.norm(frame[:, 0])
    # Sign the axis so that a positive angle swings the panel outward (along +normal).
    arm = centre - pivot
    if np.dot(np.cross(along, arm), normal) < 0:
        along = -along
    return SyntheticJoint(jt, along, pivot)


def move_points(points: np.ndarray, joint: SyntheticJoint, dq: float) -> np.ndarray:
    """Rigidly move ``(M, 3)`` points by joint displacement ``dq``."""
    if joint.type == JointType.FIXED or dq == 0:
        return points.copy()
    u = joint.axis / np.linalg.norm(joint.axis)
    if joint.type == JointType.PRISMATIC:
        return points + dq * u
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    r = np.eye(3) + np.sin(dq) * k + (1 - np.cos(dq)) * k @ k
    return (points - joint.pivot) @ r.T + joint.pivot


def make_tracks(
    points: np.ndarray,
    joint: SyntheticJoint,
    dq: np.ndarray,
    noise: TrackNoise,
    rng: np.random.Generator,
) -> np.ndarray:
    """Tracks of ``points`` through the displacements ``dq`` ``(T+1,)``: ``(T+1, M, 3)``."""
    frames = []
    for q in np.asarray(dq, dtype=float):
        p = move_points(points, joint, float(q))
        p = p + rng.normal(scale=noise.sigma, size=p.shape)
        g = rng.random(len(p)) < noise.glitch_prob
        p[g] += rng.normal(scale=noise.glitch_scale, size=(int(g.sum()), 3))
        miss = rng.random(len(p)) < noise.missing_prob
        p[miss] = np.nan
        frames.append(p)
    return np.stack(frames)


def random_walk_tracks(
    rng: np.random.Generator, num_points: int = 300, steps: int = 20, total: float = 0.045
) -> tuple[np.ndarray, np.ndarray]:
    """Points of a panel that each take an independent Gaussian random walk: no rigid motion.

    Args:
        rng: randomness.
        num_points: M.
        steps: T.
        total: rms distance (m) a point has wandered after ``steps`` steps.

    Returns:
        ``(T+1, M, 3)`` tracks and the ``(M, 3)`` panel points of the first frame.
    """
    pts, _ = random_panel(rng, num_points)
    step = total / np.sqrt(3 * steps)
    walk = np.cumsum(rng.normal(scale=step, size=(steps, num_points, 3)), 0)
    return np.concatenate([pts[None], pts[None] + walk]), pts


def two_part_tracks(
    rng: np.random.Generator,
    num_points: int = 300,
    steps: int = 20,
    share: float = 0.5,
    noise: TrackNoise | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Two panels side by side, one hinged, one sliding, moving at once (as two doors or a
    door and a drawer tracked as one part).

    Args:
        rng: randomness.
        num_points: M over both panels.
        steps: T.
        share: share of the points on the hinged panel.
        noise: tracker noise (default: 1.5 mm, nothing else).

    Returns:
        ``(T+1, M, 3)`` tracks and the ``(M, 3)`` points of the first frame.
    """
    noise = noise or TrackNoise()
    m_a = int(round(share * num_points))
    pts_a, frame = random_panel(rng, m_a)
    pts_b = (
        random_panel(rng, num_points - m_a, random_pose=False)[0]
        @ (frame / np.linalg.norm(frame, axis=0)).T
        + pts_a.mean(0)
        + 0.8 * frame[:, 0]
    )
    hinge = random_joint(rng, pts_a, frame, JointType.REVOLUTE)
    slide = SyntheticJoint(JointType.PRISMATIC, frame[:, 2].copy(), pts_b.mean(0))
    q = np.linspace(0.0, 1.0, steps + 1)
    a = make_tracks(pts_a, hinge, 0.6 * q, noise, rng)
    b = make_tracks(pts_b, slide, 0.15 * q, noise, rng)
    return np.concatenate([a, b], 1), np.concatenate([pts_a, pts_b])
