"""The safety layer between the policy and the robot: smoothing, then per-step limits.

The policy commands an end-effector target relative to the measured pose
(:func:`hiddenkin.learning.actions.delta_to_absolute`; its box allows 6 cm along each
world axis and 0.2 rad about each per step, 10 cm and 0.35 rad along a diagonal). On a
robot the layer bounds what reaches the arm, every step, in this order:

1. **Smoothing**: the target is blended with the previous safe target,
   ``x = (1 - a) x_policy + a x_prev`` (the orientation by normalised linear blending of
   the two quaternions, signs aligned), ``a = SafetyConfig.smoothing``; a jerk of the
   policy reaches the arm spread over a few steps. ``a = 0`` is off.
2. **Displacement clipping**: the target's distance from the *measured* hand position is
   cut to ``max_translation`` (a ball, whatever the direction) and its rotation from the
   measured orientation to ``max_rotation`` (about the same axis), so that a stale or
   wrong command can never ask for a large jump.
3. **Workspace box**: optionally, the target position is clamped to ``workspace``
   (world, m).

The gripper command passes unchanged (the policy's decision, fully open or closed).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["SafetyConfig", "SafetyLayer", "quat_multiply"]


@dataclass(frozen=True)
class SafetyConfig:
    """Limits of the safety layer (module docstring).

    Attributes:
        max_translation: largest distance of the target from the measured hand position
            per step (m).
        max_rotation: largest rotation of the target from the measured hand orientation
            per step (rad).
        smoothing: weight of the previous safe target in the blend, in ``[0, 1)``
            (0: no smoothing).
        workspace: ``((x0, y0, z0), (x1, y1, z1))`` world box the target position is kept
            in, or ``None`` (no box).
    """

    max_translation: float = 0.04
    max_rotation: float = 0.2
    smoothing: float = 0.3
    workspace: tuple[tuple[float, float, float], tuple[float, float, float]] | None = None

    def __post_init__(self) -> None:
        for f in ("max_translation", "max_rotation"):
            v = getattr(self, f)
            if not (np.isfinite(v) and v > 0):
                raise ValueError(f"SafetyConfig.{f} must be finite and > 0, got {v!r}")
        if not (np.isfinite(self.smoothing) and 0 <= self.smoothing < 1):
            raise ValueError(f"SafetyConfig.smoothing must be in [0, 1), got {self.smoothing!r}")
        if self.workspace is not None:
            box = np.asarray(self.workspace, dtype=float)
            if box.shape != (2, 3) or not np.isfinite(box).all() or not (box[0] < box[1]).all():
                raise ValueError(
                    "SafetyConfig.workspace must be ((x0, y0, z0), (x1, y1, z1)) with "
                    f"x0 < x1, y0 < y1, z0 < z1, got {self.workspace!r}"
                )
            object.__setattr__(self, "workspace", tuple(tuple(float(v) for v in r) for r in box))

    @classmethod
    def policy_box(cls, max_translation: float, max_rotation: float) -> SafetyConfig:
        """Limits that never bind on a policy whose box allows ``max_translation`` and
        ``max_rotation`` per axis (``DeltaActionConfig``): the box's diagonals, no
        smoothing. What the simulated evaluation runs with (the policy's own limits)."""
        return cls(max_translation * 3**0.5, max_rotation * 3**0.5, 0.0)

    def to_json(self) -> dict:
        return {
            "max_translation": self.max_translation,
            "max_rotation": self.max_rotation,
            "smoothing": self.smoothing,
            "workspace": None if self.workspace is None else [list(r) for r in self.workspace],
        }

    @classmethod
    def from_json(cls, d: dict) -> SafetyConfig:
        ws = d.get("workspace")
        return cls(
            float(d["max_translation"]),
            float(d["max_rotation"]),
            float(d["smoothing"]),
            None if ws is None else tuple(tuple(r) for r in ws),
        )


def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product of two wxyz quaternions ``(4,)``."""
    w1, x1, y1, z1 = a
    w2, x2, y2, z2 = b
    return np.array(
        [
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2,
            w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
        ]
    )


def _conj(q: np.ndarray) -> np.ndarray:
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def _unit(q: np.ndarray) -> np.ndarray:
    q = q / np.linalg.norm(q)
    return -q if q[0] < 0 else q


class SafetyLayer:
    """Applies :class:`SafetyConfig` to each step's target; :meth:`reset` per run."""

    def __init__(self, config: SafetyConfig | None = None) -> None:
        self.config = config or SafetyConfig()
        self._prev: tuple[np.ndarray, np.ndarray] | None = None
        self.clipped = False
        """Whether the last step's target was cut by a limit (not by the smoothing)."""

    def reset(self) -> None:
        self._prev = None

    def __call__(
        self, pos: np.ndarray, quat: np.ndarray, ee_pos: np.ndarray, ee_quat: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """The safe target of a policy target ``(pos, quat)`` given the measured hand pose
        ``(ee_pos, ee_quat)`` (world, wxyz; ``(3,)`` and ``(4,)`` each)."""
        cfg = self.config
        pos, quat = np.asarray(pos, np.float64), _unit(np.asarray(quat, np.float64))
        ee_pos, ee_quat = np.asarray(ee_pos, np.float64), _unit(np.asarray(ee_quat, np.float64))
        a = cfg.smoothing
        if self._prev is not None and a > 0:
            p0, q0 = self._prev
            pos = (1 - a) * pos + a * p0
            q0 = -q0 if float(q0 @ quat) < 0 else q0
            quat = _unit((1 - a) * quat + a * q0)
        clipped = False
        d = pos - ee_pos
        n = float(np.linalg.norm(d))
        if n > cfg.max_translation:
            pos = ee_pos + d * (cfg.max_translation / n)
            clipped = True
        rel = _unit(quat_multiply(quat, _conj(ee_quat)))  # target = rel * measured
        ang = 2.0 * float(np.arctan2(np.linalg.norm(rel[1:]), rel[0]))
        if ang > cfg.max_rotation:
            axis = rel[1:] / np.linalg.norm(rel[1:])
            h = 0.5 * cfg.max_rotation
            rel = np.concatenate([[np.cos(h)], np.sin(h) * axis])
            quat = _unit(quat_multiply(rel, ee_quat))
            clipped = True
        if cfg.workspace is not None:
            lo, hi = (np.asarray(v) for v in cfg.workspace)
            inside = np.clip(pos, lo, hi)
            clipped |= bool((inside != pos).any())
            pos = inside
        self.clipped = clipped
        self._prev = (pos.copy(), quat.copy())
        return pos, quat
