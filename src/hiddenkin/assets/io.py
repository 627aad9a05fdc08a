"""Export objects as MJCF / URDF, and load user assets from a URDF folder.

``to_urdf`` writes a PartNet-Mobility-style folder: ``mobility.urdf`` (one link per MuJoCo
body, box / cylinder / sphere primitives as visual and collision, inertials from the
compiled model) and ``meta.json`` (object name, kind, family, target link and joint,
ground-truth joint and handle). ``load_urdf_folder`` reads any such folder (also one not
written here, meshes included) into an ``ArticulatedObject``: the target link's parent
joint gives the ground truth, the part box comes from the link's geoms, and the handle is
the geom whose name contains ``"handle"`` or, failing that, a guess on the part's front.

User assets are taken in their URDF root frame; like generated objects they should stand
on z = 0 with their front facing +x. A joint whose range lies mostly below zero is flipped
so that a positive displacement opens the part (in the MuJoCo model and in the metadata).

Length (about 650 lines): URDF reading and writing share one element mapping (links, joints,
limits, meshes) with the MJCF writer.
"""

from __future__ import annotations

import json
import math
import xml.etree.ElementTree as ET
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.mjcf import OBJECT_CONAFFINITY, OBJECT_CONTYPE
from hiddenkin.assets.spec import ArticulatedObject, HandleSpec, JointSpec

__all__ = ["to_mjcf", "to_urdf", "load_urdf_folder", "object_meta", "URDF_NAME", "META_NAME"]

URDF_NAME = "mobility.urdf"
META_NAME = "meta.json"


# --------------------------------------------------------------------------- rotations


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    w, x, y, z = np.asarray(q, dtype=float) / np.linalg.norm(q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def _mat_to_quat(r: np.ndarray) -> np.ndarray:
    import mujoco

    q = np.zeros(4)
    mujoco.mju_mat2Quat(q, np.ascontiguousarray(r, dtype=float).reshape(9))
    return q


def _mat_to_rpy(r: np.ndarray) -> np.ndarray:
    """URDF roll-pitch-yaw (``R = Rz(yaw) Ry(pitch) Rx(roll)``)."""
    pitch = math.asin(-float(np.clip(r[2, 0], -1.0, 1.0)))
    if abs(r[2, 0]) < 1 - 1e-9:
        roll = math.atan2(r[2, 1], r[2, 2])
        yaw = math.atan2(r[1, 0], r[0, 0])
    else:  # gimbal lock: put everything in yaw
        roll = 0.0
        yaw = math.atan2(-r[0, 1], r[1, 1])
    return np.array([roll, pitch, yaw])


def _rpy_to_mat(rpy: np.ndarray) -> np.ndarray:
    r, p, y = rpy
    rx = np.array([[1, 0, 0], [0, math.cos(r), -math.sin(r)], [0, math.sin(r), math.cos(r)]])
    ry = np.array([[math.cos(p), 0, math.sin(p)], [0, 1, 0], [-math.sin(p), 0, math.cos(p)]])
    rz = np.array([[math.cos(y), -math.sin(y), 0], [math.sin(y), math.cos(y), 0], [0, 0, 1]])
    return rz @ ry @ rx


def _fmt(v) -> str:
    return " ".join(f"{float(x):.9g}" for x in np.atleast_1d(v))


# --------------------------------------------------------------------------- export


def to_mjcf(obj: ArticulatedObject, path: str | Path) -> Path:
    """Write the object's MJCF document.

    Args:
        obj: the object.
        path: output ``.xml`` file (parent folders are created).

    Returns:
        The path written.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(obj.mjcf)
    return path


def _local_name(obj_name: str, name: str) -> str:
    pre = obj_name + "/"
    return name[len(pre) :] if name.startswith(pre) else name


def object_meta(obj: ArticulatedObject, target_link: str | None = None) -> dict:
    """JSON-serialisable metadata of an object (what ``meta.json`` holds)."""
    j, h = obj.joint, obj.handle
    return {
        "name": obj.name,
        "kind": obj.kind,
        "family": obj.family,
        "target_link": target_link or _local_name(obj.name, obj.target_body),
        "target_body": obj.target_body,
        "target_joint": obj.target_joint,
        "handle_geom": obj.handle_geom,
        "joint": {
            "type": j.type.name.lower(),
            "axis": [float(x) for x in j.axis],
            "pivot": [float(x) for x in j.pivot],
            "lower": float(j.lower),
            "upper": float(j.upper),
        },
        "handle": {
            "kind": h.kind,
            "pos": [float(x) for x in h.pos],
            "quat": [float(x) for x in h.quat],
            "size": [float(x) for x in h.size],
        },
        "part_center": [float(x) for x in obj.part_center],
        "part_extent": [float(x) for x in obj.part_extent],
        "params": obj.params,
    }


def to_urdf(obj: ArticulatedObject, folder: str | Path) -> Path:
    """Write a PartNet-Mobility-style folder: ``mobility.urdf`` and ``meta.json``.

    Links are named after the MuJoCo bodies without the object prefix (``root``,
    ``part3``); joints after the MuJoCo joints (same local names). Geoms become
    visual + collision primitives of the same name.

    Args:
        obj: the object.
        folder: output folder (created).

    Returns:
        The path of ``mobility.urdf``.
    """
    import mujoco

    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    m = mujoco.MjModel.from_xml_string(obj.mjcf)
    robot = ET.Element("robot", name=obj.name)
    link_of = {}
    for b in range(1, m.nbody):
        link_of[b] = _local_name(obj.name, m.body(b).name) or f"body{b}"
    if int(m.body_parentid[1:].min()) != 0 or sum(int(p) == 0 for p in m.body_parentid[1:]) != 1:
        raise ValueError(f"{obj.name}: URDF export needs exactly one root body")
    jnt_pos = {}
    for b in range(1, m.nbody):
        link = ET.SubElement(robot, "link", name=link_of[b])
        nj = int(m.body_jntnum[b])
        if nj > 1:
            raise ValueError(f"{obj.name}: body {m.body(b).name!r} has {nj} joints")
        # The URDF link frame sits on the joint (MuJoCo allows a joint anywhere in the body).
        off = m.jnt_pos[m.body_jntadr[b]].copy() if nj == 1 else np.zeros(3)
        jnt_pos[b] = off
        if m.body_mass[b] > 0:
            inert = ET.SubElement(link, "inertial")
            rot = _quat_to_mat(m.body_iquat[b])
            ET.SubElement(
                inert, "origin", xyz=_fmt(m.body_ipos[b] - off), rpy=_fmt(_mat_to_rpy(rot))
            )
            ET.SubElement(inert, "mass", value=f"{float(m.body_mass[b]):.9g}")
            i1, i2, i3 = m.body_inertia[b]
            ET.SubElement(
                inert,
                "inertia",
                ixx=f"{i1:.9g}",
                iyy=f"{i2:.9g}",
                izz=f"{i3:.9g}",
                ixy="0",
                ixz="0",
                iyz="0",
            )
        for g in range(int(m.body_geomadr[b]), int(m.body_geomadr[b] + m.body_geomnum[b])):
            gname = _local_name(obj.name, m.geom(g).name) or f"geom{g}"
            gt = int(m.geom_type[g])
            size = m.geom_size[g]
            rgba = m.geom_rgba[g]
            origin = dict(
                xyz=_fmt(m.geom_pos[g] - off), rpy=_fmt(_mat_to_rpy(_quat_to_mat(m.geom_quat[g])))
            )
            for tag in ("visual", "collision"):
                el = ET.SubElement(link, tag, name=gname)
                ET.SubElement(el, "origin", **origin)
                geo = ET.SubElement(el, "geometry")
                if gt == int(mujoco.mjtGeom.mjGEOM_BOX):
                    ET.SubElement(geo, "box", size=_fmt(2 * size))
                elif gt == int(mujoco.mjtGeom.mjGEOM_CYLINDER):
                    ET.SubElement(
                        geo, "cylinder", radius=f"{size[0]:.9g}", length=f"{2 * size[1]:.9g}"
                    )
                elif gt == int(mujoco.mjtGeom.mjGEOM_SPHERE):
                    ET.SubElement(geo, "sphere", radius=f"{size[0]:.9g}")
                else:
                    raise ValueError(f"{obj.name}: geom {gname!r} is not a box/cylinder/sphere")
                if tag == "visual":
                    mat = ET.SubElement(el, "material", name=f"mat_{gname}")
                    ET.SubElement(mat, "color", rgba=_fmt(rgba))
    for b in range(1, m.nbody):
        parent = int(m.body_parentid[b])
        if parent == 0:
            continue
        nj = int(m.body_jntnum[b])
        # child link frame in the parent link frame (both shifted onto their joints)
        rot = _quat_to_mat(m.body_quat[b])
        xyz = m.body_pos[b] + rot @ jnt_pos[b] - jnt_pos[parent]
        if nj == 0:
            jname, jtype = f"{link_of[b]}_fixed", "fixed"
        else:
            j = int(m.body_jntadr[b])
            jname = _local_name(obj.name, m.joint(j).name) or f"joint{j}"
            t = int(m.jnt_type[j])
            if t == int(mujoco.mjtJoint.mjJNT_HINGE):
                jtype = "revolute"
            elif t == int(mujoco.mjtJoint.mjJNT_SLIDE):
                jtype = "prismatic"
            else:
                raise ValueError(f"{obj.name}: joint {jname!r} is neither hinge nor slide")
        joint = ET.SubElement(robot, "joint", name=jname, type=jtype)
        ET.SubElement(joint, "parent", link=link_of[parent])
        ET.SubElement(joint, "child", link=link_of[b])
        ET.SubElement(joint, "origin", xyz=_fmt(xyz), rpy=_fmt(_mat_to_rpy(rot)))
        if nj:
            j = int(m.body_jntadr[b])
            ET.SubElement(joint, "axis", xyz=_fmt(m.jnt_axis[j]))
            lo, hi = m.jnt_range[j] if m.jnt_limited[j] else (-math.pi, math.pi)
            ET.SubElement(
                joint, "limit", lower=f"{lo:.9g}", upper=f"{hi:.9g}", effort="100", velocity="10"
            )
            dof = int(m.jnt_dofadr[j])
            ET.SubElement(
                joint,
                "dynamics",
                damping=f"{m.dof_damping[dof]:.9g}",
                friction=f"{m.dof_frictionloss[dof]:.9g}",
            )
    ET.indent(robot)
    path = folder / URDF_NAME
    path.write_text('<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n")
    meta = object_meta(obj, link_of[m.body(obj.target_body).id])
    (folder / META_NAME).write_text(json.dumps(meta, indent=1))
    return path


# --------------------------------------------------------------------------- import


@dataclass
class _Link:
    name: str
    geoms: list[dict] = field(default_factory=list)
    parent_joint: dict | None = None
    children: list[str] = field(default_factory=list)
    inertial: tuple[float, np.ndarray, np.ndarray] | None = None  # mass, com, I (3x3)


def _parse_inertial(le: ET.Element) -> tuple[float, np.ndarray, np.ndarray] | None:
    el = le.find("inertial")
    if el is None or el.find("mass") is None:
        return None
    mass = float(el.find("mass").get("value"))
    pos, rot = _origin(el.find("origin"))
    ie = el.find("inertia")
    g = (lambda k: float(ie.get(k, 0.0))) if ie is not None else (lambda k: 0.0)
    inertia = np.array(
        [
            [g("ixx"), g("ixy"), g("ixz")],
            [g("ixy"), g("iyy"), g("iyz")],
            [g("ixz"), g("iyz"), g("izz")],
        ]
    )
    return mass, pos, rot @ inertia @ rot.T


def _combine_inertials(parts: list[tuple[float, np.ndarray, np.ndarray]]):
    """Mass, centre of mass and inertia about it of rigidly joined inertials."""
    mass = sum(p[0] for p in parts)
    if mass <= 0:
        return None
    com = sum(p[0] * p[1] for p in parts) / mass
    inertia = np.zeros((3, 3))
    for m_i, c_i, i_i in parts:
        dv = c_i - com
        inertia += i_i + m_i * (dv @ dv * np.eye(3) - np.outer(dv, dv))
    return mass, com, inertia


def _origin(el: ET.Element | None) -> tuple[np.ndarray, np.ndarray]:
    if el is None:
        return np.zeros(3), np.eye(3)
    xyz = np.array([float(x) for x in el.get("xyz", "0 0 0").split()])
    rpy = np.array([float(x) for x in el.get("rpy", "0 0 0").split()])
    return xyz, _rpy_to_mat(rpy)


def _parse_geometry(el: ET.Element, folder: Path) -> dict:
    geo = el.find("geometry")
    if geo is None or len(geo) == 0:
        raise ValueError(f"URDF {el.tag} without geometry")
    shape = geo[0]
    if shape.tag == "box":
        return {"type": "box", "size": [float(x) / 2 for x in shape.get("size", "").split()]}
    if shape.tag == "cylinder":
        return {
            "type": "cylinder",
            "size": [float(shape.get("radius")), float(shape.get("length")) / 2],
        }
    if shape.tag == "sphere":
        return {"type": "sphere", "size": [float(shape.get("radius"))]}
    if shape.tag == "mesh":
        fn = shape.get("filename", "")
        fn = fn.split("://", 1)[-1] if "://" in fn else fn
        scale = [float(x) for x in shape.get("scale", "1 1 1").split()]
        return {"type": "mesh", "file": str((folder / fn).resolve()), "scale": scale}
    raise ValueError(f"unsupported URDF geometry {shape.tag!r}")


def _parse_urdf(path: Path) -> tuple[dict[str, _Link], str]:
    root = ET.parse(path).getroot()
    if root.tag != "robot":
        raise ValueError(f"{path}: not a URDF (root element {root.tag!r})")
    links: dict[str, _Link] = {}
    materials = {}
    for mat in root.findall("material"):
        c = mat.find("color")
        if c is not None:
            materials[mat.get("name")] = [float(x) for x in c.get("rgba").split()]
    for le in root.findall("link"):
        link = _Link(le.get("name"), inertial=_parse_inertial(le))
        visuals = le.findall("visual")
        colours = {}
        default_rgba = None
        for v in visuals:
            rgba = None
            mat = v.find("material")
            if mat is not None:
                c = mat.find("color")
                rgba = (
                    [float(x) for x in c.get("rgba").split()]
                    if c is not None
                    else materials.get(mat.get("name"))
                )
            if rgba is not None:
                colours[v.get("name")] = rgba
                default_rgba = default_rgba or rgba
        shapes = le.findall("collision") or visuals
        for s in shapes:
            g = _parse_geometry(s, path.parent)
            g["pos"], g["rot"] = _origin(s.find("origin"))
            g["name"] = s.get("name")
            g["rgba"] = colours.get(s.get("name"), default_rgba) or [0.7, 0.7, 0.7, 1.0]
            link.geoms.append(g)
        links[link.name] = link
    for je in root.findall("joint"):
        parent = je.find("parent").get("link")
        child = je.find("child").get("link")
        if parent not in links or child not in links:
            raise ValueError(f"{path}: joint {je.get('name')!r} names an unknown link")
        xyz, rot = _origin(je.find("origin"))
        axis_el = je.find("axis")
        axis = np.array(
            [float(x) for x in (axis_el.get("xyz") if axis_el is not None else "1 0 0").split()]
        )
        lim = je.find("limit")
        dyn = je.find("dynamics")
        links[child].parent_joint = {
            "name": je.get("name"),
            "type": je.get("type"),
            "parent": parent,
            "pos": xyz,
            "rot": rot,
            "axis": axis,
            "lower": float(lim.get("lower", 0.0)) if lim is not None else None,
            "upper": float(lim.get("upper", 0.0)) if lim is not None else None,
            "damping": float(dyn.get("damping", 0.0)) if dyn is not None else 0.0,
            "friction": float(dyn.get("friction", 0.0)) if dyn is not None else 0.0,
        }
        links[parent].children.append(child)
    roots = [n for n, link in links.items() if link.parent_joint is None]
    if len(roots) != 1:
        raise ValueError(f"{path}: a URDF needs exactly one root link, found {roots}")
    return links, roots[0]


def _opening_range(jt: str, lower, upper) -> tuple[float, float, float]:
    """``(sign, lower, upper)`` so that ``sign * q`` opens with a range starting near 0."""
    if jt == "continuous":
        return 1.0, 0.0, 2 * math.pi
    if lower is None or upper is None:
        raise ValueError(f"a {jt} joint needs <limit lower upper>")
    if upper < lower:
        raise ValueError(f"joint limits lower={lower} > upper={upper}")
    if upper <= 0.0 or (lower < 0.0 and -lower > upper):
        return -1.0, -upper, -lower
    return 1.0, lower, upper


def load_urdf_folder(
    folder: str | Path,
    target_link: str,
    name: str | None = None,
    kind: str | None = None,
    counterbalance: bool = True,
) -> ArticulatedObject:
    """Load a URDF folder (``mobility.urdf`` or the only ``*.urdf``) as an object.

    Args:
        folder: the folder (PartNet-Mobility layout; ``meta.json`` is optional).
        target_link: link of the target part; its parent joint is the ground truth.
        name: object name (MuJoCo prefix); default: ``meta.json``'s name or the folder name.
        kind: ``"door"`` or ``"drawer"``; default: ``meta.json``'s kind, else ``"drawer"``
            for prismatic and ``"door"`` for revolute joints.
        counterbalance: cancel the weight (``gravcomp=1``) of moving bodies whose joint
            gravity loads (a horizontal hinge, a slide with a vertical component), as the
            generator does; URDF has no field for it.

    Returns:
        The object, its MJCF built with ``mujoco.MjSpec``.
    """
    import mujoco

    folder = Path(folder)
    if not folder.is_dir():
        raise FileNotFoundError(f"no such folder: {folder}")
    path = folder / URDF_NAME
    if not path.exists():
        cands = sorted(folder.glob("*.urdf"))
        if len(cands) != 1:
            raise FileNotFoundError(f"{folder}: expected {URDF_NAME} or exactly one *.urdf")
        path = cands[0]
    meta = json.loads((folder / META_NAME).read_text()) if (folder / META_NAME).exists() else {}
    links, root_name = _parse_urdf(path)
    if target_link not in links:
        raise ValueError(f"{path}: no link {target_link!r}; links are {sorted(links)}")
    tj = links[target_link].parent_joint
    if tj is None or tj["type"] not in ("revolute", "prismatic", "continuous"):
        raise ValueError(
            f"target link {target_link!r} must hang on a revolute, continuous "
            f"or prismatic joint, not {None if tj is None else tj['type']!r}"
        )
    name = name or meta.get("name") or folder.name
    pre = name + "/"

    spec = mujoco.MjSpec()
    spec.modelname = name
    spec.compiler.degree = False
    mesh_ids: dict[tuple, str] = {}

    def add_geoms(body, lk: _Link, pos: np.ndarray, rot: np.ndarray) -> None:
        for i, g in enumerate(lk.geoms):
            gpos = pos + rot @ g["pos"]
            grot = rot @ g["rot"]
            gname = pre + (g["name"] or f"{lk.name}/geom{i}")
            kw = dict(
                name=gname,
                pos=gpos,
                quat=_mat_to_quat(grot),
                rgba=g["rgba"],
                contype=OBJECT_CONTYPE,
                conaffinity=OBJECT_CONAFFINITY,
            )
            if g["type"] == "mesh":
                key = (g["file"], tuple(g["scale"]))
                if key not in mesh_ids:
                    mesh_ids[key] = f"{pre}mesh{len(mesh_ids)}"
                    spec.add_mesh(name=mesh_ids[key], file=g["file"], scale=g["scale"])
                body.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_ids[key], **kw)
            else:
                t = {
                    "box": mujoco.mjtGeom.mjGEOM_BOX,
                    "cylinder": mujoco.mjtGeom.mjGEOM_CYLINDER,
                    "sphere": mujoco.mjtGeom.mjGEOM_SPHERE,
                }[g["type"]]
                size = list(g["size"]) + [0.0] * (3 - len(g["size"]))
                body.add_geom(type=t, size=size, **kw)

    flips: dict[str, float] = {}
    inertials: dict[int, list] = {}

    def add_link(
        parent_body, lname: str, pos: np.ndarray, rot: np.ndarray, body_rot: np.ndarray
    ) -> None:
        """Add ``lname``; fixed children merge into it, moving children become bodies.

        ``pos, rot``: the link frame in ``parent_body``; ``body_rot``: that body's world
        orientation.
        """
        lk = links[lname]
        add_geoms(parent_body, lk, pos, rot)
        if lk.inertial is not None:
            mass, com, inertia = lk.inertial
            inertials.setdefault(id(parent_body), [parent_body]).append(
                (mass, pos + rot @ com, rot @ inertia @ rot.T)
            )
        for c in lk.children:
            cj = links[c].parent_joint
            cpos, crot = pos + rot @ cj["pos"], rot @ cj["rot"]
            if cj["type"] == "fixed":
                add_link(parent_body, c, cpos, crot, body_rot)
                continue
            if cj["type"] not in ("revolute", "continuous", "prismatic"):
                raise ValueError(f"joint {cj['name']!r}: type {cj['type']!r} is not supported")
            body = parent_body.add_body(name=pre + c, pos=cpos, quat=_mat_to_quat(crot))
            sign, lo, hi = _opening_range(cj["type"], cj["lower"], cj["upper"])
            flips[c] = sign
            axis = sign * cj["axis"] / np.linalg.norm(cj["axis"])
            body.add_joint(
                name=pre + (cj["name"] or c),
                type=(
                    mujoco.mjtJoint.mjJNT_SLIDE
                    if cj["type"] == "prismatic"
                    else mujoco.mjtJoint.mjJNT_HINGE
                ),
                axis=axis,
                range=[lo, hi],
                limited=mujoco.mjtLimited.mjLIMITED_TRUE,
                damping=cj["damping"],
                frictionloss=cj["friction"],
                armature=0.01,
            )
            world_axis = body_rot @ crot @ axis
            is_slide = cj["type"] == "prismatic"
            if counterbalance and (
                abs(world_axis[2]) > 1e-9 if is_slide else abs(world_axis[2]) < 1 - 1e-9
            ):
                body.gravcomp = 1.0
            add_link(body, c, np.zeros(3), np.eye(3), body_rot @ crot)

    root_body = spec.worldbody.add_body(name=pre + links[root_name].name)
    add_link(root_body, root_name, np.zeros(3), np.eye(3), np.eye(3))
    for body, *parts in inertials.values():
        comb = _combine_inertials(parts)
        if comb is None:
            continue
        mass, com, inertia = comb
        body.explicitinertial = True
        body.mass = mass
        body.ipos = com
        body.fullinertia = [
            inertia[0, 0],
            inertia[1, 1],
            inertia[2, 2],
            inertia[0, 1],
            inertia[0, 2],
            inertia[1, 2],
        ]
    mjcf = spec.to_xml()
    # Metadata comes from the text (MjSpec writes ~6 significant digits), so that it
    # matches what an environment compiles from ``obj.mjcf`` exactly.
    m = mujoco.MjModel.from_xml_string(mjcf)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)

    tb = m.body(pre + target_link).id
    jid = int(m.body_jntadr[tb])
    axis = d.xaxis[jid].copy()
    anchor = d.xanchor[jid].copy()
    geoms = [g for g in range(m.ngeom) if int(m.geom_bodyid[g]) == tb]
    if not geoms:
        raise ValueError(f"target link {target_link!r} has no geometry")
    corners = []
    s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    for g in geoms:
        rot = d.geom_xmat[g].reshape(3, 3)
        c = d.geom_xpos[g] + rot @ m.geom_aabb[g, :3]
        corners.append(c + (s * m.geom_aabb[g, 3:]) @ rot.T)
    pts = np.concatenate(corners)
    lo, hi = pts.min(0), pts.max(0)
    centre, extent = (lo + hi) / 2, (hi - lo) / 2
    is_rev = int(m.jnt_type[jid]) == int(mujoco.mjtJoint.mjJNT_HINGE)
    pivot = anchor + np.dot(centre - anchor, axis) * axis if is_rev else centre.copy()
    jlo, jhi = (float(x) for x in m.jnt_range[jid])
    joint = JointSpec(JointType.REVOLUTE if is_rev else JointType.PRISMATIC, axis, pivot, jlo, jhi)

    handle_geom = ""
    hnames = [
        g for g in geoms if m.geom(g).name.endswith("/handle") or m.geom(g).name.endswith("handle")
    ]
    hnames = hnames or [g for g in geoms if "handle" in m.geom(g).name]
    if hnames:
        g = hnames[0]
        handle_geom = m.geom(g).name
        mh = meta.get("handle", {})
        handle = HandleSpec(
            kind=str(mh.get("kind", "bar")),
            pos=d.geom_xpos[g].copy(),
            quat=np.asarray(mh.get("quat", _mat_to_quat(d.geom_xmat[g].reshape(3, 3)))),
            size=np.asarray(mh.get("size", m.geom_aabb[g, 3:])),
        )
    else:
        # No named handle: the middle of the part's front face (+x), far from a hinge.
        front = np.array([hi[0], centre[1], centre[2]])
        if is_rev:
            off = front - pivot
            off -= np.dot(off, axis) * axis
            n = np.linalg.norm(off)
            if n > 1e-9:
                front = front + 0.4 * off / n * min(n, float(np.max(extent)))
                front = np.clip(front, lo, hi)
        handle = HandleSpec(
            "edge", front, np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.01, 0.01, 0.01])
        )
    if kind is None:
        kind = meta.get("kind") or ("door" if is_rev else "drawer")
    if kind not in ("door", "drawer"):
        raise ValueError(f"kind must be 'door' or 'drawer', got {kind!r}")
    return ArticulatedObject(
        name=name,
        kind=kind,  # type: ignore[arg-type]
        family=int(meta.get("family", -1)),
        joint=joint,
        handle=handle,
        target_body=pre + target_link,
        target_joint=m.joint(jid).name,
        part_center=centre,
        part_extent=extent,
        mjcf=mjcf,
        params={
            "source": str(path),
            "target_link": target_link,
            "axis_flipped": bool(flips.get(target_link, 1.0) < 0),
        },
        handle_geom=handle_geom,
        root_body=pre + links[root_name].name,
    )
