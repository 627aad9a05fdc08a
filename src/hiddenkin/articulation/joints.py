"""Joint hypotheses: the particle container, its canonical form, and rigid motion.

A hypothesis is ``(type, axis u, pivot p)``. The axis is signed: a positive joint
displacement is the opening direction. A revolute pivot is stored canonically as the point
on the axis line closest to a reference point (the part's centroid at the first
observation), so two particles describing the same line compare equal. Prismatic and fixed
hypotheses carry no pivot; their pivot entry holds the reference point and is never used.

Sizes: ``N`` environments, ``K`` particles, ``M`` points.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import torch
from torch import Tensor

__all__ = [
    "JointType",
    "Hypotheses",
    "canonical_pivot",
    "normalize_axis",
    "apply_joint_motion",
    "rodrigues",
    "dot3",
]

_EPS = 1e-12


class JointType(IntEnum):
    """Joint types, one enum used everywhere."""

    REVOLUTE = 0
    PRISMATIC = 1
    FIXED = 2


NUM_TYPES = 3


def dot3(a: Tensor, b: Tensor) -> Tensor:
    """Dot product over a last axis of size 3, ``(..., 3) x (..., 3) -> (...)``.

    A matrix-vector product: several times faster than ``(a * b).sum(-1)``, whose reduction
    over a size-3 axis is slow on CPU for batched shapes.
    """
    p = a * b
    return p @ torch.ones(3, dtype=p.dtype, device=p.device)


def normalize_axis(u: Tensor) -> Tensor:
    """Unit vectors along the last axis; raises on a zero or non-finite vector.

    Args:
        u: ``(..., 3)`` directions.

    Returns:
        ``(..., 3)`` unit directions.
    """
    n = torch.linalg.vector_norm(u, dim=-1, keepdim=True)
    if not bool(torch.isfinite(u).all()) or bool((n <= _EPS).any()):
        raise ValueError("axis must be finite and non-zero")
    return u / n


def canonical_pivot(axis: Tensor, pivot: Tensor, reference: Tensor) -> Tensor:
    """Point on the line ``pivot + s * axis`` closest to ``reference``.

    Args:
        axis: ``(..., 3)`` unit axes.
        pivot: ``(..., 3)`` any point on each line.
        reference: ``(..., 3)`` reference points (broadcastable).

    Returns:
        ``(..., 3)`` canonical pivots.
    """
    d = reference - pivot
    return pivot + (d * axis).sum(-1, keepdim=True) * axis


@dataclass(frozen=True)
class Hypotheses:
    """A batched weighted particle set over joints.

    Attributes:
        types: ``(N, K)`` int64 joint types (``JointType`` values).
        axis: ``(N, K, 3)`` signed unit axes (fixed particles hold an arbitrary unit vector).
        pivot: ``(N, K, 3)`` canonical pivots (only meaningful for revolute particles).
        log_weights: ``(N, K)`` normalised log-weights (``logsumexp`` over K is 0).
        reference: ``(N, 3)`` reference point used for the canonical pivot.
    """

    types: Tensor
    axis: Tensor
    pivot: Tensor
    log_weights: Tensor
    reference: Tensor

    def __post_init__(self) -> None:
        n, k = self.types.shape
        if self.axis.shape != (n, k, 3) or self.pivot.shape != (n, k, 3):
            raise ValueError(
                f"axis/pivot must be (N, K, 3) = ({n}, {k}, 3), got "
                f"{tuple(self.axis.shape)} and {tuple(self.pivot.shape)}"
            )
        if self.log_weights.shape != (n, k):
            raise ValueError(f"log_weights must be (N, K) = ({n}, {k})")
        if self.reference.shape != (n, 3):
            raise ValueError(f"reference must be (N, 3) = ({n}, 3)")

    @classmethod
    def create(
        cls,
        types: Tensor,
        axis: Tensor,
        pivot: Tensor,
        reference: Tensor,
        log_weights: Tensor | None = None,
    ) -> Hypotheses:
        """Build a canonical, normalised particle set.

        Args:
            types: ``(N, K)`` joint types.
            axis: ``(N, K, 3)`` axes (normalised here).
            pivot: ``(N, K, 3)`` any point on each revolute line.
            reference: ``(N, 3)`` reference point (part centroid at the first observation).
            log_weights: ``(N, K)`` unnormalised log-weights; uniform when omitted.
        """
        if types.ndim != 2:
            raise ValueError(f"types must be (N, K), got {tuple(types.shape)}")
        n, k = types.shape
        for name, t in (("axis", axis), ("pivot", pivot)):
            if tuple(t.shape) != (n, k, 3):
                raise ValueError(f"{name} must be (N, K, 3) = ({n}, {k}, 3), got {tuple(t.shape)}")
        if tuple(reference.shape) != (n, 3):
            raise ValueError(f"reference must be (N, 3) = ({n}, 3), got {tuple(reference.shape)}")
        if bool(((types < 0) | (types > 2)).any()):
            raise ValueError("types must hold JointType values 0, 1, 2")
        types = types.to(torch.int64)
        axis = normalize_axis(axis)
        ref = reference.to(axis.dtype)
        piv = canonical_pivot(axis, pivot.to(axis.dtype), ref[:, None, :])
        piv = torch.where((types == JointType.REVOLUTE)[..., None], piv, ref[:, None, :])
        if log_weights is None:
            log_weights = torch.zeros(types.shape, dtype=axis.dtype, device=axis.device)
        if not bool(torch.isfinite(piv).all()):
            raise ValueError("pivot must be finite")
        lw = log_weights.to(axis.dtype)
        if bool(torch.isnan(lw).any()) or bool(torch.isinf(lw).all(dim=-1).any()):
            raise ValueError("log_weights must not be NaN nor all -inf in an environment")
        lw = lw - torch.logsumexp(lw, dim=-1, keepdim=True)
        return cls(types, axis, piv, lw, ref)

    @property
    def num_envs(self) -> int:
        return int(self.types.shape[0])

    @property
    def num_particles(self) -> int:
        return int(self.types.shape[1])

    @property
    def weights(self) -> Tensor:
        """``(N, K)`` normalised weights."""
        return self.log_weights.exp()

    def type_probs(self) -> Tensor:
        """``(N, 3)`` posterior mass per joint type."""
        w = self.weights
        onehot = torch.nn.functional.one_hot(self.types, 3).to(w.dtype)
        return (w[..., None] * onehot).sum(1)

    def replace(self, **kw: Tensor) -> Hypotheses:
        fields = dict(
            types=self.types,
            axis=self.axis,
            pivot=self.pivot,
            log_weights=self.log_weights,
            reference=self.reference,
        )
        fields.update(kw)
        return Hypotheses(**fields)

    def to(self, device: torch.device | str | None = None, dtype: torch.dtype | None = None):
        f = lambda t: t.to(device=device, dtype=dtype)  # noqa: E731
        return Hypotheses(
            self.types.to(device),
            f(self.axis),
            f(self.pivot),
            f(self.log_weights),
            f(self.reference),
        )


def rodrigues(axis: Tensor, angle: Tensor) -> Tensor:
    """Rotation matrices about unit ``axis`` by ``angle``.

    Args:
        axis: ``(..., 3)`` unit axes.
        angle: ``(...)`` angles in radians.

    Returns:
        ``(..., 3, 3)`` rotation matrices.
    """
    x, y, z = axis.unbind(-1)
    zero = torch.zeros_like(x)
    kx = torch.stack(
        [
            torch.stack([zero, -z, y], -1),
            torch.stack([z, zero, -x], -1),
            torch.stack([-y, x, zero], -1),
        ],
        -2,
    )
    s = torch.sin(angle)[..., None, None]
    c = torch.cos(angle)[..., None, None]
    eye = torch.eye(3, dtype=axis.dtype, device=axis.device).expand_as(kx)
    return eye + s * kx + (1 - c) * (kx @ kx)


def apply_joint_motion(
    types: Tensor, axis: Tensor, pivot: Tensor, dq: Tensor, points: Tensor
) -> Tensor:
    """Move points rigidly under each hypothesis by joint displacement ``dq``.

    Revolute: rotation about the line ``(axis, pivot)`` by ``dq`` radians (Rodrigues).
    Prismatic: translation ``dq * axis`` metres. Fixed: identity.

    Args:
        types: ``(...)`` joint types.
        axis: ``(..., 3)`` unit axes.
        pivot: ``(..., 3)`` pivots.
        dq: ``(...)`` displacements.
        points: ``(..., M, 3)`` points.

    Returns:
        ``(..., M, 3)`` moved points.
    """
    rot = rodrigues(axis, torch.where(types == JointType.REVOLUTE, dq, torch.zeros_like(dq)))
    rel = points - pivot[..., None, :]
    rotated = rel @ rot.transpose(-1, -2) + pivot[..., None, :]
    trans = points + (dq[..., None] * axis)[..., None, :]
    t = types[..., None, None]
    return torch.where(
        t == JointType.REVOLUTE, rotated, torch.where(t == JointType.PRISMATIC, trans, points)
    )
