"""The motion loop that every acting method shares: grasp, probe, follow a direction, stop.

:class:`MotionFollower` runs the episode (see :mod:`hiddenkin.controllers.flow_following`
for the phases); a method subclasses it and gives the direction to follow, how to fold in
a frame and its joint estimate. Wang et al., AKM and H-SAUR (``hiddenkin.baselines``) and
the belief-driven controller all run this loop with their own :class:`MotionLoopConfig`
subclass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hiddenkin.articulation.fit import rigid_fit_numpy
from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.controllers.grasp import FAST_GRASP, GraspPrimitive
from hiddenkin.experts.scripted import ExpertConfig
from hiddenkin.priors import PartObservation
from hiddenkin.sim.robots import FINGER_MAX
from hiddenkin.sim.transforms import mat_to_quat, quat_mul

__all__ = [
    "PartMotion",
    "part_motion",
    "rigid_motion",
    "initial_part_observation",
    "follow_action",
    "probe_directions",
    "MotionLoopConfig",
    "MotionFollower",
]

_DT = torch.float64


@dataclass(frozen=True)
class PartMotion:
    """Rigid motion of the target part since the first frame, from the tracks.

    Attributes:
        rotation: ``(3, 3)``; translation: ``(3,)`` (``y = R x + t``, world).
        angle: rotation angle (rad); valid: enough tracks were seen.
    """

    rotation: np.ndarray
    translation: np.ndarray
    angle: float
    valid: bool

    def apply(self, x: np.ndarray) -> np.ndarray:
        """Move points ``(..., 3)`` of the first frame to now."""
        return x @ self.rotation.T + self.translation


def part_motion(initial: np.ndarray, current: np.ndarray, min_points: int = 6) -> PartMotion:
    """Robust (trimmed) rigid fit of ``(M, 3)`` tracks, first frame to now (NaN: unseen)."""
    ok = np.isfinite(initial).all(1) & np.isfinite(current).all(1)
    if ok.sum() < min_points:
        return PartMotion(np.eye(3), np.zeros(3), 0.0, False)
    r, t, _, _ = rigid_fit_numpy(initial, current)
    return rigid_motion(r, t)


def rigid_motion(r: np.ndarray, t: np.ndarray) -> PartMotion:
    """The :class:`PartMotion` of a rigid fit ``y = r x + t`` (its angle from the trace)."""
    ang = float(np.arccos(np.clip((np.trace(r) - 1) / 2, -1.0, 1.0)))
    return PartMotion(r, t, ang, True)


def initial_part_observation(obs: dict[str, np.ndarray], grasp: GraspPrimitive):
    """The prior's input: target-part points of the first cloud and the handle cue.

    Falls back to the first tracks when the observation has no cloud (``obs_mode="state"``).

    Returns:
        ``hiddenkin.priors.PartObservation`` with ``N = 1``.
    """
    if "pointcloud" in obs:
        part = obs["pointcloud"][:, :3][obs["pointcloud_mask"].astype(bool)]
    else:
        part = obs["tracks"][np.isfinite(obs["tracks"]).all(1)]
    if len(part) < 3:
        part = obs["tracks"][np.isfinite(obs["tracks"]).all(1)]
    if len(part) < 3:
        raise ValueError("fewer than 3 target-part points in the first observation")
    return PartObservation(
        part_points=torch.as_tensor(part, dtype=_DT)[None],
        handle_pos=torch.as_tensor(grasp.handle_pos0, dtype=_DT)[None],
        handle_dir=torch.as_tensor(grasp.handle_dir0, dtype=_DT)[None],
    )


def follow_action(
    base: np.ndarray,
    direction: np.ndarray,
    step: float,
    motion: PartMotion,
    grasp_quat: np.ndarray,
) -> np.ndarray:
    """Move the grasp point by ``step`` along ``direction``; the hand turns with the part.

    Args:
        base: ``(3,)`` current grasp point.
        direction: ``(3,)`` unit direction.
        step: length (m).
        motion: the part's motion since the first frame.
        grasp_quat: ``(4,)`` hand orientation when the grasp closed, expressed at the
            first frame (the part's rotation at grasp time removed).

    Returns:
        The closed-finger action ``(9,)``.
    """
    q = quat_mul(mat_to_quat(motion.rotation), grasp_quat)
    return np.concatenate([base + step * direction, q, np.zeros(2)])


@dataclass(frozen=True)
class MotionLoopConfig:
    """Settings of the grasp-probe-follow loop that every acting method shares
    (:class:`MotionFollower`); each method's config extends it."""

    step: float = 0.05
    """Grasp-point displacement commanded per step (m); the hand lags its target, so the
    part moves about a third of this per step."""
    probe_step: float = 0.02
    """``step`` while probing: a gentle pull. A hard one locks a handle that sits next to
    the hinge (the hand cannot turn with a part it does not yet know) and the fingers slip
    off it."""
    probe_dist: float = 0.015
    """Median displacement of the tracked part points that ends the probe pull (m)."""
    probe_angle: float = 0.05
    """Rotation of the part (rad) that also ends the probe pull."""
    probe_steps: int = 5
    """Probe steps without progress (1 mm of new median track motion) per probe direction
    (normal, then sideways, up, down) before the next one; after all five the method's
    direction is followed anyway."""
    probe_confidence: float = 0.95
    """The probe also ends once the part has moved ``probe_dist / 3`` and the method's own
    estimate gives a moving joint type this much mass."""
    door_goal: float = 0.8
    """Stop when the part has turned this far (rad)."""
    drawer_goal: float = 0.3
    """Stop when the part has slid this far (m, with less than ``slide_max_angle`` turn)."""
    slide_max_angle: float = 0.15
    """A motion turning less than this (rad) is measured as a slide for the goal test."""
    stall_steps: int = 8
    """Stop when the median displacement of the tracked part points grew less than
    ``stall_dist`` over this many steps of following."""
    stall_dist: float = 0.005
    """See ``stall_steps`` (m)."""
    lost_dist: float = 0.06
    """The grasp is lost when the hand is this far from the tracked grasp point (m)."""
    max_retries: int = 1
    """Regrasps after a lost grasp."""
    empty_regrasps: int = 2
    """Grasps taken again when the fingers closed on nothing (closed all the way: a
    reach that timed out short of the handle, as an arm whose base still slides does),
    before the loop goes on as if it held the handle. A gripper's width reading gives it;
    ``0``: never (the loop before this setting)."""
    grasp: ExpertConfig = FAST_GRASP
    """Grasp primitive settings."""

    def __post_init__(self) -> None:
        name = type(self).__name__
        for f in (
            "step",
            "probe_step",
            "probe_dist",
            "probe_angle",
            "door_goal",
            "drawer_goal",
            "slide_max_angle",
            "stall_dist",
            "lost_dist",
            "probe_confidence",
        ):
            v = getattr(self, f)
            if not (isinstance(v, float | int) and math.isfinite(v) and v > 0):
                raise ValueError(f"{name}.{f} must be finite and > 0, got {v!r}")
        for f in ("probe_steps", "stall_steps"):
            if int(getattr(self, f)) < 1:
                raise ValueError(f"{name}.{f} must be >= 1")
        if self.max_retries < 0 or self.empty_regrasps < 0:
            raise ValueError(f"{name}.max_retries and empty_regrasps must be >= 0")
        if self.probe_confidence > 1:
            raise ValueError(f"{name}.probe_confidence must be <= 1, got {self.probe_confidence}")


def probe_directions(normal: np.ndarray) -> np.ndarray:
    """``(5, 3)`` probe pulls: the outward ``normal``, then sideways both ways, up, down."""
    n = normal / np.linalg.norm(normal)
    side = np.cross(np.array([0.0, 0.0, 1.0]), n)
    if np.linalg.norm(side) < 1e-6:
        side = np.array([1.0, 0.0, 0.0])
    side /= np.linalg.norm(side)
    up = np.cross(n, side)
    return np.stack([n, side, -side, up, -up])


class MotionFollower:
    """Shared closed loop of the acting methods: grasp, probe, follow a direction, stop.

    Subclasses give :meth:`direction` (unit ``(3,)`` at the grasp point, or ``None`` for
    the probe pull), :meth:`observe` (fold in a frame) and :meth:`estimate`.

    Args:
        config: a :class:`MotionLoopConfig` (or a subclass: every method extends it) with the
            loop's fields (``step``, ``probe_*``, goals, stall, lost, retries, ``grasp``).
    """

    name = "follower"
    probe = True
    """Pull along the front normal until motion is seen (``False``: decide at once)."""

    def __init__(self, config: Any):
        self.config = config
        self.phase = "grasp"

    # -- hooks -------------------------------------------------------------------------
    def start(self, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        """Build the estimator from the first observation."""

    def observe(self, obs: dict[str, np.ndarray]) -> None:
        """Fold in the current observation (called every step)."""

    def direction(self, grasp_point: np.ndarray, obs: dict[str, np.ndarray]) -> np.ndarray | None:
        """Unit direction ``(3,)`` for the grasp point, or ``None`` to pull along the normal."""
        return None

    def estimate(self) -> JointEstimate:
        raise NotImplementedError

    def readout(self) -> dict[str, Any]:
        return {"entropy": None, "phase": self.phase}

    def part_motion(self, obs: dict[str, np.ndarray]) -> PartMotion:
        """The part's rigid motion from the first frame to ``obs`` (after :meth:`observe`)."""
        return part_motion(self.initial_tracks, np.asarray(obs["tracks"], float))

    # -- loop --------------------------------------------------------------------------
    @property
    def done(self) -> bool:
        return self.phase == "done"

    def reset(self, env: Any, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        """Start an episode (``env`` is an ``OpenPartEnv`` just reset, ``obs`` its first)."""
        self.env = env
        self.rng = rng
        self.grasp = GraspPrimitive(env.scene, self.config.grasp)
        self.initial_tracks = np.asarray(obs["tracks"], float).copy()
        self.phase = "grasp"
        self.retries = 0
        self.empty_regrasps = 0  # grasps taken again after closing on nothing
        self.grasp_local: np.ndarray | None = None  # grasp point at the first frame
        self.grasp_quat0: np.ndarray | None = None
        self.motion = PartMotion(np.eye(3), np.zeros(3), 0.0, False)
        self.probe_k = 0  # current probe direction
        self.probe_idle = 0  # its steps without progress
        self.probe_best = 0.0  # largest median track displacement so far (m)
        self.probe_dirs = probe_directions(self.grasp.normal0)
        self.history: list[float] = []  # median track displacement per step (m)
        self.hold: np.ndarray | None = None
        self.start(obs, rng)
        self.observe(obs)

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """Fold in ``obs`` and return the action ``(9,)``."""
        c = self.config
        self.observe(obs)
        m = self.part_motion(obs)
        if m.valid:
            self.motion = m
        if self.phase == "grasp":
            a = self.grasp.act()
            if self.grasp.holding:
                if self.grasp.closed_empty() and self.empty_regrasps < c.empty_regrasps:
                    self.empty_regrasps += 1  # closed on nothing: open and reach again
                    self.grasp.regrasp()
                    ee_p, ee_q = self.grasp.ee_pose()
                    return np.concatenate([ee_p, ee_q, np.full(2, FINGER_MAX)])
                self._on_grasp()
            return a
        ee_p, ee_q = self.grasp.ee_pose()
        if self.phase == "done":
            return self.hold
        g = self.motion.apply(self.grasp_local)
        if np.linalg.norm(g - ee_p) > c.lost_dist:
            if self.retries < c.max_retries:
                self.retries += 1
                self.grasp.regrasp()
                self.phase = "grasp"
                return np.concatenate([ee_p, ee_q, np.full(2, FINGER_MAX)])
            return self._finish(ee_p, ee_q)
        # motion of the part, not of the grasp point: a handle near the hinge barely moves
        x0 = self.initial_tracks[np.isfinite(self.initial_tracks).all(1)]
        moved = (
            float(np.median(np.linalg.norm(self.motion.apply(x0) - x0, axis=1))) if len(x0) else 0.0
        )
        self.history.append(moved)
        if self._opened() or self._stalled():
            return self._finish(ee_p, ee_q)
        d = None
        if self.phase == "probe":
            self._probe_progress(moved)
            if (
                moved >= c.probe_dist
                or self.motion.angle >= c.probe_angle
                or self.probe_k >= len(self.probe_dirs)
                or self._confident(moved)
            ):
                self.phase = "follow"
            else:
                d = self.motion.rotation @ self.probe_dirs[self.probe_k]
        if self.phase != "probe":
            d = self.direction(g, obs)
        if d is None or not np.all(np.isfinite(d)) or np.linalg.norm(d) < 1e-9:
            d = self.motion.rotation @ self.grasp.normal0
        d = d / np.linalg.norm(d)
        step = c.probe_step if self.phase == "probe" else c.step
        return follow_action(g, d, step, self.motion, self.grasp_quat0)

    def _probe_progress(self, moved: float) -> None:
        """Keep a probe direction while it moves the part; the next after ``probe_steps``
        steps without 1 mm of new motion."""
        if moved > self.probe_best + 1e-3:
            self.probe_best, self.probe_idle = moved, 0
            return
        self.probe_idle += 1
        if self.probe_idle >= self.config.probe_steps:
            self.probe_k, self.probe_idle = self.probe_k + 1, 0

    def _confident(self, moved: float) -> bool:
        """The method's estimate names a moving joint with ``probe_confidence`` of the mass
        and the part has moved a third of ``probe_dist``: no need to probe further."""
        c = self.config
        if moved < c.probe_dist / 3:
            return False
        est = self.estimate()
        jt = int(est.type[0])
        return jt != int(JointType.FIXED) and float(est.type_probs[0, jt]) >= c.probe_confidence

    def _on_grasp(self) -> None:
        ee_p, ee_q = self.grasp.ee_pose()
        inv = self.motion.rotation.T
        self.grasp_local = inv @ (ee_p - self.motion.translation)
        self.grasp_quat0 = quat_mul(mat_to_quat(inv), ee_q)
        self.phase = (
            "probe"
            if self.probe
            and self.motion.angle < 0.05
            and np.linalg.norm(self.motion.translation) < self.config.probe_dist
            else "follow"
        )
        self.history = []

    def _opened(self) -> bool:
        c, m = self.config, self.motion
        if m.angle >= c.door_goal:
            return True
        centre = np.nanmean(self.initial_tracks, 0)
        slide = float(np.linalg.norm(m.apply(centre) - centre))
        return m.angle < c.slide_max_angle and slide >= c.drawer_goal

    def _stalled(self) -> bool:
        c, h = self.config, self.history
        if self.phase != "follow" or len(h) <= c.stall_steps:
            return False
        # the part's motion, not the grasp point's: a handle by the hinge barely moves
        return h[-1] - h[-1 - c.stall_steps] < c.stall_dist

    def _finish(self, ee_p: np.ndarray, ee_q: np.ndarray) -> np.ndarray:
        self.phase = "done"
        self.hold = np.concatenate([ee_p, ee_q, np.zeros(2)])
        return self.hold
