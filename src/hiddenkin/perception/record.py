"""Simulated RGB-D recordings: the scripted expert opens objects in the environment while a
static camera records colour, depth (with the environment's depth noise) and the target
mask, in the sequence-folder format (:mod:`hiddenkin.perception.sequence`).

Each sequence also holds ``truth.json`` (the true joint in the world frame, the opening per
frame, the true camera pose) and ``sim_tracks.npz``: the environment's simulated point
tracker on the same frames, for a side-by-side comparison of the two tracking paths.

The camera stands in front of and above the object (about 0.65 m above the part, as in
the paper's hardware setup), jittered per episode like the environment's cameras; the pose
written to ``camera_pose.json`` carries the environment's calibration bias (the camera
believes it is slightly elsewhere). MuJoCo's own renderer makes the images (it needs
``MUJOCO_GL=egl`` or a display).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiddenkin.perception.sequence import Intrinsics, write_frame, write_meta
from hiddenkin.sim.depth_sensor import DepthSensorModel, pixel_rays, sensor_preset

__all__ = [
    "RecordConfig",
    "Camera",
    "place_camera",
    "believed_pose",
    "target_mask",
    "record_episode",
    "record_split",
    "recording_objects",
]


CAMERA_OFFSETS: dict[str, tuple[float, float, float]] = {
    "gripper": (1.0, 0.0, 0.65),
    "franka": (0.8, 0.7, 0.6),
}
"""The default camera position per robot, relative to the part centre (object frame, m).
Straight in front of a door the Franka's arm hid 55-75% of the face once it reached the
handle (riddle_010: 26-46% of the tracks vouched for before the door moved, the door
typed prismatic); from 0.7 m to the side 67-91% stayed in view and it came out revolute."""


@dataclass(frozen=True)
class RecordConfig:
    """What a recording holds.

    Attributes:
        width, height: image size (pixels).
        fovy: vertical field of view (degrees).
        steps: control steps per episode (at most).
        every: record every this many control steps once the hand holds the handle
            (frame 0 is the state after reset, before the hand moves).
        hold: steps recorded after the expert is done.
        robot: ``"gripper"`` or ``"franka"``.
        depth_noise: depth noise std at 1 m (m), growing with depth squared (the
            environment's ``CameraNoise.depth_sigma``).
        camera_offset: camera position relative to the part centre, object frame (m;
            the object front faces +x), for a part up to ``part_span`` across; the camera
            backs off in proportion for larger parts, so that the part and its motion stay
            in view. Default (``None``): :data:`CAMERA_OFFSETS` of the robot: straight in
            front for the floating gripper; for the Franka, off to the side, where its arm
            (which reaches the handle from straight in front) hides little of the part.
        part_span: see ``camera_offset`` (m).
        pose_jitter: per-episode camera position jitter (m) and look-at jitter (rad).
        calib_bias: per-episode calibration bias std: translation (m), rotation (rad).
        max_depth: readings beyond this are 0 (no reading), as a depth sensor's range.
        sensor: a stereo depth camera's errors (``hiddenkin.sim.depth_sensor``: noise
            growing with depth, disparity quantisation, dropout, flying pixels) applied to
            each rendered depth image before ``depth_noise``; a preset name (``"d455"``)
            is accepted. ``None``: off.
        shadows: render the colour image with the lights' shadows; without, a frame
            costs a tenth (0.56 s to 0.06 s at 320 x 240 on the software renderer) and
            its depth is the same (the shadows touch the colours only).
    """

    width: int = 640
    height: int = 480
    fovy: float = 58.0
    steps: int = 160
    every: int = 2
    hold: int = 6
    robot: str = "gripper"
    depth_noise: float = 0.002
    camera_offset: tuple[float, float, float] | None = None
    part_span: float = 0.5
    pose_jitter: tuple[float, float] = (0.02, 0.02)
    calib_bias: tuple[float, float] = (0.003, 0.003)
    max_depth: float = 4.0
    sensor: DepthSensorModel | None = None
    shadows: bool = True

    def __post_init__(self) -> None:
        if isinstance(self.sensor, str):
            object.__setattr__(self, "sensor", sensor_preset(self.sensor))
        if self.width < 16 or self.height < 16:
            raise ValueError("--size must be at least 16x16")
        if self.steps < 1 or self.every < 1:
            raise ValueError("--steps and --every must be >= 1")
        if self.robot not in ("gripper", "franka"):
            raise ValueError(f"--robot must be gripper or franka, got {self.robot!r}")
        if self.camera_offset is None:
            object.__setattr__(self, "camera_offset", CAMERA_OFFSETS[self.robot])


def recording_objects(split: str, limit: int | None) -> list:
    """Objects of a split (``val_door``, ``riddle``, ...); ArticuRiddle evenly spaced."""
    from hiddenkin.assets import load_split

    if split == "riddle":
        objs = load_split("riddle")
        if limit is not None and limit < len(objs):
            idx = np.unique(np.linspace(0, len(objs) - 1, limit).round().astype(int))
            objs = [objs[i] for i in idx]
        return objs
    return load_split(split, limit)


def _look_at_pose(pos: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``(4, 4)`` camera-to-world, OpenCV axes, looking from ``pos`` at ``target``."""
    z = target - pos
    z = z / np.linalg.norm(z)
    x = np.cross(z, np.array([0.0, 0.0, 1.0]))
    x /= np.linalg.norm(x)
    y = np.cross(z, x)
    pose = np.eye(4)
    pose[:3, :3] = np.stack([x, y, z], 1)
    pose[:3, 3] = pos
    return pose


def _rotvec(v: np.ndarray) -> np.ndarray:
    a = float(np.linalg.norm(v))
    if a < 1e-12:
        return np.eye(3)
    k = v / a
    kx = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(a) * kx + (1 - np.cos(a)) * kx @ kx


class Camera:
    """A MuJoCo renderer at a fixed pose with OpenCV intrinsics (:func:`place_camera`)."""

    def __init__(self, model, pose: np.ndarray, cfg: RecordConfig) -> None:
        import mujoco

        from hiddenkin.envs.task import rendering_available

        if not rendering_available():
            raise ValueError(
                "rendering the RGB-D camera needs a display or headless GL: set "
                "MUJOCO_GL=egl (or osmesa)"
            )
        self._mj = mujoco
        self.cfg = cfg
        model.vis.global_.offwidth = max(model.vis.global_.offwidth, cfg.width)
        model.vis.global_.offheight = max(model.vis.global_.offheight, cfg.height)
        self.renderer = mujoco.Renderer(model, cfg.height, cfg.width)
        if not cfg.shadows:
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = 0
        self.cam = mujoco.MjvCamera()
        self.cam.type = mujoco.mjtCamera.mjCAMERA_FREE
        fwd = pose[:3, 2]
        dist = 1.0
        self.cam.lookat[:] = pose[:3, 3] + dist * fwd
        self.cam.distance = dist
        self.cam.azimuth = float(np.degrees(np.arctan2(fwd[1], fwd[0])))
        self.cam.elevation = float(np.degrees(np.arcsin(np.clip(fwd[2], -1, 1))))
        model.vis.global_.fovy = cfg.fovy
        self.intrinsics = Intrinsics.from_fov(cfg.width, cfg.height, cfg.fovy)
        self.model = model
        self._sensor = cfg.sensor if cfg.sensor is not None and cfg.sensor.enabled else None
        if self._sensor is not None:
            k = self.intrinsics
            self._rays = pixel_rays(k.fx, k.fy, k.cx, k.cy, cfg.height, cfg.width)

    def pose(self) -> np.ndarray:
        """The camera pose the renderer used (OpenCV axes): the midpoint of the scene's two
        stereo eyes (each is ``ipd / 2`` to the side; a mono image is rendered between)."""
        eyes = self.renderer.scene.camera
        fwd, up = np.array(eyes[0].forward, float), np.array(eyes[0].up, float)
        y = -up
        x = np.cross(y, fwd)
        p = np.eye(4)
        p[:3, :3] = np.stack([x, y, fwd], 1)
        p[:3, 3] = 0.5 * (np.array(eyes[0].pos, float) + np.array(eyes[1].pos, float))
        return p

    def render(self, data, segmentation: bool = True):
        """Colour, depth and (``segmentation``; else ``None``) MuJoCo's segmentation
        image of the scene's state: one update of the scene, rendered up to three ways."""
        r = self.renderer
        r.update_scene(data, camera=self.cam)
        rgb = r.render().copy()
        r.enable_depth_rendering()
        depth = r.render().copy()
        r.disable_depth_rendering()
        seg = None
        if segmentation:
            r.enable_segmentation_rendering()
            seg = r.render().copy()
            r.disable_segmentation_rendering()
        return rgb, depth, seg

    def capture(self, data, rng: np.random.Generator, segmentation: bool = True):
        """One frame as a depth sensor gives it: ``(H, W, 3)`` uint8 colour, ``(H, W)``
        uint16 depth in ``depth_scale`` units with the configured sensor errors and noise
        (0 beyond ``max_depth`` or without a surface), and MuJoCo's segmentation image
        (``None`` without ``segmentation``)."""
        cfg = self.cfg
        rgb, depth, seg = self.render(data, segmentation)
        if self._sensor is not None:  # MuJoCo's depth is along the optical axis
            exact = np.where(depth > cfg.max_depth, 0.0, depth)
            depth = self._sensor.apply(exact, rng, self._rays).astype(depth.dtype)
        noisy = depth + rng.normal(0, 1, depth.shape) * cfg.depth_noise * depth**2
        raw = np.rint(noisy / self.intrinsics.depth_scale)
        raw[(depth <= 0) | (depth > cfg.max_depth)] = 0
        return rgb, np.clip(raw, 0, 65535).astype(np.uint16), seg

    def close(self) -> None:
        self.renderer.close()


def place_camera(scene, cfg: RecordConfig, rng: np.random.Generator) -> Camera:
    """The recording camera of a scene: in front of and above the target part at
    ``cfg.camera_offset`` (backed off for a large part), jittered by ``cfg.pose_jitter``."""
    centre = scene.part_center_world()
    m = scene.model
    geoms = np.isin(m.geom_bodyid, scene.target_body_ids)
    span = 2 * float(m.geom_rbound[geoms].max()) if geoms.any() else cfg.part_span
    off = scene.placement.dir_to_world(np.asarray(cfg.camera_offset, float))
    off = off * max(1.0, span / cfg.part_span)
    pos = centre + off + rng.normal(0, cfg.pose_jitter[0], 3)
    look = centre + rng.normal(0, cfg.pose_jitter[1] * np.linalg.norm(off), 3)
    return Camera(scene.model, _look_at_pose(pos, look), cfg)


def believed_pose(true_pose: np.ndarray, cfg: RecordConfig, rng: np.random.Generator):
    """The camera pose a calibration believes: ``true_pose`` with a random bias
    (``cfg.calib_bias``: translation std in m, rotation std in rad)."""
    bias = np.eye(4)
    bias[:3, :3] = _rotvec(rng.normal(0, cfg.calib_bias[1], 3))
    bias[:3, 3] = rng.normal(0, cfg.calib_bias[0], 3)
    believed = true_pose.copy()
    believed[:3, :3] = bias[:3, :3] @ true_pose[:3, :3]
    believed[:3, 3] = true_pose[:3, 3] + bias[:3, 3]
    return believed


def target_mask(seg: np.ndarray, model, target_bodies: np.ndarray) -> np.ndarray:
    """``(H, W)`` bool: the pixels of MuJoCo's segmentation image ``seg`` that show a geom
    of ``target_bodies``."""
    import mujoco

    geom = seg[..., 1] == int(mujoco.mjtObj.mjOBJ_GEOM)
    ids = np.where(geom, seg[..., 0], -1)
    lut = np.zeros(model.ngeom + 1, dtype=bool)
    lut[:-1] = np.isin(model.geom_bodyid, target_bodies)
    return lut[ids]


def record_episode(
    obj, out: Path, cfg: RecordConfig, seed: int, split: str = "", index: int = 0
) -> dict:
    """Record one scripted-expert episode of ``obj`` into the folder ``out``.

    Returns:
        The ``truth.json`` content.
    """
    from hiddenkin.articulation.tracks import save_tracks
    from hiddenkin.envs.config import OpenPartConfig
    from hiddenkin.envs.episode import env_steps, run_episode
    from hiddenkin.envs.task import OpenPartEnv
    from hiddenkin.experts.scripted import ScriptedExpert
    from hiddenkin.sim.tracking import TrackerConfig

    env = OpenPartEnv(
        OpenPartConfig(
            robot=cfg.robot,
            objects=(obj,),
            obs_mode="state",
            num_tracks=128,
            tracker=TrackerConfig(num_points=128, visibility_tol=0.06),
            episode_length=cfg.steps,
            terminate_on_success=False,
        ),
        max_objects=None,
    )
    obs, info = env.reset(seed=seed)
    rng = np.random.default_rng([seed, 7])
    scene = env.scene
    expert = ScriptedExpert(scene)
    cam = place_camera(scene, cfg, rng)
    out.mkdir(parents=True, exist_ok=True)
    qs, tracks, true_pose = [], [], None
    frame, since, done_at, held = 0, 0, None, False

    def capture(obs: dict, q: float) -> None:
        nonlocal frame, true_pose
        rgb, raw, seg = cam.capture(scene.data, rng)
        if true_pose is None:
            true_pose = cam.pose()
        mask = target_mask(seg, scene.model, scene.target_body_ids) if frame == 0 else None
        write_frame(out, frame, rgb, raw, mask)
        qs.append(float(q))
        tracks.append(np.asarray(obs["tracks"], np.float32))
        frame += 1

    def observe(t: int, s) -> None:
        """A frame every ``every`` steps from the grasp on, ``hold`` steps past done."""
        nonlocal since, done_at, held
        if s.fault:
            return
        if expert.phase in ("close", "open", "done"):
            since += 1
        if expert.phase == "done" and done_at is None:
            done_at = t
        held = done_at is not None and t > done_at + cfg.hold
        if not held and since > 0 and since % cfg.every == 0:
            capture(s.obs, s.q)

    try:
        capture(obs, info["q"])
        run_episode(
            env_steps(env),
            lambda _obs: np.concatenate(expert.act()),
            cfg.steps,
            obs=obs,
            stop=lambda _s: held,
            observers=(observe,),
        )
    finally:
        cam.close()
        env.close()
    believed = believed_pose(true_pose, cfg, rng)
    jw = scene.joint_world()
    from hiddenkin.articulation.joints import JointType

    truth = {
        "object": obj.name,
        "split": split,
        "index": index,
        "seed": seed,
        "kind": obj.kind,
        "joint": {
            "type": JointType(int(jw.type)).name.lower(),
            "axis": np.asarray(jw.axis, float).tolist(),
            "pivot": np.asarray(jw.pivot, float).tolist(),
        },
        "q": qs,
        "every": cfg.every,
        "camera_pose_true": true_pose.tolist(),
        "success": bool(env.evaluate()["success"]) if frame else False,
    }
    write_meta(out, cam.intrinsics, believed, truth)
    save_tracks(out / "sim_tracks.npz", np.stack(tracks))
    return truth


def record_split(
    split: str, out: str | Path, limit: int | None, cfg: RecordConfig, seed: int = 0, log=print
) -> list[Path]:
    """Record one episode per object of a split into ``out/<split>_<index>/``."""
    objs = recording_objects(split, limit)
    root = Path(out)
    done = []
    for i, obj in enumerate(objs):
        folder = root / f"{split}_{i:03d}"
        if (folder / "truth.json").exists():
            done.append(folder)
            continue
        truth = record_episode(obj, folder, cfg, seed * 1_000_003 + i, split, i)
        log(
            f"{folder}: {truth['object']} ({truth['joint']['type']}), "
            f"{len(truth['q'])} frames, final opening {truth['q'][-1]:.3f}"
        )
        done.append(folder)
    (root / "index.json").write_text(json.dumps([str(p.name) for p in done]))
    return done
