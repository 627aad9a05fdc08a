"""The prior protocol: initial observation in, K weighted joint hypotheses out."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import torch
from torch import Tensor

from hiddenkin.articulation.inputs import as_real_tensor
from hiddenkin.articulation.joints import Hypotheses

__all__ = ["PartObservation", "Prior", "part_reference"]


@dataclass(frozen=True)
class PartObservation:
    """What a prior sees at the first observation, batched over N environments.

    Every field is a tensor or a NumPy array of float32 / float64 (NumPy input is kept
    as a CPU tensor of its dtype); other types or dtypes raise ``TypeError``.

    Attributes:
        part_points: ``(N, P, 3)`` segmented target-part points (world frame, metres);
            NaN rows are ignored.
        object_points: ``(N, Q, 3)`` the rest of the object, or ``None``.
        handle_pos: ``(N, 3)`` optional handle cue (grasp centre), or ``None``.
        handle_dir: ``(N, 3)`` optional long direction of the handle, or ``None``.
    """

    part_points: Tensor
    object_points: Tensor | None = None
    handle_pos: Tensor | None = None
    handle_dir: Tensor | None = None

    def __post_init__(self) -> None:
        for name in ("part_points", "object_points", "handle_pos", "handle_dir"):
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, as_real_tensor(name, v))
        pp = self.part_points
        if pp.ndim != 3 or pp.shape[-1] != 3:
            raise ValueError(f"part_points must be (N, P, 3), got {tuple(pp.shape)}")
        valid = torch.isfinite(pp).all(-1)
        if bool((valid.sum(-1) < 3).any()):
            raise ValueError("part_points needs at least 3 finite points per environment")
        n = pp.shape[0]
        for name in ("handle_pos", "handle_dir"):
            v = getattr(self, name)
            if v is not None and tuple(v.shape) != (n, 3):
                raise ValueError(f"{name} must be (N, 3) = ({n}, 3), got {tuple(v.shape)}")

    @property
    def num_envs(self) -> int:
        return int(self.part_points.shape[0])

    def bounds(self) -> tuple[Tensor, Tensor]:
        """``(N, 3)`` lower and upper corners of the part's finite points."""
        pp = self.part_points
        valid = torch.isfinite(pp).all(-1, keepdim=True)
        big = torch.finfo(pp.dtype).max
        lo = torch.where(valid, pp, torch.full_like(pp, big)).amin(1)
        hi = torch.where(valid, pp, torch.full_like(pp, -big)).amax(1)
        return lo, hi


def part_reference(obs: PartObservation) -> Tensor:
    """``(N, 3)`` centroid of the finite part points: the canonical pivot's reference."""
    pp = obs.part_points
    valid = torch.isfinite(pp).all(-1, keepdim=True)
    s = torch.where(valid, pp, torch.zeros_like(pp)).sum(1)
    return s / valid.sum(1).to(pp.dtype)


@runtime_checkable
class Prior(Protocol):
    """A generative prior over the target part's joint."""

    name: str

    def sample(
        self, obs: PartObservation, num_particles: int, generator: torch.Generator
    ) -> Hypotheses:
        """Draw ``num_particles`` hypotheses per environment with initial log-weights."""
        ...
