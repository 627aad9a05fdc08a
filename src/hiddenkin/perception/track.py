"""Point tracks of the target part from an RGB-D sequence (the paper's real-world path).

1. Segment the part in the first image (a mask file, a handle pixel, or SAM 2).
2. Lift the mask to 3D, keep the moving front face by the local surface-normal test
   (:func:`hiddenkin.perception.geometry.front_face`) and reduce it to ``M`` points by
   farthest-point sampling.
3. Register the initial part cloud to every later frame's cloud (cropped to a workspace
   box around the part), always from frame 0 (no compounding drift), warm-started from the
   previous frame's transform extrapolated at constant velocity. Registration is trimmed
   (coarse-to-fine correspondence distances) and occlusion-aware: source points that the
   predicted pose puts behind a closer surface (the hand) or off the image are left out of
   the fit.
4. The tracks are the registered positions of the initial points in the world frame, NaN
   where the registration cannot vouch for a point: off the image, no depth reading there,
   a surface in front of it (occluded) or none near it, or the whole frame when too few
   points found a correspondence.

Every point of a frame moves by one transform, so the tracks' errors are one shared rigid
error per frame; the tracks file records its size (``registration_sigma``, the median
inlier RMSE of the registrations) so that the belief treats them as such
(``BeliefConfig.shared_sigma``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hiddenkin.perception.geometry import (
    backproject,
    backproject_pixels,
    farthest_point_sampling,
    front_face,
    pixel_normals,
    project,
    to_world,
)
from hiddenkin.perception.register import (
    RegistrationConfig,
    RegistrationResult,
    make_registrar,
)
from hiddenkin.perception.sequence import RGBDSequence, SequenceError

__all__ = [
    "TrackConfig",
    "FrameReport",
    "TrackResult",
    "PartTracker",
    "track_sequence",
    "part_cloud",
]


@dataclass(frozen=True)
class TrackConfig:
    """Settings of the tracker.

    Attributes:
        points: ``M``, points kept by farthest-point sampling.
        crop_margin: the workspace of a frame: points within this distance of the bounding
            box of the part where the warm start puts it (m); bounds the motion between
            two frames the registration can follow.
        pixel_stride: use every this many pixels of a frame (rows and columns) for its
            cloud; the cloud is voxel-downsampled afterwards anyway.
        front_face: apply the front-face normal test to the mask.
        face_band: half thickness of the front face (m).
        registration: the registration settings.
        occlusion_tol: a point counts as occluded (or as not on the observed surface) when
            the depth at its pixel differs from its own by more than this (m).
        vouch_dist: a point farther than this from the surface observed at its pixel is
            not vouched for (m); raised to ``3 * depth_noise * z^2`` at depth ``z``.
        depth_noise: the sensor's depth noise std at 1 m (m), growing with depth squared.
        min_fitness: a frame whose registration fits fewer source points than this share
            is lost: all its tracks are NaN and the next frame starts from the last good
            transform.
        extrapolate: also register from the constant-velocity prediction (besides the
            previous transform); the candidate that explains the frame best is kept.
        colour_tol: colour difference (mean absolute RGB in [0, 1]) at which a point's
            photometric cost saturates.
        search_steps: in-plane translation steps (m) of the photometric refinement that
            follows the registration (coarse to fine; empty to skip).
        max_view_angle: a point whose surface normal turns more than this from the camera
            (degrees) is not vouched for and not registered: the face is seen edge-on or
            from behind (a door opened past the view), and the surface the camera sees
            there is another one (its edge, its inner side).
        register_points: the registration aligns the first this many of the ``M`` points
            (0: all); farthest-point order makes any prefix an even spread over the part,
            and one rigid transform needs far fewer than the tracks' ``M``.
        cost_points: the projective cost that picks and refines the candidate poses reads
            the first this many points (0, the default: all). On 12 recorded sequences a
            1000-point cost halved the time again but turned one door's axis 77 deg off
            and typed another prismatic; the registration's prefix changed nothing.
        colour_offset: the photometric cost compares colours after removing one offset
            per channel, the median difference over the points the pose sees: a face that
            turns changes its shading as a whole, which says nothing about where it is.
            Compared colour for colour, on a recorded door hinged along a horizontal edge
            (``val_door_008``, 0.29 rad open) the true pose's colour cost was 0.74 and
            that of a pose 17 cm down the face 0.18, and the tracker kept the wrong one;
            such parts were most of the recorded sequences it misestimated.
        shared_floor: the least error shared by a frame's tracks that the tracks file
            reports (m; :attr:`PartTracker.registration_sigma`): below it the errors
            that do not average out over the points (depth quantisation, the surface bias
            of a slanted view, the refinement's steps) dominate the fit's standard error.
            The sensor's noise at 1 m; it keeps a still part whose registrations carry a
            sub-millimetre bias ``fixed``.
    """

    points: int = 4000
    crop_margin: float = 0.1
    pixel_stride: int = 2
    front_face: bool = True
    face_band: float = 0.015
    registration: RegistrationConfig = field(default_factory=RegistrationConfig)
    occlusion_tol: float = 0.02
    vouch_dist: float = 0.015
    depth_noise: float = 0.002
    min_fitness: float = 0.25
    extrapolate: bool = True
    colour_tol: float = 0.15
    search_steps: tuple[float, ...] = (0.02, 0.01, 0.005)
    max_view_angle: float = 75.0
    register_points: int = 1000
    cost_points: int = 0
    colour_offset: bool = True
    shared_floor: float = 0.002

    def __post_init__(self) -> None:
        if self.points < 3:
            raise ValueError(f"--points must be >= 3, got {self.points}")
        for f in ("register_points", "cost_points"):
            v = getattr(self, f)
            if v != 0 and v < 10:
                raise ValueError(f"TrackConfig.{f} must be 0 (all points) or >= 10, got {v}")
        for f in ("crop_margin", "face_band", "occlusion_tol", "vouch_dist", "shared_floor"):
            if not getattr(self, f) > 0:
                raise ValueError(f"TrackConfig.{f} must be > 0")
        if self.pixel_stride < 1:
            raise ValueError("TrackConfig.pixel_stride must be >= 1")
        if not 0 <= self.min_fitness <= 1:
            raise ValueError("TrackConfig.min_fitness must be in [0, 1]")


@dataclass(frozen=True)
class FrameReport:
    """Registration diagnostics of one frame."""

    frame: int
    fitness: float
    """Share of the part's points the registered pose puts on the observed surface (within
    ``vouch_dist``, not occluded): the share of tracks vouched for in this frame."""
    rmse: float
    """RMS point-to-surface distance of those points (m)."""
    lost: bool
    ms: float
    """Time of the frame's tracking (crop, registration, checks), image decoding excluded."""
    cpu_ms: float = float("nan")
    """The same in this process's CPU time: what the single-threaded tracker costs a core,
    whatever else the machine is running."""

    def line(self) -> str:
        """One printable line."""
        state = "LOST" if self.lost else ""
        return (
            f"frame {self.frame:4d}  fitness {self.fitness:.3f}  inlier rmse "
            f"{self.rmse * 1000:6.2f} mm  {self.ms:6.1f} ms {state}"
        )


@dataclass(frozen=True)
class TrackResult:
    """Tracks in the ``TRACKS.npz`` layout and per-frame diagnostics.

    Attributes:
        points: ``(T+1, M, 3)`` world positions, NaN where not vouched for.
        part_points: ``(P, 3)`` the part at frame 0 (world).
        object_points: ``(Q, 3)`` the rest of the workspace crop at frame 0 (world).
        handle_pos: ``(3,)`` handle point (world) when a handle pixel was given.
        transforms: ``(T+1, 4, 4)`` camera-frame registrations (frame t from frame 0).
        registration_sigma: the error a frame's tracks share (m;
            :attr:`PartTracker.registration_sigma`).
        reports: per-frame diagnostics (frames 1..T).
    """

    points: np.ndarray
    part_points: np.ndarray
    object_points: np.ndarray
    handle_pos: np.ndarray | None
    transforms: np.ndarray
    registration_sigma: float
    reports: list[FrameReport]

    def arrays(self) -> dict[str, np.ndarray]:
        """The arrays of ``TRACKS.npz``."""
        out = {
            "points": self.points.astype(np.float32),
            "part_points": self.part_points.astype(np.float32),
            "object_points": self.object_points.astype(np.float32),
            "registration_sigma": np.float32(self.registration_sigma),
        }
        if self.handle_pos is not None:
            out["handle_pos"] = self.handle_pos.astype(np.float32)
        return out

    def save(self, path) -> None:
        """Write ``TRACKS.npz``."""
        np.savez_compressed(path, **self.arrays())


def part_cloud(
    seq: RGBDSequence, mask: np.ndarray, config: TrackConfig
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The frame-0 part points (camera frame) after the front-face test, and the crop.

    Returns:
        ``(M, 3)`` FPS part points, their ``(M, 3)`` normals (NaN where unknown) and the
        ``(Q, 3)`` other points near the part.
    """
    depth = seq.depth_m(0)
    if not np.isfinite(depth).any():
        raise SequenceError(f"{seq.source}: depth frame 0 has no reading (all zero)")
    xyz = backproject(depth, seq.intrinsics)
    valid = np.isfinite(depth)
    sel = mask & valid
    pts = xyz[sel].astype(np.float64)
    normals = pixel_normals(xyz)[sel].astype(np.float64)
    # a mask leaking onto the background: keep the depth mode of the part
    z = pts[:, 2]
    med = np.median(z)
    mad = np.median(np.abs(z - med)) + 1e-3
    near = np.abs(z - med) < max(10 * mad, 0.1)
    pts, normals = pts[near], normals[near]
    if config.front_face and np.isfinite(normals).all(-1).sum() > 50:
        _, keep = front_face(pts, normals, band=config.face_band)
        if keep.sum() >= 50:
            pts, normals = pts[keep], normals[keep]
    if len(pts) < 10:
        raise ValueError("the part mask leaves fewer than 10 points with depth")
    idx = farthest_point_sampling(pts, config.points)
    part = pts[idx]
    lo, hi = part.min(0) - 0.1, part.max(0) + 0.1
    rest = xyz[valid & ~mask].astype(np.float64)
    rest = rest[((rest > lo) & (rest < hi)).all(1)]
    if len(rest) > 4000:
        rest = rest[np.random.default_rng(0).choice(len(rest), 4000, replace=False)]
    return part, normals[idx], rest


def _crop_pixels(intr, lo: np.ndarray, hi: np.ndarray) -> tuple[slice, slice]:
    """Image rectangle covering the projection of the camera-frame box ``[lo, hi]``."""
    corners = np.array(
        [
            [x, y, z]
            for x in (lo[0], hi[0])
            for y in (lo[1], hi[1])
            for z in (max(lo[2], 0.05), max(hi[2], 0.05))
        ]
    )
    u = intr.fx * corners[:, 0] / corners[:, 2] + intr.cx
    v = intr.fy * corners[:, 1] / corners[:, 2] + intr.cy
    c0, c1 = int(max(np.floor(u.min()), 0)), int(min(np.ceil(u.max()) + 1, intr.width))
    r0, r1 = int(max(np.floor(v.min()), 0)), int(min(np.ceil(v.max()) + 1, intr.height))
    return slice(r0, max(r1, r0)), slice(c0, max(c1, c0))


class _Target:
    """One frame's cropped cloud and the depth image for the visibility test."""

    def __init__(self, depth: np.ndarray, intr, lo, hi, stride: int) -> None:
        rs, cs = _crop_pixels(intr, lo, hi)
        sub = depth[rs, cs][::stride, ::stride]
        ok = np.isfinite(sub)
        rows, cols = np.nonzero(ok)
        pts = backproject_pixels(depth, intr, rows * stride + rs.start, cols * stride + cs.start)
        inside = ((pts > lo) & (pts < hi)).all(1)
        self.points = pts[inside].astype(np.float64)
        self.depth = depth


def _visible(points: np.ndarray, depth: np.ndarray, intr, tol: float | np.ndarray) -> np.ndarray:
    """``(M,)`` bool: in the image, with a depth reading within ``tol`` of the point's own."""
    rows, cols, inside = project(points, intr)
    z_obs = depth[rows, cols]
    ok = inside & np.isfinite(z_obs)
    return ok & (np.abs(z_obs - points[:, 2]) < tol)


def _surface_residual(
    points: np.ndarray, normals: np.ndarray, depth: np.ndarray, intr, tol: float | np.ndarray
) -> np.ndarray:
    """``(M,)`` point-to-plane distance between each point and the surface observed at its
    pixel (along the point's normal; along the ray where it has none); NaN where the point
    is off the image, has no reading, or the reading is more than ``tol`` nearer or
    farther (occluded, or no surface there)."""
    rows, cols, inside = project(points, intr)
    z_obs = depth[rows, cols]
    ok = inside & np.isfinite(z_obs) & (np.abs(z_obs - points[:, 2]) < tol)
    obs = backproject_pixels(depth, intr, rows, cols).astype(np.float64)
    diff = obs - points
    r = np.abs(np.einsum("ij,ij->i", diff, np.nan_to_num(normals)))
    r = np.where(np.isfinite(normals).all(-1), r, np.abs(diff[:, 2]))
    return np.where(ok, r, np.nan)


def _apply(t: np.ndarray, pts: np.ndarray) -> np.ndarray:
    return pts @ t[:3, :3].T + t[:3, 3]


def _facing(points: np.ndarray, normals: np.ndarray, max_angle_deg: float) -> np.ndarray:
    """``(M,)`` bool: the normal faces the camera within ``max_angle_deg`` (True where a
    point has no normal)."""
    ray = points / np.linalg.norm(points, axis=1, keepdims=True)
    cos = -np.einsum("ij,ij->i", ray, normals)
    return ~np.isfinite(cos) | (cos > np.cos(np.deg2rad(max_angle_deg)))


def _tolerance(points: np.ndarray, cfg: TrackConfig, base: float | None = None) -> np.ndarray:
    """``(M,)`` tolerance ``base`` (default ``vouch_dist``) raised to three times the depth
    noise at each point's depth (m)."""
    z = points[:, 2]
    z = np.where(np.isnan(z), 1.0, z)
    return np.maximum(cfg.vouch_dist if base is None else base, 3 * cfg.depth_noise * z * z)


class _Cost:
    """Projective cost of a pose of the part in one frame: per point, the truncated
    point-to-surface distance plus the truncated colour difference at its pixel, and the
    full cost where the pose puts it where no surface is seen. A pose that slides a flat
    part along its own plane keeps the geometric cost but changes the colours at the edges
    and the handle, which is what the nearest-neighbour registration cannot see.

    Two poses are compared on the points that neither puts behind a nearer surface
    (occluded: the hand, the arm) or off the image (:meth:`better`): such a point says
    nothing about the pose, and any fixed price for it biases the comparison. At 0.5 (the
    price it once had) a pose that slid the part's occluded points out from under the
    Franka's arm onto more of a plain face looked cheaper than the true one, and a door
    standing still was tracked 11 cm away within 35 frames."""

    def __init__(self, src, normals, colours, depth, colour, intr, cfg: TrackConfig) -> None:
        self.src, self.colours = src, colours
        self.depth, self.colour, self.intr, self.cfg = depth, colour, intr, cfg
        self._n0 = np.where(np.isfinite(normals), normals, 0.0)  # no normal: no plane term
        self._memo: tuple[bytes, tuple] | None = None  # the last pose compared against

    def points(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Per point: geometric cost, photometric cost, and whether it is uninformative
        (occluded or off the image) at pose ``t``."""
        cfg = self.cfg
        p = _apply(t, self.src)
        n = self._n0 @ t[:3, :3].T
        rows, cols, inside = project(p, self.intr)
        z = self.depth[rows, cols]
        has = inside & np.isfinite(z)
        occluded = has & (z < p[:, 2] - _tolerance(p, cfg, cfg.occlusion_tol))
        intr = self.intr  # the observed point at the pixel, minus the point, along n
        dx = (cols - intr.cx) * (z / intr.fx) - p[:, 0]
        dy = (rows - intr.cy) * (z / intr.fy) - p[:, 1]
        rg = np.abs(dx * n[:, 0] + dy * n[:, 1] + (z - p[:, 2]) * n[:, 2])
        rg = np.minimum(np.where(np.isnan(rg), 1.0, rg) / _tolerance(p, cfg), 1.0) ** 2
        dc = self.colour[rows, cols] / 255.0 - self.colours
        if self.cfg.colour_offset:
            # the face's shading changes as it turns: one offset per channel, the median
            # over the points seen (every fourth: the first 256 alone, farthest-point
            # order's extremes, misread two recorded doors), is lighting, not misalignment
            seen = (has & ~occluded)[::4]
            if seen.sum() >= 10:
                dc = dc - np.median(dc[::4][seen], 0)
        rc = np.abs(dc).mean(1)
        rc = np.minimum(rc / cfg.colour_tol, 1.0)
        geo = np.where(has, rg, 1.0)
        col = np.where(has, rc, 1.0)
        return geo, col, occluded | ~inside

    def better(self, a: np.ndarray, b: np.ndarray, margin: float = 0.0, geo_slack=None):
        """Whether pose ``a`` explains the frame better than pose ``b`` by more than
        ``margin`` (mean geometric + photometric cost over the points informative at
        both); with ``geo_slack``, also only if its geometric cost is at most that much
        above ``b``'s."""
        ga, ca, fa = self.points(a)
        key = b.tobytes()
        if self._memo is None or self._memo[0] != key:
            self._memo = (key, self.points(b))
        gb, cb, fb = self._memo[1]
        both = ~(fa | fb)
        if not both.any():
            return False
        ga, ca, gb, cb = ga[both].mean(), ca[both].mean(), gb[both].mean(), cb[both].mean()
        if geo_slack is not None and ga > gb + geo_slack:
            return False
        return bool(ga + ca < gb + cb - margin)


def _best(cands: list[np.ndarray], cost: _Cost) -> np.ndarray:
    """The candidate pose that beats every one before it (:meth:`_Cost.better`)."""
    best = cands[0]
    for c in cands[1:]:
        if cost.better(c, best):
            best = c
    return best


def _refine(t: np.ndarray, cost: _Cost, face_normal: np.ndarray, steps) -> np.ndarray:
    """Coordinate descent of ``cost`` over translations in the part's front plane, taking
    only steps that leave the geometric cost as it was: along directions the geometry pins
    down, the registration is trusted; colour decides only where it does not.
    ``face_normal`` is the part's median normal at frame 0 (camera frame)."""
    if not steps:
        return t
    nf = t[:3, :3] @ (face_normal / np.linalg.norm(face_normal))
    a = np.cross(nf, [0.0, 0.0, 1.0] if abs(nf[2]) < 0.9 else [1.0, 0.0, 0.0])
    a /= np.linalg.norm(a)
    dirs = [a, np.cross(nf, a)]
    best = t
    for s in steps:
        for _ in range(3):
            improved = False
            for d in dirs:
                for sign in (1.0, -1.0):
                    c = best.copy()
                    c[:3, 3] += sign * s * d
                    if cost.better(c, best, margin=0.005, geo_slack=0.002):
                        best, improved = c, True
            if not improved:
                break
    return best


class PartTracker:
    """Frame-by-frame tracking of the masked part, what :func:`track_sequence` runs; a
    closed loop (the estimation harness with ``--tracker icp``) steps it as frames arrive.

    ``PartTracker(seq, mask, config)`` reads frame 0 (the part cloud, its colours);
    :meth:`step` registers frame ``t`` of ``seq`` (which must hold it by then) and returns
    its :class:`FrameReport`; :meth:`world_points` are the tracks of a frame in the world
    frame and :meth:`result` the whole :class:`TrackResult`.
    """

    def __init__(self, seq: RGBDSequence, mask: np.ndarray, config: TrackConfig | None = None):
        cfg = config or TrackConfig()
        self.seq, self.cfg = seq, cfg
        intr = seq.intrinsics
        self.src, self.src_n, self.rest = part_cloud(seq, mask, cfg)
        rows, cols, _ = project(self.src, intr)
        self.src_c = seq.color(0)[rows, cols].astype(np.float64) / 255.0
        m = len(self.src)
        self._nr = min(cfg.register_points or m, m)
        self._nc = min(cfg.cost_points or m, m)
        self.reg = make_registrar(self.src[: self._nr], cfg.registration)
        self._face_normal = np.nanmedian(self.src_n[: self._nc], 0)
        self.transforms: list[np.ndarray] = [np.eye(4)]
        self.points_cam: list[np.ndarray] = [self.src]
        self.reports: list[FrameReport] = []
        self.last_good, self.prev_good = np.eye(4), np.eye(4)

    def step(self, t: int) -> FrameReport:
        """Register frame ``t`` (the next one: ``t`` = frames tracked so far)."""
        if t != len(self.points_cam):
            raise ValueError(f"PartTracker.step: expected frame {len(self.points_cam)}, got {t}")
        cfg, seq, src, src_n = self.cfg, self.seq, self.src, self.src_n
        intr = seq.intrinsics
        last_good, prev_good = self.last_good, self.prev_good
        pts = np.full((len(src), 3), np.nan)
        depth, colour = seq.depth_m(t), seq.color(t)
        t0, c0 = time.perf_counter(), time.process_time()
        init = last_good
        if cfg.extrapolate:
            init = last_good @ np.linalg.inv(prev_good) @ last_good
        pred = _apply(init, src)
        lo, hi = pred.min(0) - cfg.crop_margin, pred.max(0) + cfg.crop_margin
        target = _Target(depth, intr, lo, hi, cfg.pixel_stride)
        if len(target.points) < 10:
            rep = FrameReport(
                t, 0.0, float("inf"), True, 1000 * (time.perf_counter() - t0), self._cpu(c0)
            )
            return self._record(rep, np.eye(4), pts)
        handle = self.reg.prepare(target.points)
        nc, nr = self._nc, self._nr
        cost = _Cost(src[:nc], src_n[:nc], self.src_c[:nc], depth, colour, intr, cfg)
        cands = [last_good]
        rs, rs_n = src[:nr], src_n[:nr]
        for start in [init, last_good] if cfg.extrapolate else [last_good]:
            pr = _apply(start, rs)
            seen = _visible(pr, depth, intr, 4 * _tolerance(pr, cfg, cfg.occlusion_tol))
            seen &= _facing(pr, rs_n @ start[:3, :3].T, cfg.max_view_angle)
            subset = seen if seen.sum() >= max(10, 0.2 * len(rs)) else None
            cands.append(self.reg.align(handle, start, subset).transform)
        best = _best(cands, cost)
        best = _refine(best, cost, self._face_normal, cfg.search_steps)
        res = RegistrationResult(best)
        moved = _apply(res.transform, src)
        normals = src_n @ res.transform[:3, :3].T
        resid = _surface_residual(
            moved, normals, depth, intr, _tolerance(moved, cfg, cfg.occlusion_tol)
        )
        vis = (resid < _tolerance(moved, cfg)) & _facing(moved, normals, cfg.max_view_angle)
        fitness = float(vis.mean())
        rmse = float(np.sqrt(np.mean(resid[vis] ** 2))) if vis.any() else float("inf")
        lost = fitness < cfg.min_fitness or vis.sum() < 3
        transform = np.eye(4)
        if not lost:
            self.prev_good, self.last_good = last_good, res.transform
            transform = res.transform
            pts[vis] = moved[vis]
        rep = FrameReport(t, fitness, rmse, lost, 1000 * (time.perf_counter() - t0), self._cpu(c0))
        return self._record(rep, transform, pts)

    @staticmethod
    def _cpu(c0: float) -> float:
        return 1000 * (time.process_time() - c0)

    def _record(self, rep: FrameReport, transform: np.ndarray, pts: np.ndarray) -> FrameReport:
        self.reports.append(rep)
        self.transforms.append(transform)
        self.points_cam.append(pts)
        return rep

    def world_points(self, t: int) -> np.ndarray:
        """``(M, 3)`` tracks of frame ``t`` in the world frame (NaN where not vouched)."""
        return to_world(self.points_cam[t], self.seq.camera_pose)

    @property
    def registration_sigma(self) -> float:
        """The size of the error every track of a frame shares (m; 0 before any frame):
        the median over the registered frames of the rigid fit's standard error,
        ``inlier RMSE / sqrt(inliers)``, floored at ``TrackConfig.shared_floor``.

        The inlier RMSE itself (3-13 mm on recorded doors, mostly depth noise, which is
        independent per point) overstates it by the square root of the inlier count: the
        belief scores the shared part of a residual against ``M * shared_sigma^2``, and
        with the RMSE there a 44 deg door's revolute fit beat a prismatic one by a few nats
        only and lost to it on 6 of 54 recorded doors."""
        m = len(self.src)
        errs = [
            r.rmse / np.sqrt(max(r.fitness * m, 1.0))
            for r in self.reports
            if not r.lost and np.isfinite(r.rmse)
        ]
        if not errs:
            return 0.0
        return float(max(np.median(errs), self.cfg.shared_floor))

    def result(self, handle_pixel: tuple[int, int] | None = None) -> TrackResult:
        """The tracks of every frame stepped so far."""
        seq, intr, pose = self.seq, self.seq.intrinsics, self.seq.camera_pose
        hp = None
        if handle_pixel is not None:
            d0 = seq.depth_m(0)
            x, y = handle_pixel
            if np.isfinite(d0[y, x]):
                hp = to_world(
                    backproject_pixels(d0, intr, np.array([y]), np.array([x]))[0].astype(
                        np.float64
                    ),
                    pose,
                )
        rest = self.rest
        return TrackResult(
            points=to_world(np.stack(self.points_cam), pose),
            part_points=to_world(self.src, pose),
            object_points=to_world(rest, pose) if len(rest) else np.zeros((0, 3)),
            handle_pos=hp,
            transforms=np.stack(self.transforms),
            registration_sigma=self.registration_sigma,
            reports=list(self.reports),
        )


def track_sequence(
    seq: RGBDSequence,
    mask: np.ndarray,
    config: TrackConfig | None = None,
    handle_pixel: tuple[int, int] | None = None,
    on_frame=None,
) -> TrackResult:
    """Track the masked part through the sequence (:class:`PartTracker` over its frames).

    Args:
        seq: the RGB-D sequence.
        mask: ``(H, W)`` bool target-part mask of frame 0.
        config: tracker settings.
        handle_pixel: ``(x, y)`` pixel on the handle (recorded as ``handle_pos``).
        on_frame: called with each :class:`FrameReport` as it is made.

    Returns:
        The tracks and per-frame diagnostics.
    """
    tracker = PartTracker(seq, mask, config)
    for t in range(1, len(seq)):
        rep = tracker.step(t)
        if on_frame:
            on_frame(rep)
    return tracker.result(handle_pixel)
