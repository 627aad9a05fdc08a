"""A rectangle fitted to a target part's points: the frame both structured priors share.

Doors, drawer fronts and flaps are thin panels. Their points fix a plane (the thinnest
principal direction is its normal) and, with gravity, a rectangle whose edges are where
hinges sit. The panel frame is ``(horizontal, vertical, normal)``, right-handed
(``horizontal x vertical = normal``), with the normal pointing out of the object.

Orientation cues, in order of trust: the rest of the object (the panel faces away from its
centroid), then the handle (it sticks out of the front). With neither, the outward side
is unknown and ``outward_known`` is False; priors then hedge over both sides.

Sizes: ``N`` environments, ``P`` part points, ``Q`` object points.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor

from hiddenkin.priors.base import PartObservation, part_reference

__all__ = ["Panel", "fit_panel", "finite_handle_dir", "finite_handle_pos"]

# Below this |normal . up| the panel counts as upright and gravity fixes its edges.
_UPRIGHT_COS = 0.9
# Orientation cues closer to the plane than this (metres) are not trusted.
_SIDE_TOL = 1e-3
_MIN_HALF = 1e-3
# Robust plane refits, and the least half-width (m) of the inlier band around the plane.
_REFITS = 3
# A PCA normal within asin(0.35) ~ 20 deg of horizontal is snapped to horizontal.
_SNAP_SIN = 0.35
_BAND_MIN = 3e-3
# Quantile of the points taken as the rectangle's edges (robust min / max).
_EDGE_Q = 0.005


@dataclass(frozen=True)
class Panel:
    """A fitted panel, batched over N environments.

    Attributes:
        centre: ``(N, 3)`` rectangle centre on the visible front plane.
        horizontal: ``(N, 3)`` unit in-plane horizontal direction.
        vertical: ``(N, 3)`` unit in-plane up direction (gravity projected on the plane).
        normal: ``(N, 3)`` unit outward normal.
        half_extent: ``(N, 2)`` half width (along ``horizontal``) and half height (along
            ``vertical``), metres, at least 1 mm.
        reference: ``(N, 3)`` part centroid (the canonical pivot's reference).
        outward_known: ``(N,)`` whether an orientation cue fixed the normal's sign.
        thickness: ``(N,)`` spread of the points along the normal (90% range), metres.
    """

    centre: Tensor
    horizontal: Tensor
    vertical: Tensor
    normal: Tensor
    half_extent: Tensor
    reference: Tensor
    outward_known: Tensor
    thickness: Tensor

    @property
    def rotation(self) -> Tensor:
        """``(N, 3, 3)`` columns ``(horizontal, vertical, normal)``: local -> world."""
        return torch.stack([self.horizontal, self.vertical, self.normal], -1)

    def to_local(self, x: Tensor, direction: bool = False) -> Tensor:
        """World points (or directions) ``(N, ..., 3)`` in panel coordinates."""
        rot = self.rotation
        shape = x.shape
        flat = x.reshape(shape[0], -1, 3)
        if not direction:
            flat = flat - self.centre[:, None]
        return (flat @ rot).reshape(shape)

    def to_world(self, x: Tensor, direction: bool = False) -> Tensor:
        """Panel coordinates ``(N, ..., 3)`` as world points (or directions)."""
        rot = self.rotation
        shape = x.shape
        flat = x.reshape(shape[0], -1, 3) @ rot.transpose(-1, -2)
        if not direction:
            flat = flat + self.centre[:, None]
        return flat.reshape(shape)

    def flipped(self) -> Panel:
        """The same rectangle seen from the other side (normal and horizontal negated)."""
        return Panel(
            self.centre,
            -self.horizontal,
            self.vertical,
            -self.normal,
            self.half_extent,
            self.reference,
            self.outward_known,
            self.thickness,
        )

    def select(self, flip: Tensor) -> Panel:
        """Per environment, this panel or its flipped twin; ``flip`` is ``(N,)`` bool."""
        f = flip[:, None]
        return Panel(
            self.centre,
            torch.where(f, -self.horizontal, self.horizontal),
            self.vertical,
            torch.where(f, -self.normal, self.normal),
            self.half_extent,
            self.reference,
            self.outward_known,
            self.thickness,
        )


def finite_handle_dir(obs: PartObservation) -> tuple[Tensor, Tensor]:
    """Unit handle directions and which environments have one.

    A row that is non-finite or shorter than 1e-6 means "no long direction" (a knob).

    Returns:
        ``(N, 3)`` unit directions (zeros where missing) and ``(N,)`` bool presence.
    """
    n, dt, dev = obs.num_envs, obs.part_points.dtype, obs.part_points.device
    if obs.handle_dir is None:
        return torch.zeros(n, 3, dtype=dt, device=dev), torch.zeros(n, dtype=torch.bool, device=dev)
    d = obs.handle_dir.to(dt)
    norm = d.norm(dim=-1)
    ok = torch.isfinite(d).all(-1) & (norm > 1e-6)
    d = torch.where(ok[:, None], d / torch.where(ok, norm, 1.0)[:, None], 0.0)
    return d, ok


def finite_handle_pos(obs: PartObservation) -> tuple[Tensor, Tensor]:
    """Handle positions (zeros where missing) and ``(N,)`` bool presence."""
    n, dt, dev = obs.num_envs, obs.part_points.dtype, obs.part_points.device
    if obs.handle_pos is None:
        return torch.zeros(n, 3, dtype=dt, device=dev), torch.zeros(n, dtype=torch.bool, device=dev)
    h = obs.handle_pos.to(dt)
    ok = torch.isfinite(h).all(-1)
    return torch.where(ok[:, None], h, 0.0), ok


def _masked_quantile(a: Tensor, valid: Tensor, q: float) -> Tensor:
    """``(N,)`` quantile over the valid entries of ``a`` ``(N, P)``."""
    return torch.nanquantile(torch.where(valid, a, torch.nan), q, dim=-1)


def _principal_axes(x: Tensor, mask: Tensor) -> tuple[Tensor, Tensor]:
    """Thinnest and widest principal directions ``(N, 3)`` of the masked points."""
    xm = torch.where(mask[..., None], x, 0.0)
    cnt = mask.sum(-1).to(x.dtype)
    mean = xm.sum(1) / cnt[:, None]
    xc = torch.where(mask[..., None], x - mean[:, None], 0.0)
    cov = xc.transpose(1, 2) @ xc / cnt[:, None, None]
    if bool((cov.diagonal(dim1=-2, dim2=-1).sum(-1) <= 1e-12).any()):
        raise ValueError("part_points are all (nearly) identical: no panel can be fitted")
    _, evecs = torch.linalg.eigh(cov)
    return evecs[..., 0], evecs[..., 2]


def fit_panel(obs: PartObservation) -> Panel:
    """Fit the target part's panel: plane by PCA, edges by gravity, side by context.

    Args:
        obs: the initial observation (``part_points`` ``(N, P, 3)``, NaN rows ignored).

    Returns:
        The fitted ``Panel``.

    Raises:
        ValueError: if the part's points are all (nearly) identical. Non-finite handle or
            object rows are not errors: they count as absent cues.
    """
    pp = obs.part_points
    dt = pp.dtype
    valid = torch.isfinite(pp).all(-1)  # (N, P)
    c = part_reference(obs)  # (N, 3)
    x = torch.where(valid[..., None], pp - c[:, None], 0.0)
    inlier = valid
    for _ in range(1 + _REFITS):
        normal, major = _principal_axes(x, inlier)
        # Fronts of cabinets are vertical: a nearly horizontal normal is made exactly so.
        nz = normal[:, 2:3]
        snap = nz.abs() < _SNAP_SIN
        flat = normal - nz * torch.tensor([0.0, 0.0, 1.0], dtype=dt, device=pp.device)
        flat = flat / flat.norm(dim=-1, keepdim=True).clamp_min(1e-12)
        normal = torch.where(snap, flat, normal)
        # A handle standing off one side tilts the plain PCA plane: refit on the points
        # near the plane (robust band from the median absolute deviation).
        an = (x * normal[:, None]).sum(-1)
        med = _masked_quantile(an, valid, 0.5)
        dev = (an - med[:, None]).abs()
        mad = _masked_quantile(dev, valid, 0.5)
        band = torch.maximum(2.5 * 1.4826 * mad, torch.full_like(mad, _BAND_MIN))
        near = valid & (dev <= band[:, None])
        inlier = torch.where((near.sum(-1) >= 3)[:, None], near, valid)

    # Outward side: away from the rest of the object, else towards the handle.
    side = torch.zeros(pp.shape[0], dtype=dt, device=pp.device)
    if obs.object_points is not None:
        op = obs.object_points.to(dt)
        ov = torch.isfinite(op).all(-1)
        n_obj = ov.sum(-1)
        oc = torch.where(ov[..., None], op, 0.0).sum(1) / n_obj.clamp_min(1)[:, None].to(dt)
        s = ((c - oc) * normal).sum(-1)
        side = torch.where((n_obj > 0) & (s.abs() > _SIDE_TOL), s.sign(), side)
    hpos, has_h = finite_handle_pos(obs)
    s = ((hpos - c) * normal).sum(-1)
    side = torch.where((side == 0) & has_h & (s.abs() > _SIDE_TOL), s.sign(), side)
    known = side != 0
    normal = normal * torch.where(known, side, 1.0)[:, None]

    # In-plane edges: gravity for upright panels, the major principal axis otherwise.
    up = torch.tensor([0.0, 0.0, 1.0], dtype=dt, device=pp.device).expand_as(normal)
    upright = (normal * up).sum(-1).abs() < _UPRIGHT_COS
    ref_dir = torch.where(upright[:, None], up, major)
    vert = ref_dir - (ref_dir * normal).sum(-1, keepdim=True) * normal
    vert = vert / vert.norm(dim=-1, keepdim=True).clamp_min(1e-12)
    horiz = torch.linalg.cross(vert, normal, dim=-1)

    ah = (x * horiz[:, None]).sum(-1)
    av = (x * vert[:, None]).sum(-1)
    an = (x * normal[:, None]).sum(-1)
    # Edges from near-extreme quantiles: a few stray points (mask leakage) do not move them.
    hmin = _masked_quantile(ah, valid, _EDGE_Q)
    hmax = _masked_quantile(ah, valid, 1 - _EDGE_Q)
    vmin = _masked_quantile(av, valid, _EDGE_Q)
    vmax = _masked_quantile(av, valid, 1 - _EDGE_Q)
    # Undo the quantiles' inward shift for points spread evenly over the face.
    grow = _EDGE_Q / (1 - 2 * _EDGE_Q)
    dh, dv = grow * (hmax - hmin), grow * (vmax - vmin)
    hmin, hmax, vmin, vmax = hmin - dh, hmax + dh, vmin - dv, vmax + dv
    # The front face holds most visible points; the handle lies in front, sides behind.
    front = _masked_quantile(an, valid, 0.5)
    thick = _masked_quantile(an, valid, 0.95) - _masked_quantile(an, valid, 0.05)
    centre = (
        c
        + (0.5 * (hmin + hmax))[:, None] * horiz
        + (0.5 * (vmin + vmax))[:, None] * vert
        + front[:, None] * normal
    )
    half = torch.stack([0.5 * (hmax - hmin), 0.5 * (vmax - vmin)], -1).clamp_min(_MIN_HALF)
    return Panel(centre, horiz, vert, normal, half, c, known, thick)
