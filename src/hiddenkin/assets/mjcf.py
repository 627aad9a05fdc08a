"""A tiny, MuJoCo-free description of rigid bodies made of primitives, and its MJCF text.

The procedural generator describes an object as a tree of ``BodyDesc`` holding
axis-aligned ``GeomDesc`` primitives (boxes, cylinders along a coordinate axis, spheres).
Keeping this description plain Python makes metadata (bounding boxes, centres of mass)
exact and cheap, and lets the MJCF be written as a string without compiling anything.

Collision convention: every object geom has ``contype=2, conaffinity=1``. Geoms of the
same object therefore never collide with each other (a door never catches on its
neighbour), while anything with ``contype & 1`` (a robot, a floor with MuJoCo's defaults)
still collides with them.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal
from xml.sax.saxutils import quoteattr

import numpy as np

GeomType = Literal["box", "cylinder", "sphere"]
Axis = Literal["x", "y", "z"]

OBJECT_CONTYPE = 2
OBJECT_CONAFFINITY = 1

# Quaternions (wxyz) turning a cylinder's local z onto a coordinate axis.
_AXIS_QUAT = {
    "z": (1.0, 0.0, 0.0, 0.0),
    "x": (np.sqrt(0.5), 0.0, np.sqrt(0.5), 0.0),
    "y": (np.sqrt(0.5), -np.sqrt(0.5), 0.0, 0.0),
}
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
# MuJoCo's dry friction is a soft constraint: under a steady load below `frictionloss` the
# joint still creeps. A stiffer impedance cuts the creep of a gravity-loaded flap ~10x.
_SOLIMP_FRICTION = "0.99 0.999 0.001"


@dataclass(frozen=True)
class GeomDesc:
    """One primitive, axis-aligned in its body frame.

    Attributes:
        name: full MuJoCo name (already prefixed).
        type: ``"box"``, ``"cylinder"`` or ``"sphere"``.
        size: box: ``(3,)`` half extents; cylinder: ``(radius, half_length)``; sphere:
            ``(radius,)``.
        pos: ``(3,)`` centre in the body frame.
        rgba: ``(4,)`` colour.
        axis: long axis of a cylinder in the body frame (ignored for boxes and spheres).
        density: kg/m^3, used for the inertia MuJoCo computes and for ``mass``.
    """

    name: str
    type: GeomType
    size: tuple[float, ...]
    pos: tuple[float, float, float]
    rgba: tuple[float, float, float, float]
    axis: Axis = "z"
    density: float = 500.0

    def __post_init__(self) -> None:
        want = {"box": 3, "cylinder": 2, "sphere": 1}[self.type]
        if len(self.size) != want or min(self.size) <= 0:
            raise ValueError(
                f"geom {self.name!r}: {self.type} needs {want} positive sizes, got {self.size}"
            )

    @property
    def half_extents(self) -> np.ndarray:
        """``(3,)`` half extents of the axis-aligned bounding box in the body frame."""
        if self.type == "box":
            return np.asarray(self.size, dtype=float)
        if self.type == "sphere":
            return np.full(3, self.size[0])
        r, h = self.size
        e = np.full(3, r)
        e[_AXIS_INDEX[self.axis]] = h
        return e

    @property
    def volume(self) -> float:
        if self.type == "box":
            return float(8.0 * np.prod(self.size))
        if self.type == "sphere":
            return float(4.0 / 3.0 * np.pi * self.size[0] ** 3)
        r, h = self.size
        return float(np.pi * r * r * 2.0 * h)

    @property
    def mass(self) -> float:
        return self.volume * self.density

    @property
    def quat(self) -> tuple[float, float, float, float]:
        """wxyz orientation in the body frame (identity except for x/y cylinders)."""
        return _AXIS_QUAT[self.axis] if self.type == "cylinder" else _AXIS_QUAT["z"]


@dataclass(frozen=True)
class JointDesc:
    """A hinge or slide joint at the body origin.

    Attributes:
        name: full MuJoCo name.
        type: ``"hinge"`` or ``"slide"``.
        axis: ``(3,)`` unit axis in the body frame (positive opens).
        range: ``(lower, upper)`` in rad or m.
        damping: viscous damping (N s/m or N m s/rad).
        frictionloss: dry friction (N or N m).
        armature: rotor inertia added to the joint (kg m^2 or kg).
    """

    name: str
    type: Literal["hinge", "slide"]
    axis: tuple[float, float, float]
    range: tuple[float, float]
    damping: float
    frictionloss: float
    armature: float = 0.01

    def __post_init__(self) -> None:
        if not self.range[0] < self.range[1]:
            raise ValueError(f"joint {self.name!r}: empty range {self.range}")
        if min(self.damping, self.frictionloss, self.armature) < 0:
            raise ValueError(f"joint {self.name!r}: damping/frictionloss must be >= 0")


@dataclass
class BodyDesc:
    """A rigid body: pose in its parent, optional joint, geoms and children.

    Attributes:
        name: full MuJoCo name.
        pos: ``(3,)`` origin in the parent frame (bodies are never rotated).
        joint: the joint to the parent, or None for a welded body.
        geoms: primitives in this body's frame.
        children: child bodies.
        gravcomp: fraction of the body's weight cancelled (1 = counterbalanced part).
    """

    name: str
    pos: tuple[float, float, float] = (0.0, 0.0, 0.0)
    joint: JointDesc | None = None
    geoms: list[GeomDesc] = field(default_factory=list)
    children: list[BodyDesc] = field(default_factory=list)
    gravcomp: float = 0.0


def _f(x: float) -> str:
    s = f"{float(x):.6f}".rstrip("0").rstrip(".")
    return "0" if s in ("-0", "") else s


def _v(xs) -> str:
    return " ".join(_f(x) for x in xs)


def _body_xml(b: BodyDesc, indent: int) -> list[str]:
    pad = "  " * indent
    gc = f' gravcomp="{_f(b.gravcomp)}"' if b.gravcomp else ""
    lines = [f'{pad}<body name={quoteattr(b.name)} pos="{_v(b.pos)}"{gc}>']
    if b.joint is not None:
        j = b.joint
        lines.append(
            f'{pad}  <joint name={quoteattr(j.name)} type="{j.type}" pos="0 0 0" '
            f'axis="{_v(j.axis)}" limited="true" range="{_v(j.range)}" '
            f'damping="{_f(j.damping)}" frictionloss="{_f(j.frictionloss)}" '
            f'armature="{_f(j.armature)}" solimpfriction="{_SOLIMP_FRICTION}"/>'
        )
    for g in b.geoms:
        quat = "" if g.quat == _AXIS_QUAT["z"] else f' quat="{_v(g.quat)}"'
        lines.append(
            f'{pad}  <geom name={quoteattr(g.name)} type="{g.type}" size="{_v(g.size)}" '
            f'pos="{_v(g.pos)}"{quat} rgba="{_v(g.rgba)}" density="{_f(g.density)}" '
            f'contype="{OBJECT_CONTYPE}" conaffinity="{OBJECT_CONAFFINITY}"/>'
        )
    for c in b.children:
        lines.extend(_body_xml(c, indent + 1))
    lines.append(f"{pad}</body>")
    return lines


def to_mjcf_string(model_name: str, root: BodyDesc) -> str:
    """MJCF document holding ``root`` (welded to the world at the origin).

    Args:
        model_name: the ``<mujoco model=...>`` attribute.
        root: the object's root body.

    Returns:
        The XML text.
    """
    lines = [
        f"<mujoco model={quoteattr(model_name)}>",
        '  <compiler angle="radian" autolimits="true"/>',
        "  <worldbody>",
        *_body_xml(root, 2),
        "  </worldbody>",
        "</mujoco>",
    ]
    return "\n".join(lines) + "\n"


def iter_bodies(root: BodyDesc):
    """Yield ``(body, world_offset)`` for every body of the tree, depth first."""
    stack = [(root, np.zeros(3))]
    while stack:
        b, off = stack.pop()
        here = off + np.asarray(b.pos, dtype=float)
        yield b, here
        stack.extend((c, here) for c in reversed(b.children))


def body_aabb(body: BodyDesc, offset: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Axis-aligned box of one body's own geoms (not its children) in the parent frame.

    Args:
        body: the body.
        offset: ``(3,)`` position of the body origin in the frame of interest.

    Returns:
        ``(lo, hi)``, each ``(3,)``.
    """
    if not body.geoms:
        raise ValueError(f"body {body.name!r} has no geoms")
    c = np.array([g.pos for g in body.geoms], dtype=float) + offset
    e = np.array([g.half_extents for g in body.geoms])
    return (c - e).min(0), (c + e).max(0)


def body_com(body: BodyDesc, offset: np.ndarray) -> tuple[float, np.ndarray]:
    """Mass and centre of mass of one body's own geoms.

    Returns:
        ``(mass, com)`` with ``com`` ``(3,)`` in the frame of ``offset``.
    """
    m = np.array([g.mass for g in body.geoms])
    c = np.array([g.pos for g in body.geoms], dtype=float) + offset
    return float(m.sum()), (m[:, None] * c).sum(0) / m.sum()
