"""Where the object stands in the world: its root pose, shared by the scene and the cameras.

It sits below both :mod:`hiddenkin.sim.scene` (which places the object) and
:mod:`hiddenkin.sim.cameras` (whose default views are anchored to the object), so neither
imports the other lazily.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiddenkin.sim.transforms import rotate, yaw_quat

__all__ = ["Placement", "default_placement"]


@dataclass(frozen=True)
class Placement:
    """Pose of the object's root body in the world.

    Attributes:
        pos: ``(3,)`` position of the object frame origin (m).
        yaw: rotation about world z (rad).
    """

    pos: tuple[float, float, float] | np.ndarray = (0.55, 0.0, 0.0)
    yaw: float = float(np.pi)

    def __post_init__(self) -> None:
        p = np.asarray(self.pos, dtype=float)
        if p.shape != (3,) or not np.isfinite(p).all() or not np.isfinite(self.yaw):
            raise ValueError(f"Placement needs a finite pos (3,) and yaw, got {self.pos}")
        object.__setattr__(self, "pos", p)
        object.__setattr__(self, "yaw", float(self.yaw))

    @property
    def quat(self) -> np.ndarray:
        """``(4,)`` wxyz orientation of the object frame."""
        return yaw_quat(self.yaw)

    def point_to_world(self, p: np.ndarray) -> np.ndarray:
        """Object-frame points ``(..., 3)`` to world."""
        return rotate(self.quat, p) + self.pos

    def dir_to_world(self, v: np.ndarray) -> np.ndarray:
        """Object-frame directions ``(..., 3)`` to world."""
        return rotate(self.quat, v)


def default_placement() -> Placement:
    """The object 0.55 m in front of the origin, its front facing the robot (-x)."""
    return Placement((0.55, 0.0, 0.0), float(np.pi))
