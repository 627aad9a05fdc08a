"""The geometric prior: hinges on the panel's edges, a slide along its normal, or fixed.

Like the reference axes the paper uses on real objects ("the panel edge opposite the handle
defines the reference revolute hinge, the handle-to-base direction the prismatic axis"),
but hedged: every edge hinge, the slide and the fixed joint keep some mass, and appearance
cues only shift it.

Components (per outward side of the panel):

- four revolute hinges along the rectangle edges, at ``hinge_depth`` behind the visible
  front face, signed so that a positive rotation swings the part out of the object;
- one prismatic joint along the outward normal;
- (once) the fixed joint.

When no cue fixes the outward side, both sides share the mass equally.

Cue rules (handle position in panel coordinates, normalised by the half extents):

- a vertical bar or a knob near a vertical edge: hinge on the opposite vertical edge;
- a horizontal bar near the top: a drawer or a bottom-hinged flap; below the centre: a
  top-hinged flap; centred on a wide panel: a drawer;
- no handle: the moving components share the mass evenly.

Sizes: ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.panel import Panel, finite_handle_dir, finite_handle_pos, fit_panel
from hiddenkin.priors.particles import allocate, first_of_component, jitter_axis, jitter_pivot

__all__ = ["GeometricPrior", "COMPONENTS", "edge_hypotheses"]

#: Moving components of one side, in order; the fixed joint comes last, once.
COMPONENTS = ("hinge_left", "hinge_right", "hinge_bottom", "hinge_top", "prismatic")
_NUM_MOVING = len(COMPONENTS)


@dataclass(frozen=True)
class GeometricPrior:
    """Panel-edge hinges, a normal slide and the fixed joint, weighted by appearance.

    Attributes:
        hinge_depth: distance (m) of the hinge lines behind the visible front face (0:
            hinges on the front face's outer edge, as on the procedural cabinets).
        axis_jitter_deg: standard deviation (deg) of the axis tilt around each component;
            the first particle of each component is left exact.
        pivot_jitter: standard deviation (m) of the pivot shift normal to the axis.
        fixed_mass: prior mass of the fixed joint.
        floor: least mass of every moving component (so no plausible joint gets zero).
        side_offset: normalised handle offset from the centre (0 centre, 1 edge) at which
            a handle counts as "near" an edge.
        edge_offset: normalised vertical handle offset beyond which a centred handle hugs
            the top or bottom edge (a flap's handle rather than a drawer's).
        cue_softness: width of the soft step around ``side_offset`` (normalised units).
        name: registry name.
    """

    hinge_depth: float = 0.0
    axis_jitter_deg: float = 2.0
    pivot_jitter: float = 0.005
    fixed_mass: float = 0.02
    floor: float = 0.02
    side_offset: float = 0.25
    edge_offset: float = 0.6
    cue_softness: float = 0.08
    name: str = "geometric"

    def __post_init__(self) -> None:
        checks = {
            "hinge_depth": self.hinge_depth >= 0,
            "axis_jitter_deg": 0 <= self.axis_jitter_deg <= 90,
            "pivot_jitter": self.pivot_jitter >= 0,
            "fixed_mass": 0 < self.fixed_mass < 1,
            "floor": 0 < self.floor and self.fixed_mass + _NUM_MOVING * self.floor < 1,
            "side_offset": 0 <= self.side_offset < 1,
            "edge_offset": 0 <= self.edge_offset < 1.5,
            "cue_softness": self.cue_softness > 0,
        }
        for field_name, ok in checks.items():
            if not ok:
                raise ValueError(
                    f"GeometricPrior.{field_name} out of range: {getattr(self, field_name)}"
                )

    # ------------------------------------------------------------------ cues
    def component_mass(self, obs: PartObservation, panel: Panel) -> Tensor:
        """``(N, 5)`` mass of the moving components (``COMPONENTS`` order) on the known side.

        Sums to ``1 - fixed_mass`` per environment.
        """
        hpos, has_pos = finite_handle_pos(obs)
        hdir, has_dir = finite_handle_dir(obs)
        loc = panel.to_local(hpos)
        hh = (loc[:, 0] / panel.half_extent[:, 0]).clamp(-1.5, 1.5)
        hv = (loc[:, 1] / panel.half_extent[:, 1]).clamp(-1.5, 1.5)
        dl = panel.to_local(hdir, direction=True)
        vert = torch.where(
            has_dir, dl[:, 1] ** 2 / (dl[:, :2] ** 2).sum(-1).clamp_min(1e-12), 0.5
        )  # 1: vertical bar, 0: horizontal bar, 0.5: a knob
        horiz = 1.0 - vert
        step = lambda a: torch.sigmoid((a - self.side_offset) / self.cue_softness)  # noqa: E731
        at_pos_h, at_neg_h = step(hh), step(-hh)
        mid_h = (1.0 - at_pos_h - at_neg_h).clamp_min(0.0)
        near = lambda a: torch.sigmoid((a - self.edge_offset) / self.cue_softness)  # noqa: E731
        # Drawers carry their handle centred or high, so a handle already below the centre
        # (``side_offset``) marks a top-hinged flap; above it must hug the top edge.
        near_top, near_bottom = near(hv), step(-hv)
        w, h = panel.half_extent.unbind(-1)
        wide = torch.sigmoid(torch.log(w / h) / 0.3)
        # The hinge sits on the edge opposite the handle; a handle centred left-right is a
        # drawer's, unless it hugs the top (bottom-hinged flap) or sits low (top-hinged).
        s_left = at_pos_h * (0.5 + vert)
        s_right = at_neg_h * (0.5 + vert)
        s_bottom = mid_h * near_top * (0.5 + horiz) * 0.8
        s_top = mid_h * near_bottom * (0.5 + horiz) * 0.8
        s_prism = (
            mid_h
            * (1.0 - 0.6 * near_top - 0.9 * near_bottom).clamp_min(0.0)
            * (0.5 + wide)
            * (0.5 + horiz)
        )
        cue = torch.stack([s_left, s_right, s_bottom, s_top, s_prism], -1) + 0.005
        cue = cue / cue.sum(-1, keepdim=True)
        even = torch.full_like(cue, 1.0 / _NUM_MOVING)
        m = torch.where(has_pos[:, None], cue, even)
        base = self.floor / (1.0 - self.fixed_mass)
        m = base + (1.0 - _NUM_MOVING * base) * m  # every component keeps >= floor
        return m * (1.0 - self.fixed_mass)

    # ------------------------------------------------------------------ sampling
    def sample(
        self, obs: PartObservation, num_particles: int, generator: torch.Generator
    ) -> Hypotheses:
        """Draw K hypotheses per environment around the panel's candidate joints.

        Args:
            obs: the initial observation.
            num_particles: K, at least 11 (every component keeps one particle).
            generator: random source (jitter only; the allocation is deterministic).

        Returns:
            ``Hypotheses`` with ``(N, K)`` types and normalised log-weights.
        """
        panel = fit_panel(obs)
        moving = self.component_mass(obs, panel)  # (N, 5)
        flipped = panel.flipped()
        moving_flip = self.component_mass(obs, flipped)
        known = panel.outward_known[:, None]
        m_out = torch.where(known, moving, 0.5 * moving)
        m_in = torch.where(known, torch.zeros_like(moving_flip), 0.5 * moving_flip)
        fixed = torch.full_like(moving[:, :1], self.fixed_mass)
        mass = torch.cat([m_out, m_in, fixed], -1)  # (N, 11)
        if num_particles < mass.shape[-1]:
            raise ValueError(f"num_particles must be >= {mass.shape[-1]}, got {num_particles}")
        comp, counts = allocate(mass, num_particles)

        types_c, axis_o, pivot_o = edge_hypotheses(panel, self.hinge_depth)
        _, axis_i, pivot_i = edge_hypotheses(flipped, self.hinge_depth)
        n = panel.normal
        types_all = torch.cat([types_c, types_c, types_c.new_full((1,), JointType.FIXED)])
        axis_all = torch.cat([axis_o, axis_i, n[:, None]], 1)  # (N, 11, 3)
        pivot_all = torch.cat([pivot_o, pivot_i, panel.reference[:, None]], 1)

        idx = comp[..., None].expand(-1, -1, 3)
        types = types_all.to(comp.device)[comp]
        axis = torch.gather(axis_all, 1, idx)
        pivot = torch.gather(pivot_all, 1, idx)
        keep = first_of_component(comp)
        moving_slot = types != JointType.FIXED
        axis = jitter_axis(
            axis, math.radians(self.axis_jitter_deg), generator, keep=keep | ~moving_slot
        )
        pivot = jitter_pivot(axis, pivot, self.pivot_jitter, generator, keep=keep)
        lw = torch.log(mass.gather(1, comp)) - torch.log(counts.gather(1, comp).to(mass.dtype))
        return Hypotheses.create(types, axis, pivot, panel.reference, lw)


def edge_hypotheses(panel: Panel, hinge_depth: float) -> tuple[Tensor, Tensor, Tensor]:
    """The panel's five moving candidates (``COMPONENTS`` order).

    Args:
        panel: the fitted panel (its normal taken as outward).
        hinge_depth: hinge distance behind the front face, metres.

    Returns:
        ``(5,)`` types, ``(N, 5, 3)`` signed axes, ``(N, 5, 3)`` pivots (world).
    """
    dt, dev = panel.centre.dtype, panel.centre.device
    w, h = panel.half_extent.unbind(-1)
    zero = torch.zeros_like(w)
    d = torch.full_like(w, -hinge_depth)
    # Local (horizontal, vertical, normal) hinge points on each edge.
    piv_loc = torch.stack(
        [
            torch.stack([-w, zero, d], -1),
            torch.stack([w, zero, d], -1),
            torch.stack([zero, -h, d], -1),
            torch.stack([zero, h, d], -1),
            torch.stack([zero, zero, zero], -1),
        ],
        1,
    )
    # Axis = (unit from hinge towards the centre) x normal: positive rotation opens outward.
    ax_loc = torch.tensor(
        [[0.0, -1.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
        dtype=dt,
        device=dev,
    ).expand(w.shape[0], -1, -1)
    types = torch.tensor([JointType.REVOLUTE] * 4 + [JointType.PRISMATIC], device=dev)
    return types, panel.to_world(ax_loc, direction=True), panel.to_world(piv_loc)
