"""Shared checks for asset tests (compile, simulate, compare geoms)."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.spec import ArticulatedObject


def compile_obj(obj: ArticulatedObject) -> tuple[mujoco.MjModel, mujoco.MjData]:
    m = mujoco.MjModel.from_xml_string(obj.mjcf)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    return m, d


def settle_drift(obj: ArticulatedObject, seconds: float = 2.0) -> float:
    """Target joint displacement after ``seconds`` under gravity, no contact, no actuation."""
    m, d = compile_obj(obj)
    adr = m.jnt_qposadr[m.joint(obj.target_joint).id]
    q0 = float(d.qpos[adr])
    for _ in range(int(round(seconds / m.opt.timestep))):
        mujoco.mj_step(m, d)
    assert np.isfinite(d.qpos).all()
    return abs(float(d.qpos[adr]) - q0)


def drift_ok(obj: ArticulatedObject, drift: float) -> bool:
    if obj.joint.type == JointType.REVOLUTE:
        return drift < math.radians(0.5)
    return drift < 1e-3


def geom_table(m: mujoco.MjModel, d: mujoco.MjData, prefix: str) -> dict[str, tuple]:
    """Geom name (without the object prefix) -> (type, size, world pos, world mat, rgba)."""
    out = {}
    for i in range(m.ngeom):
        name = m.geom(i).name
        assert name.startswith(prefix)
        out[name[len(prefix) :]] = (
            int(m.geom_type[i]),
            m.geom_size[i].copy(),
            d.geom_xpos[i].copy(),
            d.geom_xmat[i].copy(),
            m.geom_rgba[i].copy(),
        )
    return out


def opening_force(obj: ArticulatedObject) -> float:
    """Static force (N) at the handle that starts the target part moving, anywhere in range.

    Dry friction plus the worst net gravity load (after counterbalancing) over the range,
    divided by the handle's lever arm for a revolute joint.
    """
    m, d = compile_obj(obj)
    j = m.joint(obj.target_joint).id
    dof, adr = int(m.jnt_dofadr[j]), int(m.jnt_qposadr[j])
    worst = 0.0
    for q in np.linspace(obj.joint.lower, obj.joint.upper, 9):
        d.qpos[:] = 0.0
        d.qpos[adr] = q
        mujoco.mj_forward(m, d)
        worst = max(worst, float(d.qfrc_bias[dof] - d.qfrc_gravcomp[dof]))
    load = float(m.dof_frictionloss[dof]) + worst
    if obj.joint.type == JointType.REVOLUTE:
        r = obj.handle.pos - obj.joint.pivot
        lever = float(np.linalg.norm(r - np.dot(r, obj.joint.axis) * obj.joint.axis))
        assert lever > 0.05, f"{obj.name}: handle {lever:.3f} m from the hinge"
        return load / lever
    return load
