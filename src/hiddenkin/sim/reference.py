"""Reference implementations of the simulation's compiled kinematics (tests, ``bench env``).

Slow on purpose and written with MuJoCo's own functions and NumPy, so that the compiled
paths of :mod:`hiddenkin.sim.kinematics` (used by :mod:`hiddenkin.sim.robots`) have
something plain to be checked against, as :mod:`hiddenkin.articulation.reference` is for
the belief:

- :class:`FrankaReferenceIK`: :meth:`hiddenkin.sim.robots.Franka.ik` on ``mj_kinematics``
  and ``mj_jacSite`` of a scratch copy of the scene;
- :func:`gripper_joint_targets`: :meth:`hiddenkin.sim.robots.FloatingGripper.joint_targets`
  with ``mju_quat2Mat`` and NumPy.

The rotation error is the one NumPy implementation, :func:`hiddenkin.sim.transforms.rotation_error`.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from hiddenkin.sim.robots import HAND_R0, FloatingGripper, Franka, site_quat
from hiddenkin.sim.transforms import rotation_error

__all__ = ["FrankaReferenceIK", "gripper_joint_targets"]


class FrankaReferenceIK:
    """The Franka's damped-least-squares IK in NumPy on MuJoCo's kinematics.

    Args:
        robot: the bound Franka; its model gets a scratch ``MjData`` here.
    """

    def __init__(self, robot: Franka):
        self.robot = robot
        self._scratch = mujoco.MjData(robot.model)
        self._jacp = np.zeros((3, robot.model.nv))
        self._jacr = np.zeros((3, robot.model.nv))

    def __call__(self, data: mujoco.MjData, pos: np.ndarray, quat: np.ndarray) -> np.ndarray:
        """``(9,)`` base and arm joint targets, as :meth:`Franka.ik` computes them."""
        rb = self.robot
        cfg = rb.config
        m, s = rb.model, self._scratch
        s.qpos[:] = data.qpos
        q = data.qpos[rb.ik_qpos].copy()
        lam2 = cfg.damping**2
        for it in range(cfg.ik_iters):
            if it > 0:
                s.qpos[rb.ik_qpos] = q
            mujoco.mj_kinematics(m, s)
            mujoco.mj_comPos(m, s)
            cur_p = s.site_xpos[rb.ee_site_id]
            cur_q = site_quat(s.site_xmat[rb.ee_site_id])
            ep = pos - cur_p
            n = np.linalg.norm(ep)
            if n > cfg.max_pos_step:
                ep *= cfg.max_pos_step / n
            er = rotation_error(quat, cur_q)
            n = np.linalg.norm(er)
            if n > cfg.max_rot_step:
                er *= cfg.max_rot_step / n
            mujoco.mj_jacSite(m, s, self._jacp, self._jacr, rb.ee_site_id)
            jac = np.concatenate([self._jacp[:, rb.ik_dof], self._jacr[:, rb.ik_dof]])
            e = np.concatenate([ep, er])
            w = rb.w.copy()
            for _ in range(2):  # a joint pushed into its limit is frozen and IK re-solved
                jw = jac * w  # J W
                a = jw @ jac.T + lam2 * np.eye(6)
                sol = np.linalg.solve(a, np.concatenate([e[:, None], jac], 1))
                dq = jw.T @ sol[:, 0]
                pinv_j = jw.T @ sol[:, 1:]  # (9, 9) = W J^T (J W J^T + l^2)^-1 J
                dn = cfg.nullspace_gain * (rb.rest - q) * (w > 0)
                dn[:2] = 0.0
                dq += dn - pinv_j @ dn
                stuck = ((q + dq > rb.hi) & (dq > 0)) | ((q + dq < rb.lo) & (dq < 0))
                if not stuck.any():
                    break
                w = np.where(stuck, 0.0, w)
            q = np.clip(q + dq, rb.lo, rb.hi)
        return q


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2 * np.pi) - np.pi


def _zyx_from_mat(r: np.ndarray) -> np.ndarray:
    """Intrinsic z-y-x angles ``(yaw, pitch, roll)`` of ``R = Rz Ry Rx``."""
    yaw = math.atan2(r[1, 0], r[0, 0])
    pitch = math.atan2(-r[2, 0], math.hypot(r[2, 1], r[2, 2]))
    roll = math.atan2(r[2, 1], r[2, 2])
    return np.array([yaw, pitch, roll])


def gripper_joint_targets(
    robot: FloatingGripper, data: mujoco.MjData, pos: np.ndarray, quat: np.ndarray
) -> np.ndarray:
    """``(6,)`` slide and hinge targets, as :meth:`FloatingGripper.joint_targets` computes
    them in one compiled call."""
    w = robot.config.workspace
    p = np.clip(pos, [w[0], w[2], w[4]], [w[1], w[3], w[5]])
    rm = np.empty(9)
    mujoco.mju_quat2Mat(rm, quat)
    r = rm.reshape(3, 3) @ HAND_R0.T
    ang = _zyx_from_mat(r)
    cur = data.qpos[robot.qpos_adr[3:6]]
    # both Euler solutions; keep the one nearer the current angles, unwrapped
    alt = np.array([ang[0] + np.pi, np.pi - ang[1], ang[2] + np.pi])
    c1 = cur + _wrap(ang - cur)
    c2 = cur + _wrap(alt - cur)
    ang = c1 if np.abs(c1 - cur).sum() <= np.abs(c2 - cur).sum() else c2
    return np.concatenate([p, ang])
