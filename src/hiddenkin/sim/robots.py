"""Robots that take the paper's action: a target end-effector pose and two finger targets.

Every robot shares one end-effector frame, the ``ee`` site between the finger pads:

* local **z is the approach axis**, pointing from the palm towards the fingertips (into
  the object while grasping);
* local **y is the finger-closing axis**: finger 0 sits on the +y side, finger 1 on the
  -y side, and each finger's opening is its distance in metres from the closed position
  (``0`` = closed, ``0.04`` = fully open, so the jaw gap is about the sum of the two);
* local x = y cross z (right-handed).

The ``ee`` site is 2 cm behind the fingertips, so a handle held at the ``ee`` origin sits
between the pads. An action is ``(pos (3,), quat wxyz (4,), fingers (2,))`` in the world
frame; :meth:`Robot.apply_action` turns it into actuator targets (``data.ctrl``).

* :class:`FloatingGripper`: a parallel-jaw hand on six actuated joints (x, y, z slides,
  then yaw, pitch, roll hinges, intrinsic z-y-x, roll about the approach axis) with
  position actuators and gravity compensation. The target pose maps to joint targets in
  closed form (Euler angles unwrapped next to the current ones).
* :class:`Franka`: the Franka Panda of gymnasium-robotics (``kitchen_franka`` assets) on
  a base that slides in x and y under position control, driven by damped-least-squares IK
  (``mj_jacSite`` on the ``ee`` site, base columns down-weighted, a null-space pull to a
  ready posture) to joint position targets.
* :class:`hiddenkin.sim.arm.Arm`: any serial arm from an MJCF file (``"ur6"``, the
  project's 6-DoF arm, or ``"PATH.xml"``) on the Franka's sliding base with the same IK;
  :func:`robot_spec` names one, :func:`check_robot` checks a name.

Robots are added to a scene's ``MjSpec`` with :meth:`add_to_spec` (every element named
``robot/...``) and bound to the compiled model by name afterwards.

Grasp physics: the gripper's pads are boxes with ``condim=4`` (torsional friction),
sliding friction 1.5 and stiff contacts, squeezing with up to 40 N per finger; the
Franka keeps its asset's finger capsules (``condim=6``, friction 1) with stiffer finger
actuators (``kp=6000``, 70 N limit). Limits worth knowing: the Franka's wrist (joint 6,
upper limit 2.11 rad in this asset) cannot hold the hand horizontal much below ~0.6 m
above its base; the expert tilts the approach down for low handles. Non-finite action
parts are replaced by the current state (``apply_action`` returns ``False``); finite
targets are clipped (workspace box, joint and finger ranges) and actuator forces are
bounded, so no action can blow the simulation up.

This module holds the two robots whose MJCF it writes, each with its config dataclass and
its binding to the compiled model, and the dispatch by name (:func:`add_robot`,
:func:`make_robot`, :func:`num_joints`); what every robot shares (the action, the ee
frame, :class:`Robot`) is :mod:`hiddenkin.sim.robot_base`, the arms :mod:`hiddenkin.sim.arm`.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import mujoco
import numpy as np

from hiddenkin.sim.arm import (
    BUILTIN_ARMS,
    Arm,
    ArmConfig,
    ChainIK,
    arm_plan,
    is_arm,
    robot_spec,
)
from hiddenkin.sim.joint_tables import FRANKA_JOINTS, GRIPPER_JOINTS
from hiddenkin.sim.kinematics import site_chain, zyx_targets
from hiddenkin.sim.robot_base import (
    FINGER_MAX,
    FIXED_ROBOTS,
    PREFIX,
    Robot,
    site_quat,
)

__all__ = [
    "Robot",
    "FloatingGripper",
    "GripperConfig",
    "Franka",
    "FrankaConfig",
    "Arm",
    "ArmConfig",
    "make_robot",
    "add_robot",
    "check_robot",
    "robot_spec",
    "ROBOTS",
    "joint_names",
    "num_joints",
    "PREFIX",
    "FINGER_MAX",
    "HAND_R0",
    "site_quat",
]

# ---------------------------------------------------------------------------------------
# Floating gripper
# ---------------------------------------------------------------------------------------


@dataclass(frozen=True)
class GripperConfig:
    """Floating parallel-jaw gripper."""

    home_pos: tuple[float, float, float] = (0.0, 0.0, 0.6)
    """Position of the ``ee`` site in the ready configuration (world, m); at zero joint
    angles the approach axis is world +x and the closing axis world +y."""
    kp_lin: float = 3000.0
    """Stiffness of the x/y/z position actuators (N/m)."""
    kp_ang: float = 150.0
    """Stiffness of the yaw/pitch/roll position actuators (N m/rad)."""
    force_lin: float = 150.0
    """Force limit of each slide actuator (N)."""
    torque_ang: float = 20.0
    """Torque limit of each hinge actuator (N m)."""
    kp_finger: float = 2000.0
    """Finger actuator stiffness (N/m)."""
    force_finger: float = 40.0
    """Finger force limit (N): the grip force."""
    finger_friction: float = 1.5
    """Sliding friction of the finger pads (condim 4 adds torsional friction)."""
    workspace: tuple[float, float, float, float, float, float] = (-3, 3, -3, 3, 0.02, 2.5)
    """Target position box ``(xmin, xmax, ymin, ymax, zmin, zmax)``; targets are clipped."""
    home_jitter: float = 0.0
    """Std of the random offset of the home position at reset (m, per axis; needs rng)."""

    def __post_init__(self) -> None:
        for f in ("kp_lin", "kp_ang", "force_lin", "torque_ang", "kp_finger", "force_finger"):
            if not getattr(self, f) > 0:
                raise ValueError(f"GripperConfig.{f} must be > 0")
        if not self.finger_friction > 0:
            raise ValueError("GripperConfig.finger_friction must be > 0")
        if not self.home_jitter >= 0:
            raise ValueError("GripperConfig.home_jitter must be >= 0")
        w = self.workspace
        if not (w[0] < w[1] and w[2] < w[3] and w[4] < w[5]):
            raise ValueError("GripperConfig.workspace must be (min < max) per axis")


# hand frame relative to the carriage after yaw/pitch/roll: hand z = carriage x (approach),
# hand y = carriage y (closing), hand x = -carriage z.  R0 = Ry(+90 deg).
HAND_R0 = np.array([[0.0, 0.0, 1.0], [0.0, 1.0, 0.0], [-1.0, 0.0, 0.0]])
"""The gripper hand's fixed rotation in its roll frame (approach axis along the roll's x)."""
_R0_QUAT = np.array([np.cos(np.pi / 4), 0.0, np.sin(np.pi / 4), 0.0])


def _gripper_xml(cfg: GripperConfig) -> str:
    kvl = 2 * np.sqrt(cfg.kp_lin * 2.0)
    kva = 2 * np.sqrt(cfg.kp_ang * 0.02)
    kvf = 2 * np.sqrt(cfg.kp_finger * 0.1)
    fr = cfg.finger_friction
    return f"""<mujoco model="gripper">
  <default>
    <default class="g">
      <geom rgba="0.25 0.25 0.3 1" group="0" condim="3" friction="0.8 0.01 0.001"/>
      <default class="pad">
        <geom condim="4" friction="{fr} 0.02 0.002" rgba="0.15 0.15 0.15 1"
              solref="0.005 1" solimp="0.95 0.99 0.001"/>
      </default>
    </default>
  </default>
  <worldbody>
    <body name="mount">
      <body name="carriage" gravcomp="1" childclass="g">
        <joint name="x" type="slide" axis="1 0 0" armature="0.5" damping="5"/>
        <joint name="y" type="slide" axis="0 1 0" armature="0.5" damping="5"/>
        <joint name="z" type="slide" axis="0 0 1" armature="0.5" damping="5"/>
        <joint name="yaw" type="hinge" axis="0 0 1" armature="0.02" damping="0.5"/>
        <joint name="pitch" type="hinge" axis="0 1 0" armature="0.02" damping="0.5"/>
        <joint name="roll" type="hinge" axis="1 0 0" armature="0.02" damping="0.5"/>
        <inertial pos="0 0 0" mass="1.0" diaginertia="0.002 0.002 0.002"/>
        <body name="hand" quat="{_R0_QUAT[0]} {_R0_QUAT[1]} {_R0_QUAT[2]} {_R0_QUAT[3]}"
              gravcomp="1">
          <site name="ee" pos="0 0 0" size="0.005" rgba="1 0 0 0.5" group="4"/>
          <geom name="palm" type="box" pos="0 0 -0.055" size="0.025 0.055 0.012" mass="0.5"/>
          <geom name="wrist" type="cylinder" pos="0 0 -0.09" size="0.02 0.025" mass="0.2"/>
          <body name="finger0" pos="0 0 0" gravcomp="1">
            <joint name="finger0" type="slide" axis="0 1 0" range="0 {FINGER_MAX}"
                   armature="0.05" damping="2"/>
            <geom name="finger0_link" type="box" pos="0 0.012 -0.03" size="0.01 0.004 0.015"
                  mass="0.03"/>
            <geom name="finger0_pad" class="pad" type="box" pos="0 0.006 -0.004"
                  size="0.011 0.004 0.024" mass="0.02"/>
          </body>
          <body name="finger1" pos="0 0 0" gravcomp="1">
            <joint name="finger1" type="slide" axis="0 -1 0" range="0 {FINGER_MAX}"
                   armature="0.05" damping="2"/>
            <geom name="finger1_link" type="box" pos="0 -0.012 -0.03" size="0.01 0.004 0.015"
                  mass="0.03"/>
            <geom name="finger1_pad" class="pad" type="box" pos="0 -0.006 -0.004"
                  size="0.011 0.004 0.024" mass="0.02"/>
          </body>
        </body>
      </body>
    </body>
  </worldbody>
  <contact>
    <exclude body1="finger0" body2="finger1"/>
  </contact>
  <actuator>
    <position name="x" joint="x" kp="{cfg.kp_lin}" kv="{kvl:.3f}"
              forcerange="{-cfg.force_lin} {cfg.force_lin}"/>
    <position name="y" joint="y" kp="{cfg.kp_lin}" kv="{kvl:.3f}"
              forcerange="{-cfg.force_lin} {cfg.force_lin}"/>
    <position name="z" joint="z" kp="{cfg.kp_lin}" kv="{kvl:.3f}"
              forcerange="{-cfg.force_lin} {cfg.force_lin}"/>
    <position name="yaw" joint="yaw" kp="{cfg.kp_ang}" kv="{kva:.3f}"
              forcerange="{-cfg.torque_ang} {cfg.torque_ang}"/>
    <position name="pitch" joint="pitch" kp="{cfg.kp_ang}" kv="{kva:.3f}"
              forcerange="{-cfg.torque_ang} {cfg.torque_ang}"/>
    <position name="roll" joint="roll" kp="{cfg.kp_ang}" kv="{kva:.3f}"
              forcerange="{-cfg.torque_ang} {cfg.torque_ang}"/>
    <position name="finger0" joint="finger0" kp="{cfg.kp_finger}" kv="{kvf:.3f}"
              ctrlrange="0 {FINGER_MAX}" forcerange="{-cfg.force_finger} {cfg.force_finger}"/>
    <position name="finger1" joint="finger1" kp="{cfg.kp_finger}" kv="{kvf:.3f}"
              ctrlrange="0 {FINGER_MAX}" forcerange="{-cfg.force_finger} {cfg.force_finger}"/>
  </actuator>
</mujoco>"""


class FloatingGripper(Robot):
    """Floating parallel-jaw gripper on six actuated joints (see module docstring).

    Joints (proprio order): ``x, y, z`` slides (m, world axes; the mount is the world
    origin, so they are the ``ee`` position), ``yaw, pitch, roll`` hinges (rad, intrinsic
    z-y-x; all zero = approach along world +x, closing axis world +y), ``finger0,
    finger1`` slides (m). ``base_pos`` in the proprio is the carriage position.
    """

    name = "gripper"
    JOINTS = list(GRIPPER_JOINTS)

    def __init__(self, model: mujoco.MjModel, config: GripperConfig | None = None):
        super().__init__(model, self.JOINTS, "carriage")
        self.config = config or GripperConfig()
        self.act_ids = np.array([self._act(j) for j in self.JOINTS])
        w = self.config.workspace
        self._ws_lo = np.array([w[0], w[2], w[4]], dtype=np.float64)
        self._ws_hi = np.array([w[1], w[3], w[5]], dtype=np.float64)

    @staticmethod
    def add_to_spec(spec: mujoco.MjSpec, config: GripperConfig | None = None) -> None:
        """Attach the gripper (mount at the world origin) to ``spec``, names ``robot/*``."""
        child = mujoco.MjSpec.from_string(_gripper_xml(config or GripperConfig()))
        frame = spec.worldbody.add_frame()
        spec.attach(child, prefix=PREFIX, frame=frame)

    def joint_targets(self, data: mujoco.MjData, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """``(6,)`` slide and hinge targets reaching ``(pos, quat)`` in closed form (one
        compiled call; :func:`hiddenkin.sim.reference.gripper_joint_targets` is the same in
        NumPy)."""
        out = np.empty(6)
        zyx_targets(
            np.asarray(pos, np.float64),
            np.asarray(quat, np.float64),
            self._ws_lo,
            self._ws_hi,
            HAND_R0,
            data.qpos[self.qpos_adr[3:6]],
            out,
        )
        return out

    def set_targets(self, data, pos, quat, fingers) -> None:
        data.ctrl[self.act_ids[:6]] = self.joint_targets(data, pos, quat)
        data.ctrl[self.act_ids[6:]] = fingers

    def reset(self, data, rng=None) -> None:
        q = np.zeros(8)
        q[:3] = self.config.home_pos
        if rng is not None and self.config.home_jitter > 0:
            q[:3] += rng.normal(0.0, self.config.home_jitter, 3)
        q[6:] = FINGER_MAX
        data.qpos[self.qpos_adr] = q
        data.qvel[self.dof_adr] = 0.0
        data.ctrl[self.act_ids] = q


# ---------------------------------------------------------------------------------------
# Franka Panda on a sliding base
# ---------------------------------------------------------------------------------------

# ready posture: hand horizontal, approach along +x, closing axis along +y
_READY = np.array([0.0, 0.1, 0.0, -1.75, 0.0, 1.85, 0.0])


@dataclass(frozen=True)
class FrankaConfig:
    """Franka Panda on an x/y sliding base, driven by damped-least-squares IK."""

    mount_height: float = 0.05
    """Height of the arm's base (link0) above the floor, on a pedestal (m)."""
    base_home: tuple[float, float] = (-0.75, 0.0)
    """Home position of the sliding base in the world (m)."""
    ready_q: tuple[float, ...] = tuple(_READY)
    """Ready arm posture (7 joint angles, rad), also the null-space rest posture."""
    base_range: float = 1.5
    """The base slides within ``home +- base_range`` on each axis (m)."""
    home_jitter: float = 0.0
    """Std of the random x/y offset of the base at reset (m; needs an rng)."""
    damping: float = 0.05
    """DLS damping lambda (in the units of the stacked m / rad error)."""
    base_weight: float = 0.3
    """Relative weight of the base columns in the weighted DLS (arm columns weigh 1)."""
    max_pos_step: float = 0.06
    """Clip of the position error fed to IK per control step (m)."""
    max_rot_step: float = 0.35
    """Clip of the rotation error fed to IK per control step (rad)."""
    nullspace_gain: float = 0.05
    """Gain of the null-space pull towards ``ready_q`` per control step."""
    ik_iters: int = 2
    """DLS iterations per control step (on a kinematics-only scratch copy)."""
    kp_finger: float = 6000.0
    """Finger actuator stiffness (N/m); the grip force is ``kp`` times the squeeze."""
    arm_damping: tuple[float, float] = (15.0, 2.0)
    """Joint damping of joints 1-4 and 5-7 (the asset has 100 / 10: sluggish at 50 Hz)."""

    def __post_init__(self) -> None:
        if len(self.ready_q) != 7:
            raise ValueError("FrankaConfig.ready_q must have 7 joint angles")
        if not (self.damping > 0 and self.base_weight >= 0 and self.ik_iters >= 1):
            raise ValueError("FrankaConfig: damping > 0, base_weight >= 0, ik_iters >= 1")
        if not (self.max_pos_step > 0 and self.max_rot_step > 0 and self.base_range > 0):
            raise ValueError("FrankaConfig: step clips and base_range must be > 0")
        if not self.home_jitter >= 0:
            raise ValueError("FrankaConfig.home_jitter must be >= 0")
        if not (self.kp_finger > 0 and min(self.arm_damping) > 0 and self.mount_height >= 0):
            raise ValueError("FrankaConfig: kp_finger, arm_damping > 0; mount_height >= 0")


def _drop_import_notice() -> None:
    """gymnasium-robotics prints a notice about its AdroitHand environments' rewards to
    stderr at import (through ``farama_notifications``); only its Franka meshes are used
    here, so the notice is dropped before the import."""
    try:
        from farama_notifications import notifications
    except ImportError:  # pragma: no cover - installed with gymnasium-robotics
        return
    notifications.pop("gymnasium_robotics", None)


def franka_asset_dir() -> str:
    """Directory of gymnasium-robotics' Franka assets (chain.xml, meshes, ...)."""
    try:
        _drop_import_notice()
        import gymnasium_robotics
    except ImportError as e:  # pragma: no cover - dependency of the sim extra
        raise ImportError(
            "the Franka robot needs gymnasium-robotics (pip install 'hiddenkin[sim]')"
        ) from e
    d = os.path.join(
        os.path.dirname(gymnasium_robotics.__file__),
        "envs",
        "assets",
        "kitchen_franka",
        "franka_assets",
    )
    if not os.path.isfile(os.path.join(d, "chain.xml")):
        raise FileNotFoundError(f"Franka assets not found in {d}")
    return d


def _inner(path: str) -> str:
    txt = open(path).read()
    txt = re.sub(r"<!--.*?-->", "", txt, flags=re.S)
    txt = re.sub(r"</?mujocoinclude>", "", txt)
    return txt


_PROXY_CACHE: dict[str, list] = {}


def _ray_proxies(xml: str) -> list[tuple[str, list, list, list]]:
    """Bounding boxes ``(body, pos, quat, half size)`` of the collision meshes."""
    if xml in _PROXY_CACHE:
        return _PROXY_CACHE[xml]
    m = mujoco.MjSpec.from_string(xml).compile()
    out = []
    for g in range(m.ngeom):
        if m.geom_type[g] != mujoco.mjtGeom.mjGEOM_MESH or m.geom_group[g] != 3:
            continue
        c, h = m.geom_aabb[g, :3], m.geom_aabb[g, 3:]
        r = np.zeros(9)
        mujoco.mju_quat2Mat(r, m.geom_quat[g])
        pos = m.geom_pos[g] + r.reshape(3, 3) @ c
        out.append(
            (
                m.body(m.geom_bodyid[g]).name,
                pos.tolist(),
                m.geom_quat[g].tolist(),
                np.maximum(h * 0.92, 1e-3).tolist(),
            )
        )
    _PROXY_CACHE[xml] = out
    return out


def _franka_xml(cfg: FrankaConfig) -> str:
    d = franka_asset_dir()
    assets = _inner(os.path.join(d, "assets.xml"))
    assets = re.sub(r"<(compiler|option|size)[^>]*/>", "", assets)
    assets = assets.replace('<joint damping="100"/>', f'<joint damping="{cfg.arm_damping[0]}"/>')
    assets = assets.replace('<joint damping="10"/>', f'<joint damping="{cfg.arm_damping[1]}"/>')
    chain = _inner(os.path.join(d, "chain.xml"))
    ee = '<site name="ee" pos="0 0 0.2404" size="0.005" euler="0 0 -0.785398" group="4"/>'
    chain = chain.replace("<site name='end_effector'", ee + "\n<site name='end_effector'")
    act = _inner(os.path.join(d, "actuator.xml"))
    act = act.replace('kp="500"', f'kp="{cfg.kp_finger}"')
    h = cfg.mount_height
    bx, by = cfg.base_home
    r = cfg.base_range
    return f"""<mujoco model="franka">
  <compiler angle="radian" meshdir="{os.path.join(d, "meshes")}" autolimits="true"/>
  {assets}
  <worldbody>
    <body name="base" pos="0 0 0">
      <joint name="base_x" type="slide" axis="1 0 0" range="{bx - r} {bx + r}" damping="50"/>
      <joint name="base_y" type="slide" axis="0 1 0" range="{by - r} {by + r}" damping="50"/>
      <inertial pos="0 0 {h / 2}" mass="20" diaginertia="1 1 1"/>
      <geom name="pedestal" type="box" pos="0 0 {max(h, 0.01) / 2}"
            size="0.12 0.12 {max(h, 0.01) / 2}" rgba="0.3 0.3 0.32 1" contype="0"
            conaffinity="0"/>
      <body name="mount" pos="0 0 {h + 0.01}">
        {chain}
      </body>
    </body>
  </worldbody>
  {act}
  <actuator>
    <position name="base_x" joint="base_x" kp="20000" kv="2000" forcerange="-1500 1500"
              ctrlrange="{bx - r} {bx + r}"/>
    <position name="base_y" joint="base_y" kp="20000" kv="2000" forcerange="-1500 1500"
              ctrlrange="{by - r} {by + r}"/>
  </actuator>
</mujoco>"""


class Franka(ChainIK, Robot):
    """Franka Panda on an x/y sliding base with DLS IK (see module docstring).

    Joints (proprio order): ``base_x, base_y`` (m, world offsets of the base; the base
    body sits at ``(base_x, base_y, 0)``), ``panda0_joint1..7`` (rad),
    ``panda0_finger_joint1`` (finger 0, +y side) and ``panda0_finger_joint2`` (finger 1).
    """

    name = "franka"
    JOINTS = list(FRANKA_JOINTS)

    def __init__(self, model: mujoco.MjModel, config: FrankaConfig | None = None):
        self.config = config or FrankaConfig()
        super().__init__(model, self.JOINTS, "base")
        self.arm_act = np.array(
            [self._act(n) for n in ["base_x", "base_y"] + [f"panda0_joint{i}" for i in range(1, 8)]]
        )
        self.finger_act = np.array(
            [self._act("r_gripper_finger_joint"), self._act("l_gripper_finger_joint")]
        )
        self.ik_qpos = self.qpos_adr[:9]
        self.ik_dof = self.dof_adr[:9]
        self.lo = model.jnt_range[self.joint_ids[:9], 0].copy()
        self.hi = model.jnt_range[self.joint_ids[:9], 1].copy()
        self.rest = np.concatenate([self.config.base_home, self.config.ready_q])
        w = np.ones(9)
        w[:2] = self.config.base_weight
        self.w = w
        self.chain = site_chain(model, self.ee_site_id)
        self._ik_index = self.chain.index_of(self.ik_qpos)
        c = self.config
        self._ik_params = np.array(
            [c.damping, c.max_pos_step, c.max_rot_step, c.nullspace_gain, c.ik_iters, 2],
            dtype=np.float64,
        )

    @staticmethod
    def add_to_spec(spec: mujoco.MjSpec, config: FrankaConfig | None = None) -> None:
        """Attach the Franka (base at the world origin) to ``spec``, names ``robot/*``.

        The visual meshes move to geom group 2 and every collision mesh gets a box proxy
        (its bounding box) in group 1: depth cameras ray-cast groups 0-1, and a ray test
        against a detailed mesh costs ~10x a primitive (a 3-camera cloud would take
        ~30 ms instead of ~3 ms).
        """
        cfg = config or FrankaConfig()
        xml = _franka_xml(cfg)
        child = mujoco.MjSpec.from_string(xml)
        for b in child.bodies:
            b.gravcomp = 1.0  # the real arm compensates gravity in its controller
        for body_name, pos, quat, size in _ray_proxies(xml):
            child.body(body_name).add_geom(
                type=mujoco.mjtGeom.mjGEOM_BOX,
                pos=pos,
                quat=quat,
                size=size,
                group=1,
                contype=0,
                conaffinity=0,
                density=0.0,
                rgba=[0.9, 0.9, 0.88, 1.0],
            )
        for g in child.geoms:
            if g.group == 0 and g.type == mujoco.mjtGeom.mjGEOM_MESH:
                g.group = 2
        frame = spec.worldbody.add_frame()
        spec.attach(child, prefix=PREFIX, frame=frame)

    def set_targets(self, data, pos, quat, fingers) -> None:
        data.ctrl[self.arm_act] = self.ik(data, pos, quat)
        data.ctrl[self.finger_act] = fingers

    def reset(self, data, rng=None) -> None:
        rest = self.rest.copy()
        if rng is not None and self.config.home_jitter > 0:
            rest[:2] += rng.normal(0.0, self.config.home_jitter, 2)
            rest[:2] = np.clip(rest[:2], self.lo[:2], self.hi[:2])
        q = np.concatenate([rest, [FINGER_MAX, FINGER_MAX]])
        data.qpos[self.qpos_adr] = q
        data.qvel[self.dof_adr] = 0.0
        data.ctrl[self.arm_act] = rest
        data.ctrl[self.finger_act] = FINGER_MAX


_ROBOTS: dict[str, type[FloatingGripper] | type[Franka]] = {
    "gripper": FloatingGripper,
    "franka": Franka,
}
assert tuple(_ROBOTS) == FIXED_ROBOTS

ROBOTS = (*FIXED_ROBOTS, *BUILTIN_ARMS)
"""The robots by name: the gripper, the Franka and the builtin arms (``"ur6"``); an arm's
MJCF file is named by its path (:func:`robot_spec`, :mod:`hiddenkin.sim.arm`)."""


def _robot_class(kind: str) -> type[FloatingGripper] | type[Franka]:
    cls = _ROBOTS.get(kind)
    if cls is None:
        raise ValueError(f"robot must be 'gripper' or 'franka', got {kind!r}")
    return cls


def check_robot(kind: str) -> str:
    """``kind`` if it names a robot: ``"gripper"``, ``"franka"``, a builtin arm, or an arm's
    MJCF file whose chain, ``ee`` site and gripper check out (one-line ``ValueError``
    naming the problem otherwise)."""
    if not isinstance(kind, str) or not (kind in _ROBOTS or is_arm(kind)):
        names = ", ".join(ROBOTS)
        raise ValueError(f"robot must be one of {names} or an MJCF file (.xml), got {kind!r}")
    if is_arm(kind):
        arm_plan(kind)
    return kind


def joint_names(kind: str) -> tuple[str, ...]:
    """The joints of robot ``kind`` in proprio order (without building a scene; an arm's
    file is read and compiled alone)."""
    if is_arm(kind):
        plan = arm_plan(kind)
        return ("base_x", "base_y", *plan.arm_joints, *plan.finger_joints)
    return tuple(_robot_class(kind).JOINTS)


def num_joints(kind: str) -> int:
    """``J``, the joint count of robot ``kind`` (gripper 8, Franka 11, ``ur6`` 10): its
    proprio is ``2 J + 10`` values (:meth:`Robot.proprio`)."""
    return len(joint_names(kind))


def add_robot(spec: mujoco.MjSpec, kind: str, config=None) -> None:
    """Attach robot ``kind`` (``"gripper"``, ``"franka"`` or an arm) to ``spec``."""
    if is_arm(kind):
        Arm.add_to_spec(spec, kind, config)
    else:
        _robot_class(kind).add_to_spec(spec, config)


def make_robot(model: mujoco.MjModel, kind: str, config=None) -> Robot:
    """Bind robot ``kind`` to a compiled model that contains it."""
    if is_arm(kind):
        return Arm(model, kind, config)
    return _robot_class(kind)(model, config)
