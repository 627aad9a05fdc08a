"""Rotation helpers over batched numpy arrays (quaternions are wxyz, unit norm).

MuJoCo is used when it is installed (its C routines for single vectors); a robot's
computer without the ``sim`` extra (:mod:`hiddenkin.deploy`) computes them with NumPy.
"""

from __future__ import annotations

import numpy as np

try:
    import mujoco
except ImportError:  # no simulator installed: NumPy does single vectors too
    mujoco = None

__all__ = [
    "quat_mul",
    "quat_conj",
    "quat_to_mat",
    "mat_to_quat",
    "quat_from_axis_angle",
    "rotation_error",
    "quat_angle",
    "yaw_quat",
    "rotate",
]


def _single(*xs) -> bool:
    """All inputs are single vectors: then MuJoCo's C routines (float64) do the work, which
    beat NumPy's per-call dispatch by an order of magnitude. Every single-vector call takes
    this path, whatever its input type, so equal inputs give equal outputs everywhere."""
    return mujoco is not None and all(np.ndim(x) == 1 for x in xs)


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b``; ``(..., 4)`` each."""
    if _single(a, b) and np.shape(a) == np.shape(b) == (4,):
        out = np.empty(4)
        mujoco.mju_mulQuat(out, np.asarray(a, np.float64), np.asarray(b, np.float64))
        return out
    aw, ax, ay, az = np.moveaxis(a, -1, 0)
    bw, bx, by, bz = np.moveaxis(b, -1, 0)
    return np.stack(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ],
        -1,
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    """Conjugate (inverse of a unit quaternion); ``(..., 4)``."""
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_to_mat(q: np.ndarray) -> np.ndarray:
    """``(..., 4)`` unit quaternions to ``(..., 3, 3)`` rotation matrices."""
    if _single(q) and np.shape(q) == (4,):
        out = np.empty(9)
        mujoco.mju_quat2Mat(out, np.asarray(q, np.float64))
        return out.reshape(3, 3)
    w, x, y, z = np.moveaxis(q, -1, 0)
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
            np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
            np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
        ],
        -2,
    )


def mat_to_quat(m: np.ndarray) -> np.ndarray:
    """``(..., 3, 3)`` rotation matrices to ``(..., 4)`` unit quaternions with ``w >= 0``."""
    m = np.asarray(m, dtype=float)
    tr = m[..., 0, 0] + m[..., 1, 1] + m[..., 2, 2]
    cands = np.stack(
        [
            np.stack(
                [
                    1 + tr,
                    m[..., 2, 1] - m[..., 1, 2],
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 1, 0] - m[..., 0, 1],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 2, 1] - m[..., 1, 2],
                    1 + 2 * m[..., 0, 0] - tr,
                    m[..., 0, 1] + m[..., 1, 0],
                    m[..., 0, 2] + m[..., 2, 0],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 0, 2] - m[..., 2, 0],
                    m[..., 0, 1] + m[..., 1, 0],
                    1 + 2 * m[..., 1, 1] - tr,
                    m[..., 1, 2] + m[..., 2, 1],
                ],
                -1,
            ),
            np.stack(
                [
                    m[..., 1, 0] - m[..., 0, 1],
                    m[..., 0, 2] + m[..., 2, 0],
                    m[..., 1, 2] + m[..., 2, 1],
                    1 + 2 * m[..., 2, 2] - tr,
                ],
                -1,
            ),
        ],
        -2,
    )  # (..., 4, 4): each row is 4 q_k q (up to scale) for the k-th largest component
    diag = np.stack(
        [1 + tr, 1 + 2 * m[..., 0, 0] - tr, 1 + 2 * m[..., 1, 1] - tr, 1 + 2 * m[..., 2, 2] - tr],
        -1,
    )
    k = np.argmax(diag, -1)
    q = np.take_along_axis(cands, k[..., None, None], -2)[..., 0, :]
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., :1] < 0, -q, q)


def quat_from_axis_angle(axis: np.ndarray, angle: np.ndarray | float) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` about unit ``axis`` ``(..., 3)``."""
    axis = np.asarray(axis, dtype=float)
    half = 0.5 * np.asarray(angle, dtype=float)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * axis], -1)


def rotation_error(q_target: np.ndarray, q_current: np.ndarray) -> np.ndarray:
    """World-frame rotation vector taking ``q_current`` to ``q_target``; ``(..., 3)``."""
    d = quat_mul(q_target, quat_conj(q_current))
    d = np.where(d[..., :1] < 0, -d, d)
    s = np.linalg.norm(d[..., 1:], axis=-1, keepdims=True)
    ang = 2 * np.arctan2(s, d[..., :1])
    return np.where(s > 1e-12, d[..., 1:] * ang / np.maximum(s, 1e-12), 2 * d[..., 1:])


def quat_angle(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Angle in radians between two orientations; ``(...)``."""
    dot = np.abs((np.asarray(a) * np.asarray(b)).sum(-1))
    return 2 * np.arccos(np.clip(dot, 0.0, 1.0))


def yaw_quat(yaw: float) -> np.ndarray:
    """``(4,)`` rotation by ``yaw`` about world z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Rotate vectors ``(..., 3)`` by quaternions ``(..., 4)``."""
    if _single(q, v) and np.shape(q) == (4,) and np.shape(v) == (3,):
        out = np.empty(3)
        mujoco.mju_rotVecQuat(out, np.asarray(v, np.float64), np.asarray(q, np.float64))
        return out
    return (quat_to_mat(q) @ np.asarray(v, dtype=float)[..., None])[..., 0]
