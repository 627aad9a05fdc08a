"""The RGB-D path in the loop: tracks from the rendered depth of a running environment.

:class:`RenderedTracks` stands a recording camera (:func:`hiddenkin.perception.record.
place_camera`, the same placement, depth noise and calibration bias as ``hiddenkin
record``) in front of the environment's object, segments the target part in the first
frame from MuJoCo's segmentation (the mask a recording writes) and registers it to every
later frame with :class:`hiddenkin.perception.track.PartTracker` as the episode runs. Its
tracks replace the simulated point tracker's ``obs["tracks"]`` in the estimation harness
(``hiddenkin eval estimation --tracker icp``): world frame as the camera's calibration
believes it, NaN where the registration cannot vouch for a point.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hiddenkin.perception.record import (
    Camera,
    RecordConfig,
    _look_at_pose,
    believed_pose,
    place_camera,
)
from hiddenkin.perception.record import target_mask as render_mask
from hiddenkin.perception.sequence import RGBDSequence, SequenceError
from hiddenkin.perception.track import PartTracker, TrackConfig

__all__ = ["LiveTrackConfig", "LiveSequence", "RenderedTracks", "SimulatedCamera", "StreamTracks"]


@dataclass(frozen=True)
class LiveTrackConfig:
    """The camera and tracker of the loop.

    Attributes:
        camera: image size, placement, depth noise and calibration bias (only the camera
            fields of :class:`~hiddenkin.perception.record.RecordConfig` are read).
        track: the tracker; ``points`` is ``M``, the number of tracks a method sees.
    """

    camera: RecordConfig = field(default_factory=lambda: RecordConfig(width=320, height=240))
    track: TrackConfig = field(default_factory=lambda: TrackConfig(points=500))


class LiveSequence(RGBDSequence):
    """An :class:`RGBDSequence` that grows as frames are rendered; it holds frame 0 and
    the latest frame only (what :class:`PartTracker` reads)."""

    def __init__(self, intrinsics, camera_pose: np.ndarray, source: str = "live") -> None:
        super().__init__(intrinsics, camera_pose, 0, source, self._read)
        self._frames: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray | None]] = {}

    def append(self, color: np.ndarray, depth: np.ndarray, mask: np.ndarray | None = None):
        """Add the next frame (``(H, W, 3)`` uint8, ``(H, W)`` uint16 depth units)."""
        t = self.num_frames
        self._frames[t] = (color, depth, mask)
        for old in [k for k in self._frames if 0 < k < t]:
            del self._frames[old]
        self.num_frames = t + 1
        return t

    def _read(self, kind: str, t: int):
        if t not in self._frames:
            raise SequenceError(f"{self.source}: frame {t} is not held (frame 0 and the last)")
        color, depth, mask = self._frames[t]
        return {"color": color, "depth": depth, "mask": mask}[kind]


class RenderedTracks:
    """Tracks of the target part from a camera rendering the environment each step.

    Call :meth:`start` after the environment's reset and :meth:`step` after each of its
    steps; both return ``(M, 3)`` world tracks. :meth:`close` frees the renderer. Where
    the placed camera does not see the target part in the first frame (``blind``), every
    track of the episode is NaN: the methods get no motion evidence, as a real camera
    pointed past the part would give them, instead of the run stopping.
    """

    def __init__(self, config: LiveTrackConfig | None = None) -> None:
        self.config = config or LiveTrackConfig()
        self.camera: Camera | None = None
        self.tracker: PartTracker | None = None
        self.seq: LiveSequence | None = None
        self.blind = False

    def start(self, env, rng: np.random.Generator) -> np.ndarray:
        """A new episode: place the camera, render frame 0, segment and sample the part."""
        self.close()
        cfg = self.config
        scene = env.scene
        self.camera = place_camera(scene, cfg.camera, rng)
        self.rng = rng
        rgb, raw, seg = self.camera.capture(scene.data, rng)
        pose = believed_pose(self.camera.pose(), cfg.camera, rng)
        self.seq = LiveSequence(self.camera.intrinsics, pose, f"live:{scene.obj.name}")
        mask = render_mask(seg, scene.model, scene.target_body_ids)
        self.seq.append(rgb, raw, mask)
        self.blind = not mask.any()
        if self.blind:  # the camera does not see the part: no track is vouched for
            return self._nan()
        self.tracker = PartTracker(self.seq, mask, cfg.track)
        return self.tracker.world_points(0)

    def _nan(self) -> np.ndarray:
        return np.full((self.config.track.points, 3), np.nan)

    def step(self, env) -> np.ndarray:
        """Render and register the environment's current frame."""
        if self.camera is None or self.seq is None:
            raise RuntimeError("RenderedTracks.step before start")
        if self.tracker is None:  # blind episode (start found no part in view)
            return self._nan()
        rgb, raw, _ = self.camera.capture(env.scene.data, self.rng)
        t = self.seq.append(rgb, raw)
        self.tracker.step(t)
        return self.tracker.world_points(t)

    @property
    def registration_sigma(self) -> float:
        """Median inlier RMSE of this episode's registrations so far (m)."""
        return 0.0 if self.tracker is None else self.tracker.registration_sigma

    def close(self) -> None:
        if self.camera is not None:
            self.camera.close()
        self.camera = self.tracker = self.seq = None


RGBD_CAMERA = RecordConfig(
    width=320, height=240, robot="franka", sensor="d455", part_span=1.2, shadows=False
)
"""The closed loop's camera: 320 x 240, the D455's depth errors, at the Franka's recording
offset and backed off only for parts over 1.2 m across (about 1.2 m from the part; at the
recording's 0.5 m a door stood 2.6 m away, where the D455's noise tore its front apart
and the handle-pixel segmentation kept 59 pixels of it). Without shadows: the colour
image costs a tenth, the depth is the same, and the students' training clouds carry
the material colours, unshaded."""


class SimulatedCamera:
    """A RealSense-like camera in a simulated task: frames as :class:`hiddenkin.perception.
    stream.RGBDStream` and :class:`hiddenkin.deploy.Deployment` take them from a real one.

    :meth:`start` places the recording camera (:func:`~hiddenkin.perception.record.
    place_camera`: placement, depth sensor model, depth noise) in front of the
    environment's object and gives the first frame, the pixel a person would click (the
    true handle centre projected into the image), the intrinsics and the pose the
    calibration believes, and the same of the environment's configured cameras (the
    views the students' clouds are cast from); :meth:`frame` renders the current state.
    After :meth:`start`, :attr:`part_mask` is the first frame's mask of the part as a
    promptable segmenter (SAM 2, prompted by the click) would give it: the renderer's
    segmentation of the part's geoms, its pixels with a depth reading.
    """

    def __init__(self, camera: RecordConfig | None = None, views: bool = True) -> None:
        self.config = camera or RGBD_CAMERA
        self.use_views = bool(views)
        self.camera: Camera | None = None
        self.views: list[Camera] = []
        self.rng: np.random.Generator | None = None
        self.part_mask: np.ndarray | None = None

    def start(self, env, rng: np.random.Generator):
        """``(rgb, depth, handle_pixel, intrinsics, camera_pose, views)`` of the first
        frame; ``depth`` in the intrinsics' units (uint16, 0 = no reading); ``views``: the
        environment's configured cameras (``env.cameras``, the students' training views)
        rendered at the same size and field of view, ``(rgb, depth, intrinsics,
        camera_pose)`` each (empty with ``views=False``)."""
        self.close()
        scene = env.scene
        self.camera = place_camera(scene, self.config, rng)
        self.rng = rng
        rgb, raw, seg = self.camera.capture(scene.data, rng)
        self.part_mask = render_mask(seg, scene.model, scene.target_body_ids) & (raw > 0)
        true_pose = self.camera.pose()
        pose = believed_pose(true_pose, self.config, rng)
        handle = scene.handle_world()[0]
        p = true_pose[:3, :3].T @ (np.asarray(handle, float) - true_pose[:3, 3])
        k = self.camera.intrinsics
        pixel = (int(round(k.fx * p[0] / p[2] + k.cx)), int(round(k.fy * p[1] / p[2] + k.cy)))
        views = []
        if self.use_views:
            for spec in getattr(env, "cameras", []):
                cam = Camera(scene.model, _look_at_pose(spec.pos, spec.lookat), self.config)
                self.views.append(cam)
                vr, vd, _ = cam.capture(scene.data, rng, segmentation=False)
                views.append((vr, vd, cam.intrinsics, believed_pose(cam.pose(), self.config, rng)))
        return rgb, raw, pixel, k, pose, views

    def frame(self, env) -> tuple[np.ndarray, np.ndarray, list]:
        """``(rgb, depth, views)`` of the environment's current state (``views``: the
        configured cameras' ``(rgb, depth)``)."""
        if self.camera is None:
            raise RuntimeError("SimulatedCamera.frame before start")
        data = env.scene.data
        rgb, raw, _ = self.camera.capture(data, self.rng, segmentation=False)
        views = [c.capture(data, self.rng, segmentation=False)[:2] for c in self.views]
        return rgb, raw, views

    def close_views(self) -> None:
        """Stop rendering the configured cameras: :meth:`frame` gives the tracking
        camera's frame alone (its ``views`` empty)."""
        for c in self.views:
            c.close()
        self.views = []

    def close(self) -> None:
        for c in [self.camera, *self.views]:
            if c is not None:
                c.close()
        self.camera, self.views = None, []


class StreamTracks:
    """Tracks of the target part as a robot gets them (a ``TrackSource`` of the
    estimation harness): a :class:`SimulatedCamera` with the depth sensor model, the part
    segmented in the first frame (``segment``: from the clicked handle pixel, or the
    part's mask, :attr:`SimulatedCamera.part_mask`), farthest-point sampled,
    and registered to every frame by :class:`hiddenkin.perception.stream.RGBDStream`, the
    code :class:`hiddenkin.deploy.Deployment` runs. Its first frame's scene cloud
    replaces the simulator's (:meth:`cloud`); after it the configured cameras are no
    longer rendered (the tracks are the tracking camera's alone, the views' frames would
    only cost: four renders a step instead of one). Where the segmentation fails (the pixel
    sees no handle), every track of the episode is NaN and :attr:`error` says why."""

    def __init__(
        self, camera: RecordConfig | None = None, stream=None, segment: str = "handle-pixel"
    ) -> None:
        from hiddenkin.perception.stream import RGBDStream, StreamConfig

        if segment not in ("mask", "handle-pixel"):
            raise ValueError(f"segment must be mask or handle-pixel, got {segment!r}")
        self.segment = segment
        self.camera = SimulatedCamera(camera)
        self.stream_config = stream or StreamConfig()
        self._make = RGBDStream
        self.stream = None
        self.error: str | None = None
        self._cloud: tuple[np.ndarray, np.ndarray] | None = None
        self.ms: list[dict[str, float]] = []

    def start(self, env, rng: np.random.Generator) -> np.ndarray:
        rgb, raw, pixel, intr, pose, views = self.camera.start(env, rng)
        self.stream = self._make(self.stream_config)
        self.error, self.ms = None, []
        try:
            target = self.camera.part_mask if self.segment == "mask" else pixel
            f = self.stream.start(rgb, raw, target, intr, pose, handle_pixel=pixel)
            cloud = f
            if views:  # the first cloud sees with every camera; the tracks need one
                first = self._make(self.stream_config)
                cloud = first.start(rgb, raw, target, intr, pose, views, handle_pixel=pixel)
        except ValueError as e:
            self.error, self.stream, self._cloud = str(e), None, None
            return self._nan()
        finally:
            self.camera.close_views()  # later frames: the tracking camera alone
        self._cloud = (cloud.cloud.astype(np.float32), cloud.cloud_mask.astype(np.int8))
        self.ms.append(f.ms)
        return f.tracks

    def cloud(self) -> tuple[np.ndarray, np.ndarray] | None:
        """The first frame's scene cloud ``(Q, 6)`` and part mask ``(Q,)`` (``None``
        where the segmentation failed)."""
        return self._cloud

    def _nan(self) -> np.ndarray:
        return np.full((self.stream_config.track.points, 3), np.nan)

    def step(self, env) -> np.ndarray:
        rgb, raw, views = self.camera.frame(env)
        if self.stream is None:
            return self._nan()
        f = self.stream.step(rgb, raw, views)
        self.ms.append(f.ms)
        return f.tracks

    @property
    def registration_sigma(self) -> float:
        return 0.0 if self.stream is None else self.stream.registration_sigma

    def close(self) -> None:
        self.camera.close()
