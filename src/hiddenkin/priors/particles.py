"""Turning a discrete mixture into K particles: stratified allocation and jitter.

Sizes: ``N`` environments, ``K`` particles, ``C`` mixture components.
"""

from __future__ import annotations

import torch
from torch import Tensor

__all__ = ["allocate", "first_of_component", "jitter_axis", "jitter_pivot"]


def allocate(mass: Tensor, num_particles: int) -> tuple[Tensor, Tensor]:
    """Split K particle slots among components, one at least for every component with mass.

    Counts follow the mass (largest remainder) after every positive-mass component has
    received one slot, so a component never vanishes from the particle set.

    Args:
        mass: ``(N, C)`` non-negative component masses, each row summing to 1.
        num_particles: K, at least the number of positive-mass components of every row.

    Returns:
        ``(N, K)`` int64 component of each slot (slots of a component are contiguous) and
        ``(N, C)`` int64 counts.
    """
    if mass.ndim != 2:
        raise ValueError(f"mass must be (N, C), got {tuple(mass.shape)}")
    pos = mass > 0
    n_pos = pos.sum(-1)
    if bool((n_pos > num_particles).any()):
        raise ValueError(
            f"num_particles={num_particles} is fewer than the {int(n_pos.max())} components "
            "that carry mass"
        )
    spare = (num_particles - n_pos).to(mass.dtype)  # (N,)
    r = mass * spare[:, None]
    fl = r.floor()
    counts = pos.to(torch.int64) + fl.to(torch.int64)
    rem = num_particles - counts.sum(-1)  # (N,)
    frac = torch.where(pos, r - fl, torch.full_like(r, -1.0))
    order = torch.argsort(frac, dim=-1, descending=True, stable=True)
    rank = torch.argsort(order, dim=-1, stable=True)
    counts = counts + (rank < rem[:, None]).to(torch.int64)
    cum = counts.cumsum(-1)
    slots = torch.arange(num_particles, device=mass.device).expand(mass.shape[0], -1)
    comp = torch.searchsorted(cum, slots.contiguous(), right=True)
    return comp, counts


def first_of_component(comp: Tensor) -> Tensor:
    """``(N, K)`` bool: the slot is the first of its component (contiguous slots)."""
    first = torch.ones_like(comp, dtype=torch.bool)
    first[:, 1:] = comp[:, 1:] != comp[:, :-1]
    return first


def jitter_axis(
    axis: Tensor, std_rad: float, generator: torch.Generator, keep: Tensor | None = None
) -> Tensor:
    """Perturb unit axes by small random tilts (about ``std_rad`` per tangent direction).

    Args:
        axis: ``(N, K, 3)`` unit axes.
        std_rad: tilt standard deviation per tangent direction, radians.
        generator: random source.
        keep: optional ``(N, K)`` bool of slots left unperturbed.

    Returns:
        ``(N, K, 3)`` unit axes.
    """
    if std_rad == 0:
        return axis
    e = torch.randn(axis.shape, generator=generator, dtype=axis.dtype, device=axis.device)
    e = e - (e * axis).sum(-1, keepdim=True) * axis
    if keep is not None:
        e = torch.where(keep[..., None], 0.0, e)
    # Rotate along the tangent by |e| * std: exact great-circle step.
    ang = e.norm(dim=-1, keepdim=True) * std_rad
    t = e / e.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    out = axis * torch.cos(ang) + t * torch.sin(ang)
    return out / out.norm(dim=-1, keepdim=True)


def jitter_pivot(
    axis: Tensor,
    pivot: Tensor,
    std: float,
    generator: torch.Generator,
    keep: Tensor | None = None,
) -> Tensor:
    """Shift pivots by Gaussian noise in the plane normal to each axis.

    Args:
        axis: ``(N, K, 3)`` unit axes.
        pivot: ``(N, K, 3)`` pivots.
        std: standard deviation per in-plane direction, metres.
        generator: random source.
        keep: optional ``(N, K)`` bool of slots left unperturbed.

    Returns:
        ``(N, K, 3)`` pivots.
    """
    if std == 0:
        return pivot
    e = torch.randn(pivot.shape, generator=generator, dtype=pivot.dtype, device=pivot.device)
    e = e - (e * axis).sum(-1, keepdim=True) * axis
    if keep is not None:
        e = torch.where(keep[..., None], 0.0, e)
    return pivot + std * e
