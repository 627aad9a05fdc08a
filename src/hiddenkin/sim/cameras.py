"""Depth cameras and point clouds by ray casting (``mujoco.mj_multiRay``).

A camera is a pinhole looking from ``pos`` at ``lookat`` with vertical field of view
``fovy`` and ``width x height`` rays; one ``mj_multiRay`` call per camera casts all its
pixels. Points keep the colour of the hit geom (its material's rgba where it has one) and
the id of the hit body, so the target part can be segmented. Only geom groups 0-1 are
seen: objects and the gripper are group 0; the Franka is seen through box proxies of its
links (group 1), its meshes (visual group 2, collision group 3) are skipped for speed.

Randomisation (:class:`CameraNoise`): per episode, :func:`randomize_cameras` jitters each
camera's pose and draws a calibration bias (a small rigid transform applied to the
camera's points: the camera believes it is slightly elsewhere); per frame,
:func:`render_point_cloud` adds depth noise along each ray. A
:class:`~hiddenkin.sim.depth_sensor.DepthSensorModel` (opt-in) adds a stereo camera's
errors on each camera's pixel grid of rays: depth-dependent noise, disparity quantisation,
dropout and flying pixels.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, replace

import mujoco
import numpy as np
from numba import njit

from hiddenkin.sim.depth_sensor import DepthSensorModel
from hiddenkin.sim.placement import default_placement
from hiddenkin.sim.transforms import mat_to_quat, quat_from_axis_angle, quat_to_mat

__all__ = [
    "CameraSpec",
    "IncrementalCaster",
    "CameraNoise",
    "PointCloud",
    "default_cameras",
    "randomize_cameras",
    "render_point_cloud",
    "downsample",
    "add_cameras_to_spec",
    "camera_rays",
    "VISUAL_GROUPS",
]

VISUAL_GROUPS = np.array([1, 1, 0, 0, 0, 0], dtype=np.uint8)


@dataclass(frozen=True)
class CameraSpec:
    """A depth camera.

    Attributes:
        pos: ``(3,)`` optical centre in the world (m).
        lookat: ``(3,)`` point the optical axis passes through.
        fovy: vertical field of view (degrees).
        width, height: image size in pixels (one ray per pixel).
        bias_pos: ``(3,)`` calibration error: translation added to this camera's points.
        bias_rotvec: ``(3,)`` calibration error: rotation (axis-angle, rad) of this
            camera's points about the camera centre.
        name: camera name (MuJoCo camera ``cam/<name>`` in the scene).
    """

    pos: tuple[float, float, float] | np.ndarray
    lookat: tuple[float, float, float] | np.ndarray
    fovy: float = 60.0
    width: int = 64
    height: int = 64
    bias_pos: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
    bias_rotvec: tuple[float, float, float] | np.ndarray = (0.0, 0.0, 0.0)
    name: str = "cam"

    def __post_init__(self) -> None:
        for f in ("pos", "lookat", "bias_pos", "bias_rotvec"):
            v = np.asarray(getattr(self, f), dtype=float)
            if v.shape != (3,) or not np.isfinite(v).all():
                raise ValueError(f"CameraSpec.{f} must be a finite (3,) vector, got {v}")
            object.__setattr__(self, f, v)
        if np.linalg.norm(self.lookat - self.pos) < 1e-6:
            raise ValueError("CameraSpec.lookat must differ from pos")
        if not (1.0 <= self.fovy <= 170.0):
            raise ValueError(f"CameraSpec.fovy must be in [1, 170] degrees, got {self.fovy}")
        if not (self.width >= 1 and self.height >= 1):
            raise ValueError("CameraSpec.width and height must be >= 1")

    def rotation(self) -> np.ndarray:
        """``(3, 3)`` camera-to-world rotation; columns are the camera x (right), y (up)
        and z (backwards: the camera looks along -z), as MuJoCo cameras."""
        f = self.lookat - self.pos
        f = f / np.linalg.norm(f)
        up = np.array([0.0, 0.0, 1.0])
        if abs(f @ up) > 0.999:
            up = np.array([0.0, 1.0, 0.0])
        x = np.cross(f, up)
        x /= np.linalg.norm(x)
        y = np.cross(x, f)
        return np.stack([x, y, -f], 1)


@dataclass(frozen=True)
class CameraNoise:
    """Camera randomisation; all zeros gives exact clouds."""

    pos_jitter: float = 0.02
    """Std of the per-episode camera position jitter (m)."""
    angle_jitter: float = 0.02
    """Std of the per-episode look-at jitter, as an angle (rad)."""
    depth_sigma: float = 0.002
    """Std of the per-frame depth noise at 1 m (m); it grows with depth squared."""
    calib_pos: float = 0.005
    """Std of the per-episode calibration translation bias (m)."""
    calib_rot: float = 0.005
    """Std of the per-episode calibration rotation bias (rad)."""

    def __post_init__(self) -> None:
        for f in ("pos_jitter", "angle_jitter", "depth_sigma", "calib_pos", "calib_rot"):
            v = getattr(self, f)
            if not (np.isfinite(v) and v >= 0):
                raise ValueError(f"CameraNoise.{f} must be finite and >= 0, got {v}")

    @classmethod
    def none(cls) -> CameraNoise:
        """No randomisation at all."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0)


def default_cameras(placement=None, size: int = 48, fovy: float = 45.0) -> list[CameraSpec]:
    """Three depth cameras around the workspace in front of the object.

    Left, right and overhead-front views of the object front and the space in front of
    it where the part opens and the robot works. The default 3 x 48 x 48 rays at 45 deg
    give ~2000-2500 hits (about 1000 on the target part) for ~3-4 ms per cloud on one
    core; wider views waste rays on empty space and cost more (hits cost more than
    misses).

    Args:
        placement: the object's ``Placement`` (``default_placement()`` when omitted).
        size: image width and height of each camera (rays per side).
        fovy: vertical field of view (degrees).
    """
    if placement is None:
        placement = default_placement()
    # object-frame anchors: the object front is at +x, the workspace in front of it
    target = placement.point_to_world(np.array([0.45, 0.0, 0.55]))
    views = {
        "left": np.array([1.6, 1.0, 1.3]),
        "right": np.array([1.6, -1.0, 1.3]),
        "top": np.array([1.3, 0.0, 1.9]),
    }
    return [
        CameraSpec(placement.point_to_world(p), target, fovy, size, size, name=n)
        for n, p in views.items()
    ]


def randomize_cameras(
    cameras: Sequence[CameraSpec], rng: np.random.Generator, noise: CameraNoise
) -> list[CameraSpec]:
    """Per-episode pose jitter and calibration biases of each camera."""
    out = []
    for c in cameras:
        dist = np.linalg.norm(c.lookat - c.pos)
        pos = c.pos + rng.normal(0, noise.pos_jitter, 3)
        lookat = c.lookat + rng.normal(0, noise.angle_jitter * dist, 3)
        out.append(
            replace(
                c,
                pos=pos,
                lookat=lookat,
                bias_pos=rng.normal(0, noise.calib_pos, 3),
                bias_rotvec=rng.normal(0, noise.calib_rot, 3),
            )
        )
    return out


def add_cameras_to_spec(spec: mujoco.MjSpec, cameras: Sequence[CameraSpec]) -> None:
    """Add MuJoCo cameras ``cam/<name>`` matching the specs (for rendering images)."""
    for i, c in enumerate(cameras):
        r = c.rotation()
        spec.worldbody.add_camera(
            name=f"cam/{c.name}{i}",
            pos=c.pos.tolist(),
            quat=mat_to_quat(r).tolist(),
            fovy=float(c.fovy),
        )


def camera_rays(cam: CameraSpec) -> np.ndarray:
    """``(H * W, 3)`` unit ray directions in the world, row-major from the top-left."""
    h, w = cam.height, cam.width
    t = np.tan(np.deg2rad(cam.fovy) / 2)
    ys = (1 - 2 * (np.arange(h) + 0.5) / h) * t
    xs = (2 * (np.arange(w) + 0.5) / w - 1) * t * (w / h)
    gx, gy = np.meshgrid(xs, ys)
    d = np.stack([gx, gy, -np.ones_like(gx)], -1).reshape(-1, 3)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    return d @ cam.rotation().T


@dataclass(frozen=True)
class PointCloud:
    """A fused point cloud.

    Attributes:
        xyz: ``(P, 3)`` float32 world positions (m).
        rgb: ``(P, 3)`` float32 colours in ``[0, 1]``.
        body_id: ``(P,)`` int32 MuJoCo body id of the hit geom (segmentation).
    """

    xyz: np.ndarray
    rgb: np.ndarray
    body_id: np.ndarray

    def __iter__(self):
        return iter((self.xyz, self.rgb, self.body_id))

    def __len__(self) -> int:
        return int(self.xyz.shape[0])

    def take(self, idx: np.ndarray) -> PointCloud:
        """Subset / reorder by an index map."""
        return PointCloud(self.xyz[idx], self.rgb[idx], self.body_id[idx])


class _RayCache:
    """Per-model colour table and per-camera rays, so a frame allocates nothing new."""

    def __init__(self) -> None:
        self._colors: dict[int, np.ndarray] = {}
        self._rays: dict[tuple, np.ndarray] = {}
        self._bias: dict[bytes, np.ndarray] = {}
        self._axial: dict[tuple, tuple[np.ndarray, np.ndarray]] = {}

    def colors(self, model: mujoco.MjModel) -> np.ndarray:
        key = id(model)
        c = self._colors.get(key)
        if c is None or c.shape[0] != model.ngeom:
            c = model.geom_rgba[:, :3].copy()
            mat = model.geom_matid
            has = mat >= 0
            c[has] = model.mat_rgba[mat[has], :3]
            c = np.clip(c, 0, 1).astype(np.float32)
            self._colors = {key: c}
        return c

    def bias_rotation(self, rotvec: np.ndarray) -> np.ndarray:
        key = rotvec.tobytes()
        r = self._bias.get(key)
        if r is None:
            if len(self._bias) > 64:
                self._bias.clear()
            ang = float(np.linalg.norm(rotvec))
            r = quat_to_mat(quat_from_axis_angle(rotvec / ang, ang))
            self._bias[key] = r
        return r

    def rays(self, cam: CameraSpec) -> np.ndarray:
        key = (*cam.pos.tolist(), *cam.lookat.tolist(), cam.fovy, cam.width, cam.height)
        r = self._rays.get(key)
        if r is None:
            if len(self._rays) > 64:
                self._rays.clear()
            r = np.ascontiguousarray(camera_rays(cam))
            self._rays[key] = r
        return r

    def axial(self, cam: CameraSpec) -> tuple[np.ndarray, np.ndarray]:
        """``(H * W,)`` cosine of each ray to the optical axis (ray length to depth) and
        the ``(H, W, 3)`` rays divided by it (depth times them is the point)."""
        key = (*cam.pos.tolist(), *cam.lookat.tolist(), cam.fovy, cam.width, cam.height)
        a = self._axial.get(key)
        if a is None:
            if len(self._axial) > 64:
                self._axial.clear()
            rays = self.rays(cam)
            c = rays @ -cam.rotation()[:, 2]
            a = (c, (rays / c[:, None]).reshape(cam.height, cam.width, 3))
            self._axial[key] = a
        return a


_CACHE = _RayCache()


def _cast(model, data, cam: CameraSpec, cutoff: float) -> tuple[np.ndarray, np.ndarray]:
    return _cast_rays(model, data, cam.pos, _CACHE.rays(cam), cutoff)


def render_point_cloud(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    cameras: Sequence[CameraSpec],
    rng: np.random.Generator | None = None,
    noise: CameraNoise | None = None,
    cutoff: float = 5.0,
    sensor: DepthSensorModel | None = None,
) -> PointCloud:
    """Fuse the hits of all cameras into one cloud (variable size ``Q``).

    Casts every ray against every visible geom; :class:`IncrementalCaster` gives the same
    cloud for a sequence of frames of one scene at a fraction of the cost.

    Args:
        model, data: the scene at the current state (kinematics computed).
        cameras: the depth cameras (their calibration biases are applied).
        rng: generator of the depth noise (required when ``noise.depth_sigma > 0``).
        noise: randomisation; only ``depth_sigma`` is used here (pose jitter and
            calibration biases are per episode, see :func:`randomize_cameras`).
        cutoff: maximum ray length (m).
        sensor: a depth camera's errors, applied to each camera's ``(H, W)`` grid of
            depths before ``noise``; ``None`` (or a disabled model): exact depths.

    Returns:
        ``PointCloud`` of ``Q`` points: ``xyz (Q, 3)``, ``rgb (Q, 3)`` in [0, 1],
        ``body_id (Q,)``. Unpacks as ``xyz, rgb, body_id = render_point_cloud(...)``.
    """
    hits = [_cast(model, data, cam, cutoff) for cam in cameras]
    return _assemble(model, cameras, hits, rng, noise, sensor)


def _assemble(
    model: mujoco.MjModel,
    cameras: Sequence[CameraSpec],
    hits: Sequence[tuple[np.ndarray, np.ndarray]],
    rng: np.random.Generator | None,
    noise: CameraNoise | None,
    sensor: DepthSensorModel | None = None,
) -> PointCloud:
    """Points of the per-camera ``(geomid, dist)`` ray hits, with the sensor's errors,
    depth noise and biases."""
    sigma = 0.0 if noise is None else noise.depth_sigma
    if sigma > 0 and rng is None:
        raise ValueError("render_point_cloud: depth noise needs an rng")
    if sensor is not None and not sensor.enabled:
        sensor = None
    if sensor is not None and rng is None:
        raise ValueError("render_point_cloud: a depth sensor model needs an rng")
    colors = _CACHE.colors(model)
    xyz_all, gid_all = [], []
    for cam, (geomid, dist) in zip(cameras, hits, strict=True):
        if sensor is None:
            hit = geomid >= 0
            d = dist[hit]
        else:  # on the camera's pixel grid, in depth along the optical axis
            cos_axis, grid = _CACHE.axial(cam)
            z = np.where(geomid >= 0, dist * cos_axis, 0.0).reshape(cam.height, cam.width)
            z = sensor.apply(z, rng, grid).reshape(-1)
            hit = z > 0
            d = z[hit] / cos_axis[hit]
        rays = _CACHE.rays(cam)[hit]
        if sigma > 0:
            d = d + rng.normal(0.0, 1.0, d.shape) * sigma * d * d
        p = rays * d[:, None]  # relative to the camera centre
        if np.any(cam.bias_rotvec):
            p = p @ _CACHE.bias_rotation(cam.bias_rotvec).T
        xyz_all.append(p + (cam.pos + cam.bias_pos))
        gid_all.append(geomid[hit])
    xyz = np.concatenate(xyz_all).astype(np.float32)
    gid = np.concatenate(gid_all)
    return PointCloud(xyz, colors[gid], model.geom_bodyid[gid].astype(np.int32))


_HIDDEN_GROUP = 5  # a geom group no camera sees (VISUAL_GROUPS[5] == 0)


def ray_geom_masks(model: mujoco.MjModel) -> tuple[np.ndarray, np.ndarray]:
    """``(ngeom,)`` bool masks: the geoms the depth rays test (groups of
    :data:`VISUAL_GROUPS`), and those of them that can move (not welded to the world)."""
    vis = VISUAL_GROUPS[np.clip(model.geom_group, 0, 5)] > 0
    return vis, vis & (model.body_weldid[model.geom_bodyid] != 0)


@njit(cache=True)
def moved_geoms(xpos, xmat, pose, rbound, vis, moving, tol, moved) -> bool:
    """Mark in ``moved`` the ray-tested geoms whose bounding sphere moved more than ``tol``
    since ``pose`` (``(ngeom, 12)``: position, then flat rotation) and bring their rows of
    ``pose`` up to date (sub-``tol`` drift accumulates until it counts). Returns ``True``
    when a geom that cannot move did (the model was edited; ``pose`` is left as it was)."""
    moved[:] = False
    for g in range(xpos.shape[0]):
        if not vis[g]:
            continue
        dp = 0.0
        for k in range(3):
            dp = max(dp, abs(xpos[g, k] - pose[g, k]))
        dr = 0.0
        for k in range(9):
            dr = max(dr, abs(xmat[g, k] - pose[g, 3 + k]))
        if dp + 3.0 * dr * rbound[g] > tol:
            if not moving[g]:
                return True
            moved[g] = True
    for g in range(xpos.shape[0]):
        if moved[g]:
            for k in range(3):
                pose[g, k] = xpos[g, k]
            for k in range(9):
                pose[g, 3 + k] = xmat[g, k]
    return False


class IncrementalCaster:
    """The clouds of :func:`render_point_cloud` for successive frames of one scene, casting
    again only the rays that moving geoms can have changed.

    A frame's nearest hit along a ray changes only where a geom that moved since the last
    frame was hit before (its old surface is gone: the ray is cast again against every
    geom) or can be hit now (the ray passes through the bounding sphere of such a geom at
    its new pose: it is cast against the moved geoms alone and the nearer hit kept). All
    other rays keep their hit. Both casts are ``mj_multiRay``'s, so the cloud equals the
    full cast's up to ties between equidistant surfaces; a geom counts as moved when a
    point of its bounding sphere moved more than ``tol`` (m; ``0`` for bit-exact frames).
    In a typical step only the hand and the part it holds move, and they fill a small
    part of each image. Scenery (geoms welded to the world) that moved, which only an
    edit of the model does, makes the frame a full cast.

    Call :meth:`reset` whenever the model, the cameras or the scene changed other than by
    simulation (a new episode); a caster serves one ``(model, cameras)`` at a time. The
    cast against the moved geoms alone hides the others by moving them to geom group 5
    for the duration of one ``mj_multiRay`` call (restored after it): do not cast on the
    same model from another thread meanwhile.
    """

    def __init__(self, cameras: Sequence[CameraSpec], cutoff: float = 5.0, tol: float = 1e-7):
        if not (math.isfinite(cutoff) and cutoff > 0):
            raise ValueError(f"IncrementalCaster: cutoff must be finite and > 0, got {cutoff!r}")
        if not (math.isfinite(tol) and tol >= 0):
            raise ValueError(f"IncrementalCaster: tol must be finite and >= 0, got {tol!r}")
        self.cameras = list(cameras)
        self.cutoff = float(cutoff)
        self.tol = float(tol)
        self.reset()

    def reset(self, cameras: Sequence[CameraSpec] | None = None) -> None:
        """Forget the cached frame (optionally switching to new ``cameras``)."""
        if cameras is not None:
            self.cameras = list(cameras)
        self._model: mujoco.MjModel | None = None
        self._hits: list[tuple[np.ndarray, np.ndarray]] = []
        self._pose: np.ndarray | None = None
        self.last_recast = 0  # rays cast in the last frame (all cameras)

    def render(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        rng: np.random.Generator | None = None,
        noise: CameraNoise | None = None,
        sensor: DepthSensorModel | None = None,
    ) -> PointCloud:
        """The cloud at the current state; arguments as :func:`render_point_cloud`."""
        return _assemble(model, self.cameras, self._update(model, data), rng, noise, sensor)

    def cast(
        self, model: mujoco.MjModel, data: mujoco.MjData
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Per camera ``(geomid, dist)`` of every ray, as ``mj_multiRay`` gives them."""
        return [(g.copy(), d.copy()) for g, d in self._update(model, data)]

    def _full_cast(self, model: mujoco.MjModel, data: mujoco.MjData, pose: np.ndarray) -> None:
        self._model = model
        self._vis, self._moving = ray_geom_masks(model)
        self._moved = np.zeros(model.ngeom, dtype=bool)
        self._hits = [_cast(model, data, cam, self.cutoff) for cam in self.cameras]
        self._pose = pose.copy()
        self.last_recast = sum(len(g) for g, _ in self._hits)

    def _update(
        self, model: mujoco.MjModel, data: mujoco.MjData
    ) -> list[tuple[np.ndarray, np.ndarray]]:
        """Bring the cached hits to the current state; returns them (not copies)."""
        if self._model is not model or self._pose is None or self._pose.shape[0] != model.ngeom:
            self._full_cast(model, data, np.concatenate([data.geom_xpos, data.geom_xmat], 1))
            return self._hits
        r = model.geom_rbound
        moved = self._moved
        if moved_geoms(
            data.geom_xpos, data.geom_xmat, self._pose, r, self._vis, self._moving, self.tol, moved
        ):  # scenery moved (the model was edited)
            self._full_cast(model, data, np.concatenate([data.geom_xpos, data.geom_xmat], 1))
            return self._hits
        self.last_recast = 0
        if not moved.any():
            return self._hits
        ids = np.flatnonzero(moved)
        centres, radii = data.geom_xpos[ids], r[ids]
        for i, cam in enumerate(self.cameras):
            geomid, dist = self._hits[i]
            rays = _CACHE.rays(cam)
            lost = moved[np.maximum(geomid, 0)] & (geomid >= 0)
            near = _rays_through_spheres(rays, cam.pos, centres, radii) & ~lost
            if lost.any():
                sel = np.flatnonzero(lost)
                geomid[sel], dist[sel] = _cast_rays(model, data, cam.pos, rays[sel], self.cutoff)
            if near.any():
                sel = np.flatnonzero(near)
                g2, d2 = _cast_rays(model, data, cam.pos, rays[sel], self.cutoff, only=moved)
                closer = (g2 >= 0) & ((geomid[sel] < 0) | (d2 < dist[sel]))
                geomid[sel[closer]], dist[sel[closer]] = g2[closer], d2[closer]
            self.last_recast += int(lost.sum() + near.sum())
        return self._hits


def _rays_through_spheres(
    rays: np.ndarray, origin: np.ndarray, centres: np.ndarray, radii: np.ndarray
) -> np.ndarray:
    """``(n,)`` bool: unit rays from ``origin`` that pass through any of the spheres."""
    v = centres - origin
    dist = np.sqrt(np.einsum("ij,ij->i", v, v))
    if np.any(radii <= 0) or np.any(dist <= radii):  # unbounded geom or camera inside
        return np.ones(rays.shape[0], dtype=bool)
    cos_cone = np.sqrt(1.0 - (radii / dist) ** 2) - 1e-9
    return ((rays @ (v / dist[:, None]).T) >= cos_cone).any(1)


def _cast_rays(
    model: mujoco.MjModel,
    data: mujoco.MjData,
    origin: np.ndarray,
    rays: np.ndarray,
    cutoff: float,
    only: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """``mj_multiRay`` of ``rays``; against the geoms flagged in ``only`` alone if given
    (the others are moved to a hidden group for the call)."""
    n = rays.shape[0]
    geomid = np.empty(n, dtype=np.int32)
    dist = np.empty(n, dtype=np.float64)
    vec = np.ascontiguousarray(rays).reshape(-1)
    saved = None if only is None else model.geom_group.copy()
    try:
        if saved is not None:
            model.geom_group[~only] = _HIDDEN_GROUP
        # bodyexclude=0 drops the world body's own geoms (the floor)
        mujoco.mj_multiRay(
            model, data, origin, vec, VISUAL_GROUPS, 1, 0, geomid, dist, None, n, cutoff
        )
    finally:
        if saved is not None:
            model.geom_group[:] = saved
    return geomid, dist


def downsample(
    points: np.ndarray,
    num_points: int = 4000,
    rng: np.random.Generator | None = None,
    method: str = "random",
    voxel: float = 0.01,
) -> np.ndarray:
    """Index map choosing exactly ``num_points`` of ``Q`` points.

    Args:
        points: ``(Q, 3)`` positions, ``Q >= 1``.
        num_points: ``P``, the fixed output size.
        rng: generator (required for ``"random"`` and ``"voxel"``).
        method: ``"random"`` (uniform subset), ``"voxel"`` (one random point per voxel of
            side ``voxel``, then a random subset: evens out density) or ``"fps"``
            (farthest-point sampling; ``O(P Q)``, for offline use).
        voxel: voxel side for ``"voxel"`` (m).

    Returns:
        ``(P,)`` int64 indices into ``points``; when fewer candidates than ``P`` exist,
        they are all kept and padded by repetition (random repeats).
    """
    q = int(points.shape[0])
    if q < 1:
        raise ValueError("downsample: the cloud is empty (no camera ray hit anything)")
    if num_points < 1:
        raise ValueError(f"downsample: num_points must be >= 1, got {num_points}")
    if method == "fps":
        return _fps(points, num_points)
    if rng is None:
        raise ValueError(f"downsample method {method!r} needs an rng")
    if method == "random":
        cand = np.arange(q)
    elif method == "voxel":
        if not voxel > 0:
            raise ValueError("downsample: voxel must be > 0")
        perm = rng.permutation(q)
        keys = np.floor(points[perm] / voxel).astype(np.int64)
        _, first = np.unique(keys, axis=0, return_index=True)
        cand = perm[first]
    else:
        raise ValueError(f"downsample: unknown method {method!r} (random, voxel, fps)")
    n = cand.shape[0]
    if n >= num_points:
        return cand[rng.choice(n, num_points, replace=False)].astype(np.int64)
    extra = cand[rng.integers(0, n, num_points - n)]
    return np.concatenate([rng.permutation(cand), extra]).astype(np.int64)


def _fps(points: np.ndarray, num_points: int) -> np.ndarray:
    q = points.shape[0]
    m = min(num_points, q)
    idx = np.empty(m, dtype=np.int64)
    idx[0] = 0
    d = np.sum((points - points[0]) ** 2, axis=1)
    for i in range(1, m):  # inherently sequential; each step is vectorised over points
        idx[i] = int(np.argmax(d))
        d = np.minimum(d, np.sum((points - points[idx[i]]) ** 2, axis=1))
    if m < num_points:
        idx = np.concatenate([idx, idx[np.arange(num_points - m) % m]])
    return idx
