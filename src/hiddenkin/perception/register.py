"""Rigid registration of the first frame's part cloud to a later frame's cloud.

The default backend is ``small_gicp`` (generalized ICP, point-to-plane or point-to-point
ICP; KD-tree and covariances in C++). Registration is trimmed by a coarse-to-fine
correspondence distance schedule, warm-started by the caller and always from the same
source (the frame-0 part points). Two more backends exist for comparison
(``hiddenkin bench perception``): Open3D's CPU build, when it is installed, and a naive
point-to-point ICP with brute-force nearest neighbours in NumPy (the reference).

Why ``small_gicp``: on synthetic 640x480 sequences at 4000 points (a door swinging
0.6 rad, a panel sliding 20 cm in its own plane), its point-to-point ICP tracked with
1.6 / 1.9 mm median error at 112 / 71 ms per frame, against 3.1 / 3.5 mm at 196 / 222 ms
for Open3D's point-to-plane ICP and 1.3 / 1.7 mm at 338 / 691 ms for Open3D's GICP (whole
tracker per frame, a loaded 2-core CPU); its wheel is small and self-contained, while
Open3D's CPU wheel needs system libraries (``libusb``) to import.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from hiddenkin.perception.geometry import voxel_downsample

__all__ = ["RegistrationConfig", "RegistrationResult", "Registrar", "make_registrar"]

Method = Literal["vgicp", "gicp", "plane", "icp", "open3d-gicp", "open3d-plane", "naive"]
METHODS = ("vgicp", "gicp", "plane", "icp", "open3d-gicp", "open3d-plane", "naive")


@dataclass(frozen=True)
class RegistrationConfig:
    """Settings of one registration.

    Attributes:
        method: with ``small_gicp``: ``"icp"`` (point-to-point, the default), ``"plane"``
            (point-to-plane), ``"gicp"`` (generalized ICP), ``"vgicp"`` (voxelized GICP,
            the target's covariances are voxel statistics); with Open3D: ``"open3d-gicp"``,
            ``"open3d-plane"``; ``"naive"``: point-to-point ICP with brute-force nearest
            neighbours in NumPy (the speed reference).
        voxel: voxel size of the target cloud (m) for the nearest-neighbour methods.
        max_corr: correspondence-distance schedule (m), coarse to fine: a pair farther
            apart is not a correspondence (the trimming). ``vgicp`` uses voxels of
            ``vgicp_scale`` times these sizes.
        vgicp_scale: voxel size of a ``vgicp`` stage relative to its correspondence
            distance.
        max_iterations: iterations per stage.
        num_neighbors: neighbours for normals / covariances.
        threads: threads of the C++ backends.
    """

    method: Method = "icp"
    voxel: float = 0.008
    max_corr: tuple[float, ...] = (0.05, 0.015)
    vgicp_scale: float = 1.0
    max_iterations: int = 20
    num_neighbors: int = 10
    threads: int = 1

    def __post_init__(self) -> None:
        if self.method not in METHODS:
            raise ValueError(f"unknown registration method {self.method!r}")
        if not self.voxel > 0 or not self.max_corr or min(self.max_corr) <= 0:
            raise ValueError("registration: voxel and max_corr must be positive")
        if self.max_iterations < 1 or self.num_neighbors < 5 or self.threads < 1:
            raise ValueError("registration: max_iterations >= 1, num_neighbors >= 5, threads >= 1")


@dataclass(frozen=True)
class RegistrationResult:
    """The transform taking source points onto the target.

    How well it fits is judged by the caller against the depth image (every backend alike).

    Attributes:
        transform: ``(4, 4)`` target-from-source.
        iterations: iterations of the last stage.
    """

    transform: np.ndarray
    iterations: int = 0


class Registrar:
    """Registers subsets of one source cloud to successive target clouds."""

    def __init__(self, source: np.ndarray, config: RegistrationConfig) -> None:
        self.source = np.ascontiguousarray(source, dtype=np.float64)
        self.config = config

    def prepare(self, target: np.ndarray):
        """Downsample and index a target cloud ``(Q, 3)``; returns a backend handle."""
        raise NotImplementedError

    def align(
        self, target, init: np.ndarray, subset: np.ndarray | None = None
    ) -> RegistrationResult:
        """Register ``source[subset]`` (all when None) to a prepared target from ``init``."""
        raise NotImplementedError

    def _result(self, target, t: np.ndarray, iterations: int) -> RegistrationResult:
        return RegistrationResult(np.asarray(t, dtype=np.float64), iterations)


class _SmallGicp(Registrar):
    _TYPES = {"vgicp": "VGICP", "gicp": "GICP", "plane": "PLANE_ICP", "icp": "ICP"}

    def __init__(self, source: np.ndarray, config: RegistrationConfig) -> None:
        super().__init__(source, config)
        import small_gicp

        self._sg = small_gicp
        self._cache: dict[bytes, object] = {}
        self._full = self._cloud(None)

    def _cloud(self, subset: np.ndarray | None):
        sg, c = self._sg, self.config
        pts = self.source if subset is None else self.source[subset]
        cloud = sg.PointCloud(pts)
        tree = sg.KdTree(cloud, c.threads)
        if c.method in ("gicp", "vgicp"):
            sg.estimate_covariances(cloud, tree, c.num_neighbors, c.threads)
        elif c.method == "plane":
            sg.estimate_normals(cloud, tree, c.num_neighbors, c.threads)
        return cloud

    def prepare(self, target: np.ndarray):
        c = self.config
        pts = np.ascontiguousarray(target, dtype=np.float64)
        if c.method == "vgicp":
            cloud = self._sg.PointCloud(pts)
            maps = []
            for corr in c.max_corr:
                vm = self._sg.GaussianVoxelMap(corr * c.vgicp_scale)
                vm.insert(cloud)
                maps.append(vm)
            return maps, None
        if c.method == "icp":  # point-to-point needs no normals or covariances
            cloud = self._sg.voxelgrid_sampling(self._sg.PointCloud(pts), c.voxel, c.threads)
            return cloud, self._sg.KdTree(cloud, c.threads)
        cloud, tree = self._sg.preprocess_points(
            np.ascontiguousarray(target, dtype=np.float64), c.voxel, c.num_neighbors, c.threads
        )
        return cloud, tree

    def align(self, target, init, subset=None):
        cloud, tree = target
        c = self.config
        t, it = np.asarray(init, dtype=np.float64), 0
        if c.method == "vgicp":  # voxels without points give no correspondence: no subset
            for vm, corr in zip(cloud, c.max_corr, strict=True):
                res = self._sg.align(
                    vm,
                    self._full,
                    init_T_target_source=t,
                    max_correspondence_distance=corr,
                    num_threads=c.threads,
                    max_iterations=c.max_iterations,
                )
                t, it = np.asarray(res.T_target_source), int(res.iterations)
            return self._result(target, t, it)
        src = self._full if subset is None or subset.all() else self._cloud(np.flatnonzero(subset))
        for corr in c.max_corr:
            res = self._sg.align(
                cloud,
                src,
                tree,
                init_T_target_source=t,
                registration_type=self._TYPES[c.method],
                max_correspondence_distance=corr,
                num_threads=c.threads,
                max_iterations=c.max_iterations,
            )
            t, it = np.asarray(res.T_target_source), int(res.iterations)
        return self._result(target, t, it)


class _Open3d(Registrar):
    def __init__(self, source: np.ndarray, config: RegistrationConfig) -> None:
        super().__init__(source, config)
        try:
            import open3d as o3d
        except ImportError as e:
            raise ValueError("registration method open3d-*: install open3d-cpu") from e
        self._o3d = o3d
        self._src = self._pcd(self.source)

    def _pcd(self, pts: np.ndarray):
        o3d, c = self._o3d, self.config
        p = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        p.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(c.num_neighbors))
        if c.method == "open3d-gicp":
            p.estimate_covariances(o3d.geometry.KDTreeSearchParamKNN(c.num_neighbors))
        return p

    def prepare(self, target):
        o3d = self._o3d
        p = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(np.asarray(target, np.float64)))
        p = self._pcd(np.asarray(p.voxel_down_sample(self.config.voxel).points))
        return p, o3d.geometry.KDTreeFlann(p)

    def align(self, target, init, subset=None):
        reg, c = self._o3d.pipelines.registration, self.config
        pcd, _ = target
        src = (
            self._src
            if subset is None or subset.all()
            else self._src.select_by_index(np.flatnonzero(subset).tolist())
        )
        est = (
            reg.TransformationEstimationForGeneralizedICP()
            if c.method == "open3d-gicp"
            else reg.TransformationEstimationPointToPlane()
        )
        crit = reg.ICPConvergenceCriteria(max_iteration=c.max_iterations)
        t = np.asarray(init, dtype=np.float64)
        fn = reg.registration_generalized_icp if c.method == "open3d-gicp" else reg.registration_icp
        for corr in c.max_corr:
            t = np.asarray(fn(src, pcd, corr, t, est, crit).transformation)
        return self._result(target, t, c.max_iterations)


class _Naive(Registrar):
    """Point-to-point ICP, brute-force nearest neighbours (the speed reference)."""

    def prepare(self, target):
        return voxel_downsample(np.asarray(target, np.float64), self.config.voxel)

    def _nn(self, tgt: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        idx = np.empty(len(pts), dtype=np.int64)
        d2 = np.empty(len(pts))
        tn = (tgt * tgt).sum(1)
        for s in range(0, len(pts), 1024):
            p = pts[s : s + 1024]
            dd = (p * p).sum(1)[:, None] + tn[None] - 2 * p @ tgt.T
            j = dd.argmin(1)
            idx[s : s + 1024], d2[s : s + 1024] = j, dd[np.arange(len(p)), j]
        return idx, np.sqrt(np.maximum(d2, 0))

    def align(self, target, init, subset=None):
        src = self.source if subset is None else self.source[subset]
        t = np.asarray(init, dtype=np.float64).copy()
        it = 0
        for corr in self.config.max_corr:
            for it in range(1, self.config.max_iterations + 1):  # noqa: B007
                moved = src @ t[:3, :3].T + t[:3, 3]
                j, d = self._nn(target, moved)
                ok = d < corr
                if ok.sum() < 3:
                    break
                r, tr = _kabsch(moved[ok], target[j[ok]])
                step = np.eye(4)
                step[:3, :3], step[:3, 3] = r, tr
                t = step @ t
                if np.linalg.norm(tr) < 1e-5 and np.arccos(min(1.0, (np.trace(r) - 1) / 2)) < 1e-4:
                    break
        return self._result(target, t, it)


def _kabsch(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    cx, cy = x.mean(0), y.mean(0)
    u, _, vt = np.linalg.svd((x - cx).T @ (y - cy))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cy - r @ cx


def make_registrar(source: np.ndarray, config: RegistrationConfig | None = None) -> Registrar:
    """The registrar of ``config.method`` for a ``(M, 3)`` source cloud."""
    config = config or RegistrationConfig()
    if config.method in ("vgicp", "gicp", "plane", "icp"):
        try:
            return _SmallGicp(source, config)
        except ImportError as e:
            raise ValueError(
                "registration needs the small_gicp package: pip install 'hiddenkin[perception]'"
            ) from e
    if config.method.startswith("open3d"):
        return _Open3d(source, config)
    return _Naive(source, config)
