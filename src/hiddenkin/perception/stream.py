"""The RGB-D path one frame at a time: what a robot's control loop runs on its camera.

:class:`RGBDStream` takes the first frame with a handle pixel or a part mask, the
intrinsics and the camera pose (:meth:`RGBDStream.start`): it segments the part once
(:class:`~hiddenkin.perception.segment.HandlePixelSegmenter` or the mask, checked by
:func:`~hiddenkin.perception.segment.check_mask`), lifts it to 3D, keeps its front face and
reduces it to ``M`` points by farthest-point sampling (:func:`~hiddenkin.perception.track.
part_cloud`). Every later frame (:meth:`RGBDStream.step`) is registered by the same
:class:`~hiddenkin.perception.track.PartTracker` that :func:`~hiddenkin.perception.track.
track_sequence` runs offline, so the stream's tracks are the offline tracker's on the same
frames, bit for bit. Each :class:`StreamFrame` also carries the scene cloud a point-cloud
policy reads: the part's ``M`` points where the registration puts them, and the rest of
the frame near the part reduced by farthest-point sampling, with colours and a part mask.

More cameras (``views``: each with its intrinsics and pose, given at :meth:`RGBDStream.
start`, its frames at every step) add to the scene cloud only: their pixels where the
registered part mask reprojects (at the depth it predicts) are the part's, the others near
the part the scene's, so that the cloud sees the part and the hand from several sides, as
the simulated cameras the students are trained with do. The tracks stay the first
camera's.

Only frame 0 and the latest frame are held; nothing of the simulator is imported.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hiddenkin.perception.geometry import (
    backproject_pixels,
    farthest_point_sampling,
    project,
    to_world,
    within_radius,
)
from hiddenkin.perception.segment import HandlePixelSegmenter, check_mask
from hiddenkin.perception.sequence import Intrinsics, RGBDSequence, SequenceError
from hiddenkin.perception.track import FrameReport, PartTracker, TrackConfig

__all__ = ["StreamConfig", "StreamFrame", "FrameSequence", "RGBDStream", "check_frame"]


@dataclass(frozen=True)
class StreamConfig:
    """Settings of the stream.

    Attributes:
        track: the tracker (``points`` is ``M``, the part's points and tracks).
        part_points: the scene cloud's points of the part: the first frame's masked
            points, handle included (the tracks keep the front face only), farthest-point
            sampled and moved by each frame's registration.
        cloud_points: points of the scene cloud besides the part's (farthest-point
            sampled from the frame's points near the part).
        cloud_stride: use every this many pixels (rows and columns) for the scene cloud.
        workspace: the scene cloud keeps the frame's points within this distance of the
            part's bounding box (m): the cabinet around the part and the hand near it.
        mask_dilate: pixels around the part's reprojected mask that do not count as
            scene (its edges' mixed depth readings).
        upright: the part's front stands upright in the world (z up), as a cabinet's
            does: the handle frame's normal is levelled and a bar's direction snapped to
            the front's vertical or horizontal (:meth:`RGBDStream.handle_pose`). The
            student reads the handle frame as its training gave it, exactly: a bar
            direction 9 degrees off (the noisy depth's estimate) turned its first
            rotation command from 0.05 to -0.40.
        observed_part: the part's points are those the cameras see where the registered
            part lies (within 2.5 cm of its points), not the first frame's points moved by
            the registration: what a hand hides is missing, as in the students'
            ray-cast clouds (fewer than 30 seen: the registered ones).
        min_height: drop the scene cloud's points below this world height (m; ``None``:
            keep all): the floor or the table the robot stands on, which the students'
            training clouds never hold (the simulated cameras do not see the world's own
            geoms); over half the scene points near a cabinet were floor.
    """

    track: TrackConfig = field(default_factory=lambda: TrackConfig(points=500))
    part_points: int = 512
    cloud_points: int = 512
    cloud_stride: int = 4
    workspace: float = 0.4
    mask_dilate: int = 2
    upright: bool = True
    min_height: float | None = None
    observed_part: bool = False

    def __post_init__(self) -> None:
        if self.part_points < 3:
            raise ValueError(f"StreamConfig.part_points must be >= 3, got {self.part_points}")
        if self.cloud_points < 1:
            raise ValueError(f"StreamConfig.cloud_points must be >= 1, got {self.cloud_points}")
        if self.cloud_stride < 1:
            raise ValueError(f"StreamConfig.cloud_stride must be >= 1, got {self.cloud_stride}")
        if not self.workspace > 0:
            raise ValueError(f"StreamConfig.workspace must be > 0, got {self.workspace}")
        if self.mask_dilate < 0:
            raise ValueError(f"StreamConfig.mask_dilate must be >= 0, got {self.mask_dilate}")


@dataclass(frozen=True)
class StreamFrame:
    """What one frame gives.

    Attributes:
        t: frame number (0 for the first).
        tracks: ``(M, 3)`` world positions of the part's points, NaN where the
            registration cannot vouch for a point (the offline tracker's row ``t``).
        part: ``(M, 3)`` world positions of all the part's points under the frame's
            registration (the last good one on a lost frame).
        cloud: ``(R + Q, 6)`` the scene cloud: world xyz (m), rgb in ``[0, 1]``; the
            part's ``R`` points (``StreamConfig.part_points``, handle included) first.
        cloud_mask: ``(R + Q,)`` bool, the part's points.
        report: the registration's diagnostics (``None`` for frame 0).
        ms: wall time of the stages (``segment`` and ``fps`` at frame 0, ``icp`` and
            ``fps`` after).
    """

    t: int
    tracks: np.ndarray
    part: np.ndarray
    cloud: np.ndarray
    cloud_mask: np.ndarray
    report: FrameReport | None
    ms: dict[str, float]


class FrameSequence(RGBDSequence):
    """An :class:`RGBDSequence` that grows by :meth:`append` and holds frame 0 and the
    latest frame only (what :class:`PartTracker` reads); depth is kept in metres."""

    def __init__(self, intrinsics: Intrinsics, camera_pose: np.ndarray, source: str = "stream"):
        super().__init__(intrinsics, camera_pose, 0, source, self._read)
        self._frames: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def append(self, color: np.ndarray, depth_m: np.ndarray) -> int:
        """Add the next frame (``(H, W, 3)`` uint8, ``(H, W)`` float32 metres, NaN where
        there is no reading); returns its number."""
        t = self.num_frames
        self._frames[t] = (color, depth_m)
        for old in [k for k in self._frames if 0 < k < t]:
            del self._frames[old]
        self.num_frames = t + 1
        return t

    def _held(self, t: int) -> tuple[np.ndarray, np.ndarray]:
        if t not in self._frames:
            raise SequenceError(f"{self.source}: frame {t} is not held (frame 0 and the last)")
        return self._frames[t]

    def _read(self, kind: str, t: int):
        if kind == "mask":
            return None
        if kind == "color":
            return self._held(t)[0]
        d = self._held(t)[1]  # depth_raw of a metric frame: its units
        return np.nan_to_num(np.rint(d / self.intrinsics.depth_scale)).astype(np.uint16)

    def depth_m(self, t: int) -> np.ndarray:
        return self._held(t)[1]


def check_frame(rgb, depth, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray]:
    """A frame as the stream reads it: ``(H, W, 3)`` uint8 colour and ``(H, W)`` float32
    metric depth with NaN where there is no reading.

    ``depth`` is either integer depth units (``intr.depth_scale`` metres each, 0 = no
    reading, as a RealSense gives it) or float metres (0, NaN or inf = no reading).
    Raises a one-line ``ValueError`` naming what is wrong.
    """
    h, w = intr.height, intr.width
    rgb, depth = np.asarray(rgb), np.asarray(depth)
    if rgb.shape != (h, w, 3):
        raise ValueError(f"rgb must be ({h}, {w}, 3) as the intrinsics say, got {rgb.shape}")
    if depth.shape != (h, w):
        raise ValueError(f"depth must be ({h}, {w}) as the intrinsics say, got {depth.shape}")
    if rgb.dtype != np.uint8:
        raise ValueError(f"rgb must be uint8, got {rgb.dtype}")
    if np.issubdtype(depth.dtype, np.integer):
        d = depth.astype(np.float32) * np.float32(intr.depth_scale)
    elif np.issubdtype(depth.dtype, np.floating):
        d = depth.astype(np.float32, copy=True)
    else:
        raise ValueError(f"depth must be integer units or float metres, got {depth.dtype}")
    d[~np.isfinite(d) | (d <= 0)] = np.nan
    if not np.isfinite(d).any():
        raise ValueError("depth has no reading anywhere (all zero, NaN or inf)")
    return rgb, d


def _check_pose(camera_pose, what: str) -> np.ndarray:
    pose = np.asarray(camera_pose, dtype=np.float64)
    if pose.shape != (4, 4) or not np.isfinite(pose).all():
        raise ValueError(f"{what} must be a finite 4x4 matrix, got shape {pose.shape}")
    r = pose[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
        raise ValueError(f"{what}: the rotation block is not a rotation")
    return pose


def _nearest_reading(depth: np.ndarray, r: int, c: int, radius: int) -> tuple[int, int]:
    """The pixel nearest ``(r, c)`` within ``radius`` that has a depth reading."""
    h, w = depth.shape
    r0, c0 = max(r - radius, 0), max(c - radius, 0)
    win = depth[r0 : min(r + radius + 1, h), c0 : min(c + radius + 1, w)]
    ok = np.argwhere(np.isfinite(win))
    if len(ok) == 0:
        raise ValueError(f"handle pixel ({c}, {r}): no depth reading at or near it")
    d = (ok[:, 0] + r0 - r) ** 2 + (ok[:, 1] + c0 - c) ** 2
    rr, cc = ok[int(np.argmin(d))]
    return int(rr + r0), int(cc + c0)


def _mat_to_quat(r: np.ndarray) -> np.ndarray:
    """Unit wxyz quaternion (``w >= 0``) of a rotation matrix."""
    tr = np.trace(r)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [0.25 * s, (r[2, 1] - r[1, 2]) / s, (r[0, 2] - r[2, 0]) / s, (r[1, 0] - r[0, 1]) / s]
    else:
        i = int(np.argmax(np.diag(r)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(max(1.0 + r[i, i] - r[j, j] - r[k, k], 1e-12))
        q = [0.0] * 4
        q[0] = (r[k, j] - r[j, k]) / s
        q[1 + i] = 0.25 * s
        q[1 + j] = (r[j, i] + r[i, j]) / s
        q[1 + k] = (r[k, i] + r[i, k]) / s
    q = np.asarray(q, dtype=np.float64)
    q /= np.linalg.norm(q)
    return -q if q[0] < 0 else q


_VIEW_DEPTH_TOL = 0.03
"""How far (m) a view's depth may be from the depth the registered part predicts at its
pixel for the pixel to be the part's."""


_FRONT_BEHIND, _FRONT_BEFORE = 0.02, 0.15
"""The part's masked readings kept for its cloud: from this far behind its front to this
far before it (m; a handle stands out a few centimetres)."""

_VIEW_PART_RADIUS = 0.025
"""A view's pixel on the part's reprojected outline is the part's only within this
distance (m) of the registered part's points (the cameras' calibrations disagree by
about 1.5 cm): the cabinet's top and sides beside the outline stay the scene's."""

_MIN_OBSERVED = 30
"""Fewer observed part points than this (the part hidden): the registered ones stand in."""

_VIEW_REF_POINTS = 2000
"""At most this many registered part points are compared with a view's (a stride)."""


def _dilate(mask: np.ndarray, k: int) -> np.ndarray:
    """``mask`` grown by ``k`` pixels in every direction (a square; wrapping at the
    image's edges as ``np.roll`` does); ``k = 0``: unchanged."""
    if not k:
        return mask
    grown = mask.copy()
    for dr in range(-k, k + 1):
        for dc in range(-k, k + 1):
            grown |= np.roll(np.roll(mask, dr, 0), dc, 1)
    return grown


class RGBDStream:
    """The part's tracks and the scene cloud, one frame at a time (module docstring)."""

    def __init__(self, config: StreamConfig | None = None) -> None:
        self.config = config or StreamConfig()
        self.seq: FrameSequence | None = None
        self.tracker: PartTracker | None = None
        self.handle_pixel: tuple[int, int] | None = None

    def start(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        target,
        intrinsics: Intrinsics,
        camera_pose: np.ndarray,
        views=(),
        handle_pixel=None,
    ) -> StreamFrame:
        """Segment the part in the first frame and sample its points.

        Args:
            rgb: ``(H, W, 3)`` uint8.
            depth: ``(H, W)`` depth units or metres (:func:`check_frame`).
            target: ``(x, y)`` a pixel on the handle (column, row), or an ``(H, W)`` bool
                mask of the part.
            intrinsics: the depth image's intrinsics (colour registered to depth).
            camera_pose: ``(4, 4)`` camera-to-world (OpenCV axes).
            views: more cameras for the scene cloud, ``(rgb, depth, intrinsics,
                camera_pose)`` each (module docstring); :meth:`step` then takes their
                frames in the same order.
            handle_pixel: ``(x, y)`` with a mask ``target``: the handle pixel that
                places the handle (:meth:`handle_pose`), as it does without a mask.
        """
        if not isinstance(intrinsics, Intrinsics):
            raise ValueError(f"intrinsics must be an Intrinsics, got {type(intrinsics).__name__}")
        pose = _check_pose(camera_pose, "camera_pose")
        rgb, d = check_frame(rgb, depth, intrinsics)
        self._views = []
        for i, v in enumerate(views):
            if len(v) != 4:
                raise ValueError(f"view {i}: expected (rgb, depth, intrinsics, camera_pose)")
            vi, vp = v[2], _check_pose(v[3], f"view {i}: camera_pose")
            if not isinstance(vi, Intrinsics):
                raise ValueError(f"view {i}: intrinsics must be an Intrinsics")
            self._views.append((vi, vp))
        view_frames = self._view_frames([v[:2] for v in views])
        self.seq = FrameSequence(intrinsics, pose)
        self.seq.append(rgb, d)
        t0 = time.perf_counter()
        mask = self._segment(target, d, intrinsics)
        if handle_pixel is not None and self.handle_pixel is None:
            self.handle_pixel = self._check_pixel(handle_pixel, intrinsics)
        t1 = time.perf_counter()
        self.tracker = PartTracker(self.seq, mask, self.config.track)
        t2 = time.perf_counter()
        # the frame-0 part pixels in 3D: their reprojection marks the part in later frames
        rows, cols = np.nonzero(mask & np.isfinite(d))
        pts = backproject_pixels(d, intrinsics, rows, cols).astype(np.float64)
        # the mask's readings far behind or before the part's front are the sensor's
        # flying pixels at its outline (between the front and what is behind it): the
        # farthest-point sampling picked them first
        off = self._front_offset(pts)
        band = (off > -_FRONT_BEHIND) & (off < _FRONT_BEFORE)
        if band.sum() >= 3:
            pts, rows, cols = pts[band], rows[band], cols[band]
        self._mask_pts = pts
        keep = farthest_point_sampling(self._mask_pts, min(self.config.part_points, len(rows)))
        self._cloud_part = self._mask_pts[keep]
        self._cloud_part_rgb = rgb[rows[keep], cols[keep]] / 255.0
        frame = self._frame(0, np.eye(4), rgb, d, None, view_frames)
        ms = {"segment": 1000 * (t1 - t0), "fps": 1000 * (t2 - t1) + frame.ms["fps"]}
        return StreamFrame(**{**frame.__dict__, "ms": ms})

    def _front_normal(self) -> np.ndarray:
        """The part's front's outward normal (camera frame, toward the camera)."""
        src_n = self.tracker.src_n
        n = np.nanmedian(src_n, 0) if np.isfinite(src_n).all(1).any() else np.array([0, 0, -1.0])
        n = n / np.linalg.norm(n)
        return -n if n @ self.tracker.src.mean(0) > 0 else n

    def _front_offset(self, pts: np.ndarray) -> np.ndarray:
        """``(K,)`` how far (m) each camera-frame point stands out of the part's front."""
        n = self._front_normal()
        return pts @ n - np.median(self.tracker.src @ n)

    def _segment(self, target, depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
        arr = np.asarray(target)
        if arr.ndim == 2:
            if arr.shape != depth.shape:
                raise ValueError(
                    f"the part mask must be ({intr.height}, {intr.width}), got {arr.shape}"
                )
            self.handle_pixel = None
            return check_mask(arr.astype(bool), depth, "the part mask")
        x, y = self._check_pixel(arr, intr, "target")
        self.handle_pixel = (x, y)
        try:
            return HandlePixelSegmenter((x, y)).segment(self.seq)
        except ValueError as e:  # the segmenter names a command-line flag
            msg = str(e).replace(f"--mask-from handle-pixel {x},{y}", f"handle pixel ({x}, {y})")
            raise ValueError(msg) from None

    @staticmethod
    def _check_pixel(pixel, intr: Intrinsics, what: str = "handle_pixel") -> tuple[int, int]:
        arr = np.asarray(pixel)
        if arr.shape != (2,) or not np.isfinite(arr.astype(float)).all():
            expected = "a handle pixel (x, y) or an (H, W) mask" if what == "target" else "(x, y)"
            raise ValueError(f"{what} must be {expected}, got shape {arr.shape}")
        x, y = (int(round(float(v))) for v in arr)
        if not (0 <= x < intr.width and 0 <= y < intr.height):
            raise ValueError(
                f"handle pixel ({x}, {y}) is outside the {intr.width} x {intr.height} image"
            )
        return x, y

    def _view_frames(self, frames) -> list[tuple[np.ndarray, np.ndarray]]:
        if len(frames) != len(self._views):
            raise ValueError(f"expected frames of {len(self._views)} views, got {len(frames)}")
        out = []
        for i, ((rgb, depth), (intr, _)) in enumerate(zip(frames, self._views, strict=True)):
            try:
                out.append(check_frame(rgb, depth, intr))
            except ValueError as e:
                raise ValueError(f"view {i}: {e}") from None
        return out

    def step(self, rgb: np.ndarray, depth: np.ndarray, views=()) -> StreamFrame:
        """Register the next frame (``views``: the other cameras' ``(rgb, depth)``)."""
        if self.tracker is None or self.seq is None:
            raise RuntimeError("RGBDStream.step before start")
        rgb, d = check_frame(rgb, depth, self.seq.intrinsics)
        view_frames = self._view_frames(list(views))
        t = self.seq.append(rgb, d)
        t0 = time.perf_counter()
        rep = self.tracker.step(t)
        icp = 1000 * (time.perf_counter() - t0)
        transform = self.tracker.last_good
        frame = self._frame(t, transform, rgb, d, rep, view_frames)
        return StreamFrame(**{**frame.__dict__, "ms": {"icp": icp, "fps": frame.ms["fps"]}})

    def _frame(self, t, transform, rgb, depth, rep, view_frames=()) -> StreamFrame:
        """The tracks and the scene cloud of frame ``t`` under ``transform``."""
        cfg, tr, intr = self.config, self.tracker, self.seq.intrinsics
        pose = self.seq.camera_pose
        t0 = time.perf_counter()
        part_cam = tr.src @ transform[:3, :3].T + transform[:3, 3]
        cloud_cam = self._cloud_part @ transform[:3, :3].T + transform[:3, 3]
        rows, cols, inside = project(cloud_cam, intr)
        part_rgb = np.where(inside[:, None], rgb[rows, cols] / 255.0, self._cloud_part_rgb)
        # the frame's other points near the part, off the part's reprojected mask
        mp = self._mask_pts @ transform[:3, :3].T + transform[:3, 3]
        mr, mc, ok = project(mp, intr)
        # where the frame sees something well before the part (the hand, the arm), that
        # is the scene's: the fingers at the handle stay in the cloud
        z = depth[mr, mc]
        ok &= ~(z < mp[:, 2] - _VIEW_DEPTH_TOL)
        on_part = np.zeros(depth.shape, bool)
        on_part[mr[ok], mc[ok]] = True
        on_part = _dilate(on_part, cfg.mask_dilate)
        s = cfg.cloud_stride
        sub = depth[::s, ::s]
        rr, cc = np.nonzero(np.isfinite(sub) & ~on_part[::s, ::s])
        rr, cc = rr * s, cc * s
        pts = backproject_pixels(depth, intr, rr, cc).astype(np.float64)
        lo, hi = part_cam.min(0) - cfg.workspace, part_cam.max(0) + cfg.workspace
        near = ((pts > lo) & (pts < hi)).all(1)
        pts, rr, cc = pts[near], rr[near], cc[near]
        part_w, rest_w = to_world(cloud_cam, pose), to_world(pts, pose)
        rest_rgb = rgb[rr, cc] / 255.0
        part = to_world(part_cam, pose)  # the registered part, its mask and box (world)
        if cfg.observed_part or view_frames:
            mask_w = to_world(mp, pose)
            lo_w, hi_w = part.min(0) - cfg.workspace, part.max(0) + cfg.workspace
        if cfg.min_height is not None:
            above = rest_w[:, 2] >= cfg.min_height
            rest_w, rest_rgb = rest_w[above], rest_rgb[above]
        if cfg.observed_part:  # the part as the frame sees it, not the registration
            on, off, on_c, off_c = self._view_points(rgb, depth, intr, pose, mask_w, lo_w, hi_w)
            if len(on) >= _MIN_OBSERVED:
                part_w, part_rgb, rest_w, rest_rgb = on, on_c, off, off_c
        if view_frames:
            parts, prgb, rests, rrgb = [part_w], [part_rgb], [rest_w], [rest_rgb]
            for (vrgb, vd), (vi, vp) in zip(view_frames, self._views, strict=True):
                on, off, on_c, off_c = self._view_points(vrgb, vd, vi, vp, mask_w, lo_w, hi_w)
                parts.append(on)
                prgb.append(on_c)
                rests.append(off)
                rrgb.append(off_c)
            part_w, part_rgb = np.concatenate(parts), np.concatenate(prgb)
            rest_w, rest_rgb = np.concatenate(rests), np.concatenate(rrgb)
            if len(part_w) > cfg.part_points:
                idx = farthest_point_sampling(part_w, cfg.part_points)
                part_w, part_rgb = part_w[idx], part_rgb[idx]
        if len(rest_w):
            idx = farthest_point_sampling(rest_w, min(cfg.cloud_points, len(rest_w)))
            rest_w, rest_rgb = rest_w[idx], rest_rgb[idx]
        xyz = np.concatenate([part_w, rest_w])
        cloud = np.concatenate([xyz, np.concatenate([part_rgb, rest_rgb])], 1)
        mask = np.zeros(len(cloud), bool)
        mask[: len(part_w)] = True
        ms = {"fps": 1000 * (time.perf_counter() - t0)}
        return StreamFrame(t, tr.world_points(t), part, cloud, mask, rep, ms)

    def _view_points(self, rgb, depth, intr, pose, mask_w, lo, hi):
        """One more camera's points in the world box ``[lo, hi]``: those where the
        registered part mask ``mask_w`` reprojects at the depth it predicts (the part's)
        and the others, with their colours."""
        cfg = self.config
        cam = (mask_w - pose[:3, 3]) @ pose[:3, :3]
        mr, mc, ok = project(cam, intr)
        z = depth[mr, mc]
        ok &= np.isfinite(z) & (np.abs(z - cam[:, 2]) < _VIEW_DEPTH_TOL)
        on_part = np.zeros(depth.shape, bool)
        on_part[mr[ok], mc[ok]] = True
        grown = _dilate(on_part, max(cfg.mask_dilate, 1))
        s = cfg.cloud_stride
        sub = depth[::s, ::s]
        rr, cc = np.nonzero(np.isfinite(sub))
        rr, cc = rr * s, cc * s
        pts = to_world(backproject_pixels(depth, intr, rr, cc).astype(np.float64), pose)
        near = ((pts > lo) & (pts < hi)).all(1)
        if cfg.min_height is not None:
            near &= pts[:, 2] >= cfg.min_height
        pts, rr, cc = pts[near], rr[near], cc[near]
        part = grown[rr, cc]
        if part.any():  # the outline's dilation reaches past the part: keep what is near it
            ref = mask_w[:: max(1, len(mask_w) // _VIEW_REF_POINTS)]
            cand = np.flatnonzero(part)
            part[cand[~within_radius(pts[cand], ref, _VIEW_PART_RADIUS)]] = False
        col = rgb[rr, cc] / 255.0
        return pts[part], pts[~part], col[part], col[~part]

    def handle_pose(self, band: float = 0.01) -> tuple[np.ndarray, np.ndarray]:
        """The handle's position and frame in the first frame (world; wxyz), as the
        simulated task's handle frame has them: x the front's outward normal (toward the
        camera), z the long direction of what stands out of the front near the handle (a
        bar), or the world's vertical in the front's plane where nothing does (a knob, a
        recessed pull).

        The position is the handle pixel lifted by its depth (the nearest reading within
        6 pixels), or with a mask the centroid of the part's pixels that stand out of the
        front the most. ``band``: how far a point must stand out of the front (m).
        """
        if self.tracker is None or self.seq is None:
            raise RuntimeError("RGBDStream.handle_pose before start")
        pose, intr = self.seq.camera_pose, self.seq.intrinsics
        src_n = self.tracker.src_n
        n = np.nanmedian(src_n, 0) if np.isfinite(src_n).all(1).any() else np.array([0, 0, -1.0])
        n = n / np.linalg.norm(n)
        centre = self.tracker.src.mean(0)
        if n @ centre > 0:  # the normal faces the camera
            n = -n
        up_cam = pose[:3, :3].T @ np.array([0.0, 0.0, 1.0])
        upright = self.config.upright
        if upright:  # an upright front: its normal is level
            level = n - (n @ up_cam) * up_cam
            if np.linalg.norm(level) > 0.5:
                n = level / np.linalg.norm(level)
            else:  # a front facing up or down is not upright: nothing to snap to
                upright = False
        pts = self._mask_pts
        height = pts @ n - np.median(self.tracker.src @ n)
        if self.handle_pixel is not None:
            x, y = self.handle_pixel
            depth = self.seq.depth_m(0)
            r0, c0 = _nearest_reading(depth, y, x, 6)
            h = backproject_pixels(depth, intr, np.array([r0]), np.array([c0]))[0]
            h = h.astype(np.float64)
        else:
            top = height > max(0.6 * np.percentile(height, 99), band)
            h = pts[top].mean(0) if top.any() else centre
        near = (np.linalg.norm(pts - h, axis=1) < 0.12) & (height > band)
        z = up_cam
        if near.sum() >= 10:
            q = pts[near] - pts[near].mean(0)
            q = q - np.outer(q @ n, n)
            z = np.linalg.svd(q, full_matrices=False)[2][0]
            if z @ up_cam < 0:
                z = -z
            if upright:  # a bar stands vertical (z up) or horizontal (z = up x normal)
                vert = up_cam - (up_cam @ n) * n
                vert = vert / np.linalg.norm(vert)
                horiz = np.cross(vert, n)
                z = vert if abs(z @ vert) >= abs(z @ horiz) else horiz
        z = z - (z @ n) * n
        if np.linalg.norm(z) < 1e-6:  # vertical front: any in-plane direction
            z = np.cross(n, [1.0, 0.0, 0.0])
        z = z / np.linalg.norm(z)
        r_cam = np.stack([n, np.cross(z, n), z], 1)
        r = pose[:3, :3] @ r_cam
        return to_world(h, pose), _mat_to_quat(r)

    @property
    def registration_sigma(self) -> float:
        """The error a frame's tracks share (m; :attr:`PartTracker.registration_sigma`)."""
        return 0.0 if self.tracker is None else self.tracker.registration_sigma
