"""OpenPart: open the target part (door or drawer) of an object whose joint is hidden.

One task per file with fixed hooks (``_load_scene``, ``_initialize_episode``, ``evaluate``,
``compute_dense_reward``) and ``default_config()`` beside it.

Length (about 650 lines): the task hooks of one gymnasium environment and :func:`step_envs`,
which runs its step parts for a batch; they share the environment's state.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections import OrderedDict
from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import mujoco
import numpy as np
from gymnasium import spaces

from hiddenkin.articulation.joints import JointType
from hiddenkin.envs.config import OpenPartConfig, RandomizationConfig, RewardConfig
from hiddenkin.envs.layout import PRIVILEGED, PRIVILEGED_NAMES, ProprioLayout
from hiddenkin.envs.pool import ObjectPool, make_pool
from hiddenkin.envs.rewards import RewardTerms, task_reward
from hiddenkin.envs.spaces import NanBox
from hiddenkin.sim.cameras import (
    CameraNoise,
    CameraSpec,
    IncrementalCaster,
    default_cameras,
    downsample,
    randomize_cameras,
    render_point_cloud,
)
from hiddenkin.sim.placement import Placement, default_placement
from hiddenkin.sim.robots import FINGER_MAX, make_robot
from hiddenkin.sim.scene import Scene, build_scene
from hiddenkin.sim.tracking import PointTracker, TrackerConfig

__all__ = [
    "OpenPartEnv",
    "CompiledScene",
    "CompiledScenes",
    "compiled_scenes",
    "step_envs",
    "default_config",
    "PRIVILEGED_NAMES",
    "ACTION_LOW",
    "ACTION_HIGH",
]

# action bounds: target ee position (world, m), quaternion wxyz, finger openings (m)
ACTION_LOW = np.array([-1.5, -1.5, 0.0, -1, -1, -1, -1, 0.0, 0.0], dtype=np.float32)
ACTION_HIGH = np.array([2.0, 1.5, 2.0, 1, 1, 1, 1, FINGER_MAX, FINGER_MAX], dtype=np.float32)

_MAX_SCENES = 8  # scenes kept per environment (LRU; only the current one holds a model)
_POS_BOUND = 10.0  # m; cameras cut rays at 5 m, the workspace is ~2 m wide
_STATE_BOUND = 1.0e3  # joint states and speeds (the scene faults above 50 rad/s or m/s)


def rendering_available() -> bool:
    """Whether MuJoCo can open a GL context here (a display, or EGL / OSMesa selected)."""
    gl = os.environ.get("MUJOCO_GL", "").lower()
    return gl in ("egl", "osmesa") or bool(os.environ.get("DISPLAY"))


def _cache_bytes() -> int:
    """The process cache's bound: ``HIDDENKIN_SCENE_CACHE_MB`` (default 256) MiB."""
    mb = os.environ.get("HIDDENKIN_SCENE_CACHE_MB", "256")
    try:
        value = float(mb)
    except ValueError:
        raise ValueError(f"HIDDENKIN_SCENE_CACHE_MB must be a number of MiB, got {mb!r}") from None
    return int(max(value, 0.0) * 2**20)


@dataclasses.dataclass(frozen=True)
class CompiledScene:
    """A compiled scene shared by the environments of a process.

    Attributes:
        model: the compiled model (one per object; the environments' scenes point at it).
        template: the scene it was compiled in (its ids and part geometry; no data).
        local_pos, local_quat: the object root's pose relative to the placement frame.
        nbytes: the model's size (its buffer).
    """

    model: mujoco.MjModel
    template: Scene
    local_pos: np.ndarray
    local_quat: np.ndarray
    nbytes: int


class CompiledScenes:
    """The process's compiled scenes, keyed by what they are compiled from, least recently
    used first out once their models pass ``max_bytes`` together (the models that
    environments still hold stay alive with them: the bound is on what the cache alone
    keeps).

    Args:
        max_bytes: bound on the cached models' bytes (``None``: ``HIDDENKIN_SCENE_CACHE_MB``
            at each insertion).
    """

    def __init__(self, max_bytes: int | None = None) -> None:
        self._entries: OrderedDict[tuple, CompiledScene] = OrderedDict()
        self.max_bytes = max_bytes
        self.nbytes = 0
        self.builds = 0
        self.hits = 0

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: tuple, build) -> CompiledScene:
        """The entry of ``key``; ``build()`` makes it on a miss."""
        hit = self._entries.get(key)
        if hit is not None:
            self._entries.move_to_end(key)
            self.hits += 1
            return hit
        hit = build()
        self.builds += 1
        self._entries[key] = hit
        self.nbytes += hit.nbytes
        bound = self.max_bytes if self.max_bytes is not None else _cache_bytes()
        while self.nbytes > bound and len(self._entries) > 1:
            _, old = self._entries.popitem(last=False)
            self.nbytes -= old.nbytes
        return hit

    def clear(self) -> None:
        """Forget every entry (and the counts of builds and hits)."""
        self._entries.clear()
        self.nbytes = self.builds = self.hits = 0


_COMPILED = CompiledScenes()


def compiled_scenes() -> CompiledScenes:
    """The process's cache of compiled scenes (shared by all its environments)."""
    return _COMPILED


def _compile(obj, config: OpenPartConfig, cameras_at) -> CompiledScene:
    """Compile the scene of ``obj`` at the nominal placement."""
    nominal_placement = default_placement()
    scene = build_scene(
        obj,
        config.robot,
        nominal_placement,
        cameras=cameras_at(nominal_placement),
        timestep=config.timestep,
    )
    if int(scene.model.body_jntnum[scene.object_root_id]) != 0:
        raise ValueError(f"object {obj.name!r}: its root body must be static")
    nominal = scene.placement
    rid = scene.object_root_id
    # root pose relative to the placement frame, so a new placement composes with it
    rq = nominal.quat
    inv = np.empty(4)
    mujoco.mju_negQuat(inv, rq)
    local_pos = np.empty(3)
    mujoco.mju_rotVecQuat(local_pos, scene.model.body_pos[rid] - nominal.pos, inv)
    local_quat = np.empty(4)
    mujoco.mju_mulQuat(local_quat, inv, scene.model.body_quat[rid].copy())
    model = scene.model
    template = dataclasses.replace(scene, data=None)
    return CompiledScene(model, template, local_pos, local_quat, int(model.nbuffer))


def _detach(scene: Scene) -> None:
    """Drop a scene's model and data (the environment drew another object)."""
    scene.model = None
    scene.data = None
    scene.robot.model = None


def _attach(scene: Scene, model: mujoco.MjModel) -> None:
    """Give a detached scene a model again, with fresh data."""
    scene.model = model
    scene.data = mujoco.MjData(model)
    scene.robot.model = model


def default_config() -> OpenPartConfig:
    """The task's default configuration (Franka, training doors, 4000-point clouds)."""
    return OpenPartConfig()


class OpenPartEnv(gym.Env):
    """Open the target part of an articulated object without seeing its joint.

    **Task Description.** A robot (Franka Panda on a sliding base, or a floating
    parallel gripper) faces a cabinet and must open its target part (a door or a drawer,
    marked by its centre in the proprioception and by its segmentation mask in the point
    cloud). The part's joint is not observed: what the part *looks* like (``obj.kind``)
    may disagree with what it *does* (ArticuRiddle). Each step the policy sends a target
    end-effector pose and two finger openings; the robot converts them into joint targets
    (closed form for the gripper, damped-least-squares IK for the Franka) and the physics
    runs ``control_substeps`` steps.

    **Randomizations.** Per episode: the object drawn uniformly from the pool; its root
    offset uniformly by ``+-object_pos_range`` in x and y and rotated by
    ``+-object_yaw_range`` about z; the initial joint state (``initial_q_range``, default
    closed); each camera's position and look-at jittered and a calibration bias drawn (a
    small rigid error of that camera's points); the tracked points. Per frame: depth noise
    along each ray (and, with ``randomization.sensor``, a stereo camera's noise,
    quantisation, dropout and flying pixels); the tracker's noise, glitches and misses.

    **Success Conditions.** The joint coordinate exceeds ``success_door`` (30 deg) for a
    revolute target or ``success_drawer`` (0.2 m) for a prismatic one; thresholds follow
    the true joint, not the part's look. ``terminate_on_success`` ends the episode once the
    condition has held for ``success_hold`` consecutive steps (by default at once).
    A physics fault (non-finite state, instability warning, speed blow-up) ends the episode
    with ``terminated=True`` and ``info["fault"]=True``.

    **Action** ``Box(9,)``: target ``ee`` position (3, world, m), target orientation
    quaternion wxyz (4, normalised inside; a zero quaternion is an error), finger openings
    (2, m, ``0`` closed to ``0.04`` open). Values outside the bounds are clipped.

    **Observation** (``gymnasium.spaces.Dict``):

    - ``"proprio"`` ``(2 J + 13,)``: joint positions ``(J,)`` and velocities ``(J,)`` of
      the robot's joints (gripper, ``J = 8``: ``x, y, z`` slides, ``yaw, pitch, roll``
      hinges, two finger slides; Franka, ``J = 11``: ``base_x, base_y``, seven arm joints,
      two finger joints), base position ``(3,)``, ``ee`` position ``(3,)`` and quaternion
      wxyz ``(4,)`` (``w >= 0``), the current target-part centre ``(3,)``. Gripper: 29
      dims, Franka: 35 dims; names in :attr:`proprio_names`, named slices in
      :attr:`proprio_layout` (:class:`hiddenkin.envs.layout.ProprioLayout`).
    - ``"privileged"`` ``(18,)``: true joint type one-hot (revolute, prismatic, fixed),
      axis ``(3,)`` (world, signed: positive opens), pivot ``(3,)`` (revolute: point on the
      axis closest to the closed part centre; prismatic: the closed part centre), joint
      state ``q`` and ``dq``, handle position ``(3,)`` and quaternion wxyz ``(4,)``
      (names in :data:`PRIVILEGED_NAMES`, named slices in
      :data:`hiddenkin.envs.layout.PRIVILEGED`).
    - ``"tracks"`` ``(M, 3)``: current world positions of ``M`` tracked points on the
      target part (``hiddenkin.sim.tracking.PointTracker``: the same material points all
      episode, with tracker-like noise, glitches and misses), NaN where unobserved;
      ``"tracks_initial"`` ``(M, 3)``: the episode's first ``tracks`` observation.
      NaN never equals NaN, so ``gymnasium.utils.env_checker.check_env``'s determinism
      test needs a tracker that misses nothing (``TrackerConfig.exact``).
    - ``"pointcloud"`` ``(P, 6)`` (obs mode ``"pointcloud"`` only): fused cloud of the
      three depth cameras, xyz (world, m) and rgb in ``[0, 1]``; ``"pointcloud_mask"``
      ``(P,)`` int8: 1 on points of the target part. When the cameras hit fewer than
      ``P`` points, hits are repeated to fill ``P`` (``hiddenkin.sim.cameras.downsample``).

    **Reward** (``hiddenkin.envs.rewards``): ``lambda_r R_rot + lambda_d R_dist +
    lambda_s R_succ`` with each term in ``info`` (``reward_rot``, ``reward_dist``,
    ``reward_succ``), plus ``info["success"]``, ``info["q"]``, ``info["fault"]``.

    Args:
        config: the task configuration (``default_config()`` when omitted).
        render_mode: ``None`` or ``"rgb_array"``.
        **overrides: fields of ``OpenPartConfig`` replacing those of ``config``.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(
        self,
        config: OpenPartConfig | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ):
        cfg = config if config is not None else default_config()
        if overrides:
            if isinstance(overrides.get("randomization"), dict):
                overrides["randomization"] = RandomizationConfig(**overrides["randomization"])
            if isinstance(overrides.get("reward"), dict):
                overrides["reward"] = RewardConfig(**overrides["reward"])
            if isinstance(overrides.get("splits"), list | str):
                s = overrides["splits"]
                overrides["splits"] = (s,) if isinstance(s, str) else tuple(s)
            if isinstance(overrides.get("tracker"), dict):
                overrides["tracker"] = TrackerConfig(**overrides["tracker"])
            if isinstance(overrides.get("objects"), list):
                overrides["objects"] = tuple(overrides["objects"])
            names = {f.name for f in dataclasses.fields(OpenPartConfig)}
            bad = sorted(set(overrides) - names)
            if bad:
                raise ValueError(f"unknown OpenPartConfig field(s) {bad}")
            cfg = dataclasses.replace(cfg, **overrides)
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.config = cfg
        self.render_mode = render_mode
        self.metadata = {
            **self.metadata,
            "render_fps": round(1.0 / (cfg.control_substeps * cfg.timestep)),
        }
        self.pool: ObjectPool = make_pool(cfg.splits, cfg.objects, cfg.max_objects)
        r = cfg.randomization
        self.camera_noise = CameraNoise(
            pos_jitter=r.camera_pos_jitter,
            angle_jitter=r.camera_rot_jitter,
            depth_sigma=r.depth_noise,
            calib_pos=r.calibration_pos_bias,
            calib_rot=r.calibration_rot_bias,
        )
        self.sensor = r.sensor if r.sensor is not None and r.sensor.enabled else None
        self.tracker_config = cfg.tracker or TrackerConfig(num_points=cfg.num_tracks)
        self._scenes: dict[int, tuple[Scene, np.ndarray, np.ndarray, tuple]] = {}
        self._attached: Scene | None = None  # the one of _scenes with a model and data
        self.scene: Scene | None = None
        self._renderer: mujoco.Renderer | None = None
        self._caster: IncrementalCaster | None = None
        self._renderer_model: mujoco.MjModel | None = None
        # the spaces depend only on the robot, P and M: probe them on the first object
        probe = self._load_scene(0)
        self._proprio_layout = ProprioLayout(len(probe.robot.joint_names))
        self._proprio_names = probe.robot.proprio_names() + [
            "part_center/x",
            "part_center/y",
            "part_center/z",
        ]
        self.action_space = spaces.Box(ACTION_LOW, ACTION_HIGH, dtype=np.float32)
        self.observation_space = self._make_observation_space()
        self._needs_reset = True
        self._success_run = 0
        # the current observation, written in place every step (a vector env points these
        # at rows of its stacked buffers); the API returns copies
        self._obs_buf = self._alloc_obs()

    # -- spaces ----------------------------------------------------------------------
    def _make_observation_space(self) -> spaces.Dict:
        # finite, generous bounds: positions within _POS_BOUND of the origin, speeds below
        # the scene's fault threshold, colours in [0, 1]
        cfg = self.config
        b, v = _POS_BOUND, _STATE_BOUND
        cloud_lo = np.array([-b, -b, -b, 0, 0, 0], np.float32)
        cloud_hi = np.array([b, b, b, 1, 1, 1], np.float32)
        groups: dict[str, spaces.Space] = {
            "proprio": spaces.Box(-v, v, (len(self._proprio_names),), np.float32),
            "privileged": spaces.Box(-v, v, (len(PRIVILEGED_NAMES),), np.float32),
            "tracks": NanBox(-b, b, (cfg.num_tracks, 3), np.float32),
            "tracks_initial": NanBox(-b, b, (cfg.num_tracks, 3), np.float32),
        }
        if cfg.obs_mode == "pointcloud":
            groups["pointcloud"] = spaces.Box(
                np.tile(cloud_lo, (cfg.num_points, 1)),
                np.tile(cloud_hi, (cfg.num_points, 1)),
                dtype=np.float32,
            )
            groups["pointcloud_mask"] = spaces.MultiBinary(cfg.num_points)
        return spaces.Dict(groups)

    def _alloc_obs(self) -> dict[str, np.ndarray]:
        """Zeroed arrays of every observation group (shapes and dtypes of the space)."""
        return {k: np.zeros(sp.shape, sp.dtype) for k, sp in self.observation_space.spaces.items()}

    @property
    def proprio_names(self) -> list[str]:
        """Names of the ``proprio`` dimensions, in order."""
        return list(self._proprio_names)

    @property
    def proprio_layout(self) -> ProprioLayout:
        """Named slices of the ``proprio`` group (its robot's joint count ``J``)."""
        return self._proprio_layout

    # -- hooks -----------------------------------------------------------------------
    def _load_scene(self, index: int) -> Scene:
        """The scene of pool object ``index``, this environment's current one from now on.

        The compiled model comes from the process's cache (:class:`CompiledScenes`: one
        model per object, shared by every environment of the process); the scene around it
        (its data, its robot, the episode's placement) is this environment's own. Scenes
        are compiled at the nominal placement; an episode's placement moves the object's
        root body in the model (``body_pos`` / ``body_quat``, written again before each
        physics call, :meth:`hiddenkin.sim.scene.Scene.bind`), which is exact for a static
        root and ~100x cheaper than recompiling the Franka scene.

        The environment keeps its last ``_MAX_SCENES`` scenes (so that what is cached per
        scene elsewhere, e.g. a teacher's probed geometry, stays as it was), but only the
        current one holds a model and data; the others are detached and get them back when
        drawn again (a fresh data: a reset data is the same).
        """
        hit = self._scenes.pop(index, None)
        if hit is None:
            obj = self.pool[index]
            key = self._scene_key(obj)
            comp = _COMPILED.get(key, lambda: _compile(obj, self.config, self._cameras_at))
            t = comp.template
            scene = dataclasses.replace(
                t,
                data=mujoco.MjData(comp.model),
                robot=make_robot(comp.model, self.config.robot),
                placement=t.placement,
                last_fault="",
            )
            hit = (scene, comp.local_pos, comp.local_quat, key)
            if len(self._scenes) >= _MAX_SCENES:
                self._scenes.pop(next(iter(self._scenes)))
        elif hit[0].model is None:  # detached: the model again (compiled again if evicted)
            obj = self.pool[index]
            comp = _COMPILED.get(hit[3], lambda: _compile(obj, self.config, self._cameras_at))
            _attach(hit[0], comp.model)
        self._scenes[index] = hit
        if self._attached is not None and self._attached is not hit[0]:
            _detach(self._attached)
        self._attached = hit[0]
        return hit[0]

    def _scene_key(self, obj) -> tuple:
        """What the compiled model of ``obj`` depends on (the process cache's key)."""
        c = self.config
        return (obj.name, obj.mjcf, c.robot, c.timestep, c.camera_size, c.camera_fovy)

    def _cameras_at(self, placement: Placement) -> list[CameraSpec]:
        kw = {}
        if self.config.camera_size is not None:
            kw["size"] = self.config.camera_size
        if self.config.camera_fovy is not None:
            kw["fovy"] = self.config.camera_fovy
        return default_cameras(placement, **kw)

    def _place(self, index: int, placement: Placement) -> Scene:
        scene = self._load_scene(index)
        _, local_pos, local_quat, _ = self._scenes[index]
        q = placement.quat
        p = np.empty(3)
        mujoco.mju_rotVecQuat(p, local_pos, q)
        out = np.empty(4)
        mujoco.mju_mulQuat(out, q, local_quat)
        scene.set_root_pose(placement.pos + p, out)
        scene.placement = placement
        return scene

    def _initialize_episode(self, rng: np.random.Generator, options: dict) -> None:
        """Draw the object, its pose, the cameras and the initial joint state."""
        cfg, r = self.config, self.config.randomization
        if "object_index" in options:
            index = int(options["object_index"])
            if not 0 <= index < len(self.pool):
                raise ValueError(f"object_index {index} outside the pool of {len(self.pool)}")
        else:
            index = int(rng.integers(len(self.pool)))
        nominal = default_placement()
        offset = rng.uniform(-1, 1, 2) * r.object_pos_range
        yaw = nominal.yaw + rng.uniform(-1, 1) * r.object_yaw_range
        placement = Placement(nominal.pos + np.array([offset[0], offset[1], 0.0]), yaw)
        scene = self._place(index, placement)
        self.scene = scene
        self.object_index = index
        obj = scene.obj
        j = obj.joint
        q0 = float(rng.uniform(0.0, r.initial_q_range * j.upper)) if r.initial_q_range else 0.0
        scene.reset(rng, q0)
        self.cameras: list[CameraSpec] = randomize_cameras(
            self._cameras_at(placement), rng, self.camera_noise
        )
        m, d = scene.model, scene.data
        self._target_lut = np.zeros(m.nbody, dtype=np.int8)
        self._target_lut[scene.target_body_ids] = 1
        # part geometry in the moving body's frame (the scene carries it with the part, so
        # this holds for any initial opening)
        bid = scene.target_body_id
        rot = d.xmat[bid].reshape(3, 3)
        hp, hq = scene.handle_world()
        self._handle_local = (hp - d.xpos[bid]) @ rot
        inv = np.empty(4)
        mujoco.mju_negQuat(inv, d.xquat[bid].copy())
        self._handle_quat_local = np.empty(4)
        mujoco.mju_mulQuat(self._handle_quat_local, inv, np.asarray(hq, dtype=np.float64))
        self._center_local = (scene.part_center_world() - d.xpos[bid]) @ rot
        self._normal_local = scene.front_normal_world() @ rot
        jw = scene.joint_world()
        onehot = np.zeros(3)
        onehot[int(jw.type)] = 1.0
        self._joint_static = np.concatenate([onehot, jw.axis, jw.pivot])
        self.joint_type = JointType(int(jw.type))
        rc = cfg.reward
        revolute = self.joint_type == JointType.REVOLUTE
        self._bonus_threshold = rc.bonus_door if revolute else min(rc.bonus_drawer, 0.95 * j.upper)
        self._success_threshold = rc.success_door if revolute else rc.success_drawer
        if obj.params and "success_threshold" in obj.params:  # a user object's own line
            self._success_threshold = float(obj.params["success_threshold"])
        self._bonus_paid = False
        self.tracker = PointTracker(self.tracker_config, scene.target_body_ids, self.cameras)
        self.tracker.reset(m, d, rng)
        self._caster = IncrementalCaster(self.cameras) if cfg.incremental_cast else None
        self._tracks_initial: np.ndarray | None = None

    def evaluate(self) -> dict[str, Any]:
        """Task state: joint state, success."""
        d = self.scene.data
        q = float(d.qpos[self.scene.target_qpos_adr])
        dq = float(d.qvel[self.scene.target_dof_adr])
        return {"q": q, "dq": dq, "success": bool(q > self._success_threshold)}

    def part_frame(self) -> tuple[np.ndarray, np.ndarray]:
        """Current handle centre ``(3,)`` and outward front normal ``(3,)`` (world)."""
        d, bid = self.scene.data, self.scene.target_body_id
        rot = d.xmat[bid].reshape(3, 3)
        return d.xpos[bid] + rot @ self._handle_local, rot @ self._normal_local

    def reward_inputs(self) -> tuple:
        """``(approach, front normal, grasp centre, handle centre, q, bonus threshold,
        bonus paid)`` of the current state: the arguments of ``task_reward``."""
        d, s = self.scene.data, self.scene
        sid = s.robot.ee_site_id
        handle, normal = self.part_frame()
        return (
            d.site_xmat[sid][2::3],
            normal,
            d.site_xpos[sid],
            handle,
            float(d.qpos[s.target_qpos_adr]),
            self._bonus_threshold,
            self._bonus_paid,
        )

    def compute_dense_reward(self) -> RewardTerms:
        """The paper's task reward of the current state (pays the bonus at most once).

        ``step`` computes the same terms for a batch of environments (``step_envs``)."""
        a, n, g, h, q, thr, paid = self.reward_inputs()
        terms = task_reward(
            a, n, g, h, np.float64(q), np.float64(thr), np.bool_(paid), self.config.reward
        )
        self._bonus_paid = bool(terms.bonus_paid)
        return terms

    # -- observations ----------------------------------------------------------------
    def _proprio_into(self, out: np.ndarray) -> None:
        s = self.scene
        d, bid = s.data, s.target_body_id
        s.robot.proprio_into(d, out)  # the robot's 2 J + 10, then the part centre
        centre = self._proprio_layout.part_center
        out[centre] = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ self._center_local

    def _privileged_into(self, out: np.ndarray) -> None:
        s = self.scene
        d, bid = s.data, s.target_body_id
        hq = np.empty(4)
        mujoco.mju_mulQuat(hq, d.xquat[bid], self._handle_quat_local)
        out[PRIVILEGED.joint] = self._joint_static
        out[PRIVILEGED.q] = d.qpos[s.target_qpos_adr]
        out[PRIVILEGED.dq] = d.qvel[s.target_dof_adr]
        out[PRIVILEGED.handle_pos] = d.xpos[bid] + d.xmat[bid].reshape(3, 3) @ self._handle_local
        out[PRIVILEGED.handle_quat] = -hq if hq[0] < 0 else hq

    def proprioception(self) -> np.ndarray:
        """A fresh ``proprio`` observation group of the current state."""
        out = np.empty(len(self._proprio_names), np.float32)
        self._proprio_into(out)
        return out

    def privileged_state(self) -> np.ndarray:
        """A fresh ``privileged`` observation group of the current state."""
        out = np.empty(len(PRIVILEGED_NAMES), np.float32)
        self._privileged_into(out)
        return out

    def _pointcloud_into(
        self, cloud: np.ndarray, mask: np.ndarray, rng: np.random.Generator
    ) -> None:
        s, cfg = self.scene, self.config
        if self._caster is not None:
            pc = self._caster.render(s.model, s.data, rng, self.camera_noise, self.sensor)
        else:
            pc = render_point_cloud(
                s.model, s.data, self.cameras, rng, self.camera_noise, sensor=self.sensor
            )
        if len(pc) == 0:  # nothing in view: an all-zero cloud with an empty mask
            cloud[:] = 0.0
            mask[:] = 0
            return
        idx = downsample(pc.xyz, cfg.num_points, rng)
        cloud[:, :3] = pc.xyz[idx]
        cloud[:, 3:] = pc.rgb[idx]
        mask[:] = self._target_lut[pc.body_id[idx]]

    def render_pointcloud(self, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """A fresh ``(P, 6)`` cloud and ``(P,)`` target mask of the current state, whatever
        ``obs_mode`` is (the evaluation harness gives every method the first one)."""
        p = self.config.num_points
        cloud, mask = np.empty((p, 6), np.float32), np.empty(p, np.int8)
        self._pointcloud_into(cloud, mask, rng)
        return cloud, mask

    def _observe_into(self, out: dict[str, np.ndarray]) -> None:
        """Write the current observation into ``out``'s arrays (one per group)."""
        rng = self.np_random
        tracks = self.tracker.observe(self.scene.data, rng, self.scene.model)
        if self._tracks_initial is None:
            self._tracks_initial = tracks.astype(np.float32)
        out["tracks"][:] = tracks
        out["tracks_initial"][:] = self._tracks_initial
        self._proprio_into(out["proprio"])
        self._privileged_into(out["privileged"])
        if self.config.obs_mode == "pointcloud":
            self._pointcloud_into(out["pointcloud"], out["pointcloud_mask"], rng)

    def _observe(self) -> dict[str, np.ndarray]:
        """A fresh observation of the current state."""
        out = self._alloc_obs()
        self._observe_into(out)
        return out

    # -- gymnasium API ---------------------------------------------------------------
    def reset(self, *, seed: int | None = None, options: dict | None = None):
        """Start an episode.

        Args:
            seed: seeds ``self.np_random`` (all randomness of the episode comes from it).
            options: ``{"object_index": i}`` picks pool object ``i`` instead of a random one.

        Returns:
            ``(obs, info)``; ``info`` names the object and its true joint type.
        """
        super().reset(seed=seed)
        self._initialize_episode(self.np_random, dict(options or {}))
        self._t = 0
        self._success_run = 0
        self._needs_reset = False
        self._observe_into(self._obs_buf)
        ev = self.evaluate()
        info = {
            "object_name": self.scene.obj.name,
            "object_index": self.object_index,
            "object_kind": self.scene.obj.kind,
            "joint_type": int(self.joint_type),
            "q": ev["q"],
            "success": ev["success"],
        }
        return {k: v.copy() for k, v in self._obs_buf.items()}, info

    def _check_action(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        a = np.asarray(action, dtype=np.float64).reshape(-1)
        if a.shape != (9,):
            raise ValueError(f"action must have 9 values (pos 3, quat 4, fingers 2), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError(f"action must be finite, got {a}")
        a = np.clip(a, ACTION_LOW, ACTION_HIGH)
        n = np.linalg.norm(a[3:7])
        if n < 1e-6:
            raise ValueError("action quaternion (entries 3..6) must not be zero")
        return a[:3], a[3:7] / n, a[7:9]

    # -- the step, in the parts that step_envs runs for a batch --------------------------
    def use_observation_buffer(self, rows: dict[str, np.ndarray]) -> None:
        """Write observations into ``rows`` (one array per group, e.g. a vector env's row
        views) from now on, instead of this environment's own buffer."""
        self._obs_buf = rows

    def begin_step(self, action) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The checked action (position, unit quaternion, fingers) of a step.

        Raises:
            RuntimeError: the episode has ended (or was never reset).
            ValueError: a malformed action.
        """
        if self._needs_reset:
            raise RuntimeError("step() on an ended episode (or before reset()); call reset()")
        return self._check_action(action)

    def advance(self, checked: tuple[np.ndarray, np.ndarray, np.ndarray]) -> bool:
        """Set the robot's targets and run one control step of physics; returns whether
        the physics faulted (the episode then needs a reset)."""
        s = self.scene
        s.robot.set_targets(s.data, *checked)  # checked by begin_step: finite, unit, in bounds
        self._t += 1
        if s.step(self.config.control_substeps):
            self._needs_reset = True
            return True
        return False

    @property
    def out_of_time(self) -> bool:
        """Whether the episode has run ``episode_length`` control steps."""
        return self._t >= self.config.episode_length

    @property
    def success_threshold(self) -> float:
        """Opening (rad or m) past which the episode counts as a success."""
        return self._success_threshold

    def write_observation(self) -> None:
        """Observe the current state into the observation buffer."""
        self._observe_into(self._obs_buf)

    def end_step(self, bonus_paid: bool, ended: bool) -> None:
        """Record the step's reward bookkeeping; ``ended``: the episode needs a reset."""
        self._bonus_paid = bool(bonus_paid)
        if ended:
            self._needs_reset = True

    def step(self, action):
        r = step_envs([self], [action])
        obs = {k: v.copy() for k, v in self._obs_buf.items()}
        if r["fault"][0]:  # obs: the last observation before the fault
            info = {
                "fault": True,
                "fault_reason": self.scene.last_fault,
                "success": False,
                "q": math.nan,
                "reward_rot": 0.0,
                "reward_dist": 0.0,
                "reward_succ": 0.0,
            }
            return obs, 0.0, True, False, info
        info = {"fault": False, "success": bool(r["success"][0])}
        info.update(
            {k: float(r[k][0]) for k in ("q", "dq", "reward_rot", "reward_dist", "reward_succ")}
        )
        info["bonus_paid"] = bool(r["bonus_paid"][0])
        return (obs, float(r["reward"][0]), bool(r["terminated"][0]), bool(r["truncated"][0]), info)

    def render(self):
        """An RGB image ``(H, W, 3)`` uint8 of the scene (``render_mode="rgb_array"``)."""
        if self.render_mode is None:
            gym.logger.warn("render() called without render_mode='rgb_array'")
            return None
        if self.scene is None:
            raise RuntimeError("render() before reset()")
        h, w = self.config.render_size
        if not rendering_available():
            raise RuntimeError(
                "render() needs a display or headless GL: set MUJOCO_GL=egl (or osmesa) "
                "before MuJoCo is imported"
            )
        if self._renderer is None or self._renderer_model is not self.scene.model:
            if self._renderer is not None:
                self._renderer.close()
            self._renderer = mujoco.Renderer(self.scene.model, h, w)
            self._renderer_model = self.scene.model
        cam = mujoco.MjvCamera()
        cam.lookat[:] = self.scene.placement.pos + np.array([0.0, 0.0, 0.5])
        cam.distance, cam.azimuth, cam.elevation = 2.4, -25.0, -25.0
        self._renderer.update_scene(self.scene.data, camera=cam)
        return self._renderer.render().copy()

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


_STEP_FLOATS = ("reward", "q", "dq", "reward_rot", "reward_dist", "reward_succ")
_STEP_FLAGS = ("fault", "success", "terminated", "truncated", "bonus_paid")


def step_envs(envs: Sequence[OpenPartEnv], actions: Sequence) -> dict[str, np.ndarray]:
    """Step environments in lock step: every action is checked first, then each robot
    acts and its physics runs, then one batched reward call covers them all, and each
    environment writes its observation into its buffer in place (the parts are the
    environment's ``begin_step``, ``advance``, ``write_observation`` and ``end_step``).

    The environments must share one reward configuration (a vector env's do). A physics
    fault leaves that environment's buffer at its last observation.

    Returns:
        ``(N,)`` arrays: ``reward``, ``q``, ``dq`` (NaN on a fault), ``reward_rot``,
        ``reward_dist``, ``reward_succ`` and the flags ``fault``, ``success``,
        ``terminated``, ``truncated``, ``bonus_paid``; and ``"terms"``, the unweighted
        reward terms by name (``hiddenkin.envs.rewards.TASK_TERMS``, 0 on a fault), which
        a wrapper extends with its own terms and re-weights
        (``hiddenkin.envs.rewards.weighted_sum``).
    """
    n = len(envs)
    checked = [e.begin_step(actions[i]) for i, e in enumerate(envs)]
    floats, flags = np.zeros((len(_STEP_FLOATS), n)), np.zeros((len(_STEP_FLAGS), n), bool)
    out = dict(zip(_STEP_FLOATS, floats, strict=True)) | dict(zip(_STEP_FLAGS, flags, strict=True))
    vecs, extra = np.zeros((4, n, 3)), np.zeros((2, n))
    inputs = [*vecs, out["q"], extra[0], extra[1].astype(bool)]
    for i, e in enumerate(envs):
        if e.advance(checked[i]):
            out["fault"][i] = out["terminated"][i] = True
            out["q"][i] = out["dq"][i] = math.nan
            continue
        out["truncated"][i] = e.out_of_time
        for arr, v in zip(inputs, e.reward_inputs(), strict=True):
            arr[i] = v
        out["dq"][i] = e.scene.data.qvel[e.scene.target_dof_adr]
        out["success"][i] = out["q"][i] > e.success_threshold
        e.write_observation()
    live = ~out["fault"]
    terms = task_reward(*inputs, envs[0].config.reward)
    for k, v in (
        ("reward", terms.reward),
        ("reward_rot", terms.rot),
        ("reward_dist", terms.dist),
        ("reward_succ", terms.succ),
    ):
        out[k] = np.where(live, v, 0.0)
    out["bonus_paid"] = live & terms.bonus_paid
    out["terms"] = {k: np.where(live, v, 0.0) for k, v in terms.named().items()}
    for i in np.flatnonzero(live):
        e = envs[i]
        e._success_run = e._success_run + 1 if out["success"][i] else 0
        out["terminated"][i] = (
            e.config.terminate_on_success and e._success_run >= e.config.success_hold
        )
        envs[i].end_step(terms.bonus_paid[i], out["terminated"][i] or out["truncated"][i])
    return out
