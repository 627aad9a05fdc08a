"""A small hand-written cabinet: one door or one drawer, for tests and smoke runs.

The procedural generator lives in ``hiddenkin.assets``; this module only gives the
simulation layer a self-contained object to build scenes with. The object frame follows
``hiddenkin.assets.spec``: root body at the floor, z up, the closed front facing +x.
"""

from __future__ import annotations

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.spec import ArticulatedObject, HandleSpec, JointSpec

__all__ = ["simple_cabinet"]


def _box(name: str, pos, size, rgba: str = "0.7 0.6 0.5 1") -> str:
    p = " ".join(f"{v:.4f}" for v in pos)
    s = " ".join(f"{v:.4f}" for v in size)
    return f'<geom name="{name}" type="box" pos="{p}" size="{s}" rgba="{rgba}"/>'


def simple_cabinet(
    kind: str = "door",
    *,
    name: str = "cab",
    width: float = 0.5,
    height: float = 0.6,
    depth: float = 0.4,
    bottom: float = 0.3,
    hinge_side: str = "left",
    handle: str = "bar",
    damping: float = 0.2,
) -> ArticulatedObject:
    """A cabinet carcass with one door (revolute) or drawer (prismatic) and a handle.

    Args:
        kind: ``"door"`` or ``"drawer"``.
        name: name prefix of every MuJoCo element.
        width, height, depth: outer size of the carcass (y, z, x) in metres.
        bottom: height of the carcass bottom above the floor.
        hinge_side: ``"left"`` (-y) or ``"right"`` (+y) hinge of a door; ``"top"`` or
            ``"bottom"`` for a flap door.
        handle: ``"bar"`` (vertical on doors, horizontal on drawers) or ``"knob"``.
        damping: joint damping of the target joint.

    Returns:
        The object with its MJCF and ground truth in the object frame.
    """
    if kind not in ("door", "drawer"):
        raise ValueError(f"kind must be 'door' or 'drawer', got {kind!r}")
    if handle not in ("bar", "knob"):
        raise ValueError(f"handle must be 'bar' or 'knob', got {handle!r}")
    t = 0.015  # wall thickness
    hx, hy, hz = depth / 2, width / 2, height / 2
    cz = bottom + hz
    walls = [
        _box(f"{name}_back", (-hx + t / 2, 0, cz), (t / 2, hy, hz)),
        _box(f"{name}_left", (0, -hy + t / 2, cz), (hx, t / 2, hz)),
        _box(f"{name}_right", (0, hy - t / 2, cz), (hx, t / 2, hz)),
        _box(f"{name}_top", (0, 0, cz + hz - t / 2), (hx, hy, t / 2)),
        _box(f"{name}_bottom", (0, 0, cz - hz + t / 2), (hx, hy, t / 2)),
        _box(f"{name}_base", (0, 0, bottom / 2), (hx, hy, bottom / 2), "0.4 0.35 0.3 1"),
    ]
    front_x = hx  # closed front plane; moving fronts overlay it (no contact with walls)
    pw, ph = hy - t - 0.003, hz - t - 0.003  # half extents of the moving front
    pt = 0.01  # half thickness of the moving front
    standoff, bar_r, bar_half = 0.045, 0.009, 0.07
    handle_rgba = "0.2 0.2 0.2 1"
    if kind == "door":
        if hinge_side in ("left", "right"):
            s = -1.0 if hinge_side == "left" else 1.0
            pivot = np.array([front_x, s * (pw + 0.002), cz])
            axis = np.array([0.0, 0.0, s])  # positive angle swings the front outward
            local_center = np.array([pt, -s * pw, 0.0])
            grip_local = np.array([2 * pt + standoff, -s * (2 * pw - 0.06), 0.0])
            bar_dir = np.array([0.0, 0.0, 1.0])
            bar_quat = np.array([1.0, 0, 0, 0])
        elif hinge_side in ("top", "bottom"):
            s = -1.0 if hinge_side == "bottom" else 1.0
            pivot = np.array([front_x, 0.0, cz + s * (ph + 0.002)])
            axis = np.array([0.0, -s, 0.0])
            local_center = np.array([pt, 0.0, -s * ph])
            grip_local = np.array([2 * pt + standoff, 0.0, -s * (2 * ph - 0.06)])
            bar_dir = np.array([0.0, 1.0, 0.0])
            bar_quat = np.array([np.cos(np.pi / 4), -np.sin(np.pi / 4), 0, 0])
        else:
            raise ValueError(f"unknown hinge_side {hinge_side!r}")
        body_pos = pivot
        jtype, upper = JointType.REVOLUTE, 1.9
        jxml = (
            f'<joint name="{name}_joint" type="hinge" axis="{axis[0]} {axis[1]} {axis[2]}" '
            f'range="0 {upper}" damping="{damping}" frictionloss="0.05" armature="0.01"/>'
        )
        panel = _box(f"{name}_panel", local_center, (pt, pw, ph), "0.8 0.7 0.55 1")
        part_extent = np.array([pt, pw, ph])
        part_center = pivot + local_center
    else:
        body_pos = np.array([front_x, 0.0, cz])
        axis = np.array([1.0, 0.0, 0.0])
        jtype, upper = JointType.PRISMATIC, depth - 2 * t - 0.02
        jxml = (
            f'<joint name="{name}_joint" type="slide" axis="1 0 0" range="0 {upper:.4f}" '
            f'damping="{damping * 5}" frictionloss="0.1" armature="0.01"/>'
        )
        inner_d = depth - 2 * t - 0.03
        bh = ph * 0.8
        panel = "\n".join(
            [
                _box(f"{name}_panel", (pt, 0, 0), (pt, pw, ph), "0.8 0.7 0.55 1"),
                _box(f"{name}_dback", (-inner_d, 0, 0), (0.006, pw - 0.01, bh)),
                _box(f"{name}_dleft", (-inner_d / 2, -pw + 0.01, 0), (inner_d / 2, 0.006, bh)),
                _box(f"{name}_dright", (-inner_d / 2, pw - 0.01, 0), (inner_d / 2, 0.006, bh)),
                _box(f"{name}_dbottom", (-inner_d / 2, 0, -bh), (inner_d / 2, pw - 0.01, 0.006)),
            ]
        )
        local_center = np.array([pt, 0.0, 0.0])
        grip_local = np.array([2 * pt + standoff, 0.0, ph * 0.4])
        bar_dir = np.array([0.0, 1.0, 0.0])
        bar_quat = np.array([np.cos(np.pi / 4), -np.sin(np.pi / 4), 0, 0])
        part_extent = np.array([pt, pw, ph])
        part_center = body_pos + local_center
        pivot = part_center.copy()

    g = grip_local
    if handle == "bar":
        d = bar_dir * bar_half
        hxml = "\n".join(
            [
                f'<geom name="{name}_handle" type="capsule" size="{bar_r}" '
                f'fromto="{g[0]} {g[1] - d[1]} {g[2] - d[2]} {g[0]} {g[1] + d[1]} {g[2] + d[2]}" '
                f'rgba="{handle_rgba}" friction="1.2 0.01 0.001"/>',
            ]
            + [
                _box(
                    f"{name}_post{i}",
                    (2 * pt + standoff / 2, g[1] + sgn * d[1] * 0.85, g[2] + sgn * d[2] * 0.85),
                    (standoff / 2, 0.006, 0.006),
                    handle_rgba,
                )
                for i, sgn in enumerate((-1.0, 1.0))
            ]
        )
        hsize = np.array([bar_r, bar_r, bar_half])
    else:
        hxml = "\n".join(
            [
                f'<geom name="{name}_handle" type="sphere" size="0.016" pos="{g[0]} {g[1]} {g[2]}" '
                f'rgba="{handle_rgba}" friction="1.2 0.01 0.001"/>',
                f'<geom name="{name}_stem" type="cylinder" size="0.006 {standoff / 2}" '
                f'pos="{2 * pt + standoff / 2} {g[1]} {g[2]}" quat="0.7071 0 0.7071 0" '
                f'rgba="{handle_rgba}"/>',
            ]
        )
        hsize = np.array([0.016, 0.016, 0.016])
    bp = " ".join(f"{v:.4f}" for v in body_pos)
    mjcf = f"""<mujoco model="{name}">
  <compiler angle="radian"/>
  <worldbody>
    <body name="{name}_root">
      {"".join(walls)}
      <body name="{name}_part" pos="{bp}">
        {jxml}
        {panel}
        {hxml}
      </body>
    </body>
  </worldbody>
</mujoco>"""
    return ArticulatedObject(
        name=name,
        kind=kind,  # type: ignore[arg-type]
        family=-1,
        joint=JointSpec(jtype, axis.astype(float), pivot.astype(float), 0.0, float(upper)),
        handle=HandleSpec(handle, (body_pos + grip_local).astype(float), bar_quat, hsize),
        target_body=f"{name}_part",
        target_joint=f"{name}_joint",
        part_center=part_center.astype(float),
        part_extent=part_extent,
        mjcf=mjcf,
        params=dict(kind=kind, hinge_side=hinge_side, handle=handle),
    )
