"""Misled beliefs: DAgger episodes whose belief starts on a joint the part's look does not
have (``BeliefSettings.misled_fraction``).

On the paper's objects the prior's flow agrees with the look, and a student distilled
there can copy the look and ignore its flow: ArticuRiddle, where the two part ways, is
then opened as the look suggests (measured in docs/studies/imitation.md: no student's
held pull changes with the true joint's flow). A misled episode starts the belief with
most of its particles on one of the panel's *other* joints, the ones ArticuRiddle's edits
give a part (a hinge at the other vertical edge, a flap's hinge at the bottom edge, a
slide outward or sideways), and keeps the rest of the prior's sample, the true joint's
neighbourhood included. With the belief's teacher (``TrainConfig.teacher = "belief"``)
the label then follows the belief: first along the wrong joint, then, once the tracks and
the still pulls have moved the mass, along the true one, while the look stays the same.
Only the flow predicts that label.

Frames: world axes (the belief's). ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import math

import torch
from torch import Tensor

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.priors.panel import Panel

__all__ = ["CANDIDATES", "panel_joints", "misled_joints", "mix_particles", "jitter_joints"]

CANDIDATES = (
    "hinge_left",
    "hinge_right",
    "flap",
    "slide_out",
    "slide_left",
    "slide_right",
)
"""The panel's joints a misled belief is drawn from, in :func:`panel_joints`' order."""

_SAME_COS = math.cos(math.radians(30.0))
"""A candidate whose signed axis is within 30 deg of the true one (and, for a hinge, whose axis
line passes within a quarter of the panel's larger half-size of the true one) is the
true joint, not a misleading one."""


def panel_joints(panel: Panel, handle: Tensor) -> tuple[Tensor, Tensor, Tensor]:
    """The :data:`CANDIDATES` of each panel, each signed to open outward at the handle.

    Args:
        panel: ``N`` fitted panels (:func:`hiddenkin.priors.panel.fit_panel`).
        handle: ``(N, 3)`` the handle's position (where the opening direction is read).

    Returns:
        ``types`` ``(N, C)``, ``axis`` ``(N, C, 3)`` unit, ``pivot`` ``(N, C, 3)``.
    """
    h, v, n = panel.horizontal, panel.vertical, panel.normal
    hw, hh = panel.half_extent[:, 0:1], panel.half_extent[:, 1:2]
    c = panel.centre
    rev, pri = int(JointType.REVOLUTE), int(JointType.PRISMATIC)
    axis = torch.stack([v, v, h, n, -h, h], 1)
    pivot = torch.stack([c - hw * h, c + hw * h, c - hh * v, c, c, c], 1)
    types = torch.tensor([rev, rev, rev, pri, pri, pri], device=c.device)
    types = types.expand(c.shape[0], -1)
    # a hinge opens outward: its motion at the handle has a positive normal component
    motion = torch.linalg.cross(axis, handle[:, None] - pivot, dim=-1)
    outward = (motion * n[:, None]).sum(-1) >= 0
    flip = (types == rev) & ~outward
    axis = torch.where(flip[..., None], -axis, axis)
    return types.contiguous(), axis, pivot


def _is_true(
    types: Tensor, axis: Tensor, pivot: Tensor, true_type: Tensor, true_axis: Tensor,
    true_pivot: Tensor, scale: Tensor,
) -> Tensor:  # fmt: skip
    """``(N, C)``: the candidates that are the true joint (see ``_SAME_COS``)."""
    same_type = types == true_type[:, None]
    cos = (axis * true_axis[:, None]).sum(-1)  # signed: both open with a positive q
    off = torch.linalg.cross(
        pivot - true_pivot[:, None], true_axis[:, None].expand_as(pivot), dim=-1
    )
    near = off.norm(dim=-1) <= 0.25 * scale[:, None]
    rev = true_type[:, None] == int(JointType.REVOLUTE)
    return same_type & (cos >= _SAME_COS) & (near | ~rev)


def misled_joints(
    panel: Panel,
    handle: Tensor,
    true_type: Tensor,
    true_axis: Tensor,
    true_pivot: Tensor,
    k: int,
    generator: torch.Generator,
    axis_deg: float = 5.0,
    pivot_m: float = 0.02,
) -> Hypotheses:
    """``K`` particles per environment on one of its panel's joints that is not the true one.

    The joint is drawn uniformly among the :data:`CANDIDATES` that differ from the true
    joint (type, signed axis within 30 deg, hinge line within a quarter of the panel's size);
    each particle's axis is turned by about ``axis_deg`` and its pivot moved by about
    ``pivot_m`` (per component), as a converged belief's.

    Args:
        panel, handle: as :func:`panel_joints`.
        true_type: ``(N,)`` the true joint's type; ``true_axis``, ``true_pivot``: ``(N, 3)``.
        k: particles.
        generator: the draws' random source.

    Returns:
        ``(N, K)`` particles, uniform weights, the panel's reference as canonical reference.
    """
    types, axis, pivot = panel_joints(panel, handle)
    scale = panel.half_extent.max(-1).values
    ok = ~_is_true(types, axis, pivot, true_type, true_axis, true_pivot, scale)
    ok = torch.where(ok.any(-1, keepdim=True), ok, torch.ones_like(ok))
    u = torch.rand(ok.shape, generator=generator, dtype=axis.dtype)
    pick = torch.where(ok, u, -1.0).argmax(-1)  # uniform among the allowed candidates
    rows = torch.arange(len(pick))
    t = types[rows, pick][:, None].expand(-1, k).contiguous()
    a = axis[rows, pick][:, None].expand(-1, k, -1)
    p = pivot[rows, pick][:, None].expand(-1, k, -1)
    a, p = jitter_joints(a, p, generator, axis_deg, pivot_m)
    return Hypotheses.create(t, a, p, panel.reference)


def jitter_joints(
    axis: Tensor, pivot: Tensor, generator: torch.Generator, axis_deg: float, pivot_m: float
) -> tuple[Tensor, Tensor]:
    """Each particle's axis turned by about ``axis_deg`` (a normal draw per component,
    renormalised) and its pivot moved by about ``pivot_m`` per component: a converged
    belief's spread (``BeliefSettings.converged_axis_deg`` / ``converged_pivot_m``).
    The axes are drawn first, then the pivots."""
    a = axis + math.radians(axis_deg) * torch.randn(
        axis.shape, generator=generator, dtype=axis.dtype
    )
    a = a / a.norm(dim=-1, keepdim=True).clamp_min(1e-9)
    p = pivot + pivot_m * torch.randn(pivot.shape, generator=generator, dtype=pivot.dtype)
    return a, p


def mix_particles(take: Tensor, a: Hypotheses, b: Hypotheses) -> Hypotheses:
    """Per particle, ``a``'s where ``take`` ``(N, K)`` holds and ``b``'s elsewhere (each with
    its own log-weight, renormalised), ``b``'s reference."""
    return Hypotheses.create(
        torch.where(take, a.types, b.types),
        torch.where(take[..., None], a.axis, b.axis),
        torch.where(take[..., None], a.pivot, b.pivot),
        b.reference,
        torch.where(take, a.log_weights, b.log_weights),
    )
