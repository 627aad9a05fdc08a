"""Small synthetic part observations with known joints (tests, smoke runs, no simulator).

A cabinet front faces +x in its own frame; the target part is a thin panel whose front face
lies at ``x = 0`` (a door's hinge on that face's outer edge); the rest of the object is the
carcass behind it. The scene is then
placed in the world by a yaw and a translation.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.priors.base import PartObservation

__all__ = ["SyntheticPart", "synthetic_part"]


@dataclass(frozen=True)
class SyntheticPart:
    """A synthetic observation with its ground truth (world frame).

    Attributes:
        obs: the observation (N = 1).
        type: true joint type.
        axis: ``(3,)`` true signed axis.
        pivot: ``(3,)`` a point on the true axis (revolute), else the part centre.
        normal: ``(3,)`` the panel's true outward normal.
    """

    obs: PartObservation
    type: JointType
    axis: np.ndarray
    pivot: np.ndarray
    normal: np.ndarray


def _yaw(theta: float) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def synthetic_part(
    kind: str = "door",
    hinge: str = "left",
    seed: int = 0,
    num_points: int = 600,
    noise: float = 0.001,
    with_object: bool = True,
    with_handle: bool = True,
) -> SyntheticPart:
    """A door (hinged on ``hinge``: left/right/bottom/top) or a drawer front, placed at random.

    The handle is a bar near the edge opposite the hinge (vertical for left/right hinges,
    horizontal otherwise); a drawer has a horizontal bar at the centre of its front.

    Args:
        kind: ``"door"`` or ``"drawer"``.
        hinge: for doors, the hinged edge: ``"left"`` (-y), ``"right"`` (+y), ``"bottom"``,
            ``"top"``.
        seed: randomises size, placement and noise.
        num_points: points on the part's front face and handle.
        noise: Gaussian point noise (m).
        with_object: include carcass points.
        with_handle: include the handle cue (and its points).

    Returns:
        The observation and its ground truth.
    """
    rng = np.random.default_rng(seed)
    if kind == "door":
        w, h = rng.uniform(0.15, 0.3), rng.uniform(0.25, 0.45)  # half extents y, z
    elif kind == "drawer":
        w, h = rng.uniform(0.18, 0.3), rng.uniform(0.06, 0.12)
    else:
        raise ValueError(f"kind must be 'door' or 'drawer', got {kind!r}")
    t = 0.02  # panel thickness; the front face is at x = 0
    n_face = int(num_points * 0.85)
    face = np.stack([np.zeros(n_face), rng.uniform(-w, w, n_face), rng.uniform(-h, h, n_face)], -1)
    n_h = num_points - n_face
    if kind == "drawer" or hinge in ("bottom", "top"):
        hz = {"bottom": h - 0.05, "top": -h + 0.05}.get(hinge, 0.0) if kind == "door" else 0.0
        hpos = np.array([0.04, 0.0, hz])
        hdir = np.array([0.0, 1.0, 0.0])
    else:
        hy = w - 0.05 if hinge == "left" else -w + 0.05
        hpos = np.array([0.04, hy, 0.0])
        hdir = np.array([0.0, 0.0, 1.0])
    bar = hpos + rng.uniform(-0.08, 0.08, n_h)[:, None] * hdir
    part = np.concatenate([face, bar]) if with_handle else face

    if kind == "drawer":
        jt, axis, pivot = (
            JointType.PRISMATIC,
            np.array([1.0, 0.0, 0.0]),
            np.array([-t / 2, 0.0, 0.0]),
        )
    else:
        # Hinges on the front face's outer edge, as on the procedural cabinets.
        edge = {
            "left": (np.array([0.0, -w, 0.0]), np.array([0.0, 1.0, 0.0])),
            "right": (np.array([0.0, w, 0.0]), np.array([0.0, -1.0, 0.0])),
            "bottom": (np.array([0.0, 0.0, -h]), np.array([0.0, 0.0, 1.0])),
            "top": (np.array([0.0, 0.0, h]), np.array([0.0, 0.0, -1.0])),
        }
        if hinge not in edge:
            raise ValueError(f"hinge must be left/right/bottom/top, got {hinge!r}")
        pivot, to_centre = edge[hinge]
        axis = np.cross(to_centre, np.array([1.0, 0.0, 0.0]))
        jt = JointType.REVOLUTE

    # The carcass: back and side walls behind the panel.
    depth = 0.4
    m = 800
    back = np.stack([np.full(m, -depth), rng.uniform(-w, w, m), rng.uniform(-h, h, m)], -1)
    side = np.stack(
        [
            rng.uniform(-depth, -t, m),
            np.where(rng.random(m) < 0.5, -w - 0.01, w + 0.01),
            rng.uniform(-h, h, m),
        ],
        -1,
    )
    obj = np.concatenate([back, side])

    rot = _yaw(rng.uniform(-math.pi, math.pi))
    trans = rng.uniform(-0.5, 0.5, 3)
    place = lambda x: x @ rot.T + trans  # noqa: E731
    part_w = place(part) + rng.normal(0.0, noise, part.shape)
    obj_w = place(obj) + rng.normal(0.0, noise, obj.shape)
    f32 = lambda a: torch.as_tensor(a, dtype=torch.float32)[None]  # noqa: E731
    obs = PartObservation(
        part_points=f32(part_w),
        object_points=f32(obj_w) if with_object else None,
        handle_pos=f32(place(hpos)) if with_handle else None,
        handle_dir=f32(hdir @ rot.T) if with_handle else None,
    )
    return SyntheticPart(obs, jt, axis @ rot.T, place(pivot), np.array([1.0, 0.0, 0.0]) @ rot.T)
