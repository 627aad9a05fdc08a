"""A MuJoCo scene: one articulated object, one robot, a floor, lights and cameras.

The scene is composed with ``mujoco.MjSpec`` (the object MJCF and the robot are attached
under the prefixes ``obj/`` and ``robot/``) and compiled once per object; episodes reset
the data only. One control step is :attr:`Scene.control_substeps` physics steps of
``timestep`` seconds (default 10 x 2 ms = 50 Hz control).

World layout: z up; the robot's home sits at the origin side (gripper ``ee`` home at
``(0, 0, 0.6)``, Franka base at ``(-0.75, 0)``) facing +x. :func:`default_placement`
puts the object's front (object +x) facing the robot.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import mujoco
import numpy as np

from hiddenkin.assets.spec import ArticulatedObject, JointSpec
from hiddenkin.sim.cameras import CameraSpec, add_cameras_to_spec, default_cameras
from hiddenkin.sim.placement import Placement, default_placement
from hiddenkin.sim.robots import Robot, add_robot, make_robot
from hiddenkin.sim.transforms import quat_conj, quat_mul, rotate, yaw_quat

__all__ = [
    "Scene",
    "SceneConfig",
    "build_scene",
    "OBJ_PREFIX",
]

OBJ_PREFIX = "obj/"


@dataclass(frozen=True)
class SceneConfig:
    """Physics options of a scene."""

    timestep: float = 0.002
    """Physics step (s)."""
    control_substeps: int = 10
    """Physics steps per control step (10 x 2 ms = 50 Hz)."""
    max_speed: float = 50.0
    """A joint speed above this (m/s or rad/s) is reported as a fault."""
    impratio: float = 10.0
    """Frictional-to-normal impedance ratio (elliptic cones): firmer, less slipping grasps."""

    def __post_init__(self) -> None:
        if not (0 < self.timestep <= 0.02):
            raise ValueError(f"SceneConfig.timestep must be in (0, 0.02], got {self.timestep}")
        if self.control_substeps < 1:
            raise ValueError("SceneConfig.control_substeps must be >= 1")
        if not (self.max_speed > 0 and self.impratio >= 1):
            raise ValueError("SceneConfig: max_speed > 0 and impratio >= 1")


_FAULT_WARNINGS = np.array(
    [
        int(mujoco.mjtWarning.mjWARN_BADQACC),
        int(mujoco.mjtWarning.mjWARN_BADQVEL),
        int(mujoco.mjtWarning.mjWARN_BADQPOS),
    ]
)


@dataclass
class Scene:
    """A compiled scene with named accessors. Build it with :func:`build_scene`.

    Attributes:
        model, data: MuJoCo model and data.
        robot: the robot bound to ``model``.
        obj: the object's metadata (object frame).
        placement: the object's root pose in the world.
        cameras: the depth cameras of the scene.
        config: physics options.
        object_root_id: body id of the object root.
        target_body_id: body id of the target part.
        target_body_ids: ``(B,)`` the target body and the bodies rigidly attached below it
            (segmentation labels of the target part).
        object_body_ids: ``(B',)`` every body of the object.
        target_joint_id, target_qpos_adr, target_dof_adr: the target joint.
        last_fault: reason of the last fault reported by :meth:`step` ('' if none).
    """

    model: mujoco.MjModel
    data: mujoco.MjData
    robot: Robot
    obj: ArticulatedObject
    placement: Placement
    cameras: list[CameraSpec]
    config: SceneConfig
    object_root_id: int
    target_body_id: int
    target_body_ids: np.ndarray
    object_body_ids: np.ndarray
    target_joint_id: int
    target_qpos_adr: int
    target_dof_adr: int
    _handle_in_body: tuple[np.ndarray, np.ndarray] = field(repr=False, default=None)
    _center_in_body: np.ndarray = field(repr=False, default=None)
    _front_in_body: np.ndarray = field(repr=False, default=None)
    last_fault: str = ""
    _root: tuple[np.ndarray, np.ndarray] | None = field(repr=False, default=None)

    # -- a model shared by several scenes ----------------------------------------------
    def set_root_pose(self, pos: np.ndarray, quat: np.ndarray) -> None:
        """Put the object root at ``pos`` / ``quat`` (world) in this scene's model, and
        keep the pose: a model shared between scenes (one per environment, each with its
        own data) holds the pose of the scene bound last, so :meth:`reset`, :meth:`step`
        and :meth:`forward` write it again before they compute (:meth:`bind`)."""
        self._root = (np.array(pos, dtype=np.float64), np.array(quat, dtype=np.float64))
        self.bind()

    def bind(self) -> None:
        """Write this scene's object-root pose into the model (nothing without one).

        Only kinematics read it (``mj_kinematics`` inside ``mj_forward`` / ``mj_step``);
        ray casts and contacts read the data, which the last bound step computed. A caller
        that runs MuJoCo's kinematics on ``model`` itself calls this first."""
        if self._root is not None:
            rid = self.object_root_id
            self.model.body_pos[rid] = self._root[0]
            self.model.body_quat[rid] = self._root[1]

    # -- ground truth ------------------------------------------------------------------
    def object_root_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the object root: ``pos (3,)``, ``quat (4,)`` wxyz."""
        return self.placement.pos.copy(), self.placement.quat

    def joint_world(self) -> JointSpec:
        """The true target joint in the world frame (same limits as the object's)."""
        j = self.obj.joint
        axis = self.placement.dir_to_world(np.asarray(j.axis, dtype=float))
        pivot = self.placement.point_to_world(np.asarray(j.pivot, dtype=float))
        return JointSpec(j.type, axis, pivot, float(j.lower), float(j.upper))

    def target_q(self) -> float:
        """Current target joint coordinate (rad or m; 0 = closed)."""
        return float(self.data.qpos[self.target_qpos_adr])

    def body_pose(self, body_id: int) -> tuple[np.ndarray, np.ndarray]:
        """World pose ``pos (3,)``, ``quat (4,)`` of a body at the current state."""
        return self.data.xpos[body_id].copy(), self.data.xquat[body_id].copy()

    def handle_world(self) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the handle (``HandleSpec`` frame) at the current configuration."""
        bp, bq = self.body_pose(self.target_body_id)
        hp, hq = self._handle_in_body
        return bp + rotate(bq, hp), quat_mul(bq, hq)

    def front_normal_world(self) -> np.ndarray:
        """``(3,)`` outward normal of the part's front (object +x, carried by the part)."""
        _, bq = self.body_pose(self.target_body_id)
        return rotate(quat_mul(bq, self._front_in_body), np.array([1.0, 0.0, 0.0]))

    def part_center_world(self) -> np.ndarray:
        """``(3,)`` current world position of the closed part's centre, moved with it."""
        bp, bq = self.body_pose(self.target_body_id)
        return bp + rotate(bq, self._center_in_body)

    # -- simulation --------------------------------------------------------------------
    def reset(self, rng: np.random.Generator | None = None, q_object: float = 0.0) -> None:
        """Reset physics, put the target joint at ``q_object`` and the robot at home."""
        j = self.obj.joint
        if not (j.lower - 1e-9 <= q_object <= j.upper + 1e-9):
            raise ValueError(f"q_object {q_object} outside the joint range [{j.lower}, {j.upper}]")
        self.bind()
        mujoco.mj_resetData(self.model, self.data)
        self.data.qpos[self.target_qpos_adr] = q_object
        self.robot.reset(self.data, rng)
        mujoco.mj_forward(self.model, self.data)
        self.last_fault = ""

    def apply_action(self, pos: np.ndarray, quat: np.ndarray, fingers: np.ndarray) -> bool:
        """Robot action (see :meth:`Robot.apply_action`); ``False`` if it was sanitised."""
        return self.robot.apply_action(self.data, pos, quat, fingers)

    def step(self, n_substeps: int | None = None) -> bool:
        """Run ``n_substeps`` physics steps (default: one control step).

        Never raises on a bad state. Returns ``True`` when a fault occurred: a non-finite
        state, a MuJoCo instability warning (``mjWARN_BADQACC`` & co; MuJoCo then resets
        the data itself), or a joint speed above ``config.max_speed``. The reason is in
        :attr:`last_fault`; the caller should reset the episode.
        """
        n = self.config.control_substeps if n_substeps is None else int(n_substeps)
        m, d = self.model, self.data
        warn = d.warning.number
        before = warn[_FAULT_WARNINGS].sum()
        # a sum is finite exactly when every term is (magnitudes here are far below 1e300)
        if not math.isfinite(d.qpos.sum() + d.qvel.sum()):
            self.last_fault = "non-finite state before the step"
            return True
        self.bind()
        # one call for all substeps: MuJoCo counts (and recovers from) an instability in
        # any of them, so the counters compared after the call see it
        mujoco.mj_step(m, d, nstep=n)
        if warn[_FAULT_WARNINGS].sum() != before:
            self.last_fault = "mujoco instability warning (state was reset by MuJoCo)"
            return True
        qvel = d.qvel
        if not math.isfinite(d.qpos.sum() + qvel.sum()):
            self.last_fault = "non-finite state"
            return True
        v = max(qvel.max(initial=0.0), -qvel.min(initial=0.0))
        if v > self.config.max_speed:
            self.last_fault = f"speed blow-up ({v:.3g} > {self.config.max_speed})"
            return True
        self.last_fault = ""
        return False

    def forward(self) -> None:
        """Recompute derived quantities (kinematics, contacts) of the current state."""
        self.bind()
        mujoco.mj_forward(self.model, self.data)

    @property
    def control_dt(self) -> float:
        """Duration of one control step (s)."""
        return self.config.control_substeps * self.model.opt.timestep


def _descendants(model: mujoco.MjModel, root: int, rigid_only: bool) -> np.ndarray:
    """Bodies below ``root`` (inclusive); with ``rigid_only`` stop at bodies with joints."""
    out = [root]
    for b in range(root + 1, model.nbody):
        parent = int(model.body_parentid[b])
        if parent in out and (not rigid_only or model.body_jntnum[b] == 0):
            out.append(b)
    return np.array(out, dtype=np.int32)


def build_scene(
    obj: ArticulatedObject,
    robot: str = "gripper",
    placement: Placement | None = None,
    cameras: Sequence[CameraSpec] | None = None,
    timestep: float = 0.002,
    *,
    config: SceneConfig | None = None,
    robot_config=None,
) -> Scene:
    """Compose and compile a scene (object + robot + floor + lights + cameras).

    Args:
        obj: the articulated object (MJCF and metadata in the object frame).
        robot: ``"gripper"`` (floating parallel-jaw), ``"franka"``, or an arm: ``"ur6"`` or
            an MJCF file's robot string (:func:`hiddenkin.sim.robots.robot_spec`).
        placement: the object's root pose; :func:`default_placement` when omitted.
        cameras: depth cameras; :func:`hiddenkin.sim.cameras.default_cameras` when omitted.
        timestep: physics step (s); overridden by ``config`` when that is given.
        config: physics options.
        robot_config: ``GripperConfig`` / ``FrankaConfig`` / ``ArmConfig`` of the robot.

    Returns:
        The scene, reset to the closed object and the robot at home.
    """
    placement = placement or default_placement()
    config = config or SceneConfig(timestep=timestep)
    cams = list(cameras) if cameras is not None else default_cameras(placement)

    spec = mujoco.MjSpec()
    spec.modelname = f"scene_{obj.name}_{robot}"
    spec.option.timestep = config.timestep
    spec.option.integrator = mujoco.mjtIntegrator.mjINT_IMPLICITFAST
    spec.option.cone = mujoco.mjtCone.mjCONE_ELLIPTIC
    spec.option.impratio = config.impratio
    wb = spec.worldbody
    wb.add_geom(
        name="floor",
        type=mujoco.mjtGeom.mjGEOM_PLANE,
        size=[5, 5, 0.1],
        rgba=[0.45, 0.47, 0.5, 1],
    )
    wb.add_light(pos=[0.5, 1.0, 3.0], dir=[0, -0.3, -1], diffuse=[0.7, 0.7, 0.7])
    wb.add_light(pos=[-1.0, -1.0, 3.0], dir=[0.3, 0.3, -1], diffuse=[0.5, 0.5, 0.5])

    try:
        obj_spec = mujoco.MjSpec.from_string(obj.mjcf)
    except Exception as e:  # mujoco raises ValueError with the parser message
        raise ValueError(f"object {obj.name!r}: invalid MJCF: {e}") from e
    root = obj_spec.worldbody.first_body()
    if root is None:
        raise ValueError(f"object {obj.name!r}: MJCF has no body under <worldbody>")
    root_name = root.name
    frame = wb.add_frame(pos=placement.pos.tolist(), quat=placement.quat.tolist())
    spec.attach(obj_spec, prefix=OBJ_PREFIX, frame=frame)
    add_robot(spec, robot, robot_config)
    add_cameras_to_spec(spec, cams)
    try:
        model = spec.compile()
    except Exception as e:
        raise ValueError(f"scene for object {obj.name!r} failed to compile: {e}") from e
    data = mujoco.MjData(model)

    def bid(name: str) -> int:
        i = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, OBJ_PREFIX + name)
        if i < 0:
            raise ValueError(f"object {obj.name!r}: body {name!r} not found")
        return int(i)

    root_id = bid(root_name)
    target_id = bid(obj.target_body)
    jid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, OBJ_PREFIX + obj.target_joint)
    if jid < 0:
        raise ValueError(f"object {obj.name!r}: joint {obj.target_joint!r} not found")
    scene = Scene(
        model=model,
        data=data,
        robot=make_robot(model, robot, robot_config),
        obj=obj,
        placement=placement,
        cameras=cams,
        config=config,
        object_root_id=root_id,
        target_body_id=target_id,
        target_body_ids=_descendants(model, target_id, rigid_only=True),
        object_body_ids=_descendants(model, root_id, rigid_only=False),
        target_joint_id=int(jid),
        target_qpos_adr=int(model.jnt_qposadr[jid]),
        target_dof_adr=int(model.jnt_dofadr[jid]),
    )
    # handle and part centre in the target body's frame, from the closed configuration
    mujoco.mj_resetData(model, data)
    data.qpos[scene.target_qpos_adr] = 0.0
    mujoco.mj_kinematics(model, data)
    bp, bq = scene.body_pose(target_id)
    hp_w = placement.point_to_world(np.asarray(obj.handle.pos, dtype=float))
    hq_w = quat_mul(placement.quat, np.asarray(obj.handle.quat, dtype=float))
    inv = quat_conj(bq)
    scene._handle_in_body = (rotate(inv, hp_w - bp), quat_mul(inv, hq_w))
    # the part's front: object +x, or the object's own front yaw (a user object placed at
    # a pose whose yaw does not face its front along +x)
    front_yaw = float(obj.params.get("front_yaw", 0.0) or 0.0) if obj.params else 0.0
    front_q = quat_mul(placement.quat, yaw_quat(front_yaw)) if front_yaw else placement.quat
    scene._front_in_body = quat_mul(inv, front_q)
    scene._center_in_body = rotate(inv, placement.point_to_world(obj.part_center) - bp)
    scene.reset()
    return scene
