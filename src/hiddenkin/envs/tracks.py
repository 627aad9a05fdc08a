"""Tracked target-part points for the ``tracks`` observation group.

The simulation layer's ``hiddenkin.sim.tracking.PointTracker`` is used when it is
installed. ``RigidPointTracks`` is the fallback with the same interface (``reset(model,
data, rng)``, ``observe(data, rng) -> (M, 3)``): it picks ``M`` points on the target part's
visible surface at reset and moves them rigidly with the part's body, so its tracks are
exact and never NaN (no occlusion test).
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from hiddenkin.sim.cameras import CameraSpec, render_point_cloud

__all__ = ["RigidPointTracks", "make_tracker"]


class RigidPointTracks:
    """``M`` points fixed on the target body, seen at reset by the depth cameras.

    Args:
        num_points: ``M``.
        target_body_ids: ``(B,)`` bodies of the target part (the first one is the moving
            body the points are attached to).
        cameras: the cameras whose first frame supplies the points.
    """

    def __init__(self, num_points: int, target_body_ids: np.ndarray, cameras: Sequence[CameraSpec]):
        if num_points < 1:
            raise ValueError(f"num_points must be >= 1, got {num_points}")
        self.num_points = int(num_points)
        self.target_body_ids = np.asarray(target_body_ids, dtype=np.int64)
        self.cameras = list(cameras)
        self._local: np.ndarray | None = None
        self._body = int(self.target_body_ids[0])

    def reset(self, model: mujoco.MjModel, data: mujoco.MjData, rng: np.random.Generator) -> None:
        """Choose the points on the target part in the current state."""
        pc = render_point_cloud(model, data, self.cameras)
        on = np.isin(pc.body_id, self.target_body_ids)
        pts = pc.xyz[on].astype(np.float64)
        if pts.shape[0] == 0:
            # the cameras do not see the part: fall back to its body origin (still finite)
            pts = data.xpos[self._body][None, :].copy()
        idx = rng.choice(pts.shape[0], self.num_points, replace=pts.shape[0] < self.num_points)
        rot = data.xmat[self._body].reshape(3, 3)
        self._local = (pts[idx] - data.xpos[self._body]) @ rot

    def observe(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> np.ndarray:
        """``(M, 3)`` float32 current world positions."""
        if self._local is None:
            raise RuntimeError("RigidPointTracks.observe before reset")
        rot = data.xmat[self._body].reshape(3, 3)
        return (self._local @ rot.T + data.xpos[self._body]).astype(np.float32)


def make_tracker(num_points: int, scene, cameras: Sequence[CameraSpec], seed_noise: bool = True):
    """The simulation layer's tracker when available, else ``RigidPointTracks``.

    Args:
        num_points: ``M``.
        scene: the ``hiddenkin.sim.scene.Scene``.
        cameras: the episode's cameras.
        seed_noise: keep the tracker's own default noise model (when it has one).

    Returns:
        An object with ``reset(model, data, rng)`` and ``observe(data, rng) -> (M, 3)``.
    """
    try:
        import hiddenkin.sim.tracking as tracking
    except ModuleNotFoundError as e:
        if e.name != "hiddenkin.sim.tracking":
            raise
        tracking = None
    if tracking is not None and hasattr(tracking, "PointTracker"):
        return _sim_tracker(tracking, num_points, scene, cameras)
    return RigidPointTracks(num_points, scene.target_body_ids, cameras)


def _sim_tracker(tracking, num_points: int, scene, cameras):
    """Bind ``hiddenkin.sim.tracking.PointTracker`` to this scene (its config is built
    from the fields it declares that we know how to fill)."""
    import dataclasses

    cfg_cls = getattr(tracking, "TrackerConfig", None) or getattr(tracking, "TrackingConfig", None)
    kw = {}
    if cfg_cls is not None and dataclasses.is_dataclass(cfg_cls):
        names = {f.name for f in dataclasses.fields(cfg_cls)}
        for key in ("num_points", "M", "num_tracks"):
            if key in names:
                kw[key] = num_points
        cfg = cfg_cls(**kw)
        return tracking.PointTracker(cfg, scene=scene, cameras=cameras)
    return tracking.PointTracker(num_points)
