"""The uninformative prior: equal type mass, isotropic axes, pivots in the inflated box."""

from __future__ import annotations

from dataclasses import dataclass

import torch

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.priors.base import PartObservation, part_reference

__all__ = ["UniformPrior"]


@dataclass(frozen=True)
class UniformPrior:
    """Equal mass on revolute / prismatic / fixed; axes uniform on the sphere; revolute
    pivots uniform in the part's bounding box inflated by ``inflate`` on every side.

    Attributes:
        inflate: metres added to each side of the part's bounding box for pivots.
        name: registry name.
    """

    inflate: float = 0.05
    name: str = "uniform"

    def __post_init__(self) -> None:
        if not self.inflate >= 0:
            raise ValueError(f"inflate must be >= 0, got {self.inflate}")

    def sample(
        self, obs: PartObservation, num_particles: int, generator: torch.Generator
    ) -> Hypotheses:
        if num_particles < 3:
            raise ValueError(f"num_particles must be >= 3, got {num_particles}")
        pp = obs.part_points
        n, k, dt, dev = obs.num_envs, num_particles, pp.dtype, pp.device
        # Types in equal thirds (deterministic counts keep the type mass exactly equal).
        types = (torch.arange(k, device=dev) % 3).expand(n, k).clone()
        axis = torch.randn(n, k, 3, generator=generator, dtype=dt, device=dev)
        axis = axis / axis.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        lo, hi = obs.bounds()
        lo, hi = lo - self.inflate, hi + self.inflate
        r = torch.rand(n, k, 3, generator=generator, dtype=dt, device=dev)
        pivot = lo[:, None] + r * (hi - lo)[:, None]
        # Each type carries a third of the mass whatever K % 3 is.
        counts = torch.stack([(types == t).sum(-1) for t in JointType], -1).to(dt)
        log_w = -torch.log(counts.gather(1, types) * 3.0)
        return Hypotheses.create(types, axis, pivot, part_reference(obs), log_w)
