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

from hiddenkin.perception.record import Camera, RecordConfig, believed_pose, place_camera
from hiddenkin.perception.record import target_mask as render_mask
from hiddenkin.perception.sequence import RGBDSequence, SequenceError
from hiddenkin.perception.track import PartTracker, TrackConfig

__all__ = ["LiveTrackConfig", "LiveSequence", "RenderedTracks"]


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
