"""A simulated point tracker on the target part: M points with identity, tracker-like noise.

At :meth:`PointTracker.reset` the tracker picks ``M`` points on the target part's surfaces
that the cameras see (ray-cast hits on the target bodies: the visible front and handle),
stored in the local frame of the body they lie on, as a tracker registering every frame to
the first one would keep them. :meth:`PointTracker.observe` returns their current world
positions with Gaussian noise, occasional large glitches, and ``NaN`` where a point is
missing this frame or not visible from any camera (a ray from each camera towards the
point must reach it). Point ``j`` is the same material point throughout the episode.

Length (about 650 lines): the point tracker and the compiled visibility kernels it alone
uses.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from hiddenkin.sim.cameras import (
    VISUAL_GROUPS,
    CameraSpec,
    moved_geoms,
    ray_geom_masks,
    render_point_cloud,
)

__all__ = ["TrackerConfig", "PointTracker", "VisibilityCache"]


@dataclass(frozen=True)
class TrackerConfig:
    """Simulated tracker."""

    num_points: int = 256
    """``M``, tracked points per episode."""
    noise_sigma: float = 0.0015
    """Std of the per-frame Gaussian position noise (m)."""
    glitch_prob: float = 0.05
    """Probability per point per frame of a glitch (a large wrong displacement)."""
    glitch_scale: float = 0.05
    """Std of a glitch displacement (m)."""
    missing_prob: float = 0.2
    """Probability per point per frame that the tracker reports nothing (``NaN``)."""
    check_visibility: bool = True
    """Report ``NaN`` for points no camera sees (one ray per point per camera)."""
    visibility_tol: float = 0.01
    """A point is visible when the ray towards it stops within this of it (m)."""
    incremental_visibility: bool = True
    """Re-cast a visibility ray only where the scene changed since it was cast
    (:class:`VisibilityCache`; the same answers as casting every ray every frame)."""

    def __post_init__(self) -> None:
        if self.num_points < 1:
            raise ValueError(f"TrackerConfig.num_points must be >= 1, got {self.num_points}")
        for f in ("noise_sigma", "glitch_scale", "visibility_tol"):
            if not getattr(self, f) >= 0:
                raise ValueError(f"TrackerConfig.{f} must be >= 0")
        for f in ("glitch_prob", "missing_prob"):
            if not 0 <= getattr(self, f) <= 1:
                raise ValueError(f"TrackerConfig.{f} must be in [0, 1]")

    @classmethod
    def exact(cls, num_points: int = 256) -> TrackerConfig:
        """No noise, no glitches, nothing missing, no visibility test."""
        return cls(num_points, 0.0, 0.0, 0.0, 0.0, False)


_FEW_RAYS = 24
"""Below this many rays, one ``mj_ray`` per ray: ``mj_multiRay`` first bounds every geom
as seen from the origin (about 25 us with this scene's geoms), ``mj_ray`` costs about
1.5 us a ray from Python and ``mj_multiRay`` about 0.55 us a ray after that."""


def _cast_towards(
    model, data, origin: np.ndarray, points: np.ndarray, tol: float, batched: bool = False
):
    """Rays from ``origin`` towards ``points`` ``(n, 3)``: unit directions ``(n, 3)``,
    whether each reaches its point ``(n,)``, and the geom that stopped it short (``-1``
    where it reached the point). ``mj_multiRay`` casts them, or ``mj_ray`` one at a
    time when there are few (unless ``batched``); both test the same geoms."""
    d = points - origin
    r = np.linalg.norm(d, axis=1)
    u = np.ascontiguousarray(d / np.maximum(r, 1e-9)[:, None])
    n = points.shape[0]
    geomid = np.empty(n, dtype=np.int32)
    dist = np.empty(n, dtype=np.float64)
    if batched or n >= _FEW_RAYS:
        mujoco.mj_multiRay(
            model,
            data,
            origin,
            u.reshape(-1),
            VISUAL_GROUPS,
            1,
            0,
            geomid,
            dist,
            None,
            n,
            float(r.max() + 1.0),
        )
    else:
        one = np.empty(1, dtype=np.int32)
        for i in range(n):
            dist[i] = mujoco.mj_ray(model, data, origin, u[i], VISUAL_GROUPS, 1, 0, one)
            geomid[i] = one[0]
    seen = (geomid < 0) | (dist >= r - tol)
    return u, seen, np.where(seen, -1, geomid).astype(np.int32)


_BOX = int(mujoco.mjtGeom.mjGEOM_BOX)
_CYLINDER = int(mujoco.mjtGeom.mjGEOM_CYLINDER)
_SPHERE = int(mujoco.mjtGeom.mjGEOM_SPHERE)


@njit(cache=True, inline="always")
def _box_blocks(origin, u, reach, centre, mat, half) -> bool:
    """Whether the ray ``origin + t u`` enters the box (centre, row-major rotation ``mat``,
    half sizes) at some ``0 <= t < reach`` (slab test in the box frame)."""
    t_in, t_out = 0.0, reach
    for k in range(3):
        # the box's k-th axis is column k of its rotation
        o = (
            (origin[0] - centre[0]) * mat[k]
            + (origin[1] - centre[1]) * mat[3 + k]
            + (origin[2] - centre[2]) * mat[6 + k]
        )
        d = u[0] * mat[k] + u[1] * mat[3 + k] + u[2] * mat[6 + k]
        if abs(d) < 1e-15:
            if abs(o) > half[k]:
                return False
            continue
        t0, t1 = (-half[k] - o) / d, (half[k] - o) / d
        if t0 > t1:
            t0, t1 = t1, t0
        t_in, t_out = max(t_in, t0), min(t_out, t1)
        if t_in > t_out:
            return False
    return t_in < reach


@njit(cache=True, inline="always")
def _cylinder_blocks(origin, u, reach, centre, mat, size) -> bool:
    """Whether the ray ``origin + t u`` meets the cylinder (axis: local z, ``size`` =
    radius, half height) at some ``0 <= t < reach``: its side or one of its caps."""
    o = np.empty(3)
    d = np.empty(3)
    for k in range(3):
        o[k] = (
            (origin[0] - centre[0]) * mat[k]
            + (origin[1] - centre[1]) * mat[3 + k]
            + (origin[2] - centre[2]) * mat[6 + k]
        )
        d[k] = u[0] * mat[k] + u[1] * mat[3 + k] + u[2] * mat[6 + k]
    rad, half = size[0], size[1]
    a = d[0] * d[0] + d[1] * d[1]
    if a > 1e-15:
        b = o[0] * d[0] + o[1] * d[1]
        c = o[0] * o[0] + o[1] * o[1] - rad * rad
        disc = b * b - a * c
        if disc >= 0:
            sq = np.sqrt(disc)
            for t in ((-b - sq) / a, (-b + sq) / a):
                if 0.0 <= t < reach and abs(o[2] + t * d[2]) <= half:
                    return True
    if abs(d[2]) > 1e-15:
        for zc in (-half, half):
            t = (zc - o[2]) / d[2]
            if 0.0 <= t < reach:
                x, y = o[0] + t * d[0], o[1] + t * d[1]
                if x * x + y * y <= rad * rad:
                    return True
    return False


@njit(cache=True, inline="always")
def _sphere_blocks(origin, u, reach, centre, size) -> bool:
    """Whether the ray ``origin + t u`` crosses the sphere at some ``0 <= t < reach``."""
    o0, o1, o2 = origin[0] - centre[0], origin[1] - centre[1], origin[2] - centre[2]
    b = o0 * u[0] + o1 * u[1] + o2 * u[2]
    disc = b * b - (o0 * o0 + o1 * o1 + o2 * o2 - size[0] * size[0])
    if disc < 0:
        return False
    sq = np.sqrt(disc)
    t1, t2 = -b - sq, -b + sq
    return (0.0 <= t1 < reach) or (0.0 <= t2 < reach)


@njit(cache=True, inline="always")
def _blocks(kind, origin, u, reach, centre, mat, size) -> bool:
    """Whether geom ``kind`` (1 box, 2 cylinder, 3 sphere) meets the ray before ``reach``."""
    if kind == 1:
        return _box_blocks(origin, u, reach, centre, mat, size)
    if kind == 2:
        return _cylinder_blocks(origin, u, reach, centre, mat, size)
    return _sphere_blocks(origin, u, reach, centre, size)


@njit(cache=True)
def _cast_kernel(origin, points, idx, geom, vis_tol, out):
    """:func:`_cast_towards` for scenes whose ray-tested geoms are all boxes, cylinders and
    spheres:
    the rays towards ``points[idx]``, each tested against ``geoms`` (bounding sphere of
    the segment first, then the exact shape); a ray is stopped short when some geom meets
    it before ``distance - vis_tol``. ``blocker_out`` holds such a geom (not always the
    nearest one: any occluder settles the answer). ``geom = (xpos, xmat, size, rbound,
    kind, geoms)``, ``out = (u_out, seen_out, blocker_out)``."""
    xpos, xmat, size, rbound, kind, geoms = geom
    u_out, seen_out, blocker_out = out
    for ii in range(idx.shape[0]):
        j = idx[ii]
        d0 = points[j, 0] - origin[0]
        d1 = points[j, 1] - origin[1]
        d2 = points[j, 2] - origin[2]
        r = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
        inv = 1.0 / max(r, 1e-9)
        u = np.array([d0 * inv, d1 * inv, d2 * inv])
        reach = r - vis_tol
        blk = -1
        if reach > 0:
            for g in geoms:
                v0 = xpos[g, 0] - origin[0]
                v1 = xpos[g, 1] - origin[1]
                v2 = xpos[g, 2] - origin[2]
                t = min(max(v0 * u[0] + v1 * u[1] + v2 * u[2], 0.0), reach)
                e0, e1, e2 = v0 - t * u[0], v1 - t * u[1], v2 - t * u[2]
                if e0 * e0 + e1 * e1 + e2 * e2 > rbound[g] * rbound[g]:
                    continue
                if _blocks(kind[g], origin, u, reach, xpos[g], xmat[g], size[g]):
                    blk = g
                    break
        u_out[ii] = u
        seen_out[ii] = blk < 0
        blocker_out[ii] = blk


@njit(cache=True)
def _invalidate_kernel(geom, cam_pos, points, cache, vis_tol) -> bool:
    """Bring the cached answers to the current state (see :class:`VisibilityCache`):
    drop those the scene's changes can have altered, settle exactly the ones a moved box,
    cylinder or sphere now hides (``exact``: 1, 2, 3; 0 no exact test), update ``pose``
    of the moved geoms (:func:`~hiddenkin.sim.cameras.moved_geoms`); all in place.
    Returns ``True`` when scenery moved (the caller forgets everything).
    ``geom = (xpos, xmat, pose, rbound, vis_geom, moving, exact, size)``,
    ``cache = (valid, seen, blocker, ray, at, tol)``."""
    xpos, xmat, pose, rbound, vis_geom, moving, exact, size = geom
    valid, seen, blocker, ray, at, tol = cache
    moved = np.zeros(xpos.shape[0], dtype=np.bool_)
    if moved_geoms(xpos, xmat, pose, rbound, vis_geom, moving, tol, moved):
        return True
    ids = np.flatnonzero(moved)
    nc, m = valid.shape
    for c in range(nc):
        # cones of the moved geoms' bounding spheres seen from this camera
        cone_v = np.empty((ids.size, 3))
        cone_cos = np.empty(ids.size)
        every = False
        for i in range(ids.size):
            g = ids[i]
            v0 = xpos[g, 0] - cam_pos[c, 0]
            v1 = xpos[g, 1] - cam_pos[c, 1]
            v2 = xpos[g, 2] - cam_pos[c, 2]
            dist = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
            if rbound[g] <= 0 or dist <= rbound[g]:  # unbounded geom, or camera inside
                every = True
                break
            cone_v[i, 0], cone_v[i, 1], cone_v[i, 2] = v0 / dist, v1 / dist, v2 / dist
            cone_cos[i] = np.sqrt(1.0 - (rbound[g] / dist) ** 2) - 1e-9
        for j in range(m):
            if not valid[c, j]:
                continue
            dp = 0.0
            for k in range(3):
                dp = max(dp, abs(points[j, k] - at[c, j, k]))
            if dp > tol:  # the point moved: its ray is a new one
                valid[c, j] = False
                continue
            u = ray[c, j]
            reach = 0.0
            for k in range(3):
                reach += (at[c, j, k] - cam_pos[c, k]) ** 2
            reach = np.sqrt(reach) - vis_tol
            b = blocker[c, j]
            if b >= 0:  # hidden: only its occluder moving can change that
                if moved[b] and not (
                    exact[b] and _blocks(exact[b], cam_pos[c], u, reach, xpos[b], xmat[b], size[b])
                ):
                    valid[c, j] = False  # (a moved one that still hides it settles it)
                continue
            if not seen[c, j] or ids.size == 0:
                continue
            if every:
                valid[c, j] = False
                continue
            for i in range(ids.size):
                if u[0] * cone_v[i, 0] + u[1] * cone_v[i, 1] + u[2] * cone_v[i, 2] < cone_cos[i]:
                    continue
                g = ids[i]
                if not exact[g]:  # no exact test for this shape: cast the ray again
                    valid[c, j] = False
                    break
                if _blocks(exact[g], cam_pos[c], u, reach, xpos[g], xmat[g], size[g]):
                    seen[c, j] = False  # a moved geom now hides it: that is exact
                    blocker[c, j] = g
                    break
    return False


@njit(cache=True)
def _resolve(c0, todo, out, valid, seen) -> int:
    """Answer from the cache, camera after camera from ``c0``: a point some camera is known
    to see is marked in ``out`` and leaves ``todo``. Returns the first camera that lacks a
    cached answer for a point still in ``todo`` (the caller casts, then resumes there), or
    the number of cameras when every point asked about is settled."""
    nc, m = valid.shape
    for c in range(c0, nc):
        for j in range(m):
            if todo[j] and not valid[c, j]:
                return c
        left = False
        for j in range(m):
            if todo[j]:
                if seen[c, j]:
                    out[j] = True
                    todo[j] = False
                else:
                    left = True
        if not left:
            return nc
    return nc


@njit(cache=True)
def _true_positions(xpos, xmat, body, local, out):
    for j in range(body.shape[0]):
        b = body[j]
        for k in range(3):
            out[j, k] = (
                xpos[b, k]
                + xmat[b, 3 * k] * local[j, 0]
                + xmat[b, 3 * k + 1] * local[j, 1]
                + xmat[b, 3 * k + 2] * local[j, 2]
            )


class VisibilityCache:
    """Which of ``M`` points each camera sees, re-tested only where the scene changed.

    A camera's answer for point ``j`` (cast at some earlier frame) still holds unless the
    point moved, the geom that hid it moved, or, for a point it saw, a geom that moved
    since then can now lie across the ray (the ray passes through that geom's bounding
    sphere at its new pose). A moved box, cylinder or sphere that does cross the ray
    before the point hides it, which settles the answer without a cast (it is the
    point's occluder from then on, re-tested the same way when it moves again);
    every other such ray is cast again, against every geom. So the answers equal a full
    cast's (up to ties between equidistant surfaces and rays grazing an edge). A geom
    counts as moved when a point of its bounding sphere moved more than ``tol``; scenery
    that moved (an edit of the model) drops every answer. In a typical step only the hand
    moves, and it crosses few of the rays; while the part itself moves every ray to it
    is cast again.

    Rays are cast by a compiled kernel with the same exact shape tests when every geom
    the rays test is a box, cylinder or sphere (all generated objects and both robots'
    ray geoms are), else by ``mj_multiRay`` (``mj_ray`` for a handful). Answers are
    computed lazily: :meth:`query` casts only for the points asked about that no earlier
    camera sees.
    """

    def __init__(self, num_points: int, num_cameras: int, tol: float = 1e-7):
        self.num_points = int(num_points)
        self.num_cameras = int(num_cameras)
        self.tol = float(tol)
        self.last_cast = 0  # rays cast by the last query (all cameras)
        self._model: mujoco.MjModel | None = None
        self._cameras = None

    def _forget(self, model: mujoco.MjModel, pose: np.ndarray) -> None:
        m, c = self.num_points, self.num_cameras
        self._model = model
        self._pose = pose.copy()
        self._vis_geom, self._moving = ray_geom_masks(model)
        # boxes, cylinders and spheres the rays test (mj_multiRay skips transparent geoms):
        # a moved one that crosses a ray hides its point, no cast needed
        alpha = model.geom_rgba[:, 3].copy()
        mat = model.geom_matid >= 0
        alpha[mat] = model.mat_rgba[model.geom_matid[mat], 3]
        kind = np.zeros(model.ngeom, dtype=np.int8)
        kind[model.geom_type == _BOX] = 1
        kind[model.geom_type == _CYLINDER] = 2
        kind[model.geom_type == _SPHERE] = 3
        self._exact = np.where(self._moving & (alpha > 0), kind, 0).astype(np.int8)
        # the geoms mj_multiRay tests (bodyexclude = the world body's own, the floor); when
        # all are boxes, cylinders and spheres a compiled kernel casts the rays instead
        tested = self._vis_geom & (model.geom_bodyid != 0) & (alpha > 0)
        self._cast_geoms = np.flatnonzero(tested).astype(np.int64)
        self._kind = kind
        self._compiled_cast = bool(np.all(kind[self._cast_geoms] > 0))
        self.valid = np.zeros((c, m), dtype=bool)
        self.seen = np.zeros((c, m), dtype=bool)
        self.blocker = np.full((c, m), -1, dtype=np.int32)
        self.ray = np.zeros((c, m, 3))
        self.at = np.zeros((c, m, 3))

    def _invalidate(self, model, data, cameras, points: np.ndarray, vis_tol: float) -> None:
        if self._model is not model or self._pose.shape[0] != model.ngeom:
            self._forget(model, np.concatenate([data.geom_xpos, data.geom_xmat], axis=1))
            return
        if self._cameras is not cameras:  # the same list every call, as the tracker's
            self._cameras = cameras
            self._cam_pos = np.array([c.pos for c in cameras], dtype=np.float64)
        cam_pos = self._cam_pos
        if _invalidate_kernel(
            (
                data.geom_xpos,
                data.geom_xmat,
                self._pose,
                model.geom_rbound,
                self._vis_geom,
                self._moving,
                self._exact,
                model.geom_size,
            ),
            cam_pos,
            points,
            (self.valid, self.seen, self.blocker, self.ray, self.at, self.tol),
            vis_tol,
        ):
            self._forget(model, np.concatenate([data.geom_xpos, data.geom_xmat], axis=1))

    def query(
        self,
        model: mujoco.MjModel,
        data: mujoco.MjData,
        cameras: Sequence[CameraSpec],
        points: np.ndarray,
        want: np.ndarray,
        vis_tol: float,
    ) -> np.ndarray:
        """``(M,)`` bool: some camera sees the point (``False`` where ``want`` is).

        Args:
            model, data: the scene now (kinematics computed).
            cameras: the ``num_cameras`` cameras, the same ones every call.
            points: ``(M, 3)`` the points' true positions now.
            want: ``(M,)`` bool, the points to answer for.
            vis_tol: a ray that stops within this of its point reaches it (m).
        """
        self._invalidate(model, data, cameras, points, vis_tol)
        out = np.zeros(self.num_points, dtype=bool)
        todo = want.copy()
        self.last_cast = 0
        nc = len(cameras)
        c = _resolve(0, todo, out, self.valid, self.seen)
        while c < nc:
            cast = np.flatnonzero(todo & ~self.valid[c])
            if self._compiled_cast:
                u, seen = np.empty((cast.size, 3)), np.empty(cast.size, dtype=bool)
                blocker = np.empty(cast.size, dtype=np.int32)
                _cast_kernel(
                    cameras[c].pos,
                    points,
                    cast,
                    (
                        data.geom_xpos,
                        data.geom_xmat,
                        model.geom_size,
                        model.geom_rbound,
                        self._kind,
                        self._cast_geoms,
                    ),
                    vis_tol,
                    (u, seen, blocker),
                )
            else:
                u, seen, blocker = _cast_towards(model, data, cameras[c].pos, points[cast], vis_tol)
            self.ray[c, cast], self.seen[c, cast], self.blocker[c, cast] = u, seen, blocker
            self.at[c, cast] = points[cast]
            self.valid[c, cast] = True
            self.last_cast += cast.size
            c = _resolve(c, todo, out, self.valid, self.seen)
        return out


def _box_surface_samples(
    model: mujoco.MjModel, geom_ids: np.ndarray, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """Points on the bounding-box surfaces of geoms (exact for boxes), in body frames."""
    g = rng.choice(geom_ids, n)
    aabb = model.geom_aabb[g]  # (n, 6): centre and half sizes in the geom frame
    c, h = aabb[:, :3], aabb[:, 3:]
    u = rng.uniform(-1, 1, (n, 3))
    face = rng.integers(0, 3, n)
    u[np.arange(n), face] = np.sign(rng.uniform(-1, 1, n))
    local_geom = c + u * h
    quat = model.geom_quat[g]
    mats = np.empty((n, 9))
    for i in range(n):  # reset-time only
        mujoco.mju_quat2Mat(mats[i], quat[i])
    pts = np.einsum("nij,nj->ni", mats.reshape(n, 3, 3), local_geom) + model.geom_pos[g]
    return pts, model.geom_bodyid[g].astype(np.int32)


class PointTracker:
    """Tracks ``M`` material points of the target part (see module docstring).

    Args:
        config: tracker parameters.
        body_ids: ``(B,)`` the target part's bodies (``Scene.target_body_ids``).
        cameras: cameras used to pick visible points and test visibility.
    """

    def __init__(
        self,
        config: TrackerConfig,
        body_ids: Sequence[int] | np.ndarray,
        cameras: Sequence[CameraSpec],
    ):
        self.config = config
        self.body_ids = np.asarray(body_ids, dtype=np.int32)
        if self.body_ids.size == 0:
            raise ValueError("PointTracker needs at least one target body id")
        self.cameras = list(cameras)
        self.point_body: np.ndarray | None = None
        self.local: np.ndarray | None = None
        self._model: mujoco.MjModel | None = None
        self._cache: VisibilityCache | None = None

    @classmethod
    def for_scene(cls, scene, config: TrackerConfig | None = None) -> PointTracker:
        """A tracker of ``scene``'s target part seen by ``scene.cameras``."""
        return cls(config or TrackerConfig(), scene.target_body_ids, scene.cameras)

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator):
        """Pick ``M`` points on the visible target surfaces at the current state."""
        m = self.config.num_points
        pc = render_point_cloud(model, data, self.cameras)
        on = np.isin(pc.body_id, self.body_ids)
        if on.sum() >= 1:
            idx = np.flatnonzero(on)
            pick = idx[rng.choice(idx.size, m, replace=idx.size < m)]
            world = pc.xyz[pick].astype(np.float64)
            bodies = pc.body_id[pick]
            xpos, xmat = data.xpos[bodies], data.xmat[bodies].reshape(-1, 3, 3)
            local = np.einsum("nji,nj->ni", xmat, world - xpos)  # R^T (p - x)
        else:  # nothing visible: fall back to the part's geom surfaces
            geoms = np.flatnonzero(np.isin(model.geom_bodyid, self.body_ids))
            if geoms.size == 0:
                raise ValueError("PointTracker: the target bodies have no geoms")
            local, bodies = _box_surface_samples(model, geoms, m, rng)
        self.point_body = bodies.astype(np.int32)
        self.local = np.ascontiguousarray(local, dtype=np.float64)
        self._model = model
        self._cache = (
            VisibilityCache(m, len(self.cameras)) if self.config.incremental_visibility else None
        )
        return self

    def true_positions(self, data: mujoco.MjData) -> np.ndarray:
        """``(M, 3)`` exact current world positions of the tracked points."""
        if self.local is None:
            raise RuntimeError("PointTracker.reset must be called before observing")
        out = np.empty((self.point_body.shape[0], 3))
        _true_positions(data.xpos, data.xmat, self.point_body, self.local, out)
        return out

    def visible(self, model: mujoco.MjModel, data: mujoco.MjData, points: np.ndarray):
        """``(n,)`` bool: some camera's ray towards the point reaches it (every ray cast:
        the reference of :class:`VisibilityCache`)."""
        vis = np.zeros(points.shape[0], dtype=bool)
        for cam in self.cameras:
            todo = np.flatnonzero(~vis)  # a later camera only tests what is still unseen
            if todo.size == 0:
                break
            vis[todo] = _cast_towards(
                model, data, cam.pos, points[todo], self.config.visibility_tol, batched=True
            )[1]
        return vis

    def observe(
        self, data: mujoco.MjData, rng: np.random.Generator, model: mujoco.MjModel | None = None
    ) -> np.ndarray:
        """``(M, 3)`` float32 observed positions (``NaN`` rows: missing / not visible).

        Args:
            data: current state (kinematics computed).
            rng: generator of noise, glitches and misses.
            model: the model (defaults to the one given to :meth:`reset`).
        """
        c = self.config
        true = self.true_positions(data)
        p = true.copy()
        m = p.shape[0]
        if c.noise_sigma > 0:
            p += rng.normal(0.0, c.noise_sigma, p.shape)
        if c.glitch_prob > 0:
            g = rng.random(m) < c.glitch_prob
            p[g] += rng.normal(0.0, c.glitch_scale, (int(g.sum()), 3))
        keep = np.ones(m, dtype=bool)
        if c.missing_prob > 0:
            keep &= rng.random(m) >= c.missing_prob
        if c.check_visibility:  # only for points the tracker reports at all
            model = model if model is not None else self._model
            if self._cache is not None:
                keep &= self._cache.query(model, data, self.cameras, true, keep, c.visibility_tol)
            else:
                idx = np.flatnonzero(keep)
                keep[idx] = self.visible(model, data, true[idx])
        out = p.astype(np.float32)
        out[~keep] = np.nan
        return out
