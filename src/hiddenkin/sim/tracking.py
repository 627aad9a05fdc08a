"""A simulated point tracker on the target part: M points with identity, tracker-like noise.

At :meth:`PointTracker.reset` the tracker picks ``M`` points on the target part's surfaces
that the cameras see (ray-cast hits on the target bodies: the visible front and handle),
stored in the local frame of the body they lie on, as a tracker registering every frame to
the first one would keep them. :meth:`PointTracker.observe` returns their current world
positions with Gaussian noise, occasional large glitches, and ``NaN`` where a point is
missing this frame or not visible from any camera (a ray from each camera towards the
point must reach it). Point ``j`` is the same material point throughout the episode.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import mujoco
import numpy as np

from hiddenkin.sim.cameras import VISUAL_GROUPS, CameraSpec, render_point_cloud

__all__ = ["TrackerConfig", "PointTracker"]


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
        self.local = local
        self._model = model
        return self

    def true_positions(self, data: mujoco.MjData) -> np.ndarray:
        """``(M, 3)`` exact current world positions of the tracked points."""
        if self.local is None:
            raise RuntimeError("PointTracker.reset must be called before observing")
        b = self.point_body
        return data.xpos[b] + np.einsum("nij,nj->ni", data.xmat[b].reshape(-1, 3, 3), self.local)

    def visible(self, model: mujoco.MjModel, data: mujoco.MjData, points: np.ndarray):
        """``(M,)`` bool: some camera's ray towards the point reaches it."""
        vis = np.zeros(points.shape[0], dtype=bool)
        for cam in self.cameras:
            todo = np.flatnonzero(~vis)  # a later camera only tests what is still unseen
            n = todo.size
            if n == 0:
                break
            d = points[todo] - cam.pos
            r = np.linalg.norm(d, axis=1)
            u = np.ascontiguousarray(d / np.maximum(r, 1e-9)[:, None])
            geomid = np.empty(n, dtype=np.int32)
            dist = np.empty(n, dtype=np.float64)
            mujoco.mj_multiRay(
                model, data, cam.pos, u.reshape(-1), VISUAL_GROUPS, 1, 0, geomid, dist, None,
                n, float(r.max() + 1.0),
            )
            vis[todo] = (geomid < 0) | (dist >= r - self.config.visibility_tol)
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
        p = self.true_positions(data)
        m = p.shape[0]
        if c.noise_sigma > 0:
            p = p + rng.normal(0.0, c.noise_sigma, p.shape)
        if c.glitch_prob > 0:
            g = rng.random(m) < c.glitch_prob
            p[g] += rng.normal(0.0, c.glitch_scale, (int(g.sum()), 3))
        keep = np.ones(m, dtype=bool)
        if c.missing_prob > 0:
            keep &= rng.random(m) >= c.missing_prob
        if c.check_visibility:
            model = model if model is not None else self._model
            idx = np.flatnonzero(keep)  # only points the tracker reports at all
            keep[idx] = self.visible(model, data, self.true_positions(data)[idx])
        out = p.astype(np.float32)
        out[~keep] = np.nan
        return out
