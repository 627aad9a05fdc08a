"""Forward kinematics, site Jacobian and damped-least-squares IK of one serial chain, compiled.

The Franka's IK runs every control step. Done with MuJoCo it costs ``mj_kinematics`` and
``mj_comPos`` of the whole scene (the cabinet's bodies too) and a dozen small NumPy calls
per iteration; here the chain from the world to the ``ee`` site is read off the compiled
model once (:class:`SiteChain`) and one Numba call runs the whole IK. The arithmetic is
MuJoCo's (``mj_kinematics``: body offset, then each joint's motion about its anchor;
``mj_jacSite``: ``axis x (site - anchor)`` for a hinge, ``axis`` for a slide), so the
results agree with the MuJoCo path to rounding (``tests/sim/test_kinematics.py``).

Only hinge and slide joints may sit on the chain; joints on the chain that IK does not
move keep their current ``qpos``. The 6x6 DLS system is solved by Cholesky (it is
symmetric positive definite: ``J W J^T + lambda^2 I``), since NumPy's LAPACK is not
available inside Numba without SciPy.
"""

from __future__ import annotations

from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

__all__ = [
    "SiteChain",
    "site_chain",
    "chain_site_pose",
    "chain_site_jacobian",
    "dls_ik",
    "zyx_targets",
]

_HINGE = int(mujoco.mjtJoint.mjJNT_HINGE)
_SLIDE = int(mujoco.mjtJoint.mjJNT_SLIDE)


@dataclass(frozen=True)
class SiteChain:
    """The bodies and joints from the world to one site, in MuJoCo's order (root first).

    Attributes:
        body_pos, body_quat: ``(B, 3)``, ``(B, 4)`` each body's offset in its parent.
        body_jnt: ``(B + 1,)`` joint ranges: body ``b`` owns joints
            ``body_jnt[b]:body_jnt[b + 1]``.
        jnt_type: ``(J,)`` hinge or slide.
        jnt_pos, jnt_axis: ``(J, 3)`` anchor and axis in the body frame.
        jnt_qposadr: ``(J,)`` each joint's ``qpos`` address.
        jnt_qpos0: ``(J,)`` its reference ``qpos0``.
        site_pos, site_quat: the site in its body's frame.
        site_id: the site.
    """

    body_pos: np.ndarray
    body_quat: np.ndarray
    body_jnt: np.ndarray
    jnt_type: np.ndarray
    jnt_pos: np.ndarray
    jnt_axis: np.ndarray
    jnt_qposadr: np.ndarray
    jnt_qpos0: np.ndarray
    site_pos: np.ndarray
    site_quat: np.ndarray
    site_id: int

    def index_of(self, qpos_adr: np.ndarray) -> np.ndarray:
        """``(len(qpos_adr),)`` chain joint index of each ``qpos`` address."""
        where = {int(a): j for j, a in enumerate(self.jnt_qposadr)}
        missing = [int(a) for a in qpos_adr if int(a) not in where]
        if missing:
            raise ValueError(f"qpos addresses {missing} are not on the chain to the site")
        return np.array([where[int(a)] for a in qpos_adr], dtype=np.int64)


def site_chain(model: mujoco.MjModel, site_id: int) -> SiteChain:
    """Read the chain from the world to ``site_id`` off a compiled model."""
    bodies = []
    b = int(model.site_bodyid[site_id])
    while b != 0:
        if int(model.body_mocapid[b]) >= 0:
            raise ValueError(f"body {b} on the chain to site {site_id} is a mocap body")
        bodies.append(b)
        b = int(model.body_parentid[b])
    bodies.reverse()
    jnt, bounds = [], [0]
    for b in bodies:
        first = int(model.body_jntadr[b])
        for j in range(first, first + int(model.body_jntnum[b])):
            if int(model.jnt_type[j]) not in (_HINGE, _SLIDE):
                raise ValueError(f"joint {j} on the chain to site {site_id}: not a hinge/slide")
            jnt.append(j)
        bounds.append(len(jnt))
    jnt_arr = np.array(jnt, dtype=np.int64)
    adr = model.jnt_qposadr[jnt_arr].astype(np.int64)
    return SiteChain(
        body_pos=model.body_pos[bodies].astype(np.float64),
        body_quat=model.body_quat[bodies].astype(np.float64),
        body_jnt=np.array(bounds, dtype=np.int64),
        jnt_type=model.jnt_type[jnt_arr].astype(np.int64),
        jnt_pos=model.jnt_pos[jnt_arr].astype(np.float64),
        jnt_axis=model.jnt_axis[jnt_arr].astype(np.float64),
        jnt_qposadr=adr,
        jnt_qpos0=model.qpos0[adr].astype(np.float64),
        site_pos=model.site_pos[site_id].astype(np.float64),
        site_quat=model.site_quat[site_id].astype(np.float64),
        site_id=int(site_id),
    )


# -- quaternion helpers (wxyz, MuJoCo's conventions) ----------------------------------


@njit(cache=True, inline="always")
def _qmul(a, b, out):
    w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3]
    x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2]
    y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1]
    z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0]
    out[0], out[1], out[2], out[3] = w, x, y, z


@njit(cache=True, inline="always")
def _qrot(q, v, out):
    """``out = R(q) v`` (``q`` unit)."""
    w, x, y, z = q[0], q[1], q[2], q[3]
    # t = 2 (q_vec x v); out = v + w t + q_vec x t
    tx = 2.0 * (y * v[2] - z * v[1])
    ty = 2.0 * (z * v[0] - x * v[2])
    tz = 2.0 * (x * v[1] - y * v[0])
    out[0] = v[0] + w * tx + (y * tz - z * ty)
    out[1] = v[1] + w * ty + (z * tx - x * tz)
    out[2] = v[2] + w * tz + (x * ty - y * tx)


@njit(cache=True)
def _forward(q, chain, anchor, axis, site_x, site_q):
    """Chain FK at joint values ``q`` (J,): each joint's world anchor and axis (before its
    own motion, as MuJoCo records them), the site's position and unit quaternion."""
    body_pos, body_quat, body_jnt, jnt_type, jnt_pos, jnt_axis, jnt_qpos0, site_pos, site_quat = (
        chain
    )
    xpos = np.zeros(3)
    xquat = np.array([1.0, 0.0, 0.0, 0.0])
    tmp3 = np.empty(3)
    tmp4 = np.empty(4)
    loc = np.empty(4)
    for b in range(body_pos.shape[0]):
        _qrot(xquat, body_pos[b], tmp3)
        for k in range(3):
            xpos[k] += tmp3[k]
        _qmul(xquat, body_quat[b], tmp4)
        xquat[:] = tmp4
        for j in range(body_jnt[b], body_jnt[b + 1]):
            _qrot(xquat, jnt_axis[j], tmp3)
            axis[j] = tmp3
            _qrot(xquat, jnt_pos[j], tmp3)
            for k in range(3):
                anchor[j, k] = xpos[k] + tmp3[k]
            dq = q[j] - jnt_qpos0[j]
            if jnt_type[j] == _SLIDE:
                for k in range(3):
                    xpos[k] += axis[j, k] * dq
            else:
                a = jnt_axis[j]
                n = np.sqrt(a[0] * a[0] + a[1] * a[1] + a[2] * a[2])
                s = np.sin(0.5 * dq) / n
                loc[0], loc[1], loc[2], loc[3] = np.cos(0.5 * dq), a[0] * s, a[1] * s, a[2] * s
                _qmul(xquat, loc, tmp4)
                xquat[:] = tmp4
                _qrot(xquat, jnt_pos[j], tmp3)
                for k in range(3):
                    xpos[k] = anchor[j, k] - tmp3[k]
        n = np.sqrt(xquat[0] ** 2 + xquat[1] ** 2 + xquat[2] ** 2 + xquat[3] ** 2)
        for k in range(4):
            xquat[k] /= n
    _qrot(xquat, site_pos, tmp3)
    for k in range(3):
        site_x[k] = xpos[k] + tmp3[k]
    _qmul(xquat, site_quat, site_q)
    n = np.sqrt(site_q[0] ** 2 + site_q[1] ** 2 + site_q[2] ** 2 + site_q[3] ** 2)
    sgn = -1.0 if site_q[0] < 0 else 1.0
    for k in range(4):
        site_q[k] *= sgn / n


@njit(cache=True)
def _jacobian(jnt_type, anchor, axis, site_x, jac):
    """``(6, J)`` site Jacobian (rows: linear, angular) from the FK's anchors and axes."""
    for j in range(jnt_type.shape[0]):
        a = axis[j]
        if jnt_type[j] == _SLIDE:
            jac[0, j], jac[1, j], jac[2, j] = a[0], a[1], a[2]
            jac[3, j] = jac[4, j] = jac[5, j] = 0.0
        else:
            r0 = site_x[0] - anchor[j, 0]
            r1 = site_x[1] - anchor[j, 1]
            r2 = site_x[2] - anchor[j, 2]
            jac[0, j] = a[1] * r2 - a[2] * r1
            jac[1, j] = a[2] * r0 - a[0] * r2
            jac[2, j] = a[0] * r1 - a[1] * r0
            jac[3, j], jac[4, j], jac[5, j] = a[0], a[1], a[2]


@njit(cache=True)
def _rot_error(q_target, q_cur, out):
    """World-frame rotation vector taking ``q_cur`` to ``q_target`` (``mju_subQuat`` then
    ``mju_rotVecQuat`` by ``q_cur``)."""
    neg = np.array([q_cur[0], -q_cur[1], -q_cur[2], -q_cur[3]])
    d = np.empty(4)
    _qmul(neg, q_target, d)
    ax = np.array([d[1], d[2], d[3]])
    s = np.sqrt(ax[0] ** 2 + ax[1] ** 2 + ax[2] ** 2)
    if s < 1e-15:  # mju_normalize3's fallback axis
        ax[0], ax[1], ax[2] = 1.0, 0.0, 0.0
    else:
        for k in range(3):
            ax[k] /= s
    speed = 2.0 * np.arctan2(s, d[0])
    if speed > np.pi:
        speed -= 2.0 * np.pi
    for k in range(3):
        ax[k] *= speed
    _qrot(q_cur, ax, out)


@njit(cache=True)
def _chol_solve(a, b):
    """Solve ``a x = b`` (``a`` SPD ``(n, n)``, ``b`` ``(n, m)``) by Cholesky, in place on
    copies; returns ``x``."""
    n = a.shape[0]
    ll = np.zeros((n, n))
    for i in range(n):
        for j in range(i + 1):
            s = a[i, j]
            for k in range(j):
                s -= ll[i, k] * ll[j, k]
            if i == j:
                ll[i, i] = np.sqrt(s)
            else:
                ll[i, j] = s / ll[j, j]
    x = b.copy()
    for c in range(x.shape[1]):
        for i in range(n):
            s = x[i, c]
            for k in range(i):
                s -= ll[i, k] * x[k, c]
            x[i, c] = s / ll[i, i]
        for i in range(n - 1, -1, -1):
            s = x[i, c]
            for k in range(i + 1, n):
                s -= ll[k, i] * x[k, c]
            x[i, c] = s / ll[i, i]
    return x


@njit(cache=True)
def _dls_ik(q_chain, ik_idx, target_pos, target_quat, chain, w0, rest, lo, hi, params):
    """Damped-least-squares IK on the site chain; ``chain``: :func:`_chain_args`."""
    jnt_type = chain[_CHAIN_JNT_TYPE]
    nj = q_chain.shape[0]
    ni = ik_idx.shape[0]
    damping, max_pos, max_rot, gain = params[0], params[1], params[2], params[3]
    iters, n_locked = int(params[4]), int(params[5])
    lam2 = damping * damping
    qc = q_chain.copy()
    q = np.empty(ni)
    for i in range(ni):
        q[i] = qc[ik_idx[i]]
    anchor = np.empty((nj, 3))
    axis = np.empty((nj, 3))
    site_x = np.empty(3)
    site_q = np.empty(4)
    jfull = np.empty((6, nj))
    jac = np.empty((6, ni))
    e = np.empty(6)
    er = np.empty(3)
    rhs = np.empty((6, ni + 1))
    a = np.empty((6, 6))
    dq = np.empty(ni)
    dn = np.empty(ni)
    for _ in range(iters):
        for i in range(ni):
            qc[ik_idx[i]] = q[i]
        _forward(
            qc,
            chain,
            anchor,
            axis,
            site_x,
            site_q,
        )
        n = 0.0
        for k in range(3):
            e[k] = target_pos[k] - site_x[k]
            n += e[k] * e[k]
        n = np.sqrt(n)
        if n > max_pos:
            for k in range(3):
                e[k] *= max_pos / n
        _rot_error(target_quat, site_q, er)
        n = np.sqrt(er[0] ** 2 + er[1] ** 2 + er[2] ** 2)
        if n > max_rot:
            for k in range(3):
                er[k] *= max_rot / n
        for k in range(3):
            e[3 + k] = er[k]
        _jacobian(jnt_type, anchor, axis, site_x, jfull)
        for r in range(6):
            for i in range(ni):
                jac[r, i] = jfull[r, ik_idx[i]]
        w = w0.copy()
        for _attempt in range(2):  # a joint pushed into its limit is frozen, IK re-solved
            for r in range(6):
                for c in range(6):
                    s = lam2 if r == c else 0.0
                    for i in range(ni):
                        s += jac[r, i] * w[i] * jac[c, i]
                    a[r, c] = s
                rhs[r, 0] = e[r]
                for i in range(ni):
                    rhs[r, 1 + i] = jac[r, i]
            sol = _chol_solve(a, rhs)  # (6, 1 + ni)
            for i in range(ni):
                s = 0.0
                for r in range(6):
                    s += jac[r, i] * sol[r, 0]
                dq[i] = w[i] * s
                dn[i] = gain * (rest[i] - q[i]) if (w[i] > 0 and i >= n_locked) else 0.0
            # dq += dn - W J^T (J W J^T + l^2)^-1 J dn
            for i in range(ni):
                s = 0.0
                for c in range(ni):
                    t = 0.0
                    for r in range(6):
                        t += jac[r, i] * sol[r, 1 + c]
                    s += w[i] * t * dn[c]
                dq[i] += dn[i] - s
            stuck = False
            for i in range(ni):
                if (q[i] + dq[i] > hi[i] and dq[i] > 0) or (q[i] + dq[i] < lo[i] and dq[i] < 0):
                    stuck = True
                    w[i] = 0.0
            if not stuck:
                break
        for i in range(ni):
            q[i] = min(max(q[i] + dq[i], lo[i]), hi[i])
    return q


_CHAIN_JNT_TYPE = 3  # position of jnt_type in _chain_args


def _chain_args(chain: SiteChain) -> tuple:
    """The chain's arrays as the kernels take them (one tuple): body_pos, body_quat,
    body_jnt, jnt_type, jnt_pos, jnt_axis, jnt_qpos0, site_pos, site_quat."""
    return (
        chain.body_pos,
        chain.body_quat,
        chain.body_jnt,
        chain.jnt_type,
        chain.jnt_pos,
        chain.jnt_axis,
        chain.jnt_qpos0,
        chain.site_pos,
        chain.site_quat,
    )


def chain_site_pose(chain: SiteChain, qpos: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The site's world position ``(3,)`` and quaternion wxyz ``(4,)`` (``w >= 0``) at ``qpos``
    (the model's full ``qpos``)."""
    q = np.ascontiguousarray(qpos[chain.jnt_qposadr], dtype=np.float64)
    nj = q.shape[0]
    x, quat = np.empty(3), np.empty(4)
    _forward(q, _chain_args(chain), np.empty((nj, 3)), np.empty((nj, 3)), x, quat)
    return x, quat


def chain_site_jacobian(chain: SiteChain, qpos: np.ndarray) -> np.ndarray:
    """``(6, J)`` Jacobian of the site (linear rows, then angular) w.r.t. the chain's joints."""
    q = np.ascontiguousarray(qpos[chain.jnt_qposadr], dtype=np.float64)
    nj = q.shape[0]
    anchor, axis, x = np.empty((nj, 3)), np.empty((nj, 3)), np.empty(3)
    _forward(q, _chain_args(chain), anchor, axis, x, np.empty(4))
    jac = np.empty((6, nj))
    _jacobian(chain.jnt_type, anchor, axis, x, jac)
    return jac


def dls_ik(
    chain: SiteChain,
    qpos: np.ndarray,
    ik_index: np.ndarray,
    target_pos: np.ndarray,
    target_quat: np.ndarray,
    weights: np.ndarray,
    rest: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    params: np.ndarray,
) -> np.ndarray:
    """Joint targets of the IK joints after weighted DLS iterations from ``qpos``.

    Args:
        chain: the chain to the controlled site.
        qpos: the model's full ``qpos`` (current configuration).
        ik_index: ``(I,)`` chain joint index of each IK joint (``SiteChain.index_of``).
        target_pos, target_quat: the site's target (world; quaternion unit, wxyz).
        weights: ``(I,)`` column weights ``W``.
        rest: ``(I,)`` null-space rest posture.
        lower, upper: ``(I,)`` joint limits.
        params: ``(damping, max_pos_step, max_rot_step, nullspace_gain, iterations,
            n_no_nullspace)``: the first ``n_no_nullspace`` IK joints get no null-space pull.

    Returns:
        ``(I,)`` targets within the limits.
    """
    q = np.ascontiguousarray(qpos[chain.jnt_qposadr], dtype=np.float64)
    return _dls_ik(
        q,
        ik_index,
        np.asarray(target_pos, np.float64),
        np.asarray(target_quat, np.float64),
        _chain_args(chain),
        weights,
        rest,
        lower,
        upper,
        params,
    )


@njit(cache=True, inline="always")
def _wrap(a):
    return (a + np.pi) % (2.0 * np.pi) - np.pi


@njit(cache=True)
def zyx_targets(pos, quat, lower, upper, r0, cur, out):
    """Closed-form targets of a floating hand on ``x, y, z`` slides and intrinsic z-y-x
    hinges: ``out[:3]`` the position clipped to ``[lower, upper]``, ``out[3:]`` the angles
    of ``R(quat) r0^T``, of its two Euler solutions the one nearer the current angles
    ``cur``, unwrapped next to them (``mju_quat2Mat``'s formula for ``R``)."""
    for k in range(3):
        out[k] = min(max(pos[k], lower[k]), upper[k])
    q0, q1, q2, q3 = quat[0], quat[1], quat[2], quat[3]
    rm = np.empty((3, 3))
    rm[0, 0] = q0 * q0 + q1 * q1 - q2 * q2 - q3 * q3
    rm[1, 1] = q0 * q0 - q1 * q1 + q2 * q2 - q3 * q3
    rm[2, 2] = q0 * q0 - q1 * q1 - q2 * q2 + q3 * q3
    rm[0, 1] = 2.0 * (q1 * q2 - q0 * q3)
    rm[0, 2] = 2.0 * (q1 * q3 + q0 * q2)
    rm[1, 0] = 2.0 * (q1 * q2 + q0 * q3)
    rm[1, 2] = 2.0 * (q2 * q3 - q0 * q1)
    rm[2, 0] = 2.0 * (q1 * q3 - q0 * q2)
    rm[2, 1] = 2.0 * (q2 * q3 + q0 * q1)
    r = np.zeros((3, 3))  # rm @ r0.T (no BLAS inside Numba without SciPy)
    for i in range(3):
        for j in range(3):
            for k in range(3):
                r[i, j] += rm[i, k] * r0[j, k]
    yaw = np.arctan2(r[1, 0], r[0, 0])
    pitch = np.arctan2(-r[2, 0], np.hypot(r[2, 1], r[2, 2]))
    roll = np.arctan2(r[2, 1], r[2, 2])
    a = (yaw, pitch, roll)
    b = (yaw + np.pi, np.pi - pitch, roll + np.pi)
    d1 = d2 = 0.0
    for k in range(3):
        d1 += abs(_wrap(a[k] - cur[k]))
        d2 += abs(_wrap(b[k] - cur[k]))
    for k in range(3):
        out[3 + k] = cur[k] + (_wrap(a[k] - cur[k]) if d1 <= d2 else _wrap(b[k] - cur[k]))
