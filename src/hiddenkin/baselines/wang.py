"""Wang et al. 2024 (online axis estimation while manipulating): one estimate, refitted.

The target part's tracked points (the env's ``tracks``) are fitted with one rigid motion
over a sliding window of frames (trimmed Kabsch, ``hiddenkin.articulation.fit``), and the
screw of that motion (:func:`~hiddenkin.articulation.fit.screw_from_rigid`) gives the
joint: revolute when the rotation angle is significant (above ``min_angle`` and turning
the part's points by more than ``rot_ratio`` times its slide along the screw axis), else
prismatic along the displacement. Before any motion (grasp point moved less than
``min_motion``) there is no estimate to follow: the controller pulls along the outward
front normal and reports ``fixed``. Afterwards the grasp point follows the current
estimate (revolute: ``u x (g - p)``; prismatic: ``u``), refitted every step as motion
accumulates. A single estimate, no distribution: ``type_probs`` is one-hot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch

from hiddenkin.articulation.fit import rigid_fit_numpy, screw_from_rigid
from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.controllers.motion import MotionFollower, MotionLoopConfig

__all__ = ["WangConfig", "fit_joint", "WangOnline"]

_DT = torch.float64


@dataclass(frozen=True)
class WangConfig(MotionLoopConfig):
    """Settings of the online-fit baseline (motion fields as the flow follower's)."""

    window: int = 40
    """Frames of the sliding window (the fit runs from its oldest frame to now)."""
    min_angle: float = math.radians(4.0)
    """Smallest rotation angle (rad) that can make the fit revolute."""
    rot_ratio: float = 1.0
    """Revolute when angle x part radius > rot_ratio x |slide along the screw axis|."""
    min_motion: float = 0.005
    """Grasp-point displacement (m) before the fit is trusted."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.window < 2:
            raise ValueError("WangConfig.window must be >= 2")
        for f in ("min_angle", "rot_ratio", "min_motion"):
            if not getattr(self, f) > 0:
                raise ValueError(f"WangConfig.{f} must be > 0")


def fit_joint(
    x: np.ndarray,
    y: np.ndarray,
    min_angle: float = math.radians(4.0),
    rot_ratio: float = 1.0,
    min_motion: float = 0.005,
    fallback_axis: np.ndarray | None = None,
) -> JointEstimate:
    """One joint from tracked points before ``x`` and after ``y`` (``(M, 3)``, NaN unseen).

    Args:
        x, y: the two frames.
        min_angle: rotation (rad) needed for a revolute call.
        rot_ratio: revolute when ``angle * radius > rot_ratio * |slide|`` (radius: RMS
            distance of the points from their centroid).
        min_motion: below this largest point displacement (m) the part counts as fixed.
        fallback_axis: ``(3,)`` axis reported for a fixed call (default ``+z``).

    Returns:
        ``JointEstimate`` with ``N = 1`` (one-hot ``type_probs``).
    """
    ok = np.isfinite(x).all(1) & np.isfinite(y).all(1)
    ref = np.nanmean(x, 0) if np.isfinite(x).any() else np.zeros(3)
    fb = np.array([0.0, 0.0, 1.0]) if fallback_axis is None else np.asarray(fallback_axis, float)
    fixed = JointEstimate(
        torch.tensor([int(JointType.FIXED)]),
        torch.tensor([[0.0, 0.0, 1.0]], dtype=_DT),
        torch.as_tensor(fb / np.linalg.norm(fb), dtype=_DT)[None],
        torch.as_tensor(ref, dtype=_DT)[None],
    )
    if ok.sum() < 4:
        return fixed
    rn, tn, _, _ = rigid_fit_numpy(x, y)
    r = torch.as_tensor(rn[None], dtype=_DT)
    t = torch.as_tensor(tn[None], dtype=_DT)
    xo = x[ok]
    moved = xo @ rn.T + tn - xo
    if np.median(np.linalg.norm(moved, axis=1)) < min_motion:
        return fixed
    c = xo.mean(0)
    axis, angle, pivot, slide = screw_from_rigid(r, t, torch.as_tensor(c[None], dtype=_DT))
    radius = float(np.sqrt(((xo - c) ** 2).sum(1).mean()))
    ang = float(angle[0])
    if ang > min_angle and ang * radius > rot_ratio * abs(float(slide[0])):
        return JointEstimate(
            torch.tensor([int(JointType.REVOLUTE)]),
            torch.tensor([[1.0, 0.0, 0.0]], dtype=_DT),
            axis,
            pivot,
        )
    d = moved.mean(0)
    u = d / max(np.linalg.norm(d), 1e-12)
    return JointEstimate(
        torch.tensor([int(JointType.PRISMATIC)]),
        torch.tensor([[0.0, 1.0, 0.0]], dtype=_DT),
        torch.as_tensor(u, dtype=_DT)[None],
        torch.as_tensor(c, dtype=_DT)[None],
    )


def joint_direction(est: JointEstimate, g: np.ndarray) -> np.ndarray | None:
    """Unit motion of point ``g`` ``(3,)`` under a joint estimate (``None`` for fixed)."""
    jt = int(est.type[0])
    u = est.axis[0].numpy()
    if jt == int(JointType.PRISMATIC):
        return u
    if jt == int(JointType.REVOLUTE):
        d = np.cross(u, g - est.pivot[0].numpy())
        n = np.linalg.norm(d)
        return d / n if n > 1e-9 else None
    return None


class WangOnline(MotionFollower):
    """Track, fit one joint over a sliding window, follow it, refit (module docstring).

    Args:
        config: settings.
    """

    name = "wang"

    def __init__(self, config: WangConfig | None = None):
        super().__init__(config or WangConfig())

    def start(self, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        self.frames: list[np.ndarray] = []
        self._est: JointEstimate | None = None

    def observe(self, obs: dict[str, np.ndarray]) -> None:
        c = self.config
        self.frames.append(np.asarray(obs["tracks"], float))
        if len(self.frames) > c.window:
            self.frames = self.frames[-c.window :]
        self._est = None

    def estimate(self) -> JointEstimate:
        if self._est is None:
            c = self.config
            fb = getattr(getattr(self, "grasp", None), "normal0", None)
            x, y = self.frames[0], self.frames[-1]
            self._est = fit_joint(x, y, c.min_angle, c.rot_ratio, c.min_motion, fb)
        return self._est

    def direction(self, grasp_point: np.ndarray, obs: dict[str, Any]) -> np.ndarray | None:
        return joint_direction(self.estimate(), grasp_point)
