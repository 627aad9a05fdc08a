"""Metadata of an articulated object: the contract between assets, environments and eval.

Every object source (procedural cabinets, ArticuRiddle edits, user URDF/MJCF) returns an
``ArticulatedObject``: a function that adds the object to a ``mujoco.MjSpec`` plus the
ground-truth joint of the target part, expressed in the object's own frame (the frame of
its root body, z up, the closed front facing +x). Environments place the root body in the
world and transform these quantities with the placement.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from hiddenkin.articulation.joints import JointType

PartKind = Literal["door", "drawer"]


@dataclass(frozen=True)
class JointSpec:
    """Ground truth of the target part's joint, in the object frame.

    Attributes:
        type: revolute or prismatic (fixed parts are not targets).
        axis: ``(3,)`` signed unit axis; a positive displacement opens the part.
        pivot: ``(3,)`` a point on a revolute axis (canonical w.r.t. the closed part centre);
            for prismatic joints the closed part centre.
        lower: joint lower limit (rad or m), 0 = closed.
        upper: joint upper limit (rad or m).
    """

    type: JointType
    axis: np.ndarray
    pivot: np.ndarray
    lower: float
    upper: float


@dataclass(frozen=True)
class HandleSpec:
    """Handle of the target part at the closed configuration, in the object frame.

    Attributes:
        kind: ``"bar"``, ``"knob"`` or ``"edge"`` (recessed / edge pull).
        pos: ``(3,)`` grasp centre.
        quat: ``(4,)`` wxyz orientation; its local z is the long direction of a bar (of an
            edge pull's flange; vertical for a knob) and, for generated objects, its local
            x is the outward normal of the front the handle stands on.
        size: ``(3,)`` half extents of the handle's bounding box, in the handle's frame
            (the grasped element: a bar's cylinder, a knob's head, an edge pull's flange).
    """

    kind: str
    pos: np.ndarray
    quat: np.ndarray
    size: np.ndarray


@dataclass(frozen=True)
class ArticulatedObject:
    """An object with one target part.

    Attributes:
        name: unique name (also the MuJoCo name prefix of all its elements).
        kind: ``"door"`` or ``"drawer"`` (what the target part *looks* like).
        family: shape family id (splits hold out whole families).
        joint: ground truth of the target joint (what it *does*).
        handle: handle of the target part.
        target_body: MuJoCo body name of the target part.
        target_joint: MuJoCo joint name of the target part.
        part_center: ``(3,)`` centre of the closed target part.
        part_extent: ``(3,)`` half extents of the closed target part's box.
        params: the generator parameters (JSON-serialisable), for reproduction.
        mjcf: MJCF XML of the object alone (a ``<mujoco>`` document).
        handle_geom: MuJoCo geom name of the target handle's grasp element (its centre is
            ``handle.pos``); empty when unknown.
        root_body: MuJoCo body name of the object's root (welded where the environment
            places it); empty when unknown.
    """

    name: str
    kind: PartKind
    family: int
    joint: JointSpec
    handle: HandleSpec
    target_body: str
    target_joint: str
    part_center: np.ndarray
    part_extent: np.ndarray
    mjcf: str
    params: dict = field(default_factory=dict)
    handle_geom: str = ""
    root_body: str = ""
