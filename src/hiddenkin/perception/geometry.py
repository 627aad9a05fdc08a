"""Depth-image geometry: back-projection, projection, normals, farthest-point sampling and
the front-face test.

Camera coordinates follow OpenCV (x right, y down, z forward); ``camera_pose`` maps them to
the world. Pixel ``(u, v)`` is column ``u``, row ``v``.
"""

from __future__ import annotations

import numpy as np
from numba import njit

from hiddenkin.perception.sequence import Intrinsics

__all__ = [
    "backproject",
    "backproject_pixels",
    "project",
    "to_world",
    "pixel_normals",
    "farthest_point_sampling",
    "front_face",
    "FrontFace",
]


def backproject_pixels(
    depth: np.ndarray, intr: Intrinsics, rows: np.ndarray, cols: np.ndarray
) -> np.ndarray:
    """Camera-frame points of selected pixels.

    Args:
        depth: ``(H, W)`` metric depth (NaN = no reading).
        intr: intrinsics.
        rows, cols: ``(Q,)`` pixel indices.

    Returns:
        ``(Q, 3)`` float32 points (NaN where the depth is missing).
    """
    z = depth[rows, cols].astype(np.float32)
    x = (cols.astype(np.float32) - np.float32(intr.cx)) * z / np.float32(intr.fx)
    y = (rows.astype(np.float32) - np.float32(intr.cy)) * z / np.float32(intr.fy)
    return np.stack([x, y, z], -1)


def backproject(depth: np.ndarray, intr: Intrinsics) -> np.ndarray:
    """``(H, W, 3)`` float32 camera-frame point of every pixel (NaN without depth)."""
    h, w = depth.shape
    v, u = np.mgrid[0:h, 0:w]
    return backproject_pixels(depth, intr, v.ravel(), u.ravel()).reshape(h, w, 3)


def to_world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Apply a ``(4, 4)`` transform to ``(..., 3)`` points."""
    return points @ pose[:3, :3].T.astype(points.dtype) + pose[:3, 3].astype(points.dtype)


def project(points_cam: np.ndarray, intr: Intrinsics) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Pixel of camera-frame points.

    Args:
        points_cam: ``(Q, 3)`` camera-frame points.
        intr: intrinsics.

    Returns:
        ``rows (Q,)``, ``cols (Q,)`` int64 (nearest pixel) and ``inside (Q,)`` bool: in front
        of the camera and within the image.
    """
    z = points_cam[:, 2]
    with np.errstate(invalid="ignore", divide="ignore"):
        u = intr.fx * points_cam[:, 0] / z + intr.cx
        v = intr.fy * points_cam[:, 1] / z + intr.cy
    inside = (z > 1e-6) & (u > -0.5) & (u < intr.width - 0.5) & (v > -0.5) & (v < intr.height - 0.5)
    cols = np.rint(np.where(inside, u, 0.0)).astype(np.int64)
    rows = np.rint(np.where(inside, v, 0.0)).astype(np.int64)
    return rows, cols, inside


def pixel_normals(xyz: np.ndarray, step: int = 2) -> np.ndarray:
    """Per-pixel surface normals from the organised cloud by central differences.

    Args:
        xyz: ``(H, W, 3)`` camera-frame points (NaN without depth).
        step: pixel offset of the differences (larger is smoother).

    Returns:
        ``(H, W, 3)`` unit normals facing the camera (``n . p < 0``); NaN where a
        neighbour has no depth.
    """
    p = xyz
    dx = np.full_like(p, np.nan)
    dy = np.full_like(p, np.nan)
    dx[:, step:-step] = p[:, 2 * step :] - p[:, : -2 * step]
    dy[step:-step] = p[2 * step :] - p[: -2 * step]
    n = np.cross(dx, dy)
    norm = np.linalg.norm(n, axis=-1, keepdims=True)
    with np.errstate(invalid="ignore", divide="ignore"):
        n = n / norm
    flip = np.sum(n * p, -1, keepdims=True) > 0
    return np.where(flip, -n, n)


@njit(cache=True)
def _fps_kernel(points: np.ndarray, m: int, start: int) -> np.ndarray:
    q = points.shape[0]
    idx = np.empty(m, dtype=np.int64)
    dist = np.full(q, np.inf)
    cur = start
    for i in range(m):
        idx[i] = cur
        best, best_j = -1.0, 0
        px, py, pz = points[cur, 0], points[cur, 1], points[cur, 2]
        for j in range(q):
            dx = points[j, 0] - px
            dy = points[j, 1] - py
            dz = points[j, 2] - pz
            d = dx * dx + dy * dy + dz * dz
            if d < dist[j]:
                dist[j] = d
            if dist[j] > best:
                best, best_j = dist[j], j
        cur = best_j
    return idx


def farthest_point_sampling(points: np.ndarray, num: int, start: int = 0) -> np.ndarray:
    """Indices of ``num`` points chosen by farthest-point sampling (exact, ``O(num Q)``).

    Args:
        points: ``(Q, 3)`` finite points.
        num: how many to keep; all of them (in FPS order) when ``Q <= num``.
        start: index of the first point.

    Returns:
        ``(min(num, Q),)`` int64 indices.
    """
    q = int(points.shape[0])
    if q == 0:
        return np.zeros(0, dtype=np.int64)
    if num < 1:
        raise ValueError(f"farthest_point_sampling: num must be >= 1, got {num}")
    return _fps_kernel(np.ascontiguousarray(points, dtype=np.float64), min(num, q), start)


class FrontFace:
    """The front plane of a part: unit ``normal`` (towards the camera) and ``offset``
    (``normal . x = offset`` on the plane), both in the frame of the points given."""

    def __init__(self, normal: np.ndarray, offset: float) -> None:
        self.normal = normal
        self.offset = float(offset)

    def signed_distance(self, points: np.ndarray) -> np.ndarray:
        """``(Q,)`` distance in front of the plane (positive towards the camera)."""
        return points @ self.normal - self.offset


@njit(cache=True)
def _within_kernel(points: np.ndarray, ref: np.ndarray, r2: float) -> np.ndarray:
    out = np.zeros(points.shape[0], np.bool_)
    for i in range(points.shape[0]):
        px, py, pz = points[i, 0], points[i, 1], points[i, 2]
        for j in range(ref.shape[0]):
            dx, dy, dz = px - ref[j, 0], py - ref[j, 1], pz - ref[j, 2]
            if dx * dx + dy * dy + dz * dz <= r2:
                out[i] = True
                break
    return out


def within_radius(points: np.ndarray, ref: np.ndarray, radius: float) -> np.ndarray:
    """``(N,)`` whether each of ``points`` ``(N, 3)`` lies within ``radius`` of any of
    ``ref`` ``(M, 3)`` (a compiled scan that stops at the first reference point within
    reach; the same answer as the minimum over the full ``N x M`` distance matrix)."""
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 3)
    ref = np.ascontiguousarray(ref, dtype=np.float64).reshape(-1, 3)
    if len(pts) == 0 or len(ref) == 0:
        return np.zeros(len(pts), bool)
    return _within_kernel(pts, ref, float(radius) ** 2)


def front_face(
    points: np.ndarray, normals: np.ndarray, max_angle_deg: float = 25.0, band: float = 0.015
) -> tuple[FrontFace, np.ndarray]:
    """The local surface-normal test that keeps the moving front face of a part.

    A drawer's mask can include the box behind its front. The front face is the largest
    set of points sharing one normal and one plane: the normal is the dominant direction
    of the (camera-facing) normals, refined on the points within ``max_angle_deg`` of it;
    the plane offset is the median along it of those points, refined on the points within
    ``band`` of the plane. Points on the plane (within ``band``) and points in front of it
    (the handle) are kept; points behind it with other normals (box sides) are dropped.

    Args:
        points: ``(Q, 3)`` part points (camera frame).
        normals: ``(Q, 3)`` their unit normals (NaN allowed).
        max_angle_deg: normal agreement of the face.
        band: half thickness of the face (m).

    Returns:
        The plane and the ``(Q,)`` bool mask of kept points.
    """
    good = np.isfinite(normals).all(-1)
    if good.sum() < 3:
        raise ValueError("front-face test: fewer than 3 points with a normal")
    n = normals[good]
    cos = np.cos(np.deg2rad(max_angle_deg))
    # dominant normal: the one with the most others within the cone (a subsample votes)
    cand = n[:: max(1, n.shape[0] // 256)]
    votes = ((cand @ n.T) > cos).sum(1)
    u = cand[int(np.argmax(votes))]
    for _ in range(3):
        agree = n @ u > cos
        u = n[agree].mean(0)
        u /= np.linalg.norm(u)
    on = (normals @ u > cos) & good
    off = np.median(points[on] @ u)
    for _ in range(2):
        d = points @ u - off
        sel = on & (np.abs(d) < band)
        if sel.sum() >= 3:
            off = float(np.median(points[sel] @ u))
    plane = FrontFace(u, off)
    d = plane.signed_distance(points)
    keep = np.abs(d) < band
    keep |= d >= band  # in front of the face: the handle
    return plane, keep


def voxel_downsample(points: np.ndarray, voxel: float) -> np.ndarray:
    """One point (the mean) per occupied voxel of side ``voxel``: ``(Q', 3)``."""
    if len(points) == 0:
        return points
    keys = np.floor(points / voxel).astype(np.int64)
    _, inv, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    out = np.zeros((len(counts), 3))
    np.add.at(out, inv.reshape(-1), points)
    return out / counts[:, None]
