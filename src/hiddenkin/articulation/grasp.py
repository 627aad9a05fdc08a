"""The motion the belief predicts at one point: where a held grasp point should go next.

The flow (:mod:`hiddenkin.articulation.flow`) renders the belief at every cloud point,
each particle's field divided by its mean magnitude over the part. A hand that holds the
part needs the motion at *its* point, as a direction and a turn per unit of travel:

- revolute particle ``k``: ``v_k = u_k x (g - p_k)``, ``r_k = |v_k|`` the grasp point's
  distance to the axis; the unit direction ``d_k = v_k / r_k`` and the turn per metre of
  grasp-point travel ``omega_k = u_k / r_k`` (rad/m). ``r_k`` is floored at ``min_radius``:
  a grasp on the axis itself cannot say which way the part turns, and the turn per metre
  would grow without bound;
- prismatic: ``d_k = u_k``, ``omega_k = 0``;
- fixed: ``d_k = 0``, ``omega_k = 0``.

The belief's readout is the weighted sum, ``d = sum_k w_k d_k`` and
``omega = sum_k w_k omega_k``. ``|d| <= 1``, with 1 when every particle agrees and less
where they disagree (or hold mass on ``fixed``), so ``|d|`` reads as the belief's
certainty about the direction. Moving the grasp point by ``s d`` and turning the hand by
``s omega`` is, for a converged belief, the joint's own rigid motion of the held point.

Sizes: ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import torch
from torch import Tensor

from hiddenkin.articulation.joints import Hypotheses, JointType

__all__ = ["GraspMotion", "grasp_motion", "DEFAULT_MIN_RADIUS"]

DEFAULT_MIN_RADIUS = 0.03
"""Floor on a revolute particle's radius at the grasp point (m)."""


class GraspMotion(tuple):
    """``(direction (N, 3), turn (N, 3))``: the belief's predicted motion at the grasp point
    per metre of its travel (unit-free direction with norm <= 1; rad/m)."""

    __slots__ = ()

    def __new__(cls, direction: Tensor, turn: Tensor) -> GraspMotion:
        return super().__new__(cls, (direction, turn))

    @property
    def direction(self) -> Tensor:
        return self[0]

    @property
    def turn(self) -> Tensor:
        return self[1]


def grasp_motion(
    h: Hypotheses, point: Tensor, *, min_radius: float = DEFAULT_MIN_RADIUS
) -> GraspMotion:
    """The belief's predicted motion at one point per environment (module docstring).

    Args:
        h: the particles, ``N`` environments of ``K``.
        point: ``(N, 3)`` the grasp point (world, m), in the particles' dtype.
        min_radius: floor on a revolute particle's distance to its axis (m), > 0.

    Returns:
        ``GraspMotion(direction (N, 3), turn (N, 3))``.
    """
    n = h.num_envs
    if point.shape != (n, 3):
        raise ValueError(f"point must be (N, 3) = ({n}, 3), got {tuple(point.shape)}")
    if point.dtype != h.axis.dtype:
        raise ValueError(f"point must have the belief's dtype {h.axis.dtype}, got {point.dtype}")
    if not bool(torch.isfinite(point).all()):
        raise ValueError("point must be finite")
    if not min_radius > 0:
        raise ValueError(f"min_radius must be > 0, got {min_radius}")
    w = h.log_weights.exp()  # (N, K)
    rev = (h.types == int(JointType.REVOLUTE)).to(point.dtype)
    pri = (h.types == int(JointType.PRISMATIC)).to(point.dtype)
    v = torch.linalg.cross(h.axis, point[:, None, :] - h.pivot, dim=-1)  # (N, K, 3)
    r = v.norm(dim=-1).clamp_min(min_radius)  # (N, K)
    a = w * rev / r
    direction = (a[..., None] * v).sum(1) + ((w * pri)[..., None] * h.axis).sum(1)
    turn = (a[..., None] * h.axis).sum(1)
    return GraspMotion(direction, turn)
