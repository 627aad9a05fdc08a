"""Any serial arm from an MJCF file as the robot, driven by the Franka's damped-least-squares IK.

A robot is named by a string wherever ``"franka"`` or ``"gripper"`` is accepted (the
scene, the environments, the training configuration, the commands' ``--robot``):

* a builtin arm's name, :data:`BUILTIN_ARMS` (``"ur6"``: :mod:`hiddenkin.sim.ur6`);
* an MJCF file, ``"PATH.xml"``, with optional settings after a ``?``:
  ``"PATH.xml?ee_site=tool&gripper=left,right"`` (:func:`robot_spec` writes it from the
  commands' ``--robot PATH.xml --ee-site tool --gripper-actuators left,right``).

What the file must hold, and what the defaults assume:

* a site, ``ee_site`` (default ``ee``), in the robots' shared frame
  (:mod:`hiddenkin.sim.robots`: z the approach axis, y the closing axis with finger 0 on
  its +y side, the origin between the pads about 2 cm behind the fingertips);
* a serial chain from the world to that site of hinge and slide joints only (no free or
  ball joint, no equality constraint on it: no closed loop);
* one or two gripper actuators, each driving one finger joint (not a tendon): named by
  ``gripper``, or, when not named, every actuator that drives no joint of the chain. A
  finger opening ``o`` in ``[0, 0.04]`` m maps linearly onto the actuator's control range
  (its low end closed), and the finger joint's range back onto ``[0, 0.04]``; with one
  actuator both fingers follow the mean opening;
* position servos on the arm joints: an actuator on an arm joint must be a position
  actuator (``ctrl`` is the joint's target), and a joint without one gets one here
  (:attr:`ArmConfig.kp`);
* the ready posture: :attr:`ArmConfig.ready_q`, else the file's keyframe ``home``, else
  its reference configuration ``qpos0``; it is also the IK's null-space rest posture;
* the pedestal's height: :attr:`ArmConfig.mount_height`, else the file's
  ``<custom><numeric name="mount_height" data="H"/></custom>``, else 0.05 m.

A file that breaks one of these is refused with one line naming the problem.

The arm stands on a sliding x/y base like the Franka's (:attr:`ArmConfig.sliding_base`:
the same home, range and IK weight; a pedestal of :attr:`ArmConfig.mount_height`), every
body compensates gravity (as a real arm's controller does), and :meth:`Arm.ik` is
:func:`hiddenkin.sim.kinematics.dls_ik`, the Franka's compiled IK, on the chain from the
base to the ``ee`` site with the joints' limits. Every element of the file is named
``robot/...`` in the scene; the base's own are ``robot/mobile_base``, ``robot/base_x``,
``robot/base_y``.
"""

from __future__ import annotations

import functools
import os
from dataclasses import dataclass, field

import mujoco
import numpy as np

from hiddenkin.sim.kinematics import dls_ik, site_chain
from hiddenkin.sim.robot_base import FINGER_MAX, FIXED_ROBOTS, PREFIX, Robot
from hiddenkin.sim.ur6 import UR6_GRIPPER, ur6_xml

__all__ = [
    "BUILTIN_ARMS",
    "MOUNT_HEIGHT",
    "ArmSource",
    "ArmConfig",
    "ArmPlan",
    "Arm",
    "robot_spec",
    "parse_arm",
    "is_arm",
    "arm_plan",
]


@dataclass(frozen=True)
class _Builtin:
    xml: object  # () -> str
    ee_site: str
    gripper: tuple[str, ...]


BUILTIN_ARMS: dict[str, _Builtin] = {
    "ur6": _Builtin(ur6_xml, "ee", UR6_GRIPPER),
}
"""The arms written by the project, by name: their MJCF, ``ee`` site and gripper actuators."""

MOUNT_HEIGHT = "mount_height"
"""The name of an arm file's ``<numeric>`` giving its pedestal height (m; 0.05 without)."""

_BASE_BODY, _BASE_JOINTS = "mobile_base", ("base_x", "base_y")


@dataclass(frozen=True)
class ArmSource:
    """Where an arm comes from: a builtin name or an MJCF file, its ``ee`` site and gripper.

    Attributes:
        name: the builtin's name, or ``None`` for a file.
        path: the MJCF file (absolute), or ``None`` for a builtin.
        ee_site: the site the IK moves.
        gripper: the gripper's actuators (one or two); empty: those that drive no arm joint.
    """

    name: str | None = None
    path: str | None = None
    ee_site: str = "ee"
    gripper: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        if (self.name is None) == (self.path is None):
            raise ValueError("ArmSource needs a builtin name or a path, not both")
        if self.name is not None and self.name not in BUILTIN_ARMS:
            raise ValueError(f"unknown arm {self.name!r}; builtin: {', '.join(BUILTIN_ARMS)}")
        if not self.ee_site:
            raise ValueError("ArmSource.ee_site must not be empty")
        if len(self.gripper) > 2 or any(not g for g in self.gripper):
            raise ValueError(f"name one or two gripper actuators, got {','.join(self.gripper)!r}")

    @property
    def spec(self) -> str:
        """The robot string of this source (:func:`robot_spec`)."""
        if self.name is not None:
            b = BUILTIN_ARMS[self.name]
            if self.ee_site == b.ee_site and self.gripper in ((), b.gripper):
                return self.name
            return _format(self.name, self.ee_site, self.gripper)
        return _format(str(self.path), self.ee_site, self.gripper)

    @property
    def label(self) -> str:
        """A short name, the robot's :attr:`Robot.name`: the builtin's, or ``arm:`` and the
        file's stem (never ``franka`` or ``gripper``, which the experts read as those)."""
        if self.name is not None:
            return self.name
        return "arm:" + os.path.splitext(os.path.basename(self.path or ""))[0]

    def load(self) -> mujoco.MjSpec:
        """A fresh ``MjSpec`` of the arm's MJCF (one line naming the file if it fails)."""
        if self.name is not None:
            return mujoco.MjSpec.from_string(BUILTIN_ARMS[self.name].xml())
        assert self.path is not None
        if not os.path.isfile(self.path):
            raise ValueError(f"robot file {self.path} does not exist")
        try:
            return mujoco.MjSpec.from_file(self.path)
        except Exception as e:  # mujoco raises ValueError with the parser's message
            raise ValueError(f"robot file {self.path}: invalid MJCF: {_one_line(e)}") from e


def _one_line(e: Exception) -> str:
    return " ".join(str(e).split())


def robot_spec(
    robot: str, ee_site: str | None = None, gripper_actuators: str | tuple[str, ...] | None = None
) -> str:
    """The robot string of ``--robot ROBOT --ee-site NAME --gripper-actuators A,B``.

    ``robot`` is a robot's name (``franka``, ``gripper``, a builtin arm) or an MJCF file's
    path (made absolute here, so the string names the same file from any directory).
    The two settings apply to arms only; given for the Franka or the gripper they are an
    error. A builtin arm with its own site and gripper stays its name (``"ur6"``).
    """
    if isinstance(gripper_actuators, str):
        gripper_actuators = tuple(g.strip() for g in gripper_actuators.split(",") if g.strip())
    grip = tuple(gripper_actuators or ())
    if robot in FIXED_ROBOTS:
        if ee_site or grip:
            raise ValueError(f"--ee-site and --gripper-actuators are for arms, not the {robot}")
        return robot
    base, _, query = robot.partition("?")
    if query:  # already a robot string: its settings, then the given ones over them
        src = parse_arm(robot)
        ee_site = ee_site or src.ee_site
        grip = grip or src.gripper
    if base in BUILTIN_ARMS:
        return ArmSource(name=base, ee_site=ee_site or "ee", gripper=grip).spec
    if not base.lower().endswith(".xml"):
        names = ", ".join((*FIXED_ROBOTS, *BUILTIN_ARMS))
        raise ValueError(f"--robot must be one of {names} or an MJCF file (.xml), got {robot!r}")
    return ArmSource(
        path=os.path.abspath(os.path.expanduser(base)), ee_site=ee_site or "ee", gripper=grip
    ).spec


def _format(base: str, ee_site: str, grip: tuple[str, ...]) -> str:
    """``base`` with its settings after ``?`` (the defaults left out)."""
    for name in (ee_site, *grip):
        if any(ch in name for ch in "?&=,"):
            raise ValueError(f"a site or actuator name with ?, &, = or , cannot be named: {name!r}")
    opts = []
    if ee_site != "ee":
        opts.append(f"ee_site={ee_site}")
    if grip:
        opts.append("gripper=" + ",".join(grip))
    return base + ("?" + "&".join(opts) if opts else "")


def is_arm(robot: str) -> bool:
    """Whether ``robot`` names an arm (a builtin arm or an MJCF file), by its string alone."""
    base = robot.partition("?")[0]
    return base in BUILTIN_ARMS or base.lower().endswith(".xml")


def parse_arm(robot: str) -> ArmSource:
    """The :class:`ArmSource` of a robot string (:func:`robot_spec`'s format)."""
    base, _, query = robot.partition("?")
    opts: dict[str, str] = {}
    for item in query.split("&") if query else ():
        k, eq, v = item.partition("=")
        if k not in ("ee_site", "gripper") or not eq:
            raise ValueError(f"robot {robot!r}: unknown setting {item!r} (ee_site=, gripper=)")
        opts[k] = v
    ee = opts.get("ee_site") or None
    grip = tuple(g for g in opts.get("gripper", "").split(",") if g)
    if base in BUILTIN_ARMS:
        b = BUILTIN_ARMS[base]
        return ArmSource(name=base, ee_site=ee or b.ee_site, gripper=grip or b.gripper)
    if not base.lower().endswith(".xml"):
        raise ValueError(f"robot {robot!r} is neither a builtin arm nor an MJCF file (.xml)")
    return ArmSource(path=os.path.abspath(base), ee_site=ee or "ee", gripper=grip)


@dataclass(frozen=True)
class ArmConfig:
    """An arm on an x/y sliding base (like the Franka's), driven by damped-least-squares IK.

    The IK fields mean what :class:`hiddenkin.sim.robots.FrankaConfig`'s do, with its
    values.
    """

    mount_height: float | None = None
    """Height of the arm's base above the floor, on a pedestal (m); ``None``: the file's
    numeric :data:`MOUNT_HEIGHT`, else 0.05 m."""
    sliding_base: bool = True
    """The base slides in x and y under position control, its columns in the IK weighted by
    ``base_weight``; ``False``: the arm stands fixed at ``base_home``."""
    base_home: tuple[float, float] = (-0.75, 0.0)
    """Home position of the base in the world (m)."""
    base_range: float = 1.5
    """The base slides within ``home +- base_range`` on each axis (m)."""
    ready_q: tuple[float, ...] | None = None
    """Ready posture of the arm joints (rad / m), also the null-space rest posture;
    ``None``: the file's keyframe ``home``, else its ``qpos0``."""
    home_jitter: float = 0.0
    """Std of the random x/y offset of the base at reset (m; needs an rng and a sliding
    base)."""
    damping: float = 0.05
    """DLS damping lambda."""
    base_weight: float = 0.3
    """Relative weight of the base columns in the weighted DLS (arm columns weigh 1)."""
    max_pos_step: float = 0.06
    """Clip of the position error fed to IK per control step (m)."""
    max_rot_step: float = 0.35
    """Clip of the rotation error fed to IK per control step (rad)."""
    nullspace_gain: float = 0.05
    """Gain of the null-space pull towards the ready posture per control step."""
    ik_iters: int = 2
    """DLS iterations per control step."""
    kp: float = 1000.0
    """Stiffness of the position servo given to an arm joint without an actuator (N m/rad
    or N/m; critically damped for a unit inertia, force-unlimited)."""

    def __post_init__(self) -> None:
        if self.mount_height is not None and not self.mount_height >= 0:
            raise ValueError("ArmConfig.mount_height must be >= 0")
        if not (self.damping > 0 and self.base_weight >= 0 and self.ik_iters >= 1):
            raise ValueError("ArmConfig: damping > 0, base_weight >= 0, ik_iters >= 1")
        if not (self.max_pos_step > 0 and self.max_rot_step > 0 and self.base_range > 0):
            raise ValueError("ArmConfig: step clips and base_range must be > 0")
        if not (self.home_jitter >= 0 and self.kp > 0):
            raise ValueError("ArmConfig: home_jitter >= 0, kp > 0")
        if self.ready_q is not None and not np.isfinite(np.asarray(self.ready_q, float)).all():
            raise ValueError("ArmConfig.ready_q must be finite")


@dataclass(frozen=True)
class ArmPlan:
    """What :func:`arm_plan` read off an arm's file (names without the ``robot/`` prefix).

    Attributes:
        source: the arm.
        arm_joints: the chain's joints from the base to the ``ee`` site.
        arm_actuators: per arm joint its position actuator, ``None`` where one is added.
        gripper: the gripper's actuators; ``finger_joints`` the two fingers' joints (one
            joint twice for a one-actuator gripper).
        ctrl_range: ``(G, 2)`` each gripper actuator's control range (low end closed).
        finger_range: ``(2, 2)`` each finger joint's range (low end closed).
        lower, upper: ``(A,)`` the arm joints' limits (``-inf`` / ``inf`` where unlimited).
        home: ``(A,)`` the ready posture.
        mount_height: the file's pedestal height (m).
    """

    source: ArmSource
    arm_joints: tuple[str, ...]
    arm_actuators: tuple[str | None, ...]
    gripper: tuple[str, ...]
    finger_joints: tuple[str, str]
    ctrl_range: np.ndarray = field(repr=False)
    finger_range: np.ndarray = field(repr=False)
    lower: np.ndarray = field(repr=False)
    upper: np.ndarray = field(repr=False)
    home: np.ndarray = field(repr=False)
    mount_height: float = 0.05


def _names(m: mujoco.MjModel, kind: mujoco.mjtObj, n: int) -> list[str]:
    return [mujoco.mj_id2name(m, kind, i) or f"#{i}" for i in range(n)]


def _is_position_servo(m: mujoco.MjModel, a: int) -> bool:
    """``ctrl`` is the joint's target: a fixed gain ``kp`` and an affine bias ``-kp q``."""
    return (
        int(m.actuator_gaintype[a]) == int(mujoco.mjtGain.mjGAIN_FIXED)
        and int(m.actuator_biastype[a]) == int(mujoco.mjtBias.mjBIAS_AFFINE)
        and m.actuator_gainprm[a, 0] > 0
        and np.isclose(m.actuator_biasprm[a, 1], -m.actuator_gainprm[a, 0])
    )


@functools.lru_cache(maxsize=32)
def _plan(source: ArmSource, mtime: float) -> ArmPlan:
    where = f"robot {source.name!r}" if source.name else f"robot file {source.path}"
    spec = source.load()
    try:
        m = spec.compile()
    except Exception as e:
        raise ValueError(f"{where} does not compile: {_one_line(e)}") from e
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, source.ee_site)
    if sid < 0:
        sites = ", ".join(_names(m, mujoco.mjtObj.mjOBJ_SITE, m.nsite)) or "none"
        raise ValueError(
            f"{where} has no site {source.ee_site!r} (its sites: {sites}); name the "
            "end-effector site with --ee-site"
        )
    jname = _names(m, mujoco.mjtObj.mjOBJ_JOINT, m.njnt)
    for j in range(m.njnt):
        if jname[j] in (*_BASE_JOINTS, _BASE_BODY):
            raise ValueError(f"{where}: the name {jname[j]!r} is the sliding base's own")
    # the chain: every body from the site's up to the world
    chain_bodies, b = [], int(m.site_bodyid[sid])
    while b != 0:
        chain_bodies.append(b)
        b = int(m.body_parentid[b])
    chain_bodies.reverse()
    chain: list[int] = []
    for b in chain_bodies:
        for j in range(int(m.body_jntadr[b]), int(m.body_jntadr[b]) + int(m.body_jntnum[b])):
            t = int(m.jnt_type[j])
            if t == int(mujoco.mjtJoint.mjJNT_FREE):
                raise ValueError(
                    f"{where}: joint {jname[j]!r} is a free joint; the arm's base must be "
                    "fixed to the world (the base slides here)"
                )
            if t not in (int(mujoco.mjtJoint.mjJNT_HINGE), int(mujoco.mjtJoint.mjJNT_SLIDE)):
                raise ValueError(
                    f"{where}: joint {jname[j]!r} on the chain to {source.ee_site!r} is a "
                    "ball joint; a serial arm of hinge and slide joints is needed"
                )
            chain.append(j)
    if not chain:
        raise ValueError(f"{where}: no joint between the world and site {source.ee_site!r}")
    chain_set = set(chain)
    for e in range(m.neq):
        objs = (int(m.eq_obj1id[e]), int(m.eq_obj2id[e]))
        t = int(m.eq_type[e])
        on = (
            t == int(mujoco.mjtEq.mjEQ_JOINT)
            and any(o in chain_set for o in objs)
            or t in (int(mujoco.mjtEq.mjEQ_CONNECT), int(mujoco.mjtEq.mjEQ_WELD))
            and any(o in chain_bodies for o in objs)
        )
        if on:
            raise ValueError(
                f"{where}: an equality constraint acts on the chain to {source.ee_site!r} "
                "(a closed loop or coupled joints); a serial arm is needed"
            )
    aname = _names(m, mujoco.mjtObj.mjOBJ_ACTUATOR, m.nu)
    on_joint = {
        int(m.actuator_trnid[a, 0]): a
        for a in range(m.nu)
        if int(m.actuator_trntype[a]) == int(mujoco.mjtTrn.mjTRN_JOINT)
    }
    arm_act: list[str | None] = []
    for j in chain:
        a = on_joint.get(j)
        if a is not None and not _is_position_servo(m, a):
            raise ValueError(
                f"{where}: actuator {aname[a]!r} on arm joint {jname[j]!r} is not a position "
                "servo (its ctrl must be the joint's target)"
            )
        arm_act.append(None if a is None else aname[a])
    if source.gripper:
        grip = []
        for g in source.gripper:
            a = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_ACTUATOR, g)
            if a < 0:
                raise ValueError(
                    f"{where} has no actuator {g!r} (its actuators: {', '.join(aname) or 'none'})"
                )
            grip.append(a)
    else:
        grip = [a for a in range(m.nu) if aname[a] not in arm_act]
        if not grip:
            raise ValueError(
                f"{where} has no actuated gripper: every actuator drives an arm joint (add "
                "finger actuators, or name them with --gripper-actuators)"
            )
        if len(grip) > 2:
            raise ValueError(
                f"{where}: {len(grip)} actuators drive no arm joint "
                f"({', '.join(aname[a] for a in grip)}); name the gripper's one or two "
                "with --gripper-actuators"
            )
    fingers = []
    for a in grip:
        if int(m.actuator_trntype[a]) != int(mujoco.mjtTrn.mjTRN_JOINT):
            raise ValueError(
                f"{where}: gripper actuator {aname[a]!r} does not drive a joint (a tendon or "
                "a site); each gripper actuator must drive one finger joint"
            )
        j = int(m.actuator_trnid[a, 0])
        if j in chain_set:
            raise ValueError(
                f"{where}: gripper actuator {aname[a]!r} drives arm joint {jname[j]!r}; the "
                f"fingers must sit below site {source.ee_site!r}"
            )
        if not m.jnt_limited[j]:
            raise ValueError(f"{where}: finger joint {jname[j]!r} has no range")
        fingers.append(j)
    ctrl = np.array(
        [
            m.actuator_ctrlrange[a] if m.actuator_ctrllimited[a] else m.jnt_range[j]
            for a, j in zip(grip, fingers, strict=True)
        ],
        dtype=np.float64,
    )
    if len(fingers) == 1:
        fingers = fingers * 2
    frange = m.jnt_range[fingers].astype(np.float64)
    lim = m.jnt_limited[chain].astype(bool)
    lower = np.where(lim, m.jnt_range[chain, 0], -np.inf)
    upper = np.where(lim, m.jnt_range[chain, 1], np.inf)
    adr = m.jnt_qposadr[chain]
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "home")
    home = (m.key_qpos[key] if key >= 0 else m.qpos0)[adr].astype(np.float64)
    num = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_NUMERIC, MOUNT_HEIGHT)
    mount = float(m.numeric_data[m.numeric_adr[num]]) if num >= 0 else 0.05
    if not (np.isfinite(mount) and mount >= 0):
        raise ValueError(f"{where}: numeric {MOUNT_HEIGHT} must be >= 0, got {mount}")
    return ArmPlan(
        source=source,
        arm_joints=tuple(jname[j] for j in chain),
        arm_actuators=tuple(arm_act),
        gripper=tuple(aname[a] for a in grip),
        finger_joints=(jname[fingers[0]], jname[fingers[1]]),
        ctrl_range=ctrl,
        finger_range=frange,
        lower=lower,
        upper=upper,
        home=np.clip(home, lower, upper),
        mount_height=mount,
    )


def arm_plan(robot: str | ArmSource) -> ArmPlan:
    """Read and check an arm's file (cached per file and modification time)."""
    src = parse_arm(robot) if isinstance(robot, str) else robot
    mtime = os.path.getmtime(src.path) if src.path and os.path.isfile(src.path) else 0.0
    return _plan(src, mtime)


class ChainIK:
    """The damped least-squares IK that the Franka and every arm share, on the robot's
    chain from its base to the ``ee`` site (``chain``, ``_ik_index``, weights ``w``, ready
    posture ``rest``, limits ``lo`` / ``hi``, ``_ik_params``)."""

    def ik(self, data: mujoco.MjData, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """Base and arm joint targets moving the ``ee`` site towards the target.

        Weighted damped least squares from the current configuration, ``ik_iters``
        iterations, errors clipped per control step, a null-space pull to the ready
        posture (not on the base), and joint limits enforced. One compiled call on the
        chain to the ``ee`` site (:mod:`hiddenkin.sim.kinematics`);
        :class:`hiddenkin.sim.reference.FrankaReferenceIK` is the same computation on
        MuJoCo's kinematics for the Franka.
        """
        return dls_ik(
            self.chain,
            data.qpos,
            self._ik_index,
            pos,
            quat,
            self.w,
            self.rest,
            self.lo,
            self.hi,
            self._ik_params,
        )


class Arm(ChainIK, Robot):
    """A serial arm from an MJCF file on an x/y sliding base, with DLS IK (module docstring).

    Joints (proprio order): ``base_x, base_y`` (m, with a sliding base), the arm's joints
    from its base to the ``ee`` site, then finger 0's and finger 1's joints.
    """

    def __init__(self, model: mujoco.MjModel, robot: str | ArmSource, config=None):
        self.config = config or ArmConfig()
        plan = arm_plan(robot)
        self.plan = plan
        self.name = plan.source.label
        c = self.config
        base = list(_BASE_JOINTS) if c.sliding_base else []
        joints = [*base, *plan.arm_joints, *plan.finger_joints]
        super().__init__(model, joints, _BASE_BODY, ee_site=plan.source.ee_site)
        acts = [*base] + [
            a or f"servo/{j}" for a, j in zip(plan.arm_actuators, plan.arm_joints, strict=True)
        ]
        self.arm_act = np.array([self._act(a) for a in acts])
        self.finger_act = np.array([self._act(a) for a in plan.gripper])
        nb, na = len(base), len(plan.arm_joints)
        self.ik_qpos = self.qpos_adr[: nb + na]
        bx, by = c.base_home
        r = c.base_range
        blo, bhi = [bx - r, by - r][:nb], [bx + r, by + r][:nb]
        self.lo = np.concatenate([blo, plan.lower]).astype(np.float64)
        self.hi = np.concatenate([bhi, plan.upper]).astype(np.float64)
        ready = plan.home if c.ready_q is None else np.asarray(c.ready_q, np.float64)
        if ready.shape != (na,):
            raise ValueError(f"ArmConfig.ready_q must have {na} values (the arm's joints)")
        self.rest = np.concatenate([list(c.base_home)[:nb], np.clip(ready, plan.lower, plan.upper)])
        self.w = np.ones(nb + na)
        self.w[:nb] = c.base_weight
        self.chain = site_chain(model, self.ee_site_id)
        self._ik_index = self.chain.index_of(self.ik_qpos)
        self._ik_params = np.array(
            [c.damping, c.max_pos_step, c.max_rot_step, c.nullspace_gain, c.ik_iters, nb],
            dtype=np.float64,
        )
        fr = plan.finger_range
        self._f_lo, self._f_span = fr[:, 0].copy(), (fr[:, 1] - fr[:, 0]) / FINGER_MAX
        cr = plan.ctrl_range
        self._c_lo, self._c_span = cr[:, 0].copy(), (cr[:, 1] - cr[:, 0]) / FINGER_MAX
        self._one_finger = len(plan.gripper) == 1

    @staticmethod
    def add_to_spec(spec: mujoco.MjSpec, robot: str | ArmSource, config=None) -> None:
        """Attach the arm on its base (at the world origin) to ``spec``, names ``robot/*``."""
        cfg = config or ArmConfig()
        plan = arm_plan(robot)
        src = plan.source
        child = src.load()
        for k in list(child.keys):  # the file's keyframes do not fit the scene's qpos
            child.delete(k)
        for n in list(child.numerics):
            if n.name == MOUNT_HEIGHT:
                child.delete(n)
        for b in child.bodies:
            b.gravcomp = 1.0
        h = plan.mount_height if cfg.mount_height is None else float(cfg.mount_height)
        bx, by = cfg.base_home
        r = cfg.base_range
        home = [0.0, 0.0, 0.0] if cfg.sliding_base else [bx, by, 0.0]
        base = spec.worldbody.add_body(name=PREFIX + _BASE_BODY, pos=home)
        base.add_geom(
            name=PREFIX + "pedestal",
            type=mujoco.mjtGeom.mjGEOM_BOX,
            pos=[0, 0, max(h, 0.01) / 2],
            size=[0.12, 0.12, max(h, 0.01) / 2],
            rgba=[0.3, 0.3, 0.32, 1],
            contype=0,
            conaffinity=0,
            mass=20.0 if cfg.sliding_base else 0.0,
        )
        if cfg.sliding_base:
            for name, axis, c in (("base_x", [1, 0, 0], bx), ("base_y", [0, 1, 0], by)):
                base.add_joint(
                    name=PREFIX + name,
                    type=mujoco.mjtJoint.mjJNT_SLIDE,
                    axis=axis,
                    range=[c - r, c + r],
                    damping=50.0,
                )
                a = spec.add_actuator(
                    name=PREFIX + name,
                    target=PREFIX + name,
                    trntype=mujoco.mjtTrn.mjTRN_JOINT,
                    ctrlrange=[c - r, c + r],
                    forcerange=[-1500, 1500],
                )
                a.set_to_position(kp=20000.0, kv=2000.0)
        frame = base.add_frame(pos=[0, 0, h + 0.01 if cfg.sliding_base else h])
        spec.attach(child, prefix=PREFIX, frame=frame)
        kv = 2.0 * float(np.sqrt(cfg.kp))
        for j, a, lo, hi in zip(
            plan.arm_joints, plan.arm_actuators, plan.lower, plan.upper, strict=True
        ):
            if a is not None:
                continue
            act = spec.add_actuator(
                name=PREFIX + "servo/" + j, target=PREFIX + j, trntype=mujoco.mjtTrn.mjTRN_JOINT
            )
            act.set_to_position(kp=cfg.kp, kv=kv)
            if np.isfinite(lo) and np.isfinite(hi):
                act.ctrlrange = [lo, hi]

    # -- fingers ---------------------------------------------------------------------
    def finger_opening(self, data: mujoco.MjData) -> np.ndarray:
        """``(2,)`` opening of finger 0 and finger 1 in metres (the joints' ranges mapped
        onto ``[0, 0.04]``)."""
        return (data.qpos[self.finger_qpos_adr] - self._f_lo) / self._f_span

    def _finger_ctrl(self, fingers: np.ndarray) -> np.ndarray:
        f = np.asarray(fingers, np.float64)
        if self._one_finger:
            f = f[:1] * 0.5 + f[1:] * 0.5
        return self._c_lo + self._c_span * f

    # -- control ---------------------------------------------------------------------

    def set_targets(self, data, pos, quat, fingers) -> None:
        data.ctrl[self.arm_act] = self.ik(data, pos, quat)
        data.ctrl[self.finger_act] = self._finger_ctrl(fingers)

    def reset(self, data, rng=None) -> None:
        rest = self.rest.copy()
        nb = int(self._ik_params[5])
        if rng is not None and self.config.home_jitter > 0 and nb:
            rest[:nb] += rng.normal(0.0, self.config.home_jitter, nb)
            rest[:nb] = np.clip(rest[:nb], self.lo[:nb], self.hi[:nb])
        opened = np.full(2, FINGER_MAX)
        data.qpos[self.qpos_adr[: len(rest)]] = rest
        data.qpos[self.finger_qpos_adr] = self._f_lo + self._f_span * opened
        data.qvel[self.dof_adr] = 0.0
        data.ctrl[self.arm_act] = rest
        data.ctrl[self.finger_act] = self._finger_ctrl(opened)
