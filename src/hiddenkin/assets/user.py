"""A user's own object: an MJCF file (or a URDF folder) with one named target joint.

:func:`load_user_object` turns a file the project did not write into an
``ArticulatedObject`` that every environment, method and evaluation takes:

- **Reading.** ``MjSpec.from_file`` resolves ``<include>``, ``meshdir`` / ``texturedir``
  and every mesh, texture, height field and skin file relative to the file; the file
  names are then written back as absolute paths (the object's MJCF is a string that
  ``hiddenkin.sim.scene.build_scene`` parses with ``MjSpec.from_string``). A URDF folder
  goes through :func:`hiddenkin.assets.io.load_urdf_folder` first.
- **Fixing the base.** Free joints are removed (the root is welded where the object is
  placed); every other hinge, slide and ball joint is removed too (its body frozen at the
  file's configuration) unless ``hold_others=False``. Actuators, sensors, tendons,
  equalities and keyframes are dropped (the robot's scene has its own); a ground plane at
  the top level of ``<worldbody>`` is dropped (the scene has a floor).
- **Opening sign.** A positive joint displacement must open the part: the side of the
  range away from 0 that is larger opens (``open_direction`` overrides); a joint opened
  by negative values is flipped (its axis and range negated). The file's configuration
  (``qpos = 0``) is the closed one.
- **Handle.** ``handle`` names a body or geom in the target's subtree; without it the
  protruding geom of that subtree on its free edge is chosen (:func:`find_handle`).
- **Placement** (:func:`frame_transform`). The object frame has the part's front (the
  side it opens toward) on +x, as the environments expect; automatically the object
  stands on the floor with its handle where the benchmark's handles are (0.32 m in front
  of the object origin on its centre line), or ``pose`` puts the file's frame at a world
  pose. Automatically, a handle lower than 0.25 m on the floor lifts the object so that
  it is at 0.45 m (a table). An object too large, a handle out of the Franka's reach or a
  part opening away from the robot is a ``ValueError`` naming the problem.
- **Success.** Opening ``>= min(30 deg, 70% of the range)`` (hinge) or ``>= min(0.20 m,
  70% of the range)`` (slide), in ``params["success_threshold"]`` (the environment reads
  it).

Ground truth (``JointSpec``, ``HandleSpec``, ``part_center`` / ``part_extent``) is read
from the compiled object MJCF, in the object frame. Every problem raises a one-line
``ValueError`` / ``FileNotFoundError`` before anything is written.

Length (about 600 lines): reading and repairing the file, the handle search and the
placement share one compiled model of the file.
"""

from __future__ import annotations

import math
import os
import re
import xml.etree.ElementTree as ET
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.mjcf import OBJECT_CONAFFINITY, OBJECT_CONTYPE
from hiddenkin.assets.spec import ArticulatedObject, HandleSpec, JointSpec

__all__ = [
    "ROOT_BODY",
    "REACH",
    "UserObjectRequest",
    "load_user_object",
    "load_objects_file",
    "success_threshold",
    "parse_pose",
]

ROOT_BODY = "object_root"
"""Name of the body that wraps the file's ``<worldbody>`` (the object's static root)."""

HANDLE_X = 0.32
"""Automatic placement: the handle's distance in front of the object origin (m, object
+x; the benchmark's handles sit at 0.24-0.38 m), which the default placement puts 0.23 m
in front of the gripper's home."""

REACH = {"x": (0.0, 0.9), "y": (-0.8, 0.8), "z": (0.15, 1.1)}
"""World box (m) a handle must lie in: what the Franka on its sliding base reaches while
the default cameras still see the part."""

NOMINAL = ((0.55, 0.0, 0.0), math.pi)
"""The environments' nominal placement of the object frame (``hiddenkin.sim.placement.
default_placement``: position, yaw), which an explicit pose is expressed against."""

LOW_Z = 0.25
"""Automatic placement: a handle lower than this on the floor (the benchmark's lowest
handles; below it the Franka's wrist cannot keep the hand level) is lifted to
:data:`LIFT_Z`."""

LIFT_Z = 0.45
"""The handle height (m) a low object is lifted to (as if it stood on a table)."""

MAX_SIZE = (1.2, 2.0, 2.2)
"""Largest object (depth, width, height, m) placed automatically."""

MAX_GRASP_WIDTH = 0.078
"""Widest handle section (m) the parallel fingers close on (2 x 0.04 m opening)."""

_SUCCESS = {JointType.REVOLUTE: math.radians(30.0), JointType.PRISMATIC: 0.20}
_SUCCESS_SHARE = 0.7


@dataclass(frozen=True)
class UserObjectRequest:
    """What names a user object: the file, the target joint, optionally the handle.

    Attributes:
        path: an MJCF file, a URDF file or a URDF folder.
        joint: name of the target joint (a hinge or a slide).
        handle: a body or geom of the target's subtree (``None``: found automatically).
        open_direction: ``+1`` / ``-1``: which sign of the joint opens (``None``: the
            larger side of the range).
        pose: ``(x, y, z, yaw)`` world pose of the file's frame (``None``: automatic).
    """

    path: str
    joint: str
    handle: str | None = None
    open_direction: int | None = None
    pose: tuple[float, float, float, float] | None = None


def success_threshold(jtype: JointType, opening_range: float) -> float:
    """Opening (rad or m) a user object must reach: ``min(30 deg | 0.2 m, 70% range)``."""
    return float(min(_SUCCESS[JointType(int(jtype))], _SUCCESS_SHARE * opening_range))


def parse_pose(text: str) -> tuple[float, float, float, float]:
    """``"x,y,z,yaw"`` (m, m, m, rad) as four floats."""
    try:
        vals = tuple(float(v) for v in str(text).split(","))
    except ValueError:
        vals = ()
    if len(vals) != 4 or not all(math.isfinite(v) for v in vals):
        raise ValueError(f"--pose must be x,y,z,yaw (four numbers, m and rad), got {text!r}")
    return vals  # type: ignore[return-value]


# --------------------------------------------------------------------------- reading


def _one_line(e: BaseException) -> str:
    return re.sub(r"\s+", " ", str(e)).strip()


def _read_spec(path: Path):
    """The file's ``MjSpec`` (``<include>`` resolved), or a one-line ``ValueError``."""
    import mujoco

    if not path.exists():
        raise FileNotFoundError(f"no such file: {path}")
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as e:  # mujoco raises ValueError with the parser's message
        raise ValueError(f"{path}: not a valid MJCF file: {_one_line(e)}") from e


def _urdf_spec(path: Path, joint: str):
    """A URDF file or folder as an ``MjSpec`` (through ``load_urdf_folder``) and the
    name its MJCF gives ``joint``."""
    import mujoco

    from hiddenkin.assets.io import URDF_NAME, _parse_urdf, load_urdf_folder

    folder = path if path.is_dir() else path.parent
    urdf = path if path.is_file() else folder / URDF_NAME
    if not urdf.exists():
        cands = sorted(folder.glob("*.urdf"))
        if len(cands) != 1:
            raise FileNotFoundError(f"{folder}: expected {URDF_NAME} or exactly one *.urdf")
        urdf = cands[0]
    try:
        links, _ = _parse_urdf(urdf)
    except ET.ParseError as e:
        raise ValueError(f"{urdf}: not a valid URDF file: {_one_line(e)}") from e
    moving = {
        lk.parent_joint["name"]: (n, lk.parent_joint["type"])
        for n, lk in links.items()
        if lk.parent_joint is not None
    }
    choices = sorted(j for j, (_, t) in moving.items() if t in ("revolute", "prismatic"))
    if joint not in moving:
        raise ValueError(f"{urdf}: no joint {joint!r}; its hinge and slide joints: {choices}")
    link, jt = moving[joint]
    if jt not in ("revolute", "prismatic", "continuous"):
        raise ValueError(f"{urdf}: joint {joint!r} is {jt}, not a hinge or slide: {choices}")
    obj = load_urdf_folder(folder, link, name=folder.name)
    return mujoco.MjSpec.from_string(obj.mjcf), obj.target_joint


_ASSET_LISTS = (
    ("meshes", "meshdir"),
    ("textures", "texturedir"),
    ("hfields", None),
    ("skins", None),
)


def _absolute_assets(spec, base: Path) -> None:
    """Rewrite every asset file of ``spec`` as an absolute path; a missing one raises."""
    for attr, dir_attr in _ASSET_LISTS:
        sub = getattr(spec, dir_attr) if dir_attr else ""
        for a in getattr(spec, attr):
            files = [("file", a.file)] if getattr(a, "file", "") else []
            if attr == "textures":
                files += [(f"cubefiles[{i}]", f) for i, f in enumerate(a.cubefiles) if f]
            for key, f in files:
                p = Path(f) if os.path.isabs(f) else (base / sub / f)
                if not p.exists():
                    what = attr[:-1] if attr != "meshes" else "mesh"
                    raise FileNotFoundError(
                        f"{what} {a.name or f!r}: file {p} does not exist (paths are "
                        f"relative to the file{f' and its {dir_attr}' if sub else ''})"
                    )
                if key == "file":
                    a.file = str(p.resolve())
                else:
                    files_ = list(a.cubefiles)
                    files_[int(key[10:-1])] = str(p.resolve())
                    a.cubefiles = files_
    spec.meshdir = ""
    spec.texturedir = ""


def _joint_kinds():
    import mujoco

    t = mujoco.mjtJoint
    return {
        int(t.mjJNT_FREE): "free",
        int(t.mjJNT_BALL): "ball",
        int(t.mjJNT_SLIDE): "slide",
        int(t.mjJNT_HINGE): "hinge",
    }


def _prepare_spec(spec, joint: str, source: Path, hold_others: bool, open_direction):
    """Fix the base, freeze the other joints, name what is unnamed, flip the target so a
    positive displacement opens. Returns ``(target joint, sign)``."""
    import mujoco

    kinds = _joint_kinds()
    joints = list(spec.joints)
    movable = sorted(j.name for j in joints if kinds[int(j.type)] in ("hinge", "slide") and j.name)
    target = next((j for j in joints if j.name == joint), None)
    if target is None:
        raise ValueError(f"{source}: no joint {joint!r}; its hinge and slide joints: {movable}")
    tkind = kinds[int(target.type)]
    if tkind not in ("hinge", "slide"):
        raise ValueError(
            f"{source}: joint {joint!r} is a {tkind} joint; the target must be a hinge or a "
            f"slide: {movable}"
        )
    for j in joints:
        if j is target:
            continue
        if kinds[int(j.type)] == "free" or hold_others:
            spec.delete(j)
    for group in ("actuators", "sensors", "tendons", "equalities", "keys"):
        for el in list(getattr(spec, group)):
            spec.delete(el)
    for g in list(spec.worldbody.geoms):
        if int(g.type) == int(mujoco.mjtGeom.mjGEOM_PLANE):
            spec.delete(g)
    # names: the target's body and every geom must be addressable
    for i, b in enumerate(spec.bodies):
        if b is not spec.worldbody and not b.name:
            b.name = f"body{i}"
    for i, g in enumerate(spec.geoms):
        if not g.name:
            g.name = f"geom{i}"
        # collisions: object geoms collide with the robot, never with each other
        if g.contype or g.conaffinity:
            g.contype, g.conaffinity = OBJECT_CONTYPE, OBJECT_CONAFFINITY
    # opening sign
    lo, hi = (float(v) for v in target.range)
    if not (target.range[0] < target.range[1]):
        raise ValueError(
            f"{source}: joint {joint!r} has no opening range (range {lo:g} {hi:g}, or none); "
            "give it a range with 0 (the file's configuration) at its closed end"
        )
    if not (lo <= 1e-9 and hi >= -1e-9):
        raise ValueError(
            f"{source}: joint {joint!r} range [{lo:g}, {hi:g}] does not contain the file's "
            "configuration (0), which is taken as closed"
        )
    if open_direction is None:
        sign = 1.0 if hi >= -lo else -1.0
    elif int(open_direction) in (1, -1):
        sign = float(open_direction)
    else:
        raise ValueError(f"--open-direction must be +1 or -1, got {open_direction!r}")
    if (hi if sign > 0 else -lo) <= 1e-9:
        raise ValueError(
            f"{source}: joint {joint!r} cannot open toward {'+' if sign > 0 else '-'} "
            f"(range [{lo:g}, {hi:g}]): its opening range is zero"
        )
    if sign < 0:
        target.axis = [-float(v) for v in target.axis]
        target.range = [-hi, -lo]
    if target.armature <= 0:
        target.armature = 0.01
    return target, sign


# --------------------------------------------------------------------------- geometry


_CUBE = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)


def _geom_corners(m, d, g: int) -> np.ndarray:
    """``(8, 3)`` world corners of geom ``g``'s oriented bounding box."""
    rot = d.geom_xmat[g].reshape(3, 3)
    c = d.geom_xpos[g] + rot @ m.geom_aabb[g, :3]
    return c + (_CUBE * m.geom_aabb[g, 3:]) @ rot.T


def _subtree(m, body: int) -> list[int]:
    out = [body]
    for b in range(body + 1, m.nbody):
        if int(m.body_parentid[b]) in out:
            out.append(b)
    return out


def _part_geoms(m, body: int) -> list[int]:
    bodies = set(_subtree(m, body))
    return [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) in bodies]


def _opening_dir(m, d, jid: int, point: np.ndarray) -> np.ndarray:
    """``(3,)`` unit direction ``point`` moves in when the target joint opens."""
    axis = d.xaxis[jid]
    if int(m.jnt_type[jid]) == int(_slide()):
        return axis / np.linalg.norm(axis)
    v = np.cross(axis, point - d.xanchor[jid])
    n = np.linalg.norm(v)
    return v / n if n > 1e-9 else np.zeros(3)


def _front(m, d, jid: int, body: int) -> np.ndarray:
    """``(3,)`` outward normal of the part's front: a slide's axis; for a hinge, the axis of
    the part's largest geom nearest the direction its centre opens toward."""
    geoms = _part_geoms(m, body)
    if not geoms:
        raise ValueError(f"the target body {m.body(body).name!r} has no geometry")
    panel = max(geoms, key=lambda g: float(np.prod(2 * m.geom_aabb[g, 3:])))
    centre = _geom_corners(m, d, panel).mean(0)
    n = _opening_dir(m, d, jid, centre)
    if int(m.jnt_type[jid]) == int(_slide()) or np.linalg.norm(n) < 0.5:
        return n
    rot = d.geom_xmat[panel].reshape(3, 3)
    dots = rot.T @ n
    i = int(np.argmax(np.abs(dots)))
    return rot[:, i] * np.sign(dots[i])


def _slide():
    import mujoco

    return mujoco.mjtJoint.mjJNT_SLIDE


@dataclass(frozen=True)
class HandleChoice:
    """The geom grasped (``geom`` id, or -1 for an edge pull) and why it was chosen."""

    geom: int
    pos: np.ndarray
    how: str


def find_handle(m, d, jid: int, body: int, named: str | None = None) -> HandleChoice:
    """The handle of the target part (compiled model ``m`` at its closed state ``d``).

    A named handle is a geom, or a body whose most protruding geom is taken; it must be in
    the target body's subtree. Automatically: the geoms standing out of the part's front
    (the side it opens toward) by at least 5 mm and at least 60% of the most protruding
    one; of those, for a hinge the ones at least 80% as far from the axis as the farthest
    (its free edge), for a slide the ones nearest the front's centre; then the largest
    (the grip rather than its posts or an edge pull's lip). A hinged part with none on its
    face (a lid) takes those standing out past its free edge instead. Without any, an edge
    pull at the front's free edge.
    """
    import mujoco

    geoms = _part_geoms(m, body)
    if not geoms:
        raise ValueError(f"the target body {m.body(body).name!r} has no geometry")
    corners = {g: _geom_corners(m, d, g) for g in geoms}
    vol = {g: float(np.prod(2 * m.geom_aabb[g, 3:])) for g in geoms}
    panel = max(geoms, key=lambda g: vol[g])
    centre = corners[panel].mean(0)
    n = _front(m, d, jid, body)
    if np.linalg.norm(n) < 0.5:
        raise ValueError(f"the target part {m.body(body).name!r} sits on its hinge axis")
    front = float((corners[panel] @ n).max())
    axis, anchor = d.xaxis[jid], d.xanchor[jid]
    hinge = int(m.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_HINGE)

    def lever(p: np.ndarray) -> float:
        r = p - anchor
        return float(np.linalg.norm(r - (r @ axis) * axis))

    def lateral(p: np.ndarray) -> float:
        r = p - centre
        return float(np.linalg.norm(r - (r @ n) * n))

    def protrusion(g: int) -> float:
        return float((corners[g] @ n).max()) - front

    if named is not None:
        gid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, named)
        bid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, named)
        if gid >= 0:
            cands = [gid]
        elif bid >= 0:
            cands = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == bid]
            if not cands:
                raise ValueError(f"handle body {named!r} has no geometry")
        else:
            raise ValueError(f"no body or geom named {named!r} (--handle)")
        if not set(cands) <= set(geoms):
            raise ValueError(
                f"handle {named!r} is not in the subtree of the target body "
                f"{m.body(body).name!r}; its geoms: {sorted(m.geom(g).name for g in geoms)}"
            )
        g = max(cands, key=protrusion)
        return HandleChoice(g, corners[g].mean(0), f"named: {m.geom(g).name}")
    small = [g for g in geoms if g != panel and vol[g] < 0.25 * vol[panel]]
    prot = {g: protrusion(g) for g in small}
    out = [g for g in small if prot[g] > 0.005]
    past_edge = ""
    if not out and hinge:  # a lid's grip stands out past its free edge, not its face
        r = centre - anchor
        r = r - (r @ axis) * axis
        if np.linalg.norm(r) > 1e-9:
            r = r / np.linalg.norm(r)
            edge = float((corners[panel] @ r).max())
            prot = {g: float((corners[g] @ r).max()) - edge for g in small}
            out = [g for g in small if prot[g] > 0.005]
            past_edge = " (past the free edge)"
    if out:
        top = max(prot[g] for g in out)
        out = [g for g in out if prot[g] >= 0.6 * top]
        if hinge:
            far = max(lever(corners[g].mean(0)) for g in out)
            out = [g for g in out if lever(corners[g].mean(0)) >= 0.8 * far]
            why = "protruding geom on the free edge"
        else:
            near = min(lateral(corners[g].mean(0)) for g in out)
            out = [g for g in out if lateral(corners[g].mean(0)) <= near + 0.02]
            why = "protruding geom on the front"
        g = max(out, key=lambda g: (vol[g], prot[g]))  # the grip, not a post or a lip
        why += past_edge
        return HandleChoice(g, corners[g].mean(0), f"automatic: {m.geom(g).name} ({why})")
    # no handle: the front face's free edge (hinge) or centre (slide)
    pts = np.concatenate([corners[g] for g in geoms])
    lo, hi = pts.min(0), pts.max(0)
    p = centre + (front - float(centre @ n)) * n
    if hinge:
        r = p - anchor
        r = r - (r @ axis) * axis - ((r - (r @ axis) * axis) @ n) * n
        if np.linalg.norm(r) > 1e-9:
            p = p - 0.15 * r  # 85% of the way to the free edge
    return HandleChoice(
        -1, np.clip(p, lo, hi), "automatic: no protruding geom, an edge pull on the front"
    )


def _handle_spec(m, d, choice: HandleChoice, front: np.ndarray) -> HandleSpec:
    """The ``HandleSpec`` of a choice (world = the object's frame here)."""
    if choice.geom < 0:
        return HandleSpec(
            "edge",
            choice.pos.copy(),
            _frame_quat(front, np.array([0, 0, 1.0])),
            np.array([0.01, 0.01, 0.01]),
        )
    g = choice.geom
    rot = d.geom_xmat[g].reshape(3, 3)
    half = m.geom_aabb[g, 3:]
    # the long direction: the box axis of largest extent, off the front normal
    axes = [rot[:, i] for i in range(3)]
    score = [half[i] * (1.0 - abs(float(axes[i] @ front))) for i in range(3)]
    long_dir = axes[int(np.argmax(score))]
    q = _frame_quat(front, long_dir)
    from hiddenkin.assets.io import _quat_to_mat

    hr = _quat_to_mat(q)
    corners = _geom_corners(m, d, g) - choice.pos
    size = np.abs(corners @ hr).max(0)
    ratio = size[2] / max(size[1], 1e-6)
    kind = "bar" if ratio > 2.0 else "knob"
    return HandleSpec(kind, choice.pos.copy(), q, size)


def _frame_quat(x: np.ndarray, z: np.ndarray) -> np.ndarray:
    """wxyz quaternion of the frame with local x along ``x`` and local z nearest ``z``."""
    from hiddenkin.assets.io import _mat_to_quat

    x = x / np.linalg.norm(x)
    z = z - (z @ x) * x
    if np.linalg.norm(z) < 1e-6:
        z = np.array([0.0, 0.0, 1.0]) - x[2] * x
        if np.linalg.norm(z) < 1e-6:
            z = np.array([0.0, 1.0, 0.0]) - x[1] * x
    z = z / np.linalg.norm(z)
    return _mat_to_quat(np.stack([x, np.cross(z, x), z], 1))


def _grasp_width(m, d, choice: HandleChoice, front: np.ndarray, kind: str, q) -> float:
    """Width (m) of the handle across the fingers' closing direction."""
    if choice.geom < 0:
        return 0.0
    from hiddenkin.assets.io import _quat_to_mat

    long_dir = np.array([0.0, 0.0, 1.0]) if kind == "knob" else _quat_to_mat(q)[:, 2]
    c = np.cross(-front, long_dir)
    if np.linalg.norm(c) < 1e-6:
        c = np.cross(-front, np.array([0.0, 0.0, 1.0]))
    c = c / max(np.linalg.norm(c), 1e-9)
    # the geom's box extent along its own axis nearest the closing direction (a round bar's
    # diameter, not its box's diagonal)
    rot = d.geom_xmat[choice.geom].reshape(3, 3)
    i = int(np.argmax(np.abs(rot.T @ c)))
    return float(2 * m.geom_aabb[choice.geom, 3 + i])


# --------------------------------------------------------------------------- placement


def _yaw_rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def frame_transform(
    handle: np.ndarray,
    front: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    pose: tuple[float, float, float, float] | None,
) -> tuple[np.ndarray, float, float, list[str]]:
    """Where the file's frame goes in the object frame.

    Args:
        handle: ``(3,)`` handle centre in the file frame.
        front: ``(3,)`` the part's opening direction in the file frame.
        lo, hi: ``(3,)`` the file's bounding box (all geoms).
        pose: world pose ``(x, y, z, yaw)`` of the file frame, or ``None`` (automatic).

    Returns:
        ``(pos (3,), yaw, front_yaw, notes)``: the file frame's position and yaw in the
        object frame, the yaw of the part's front in the object frame (0 automatically)
        and what was done.

    Raises:
        ValueError: the object is too large, its handle out of reach, or its part opens
            away from the robot.
    """
    notes: list[str] = []
    fh = np.array([front[0], front[1], 0.0])
    if np.linalg.norm(fh) < 0.3:  # a vertical opening (a lid): face the handle's side
        fh = np.array([handle[0] - (lo[0] + hi[0]) / 2, handle[1] - (lo[1] + hi[1]) / 2, 0])
        if np.linalg.norm(fh) < 1e-6:
            fh = np.array([1.0, 0.0, 0.0])
        notes.append("the part opens upward: its front is the handle's side")
    front_yaw_file = math.atan2(fh[1], fh[0])
    p0_pos, p0_yaw = np.array(NOMINAL[0]), NOMINAL[1]
    if pose is None:
        yaw = -front_yaw_file
        r = _yaw_rot(yaw)
        box = np.array(
            [[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1]) for c in (lo[2], hi[2])]
        )
        rb = box @ r.T
        size = np.ptp(rb, 0)
        if np.any(size > np.array(MAX_SIZE)):
            raise ValueError(
                f"object too large to place in front of the robot: {size[0]:.2f} x "
                f"{size[1]:.2f} x {size[2]:.2f} m (depth x width x height; at most "
                f"{MAX_SIZE[0]} x {MAX_SIZE[1]} x {MAX_SIZE[2]} m)"
            )
        h = r @ handle
        z = -float(rb[:, 2].min())
        hz = h[2] + z
        if hz > REACH["z"][1]:
            raise ValueError(
                f"handle out of reach: {hz:.2f} m above the floor with the object standing on "
                f"it; the Franka reaches handles {REACH['z'][0]:.2f}-{REACH['z'][1]:.2f} m high"
            )
        if hz < LOW_Z:
            notes.append(f"handle {hz:.2f} m high on the floor: object lifted to {LIFT_Z} m")
            z += LIFT_Z - hz
        pos = np.array([HANDLE_X - h[0], -h[1], z])
        return pos, yaw, 0.0, notes
    x, y, z, yaw_w = pose
    # object frame = default placement^-1 * world
    yaw = yaw_w - p0_yaw
    pos = _yaw_rot(-p0_yaw) @ (np.array([x, y, z]) - p0_pos)
    h_world = np.array([x, y, z]) + _yaw_rot(yaw_w) @ handle
    f_world = _yaw_rot(yaw_w) @ (fh / np.linalg.norm(fh))
    for i, k in enumerate("xyz"):
        a, b = REACH[k]
        if not a <= h_world[i] <= b:
            raise ValueError(
                f"handle out of reach at world ({h_world[0]:.2f}, {h_world[1]:.2f}, "
                f"{h_world[2]:.2f}) m: the Franka reaches x {REACH['x'][0]}..{REACH['x'][1]}, "
                f"y {REACH['y'][0]}..{REACH['y'][1]}, z {REACH['z'][0]}..{REACH['z'][1]} m"
            )
    if f_world[0] > -0.5:
        raise ValueError(
            f"the part opens away from the robot at --pose yaw {yaw_w:.2f} (its front faces "
            f"yaw {math.atan2(f_world[1], f_world[0]):.2f} rad; the robot is toward yaw "
            f"{math.pi:.2f}): a grasp from the robot's side cannot open it"
        )
    fy = front_yaw_file + yaw
    return pos, yaw, math.atan2(math.sin(fy), math.cos(fy)), notes


def _wrap_worldbody(xml: str, pos: np.ndarray, yaw: float) -> str:
    """The MJCF with every child of ``<worldbody>`` moved under one static root body."""
    root = ET.fromstring(xml)
    wb = root.find("worldbody")
    kids = list(wb)
    for k in kids:
        wb.remove(k)
    q = (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))
    body = ET.SubElement(
        wb,
        "body",
        name=ROOT_BODY,
        pos=" ".join(f"{v:.9g}" for v in pos),
        quat=" ".join(f"{v:.9g}" for v in q),
    )
    body.extend(kids)
    ET.indent(root)
    return ET.tostring(root, encoding="unicode") + "\n"


# --------------------------------------------------------------------------- loading


def _slug(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9_.-]+", "_", text).strip("_") or "object"


def load_user_object(
    path: str | Path,
    joint: str,
    handle: str | None = None,
    *,
    open_direction: int | None = None,
    pose: tuple[float, float, float, float] | None = None,
    hold_others: bool = True,
    name: str | None = None,
) -> ArticulatedObject:
    """Load a user's MJCF file or URDF folder as an object with target joint ``joint``.

    Args:
        path: an MJCF ``.xml`` file, a ``.urdf`` file or a URDF folder.
        joint: the target joint (a hinge or a slide of the file).
        handle: a body or geom in the target's subtree (``None``: :func:`find_handle`).
        open_direction: ``+1`` / ``-1``: the sign of the joint that opens (``None``: the
            larger side of the range).
        pose: world pose ``(x, y, z, yaw)`` of the file frame (``None``: automatic).
        hold_others: freeze every other joint at the file's configuration.
        name: the object's name (default: the file's stem and the joint).

    Returns:
        The object; ``params`` holds ``source``, ``joint``, ``handle`` (the geom grasped),
        ``handle_how`` (named or automatic, and why), ``open_direction``,
        ``opening_range``, ``success_threshold``, ``front_yaw`` and ``notes``.

    Raises:
        FileNotFoundError: no such file, or a missing mesh / texture.
        ValueError: a file that does not parse, a joint that is absent, free or ball, a
            zero range, a handle outside the target's subtree, an object too large or out
            of reach (one line each).
    """
    import mujoco

    path = Path(path)
    if path.is_dir() or path.suffix.lower() == ".urdf":
        spec, mj_joint = _urdf_spec(path, joint)
        base = path if path.is_dir() else path.parent
    else:
        spec = _read_spec(path)
        mj_joint, base = joint, path.parent
    _absolute_assets(spec, Path(spec.modelfiledir or base) if not path.is_dir() else base)
    target, sign = _prepare_spec(spec, mj_joint, path, hold_others, open_direction)
    tbody_name = target.parent.name
    try:
        xml_file = spec.to_xml()
    except Exception as e:
        raise ValueError(f"{path}: does not compile: {_one_line(e)}") from e
    m = mujoco.MjModel.from_xml_string(xml_file)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    jid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, mj_joint)
    tb = int(m.jnt_bodyid[jid])
    if handle is not None and mj_joint != joint:  # a URDF's names carry its folder's prefix
        pre = mj_joint[: len(mj_joint) - len(joint)]
        for kind in (mujoco.mjtObj.mjOBJ_GEOM, mujoco.mjtObj.mjOBJ_BODY):
            if mujoco.mj_name2id(m, kind, pre + handle) >= 0:
                handle = pre + handle
                break
    choice = find_handle(m, d, jid, tb, handle)
    front = _front(m, d, jid, tb)
    allc = np.concatenate([_geom_corners(m, d, g) for g in range(m.ngeom)])
    pos, yaw, front_yaw, notes = frame_transform(choice.pos, front, allc.min(0), allc.max(0), pose)
    mjcf = _wrap_worldbody(xml_file, pos, yaw)
    # gravity-loaded target (a flap, a vertical slide): counterbalanced, as generated
    # objects are
    m2 = mujoco.MjModel.from_xml_string(mjcf)
    d2 = mujoco.MjData(m2)
    mujoco.mj_forward(m2, d2)
    jid = mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_JOINT, mj_joint)
    is_rev = int(m2.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_HINGE)
    ax = d2.xaxis[jid]
    if (abs(ax[2]) < 1 - 1e-6) if is_rev else (abs(ax[2]) > 1e-6):
        root = ET.fromstring(mjcf)
        for b in root.iter("body"):
            if b.get("name") == tbody_name:
                for bb in b.iter("body"):
                    bb.set("gravcomp", "1")
        mjcf = ET.tostring(root, encoding="unicode") + "\n"
        m2 = mujoco.MjModel.from_xml_string(mjcf)
        d2 = mujoco.MjData(m2)
        mujoco.mj_forward(m2, d2)
    tb = int(m2.jnt_bodyid[jid])
    # ground truth from the text the environment compiles
    axis = d2.xaxis[jid].copy()
    anchor = d2.xanchor[jid].copy()
    pgeoms = [g for g in range(m2.ngeom) if int(m2.geom_bodyid[g]) in set(_subtree(m2, tb))]
    pts = np.concatenate([_geom_corners(m2, d2, g) for g in pgeoms])
    lo, hi = pts.min(0), pts.max(0)
    centre, extent = (lo + hi) / 2, (hi - lo) / 2
    pivot = anchor + np.dot(centre - anchor, axis) * axis if is_rev else centre.copy()
    jlo, jhi = (float(v) for v in m2.jnt_range[jid])
    jtype = JointType.REVOLUTE if is_rev else JointType.PRISMATIC
    jspec = JointSpec(jtype, axis, pivot, jlo, jhi)
    if is_rev and jhi < math.radians(10):
        notes.append(
            f"the hinge opens only {math.degrees(jhi):.1f} deg: MJCF angles are degrees unless "
            '<compiler angle="radian"/>'
        )
    hgeom = m.geom(choice.geom).name if choice.geom >= 0 else ""
    if hgeom:
        g2 = mujoco.mj_name2id(m2, mujoco.mjtObj.mjOBJ_GEOM, hgeom)
        hchoice = HandleChoice(g2, _geom_corners(m2, d2, g2).mean(0), choice.how)
    else:
        r = _yaw_rot(yaw)
        hchoice = HandleChoice(-1, r @ choice.pos + pos, choice.how)
    front2 = _front(m2, d2, jid, tb)
    fh = np.array([math.cos(front_yaw), math.sin(front_yaw), 0.0])
    hspec = _handle_spec(m2, d2, hchoice, fh if abs(front2[2]) > 0.95 else front2)
    width = _grasp_width(m2, d2, hchoice, fh, hspec.kind, hspec.quat)
    if width > MAX_GRASP_WIDTH:
        raise ValueError(
            f"handle {hgeom!r} is {100 * width:.1f} cm across where the fingers close; they "
            f"open {100 * MAX_GRASP_WIDTH:.1f} cm: name a thinner handle with --handle"
        )
    short = joint[len(path.stem) + 1 :] if joint.startswith(path.stem + "/") else joint
    name = name or _slug(f"{path.stem}-{short}")
    return ArticulatedObject(
        name=name,
        kind="door" if is_rev else "drawer",
        family=-1,
        joint=jspec,
        handle=hspec,
        target_body=m2.body(tb).name,
        target_joint=mj_joint,
        part_center=centre,
        part_extent=extent,
        mjcf=mjcf,
        params={
            "source": str(path.resolve()),
            "joint": joint,
            "handle": hgeom,
            "handle_how": choice.how,
            "open_direction": int(sign),
            "opening_range": float(jhi),
            "success_threshold": success_threshold(jtype, float(jhi)),
            "front_yaw": float(front_yaw),
            "pose": None if pose is None else [float(v) for v in pose],
            "notes": notes,
        },
        handle_geom=hgeom,
        root_body=ROOT_BODY,
    )


def load_objects_file(path: str | Path) -> list[ArticulatedObject]:
    """The objects of an objects file: a JSON list of ``{"path", "joint", "handle"?,
    "open_direction"?, "pose"?, "name"?}`` (paths relative to the file)."""
    import json

    path = Path(path)
    try:
        entries = json.loads(path.read_text())
    except FileNotFoundError:
        raise FileNotFoundError(f"no such objects file: {path}") from None
    except json.JSONDecodeError as e:
        raise ValueError(f"{path}: not JSON: {_one_line(e)}") from e
    if not isinstance(entries, list) or not entries:
        raise ValueError(f"{path}: an objects file is a non-empty JSON list of objects")
    out, names = [], set()
    for i, e in enumerate(entries):
        if not isinstance(e, dict) or "path" not in e or "joint" not in e:
            raise ValueError(f"{path}: entry {i} needs 'path' and 'joint'")
        p = Path(e["path"])
        p = p if p.is_absolute() else path.parent / p
        pose = e.get("pose")
        obj = load_user_object(
            p,
            str(e["joint"]),
            e.get("handle"),
            open_direction=e.get("open_direction"),
            pose=None if pose is None else tuple(float(v) for v in pose),
            name=e.get("name"),
        )
        if obj.name in names:
            raise ValueError(f"{path}: entry {i}: the name {obj.name!r} is taken; give 'name'")
        names.add(obj.name)
        out.append(obj)
    return out
