"""What every robot shares: the action, the ``ee`` frame and :class:`Robot`, the binding to
a compiled model.

The robots themselves are :mod:`hiddenkin.sim.robots` (the floating gripper, the Franka
and the dispatch by name) and :mod:`hiddenkin.sim.arm` (any serial arm from an MJCF file);
both build on this module, so neither imports the other's internals. The conventions of
the ``ee`` frame and the action are in :mod:`hiddenkin.sim.robots`' docstring.
"""

from __future__ import annotations

import mujoco
import numpy as np

from hiddenkin.sim.joint_tables import FINGER_MAX

__all__ = ["Robot", "PREFIX", "FINGER_MAX", "FIXED_ROBOTS", "site_quat", "sanitize_action"]

PREFIX = "robot/"
FIXED_ROBOTS = ("gripper", "franka")
"""The robots whose MJCF is written in :mod:`hiddenkin.sim.robots` (not arms from a file)."""


def site_quat(xmat: np.ndarray) -> np.ndarray:
    """``(4,)`` wxyz quaternion (``w >= 0``) of a site's flat ``(9,)`` rotation matrix."""
    q = np.empty(4)
    mujoco.mju_mat2Quat(q, xmat)
    return -q if q[0] < 0 else q


def sanitize_action(
    pos: np.ndarray, quat: np.ndarray, fingers: np.ndarray, cur_pos, cur_quat, cur_fing
) -> tuple[np.ndarray, np.ndarray, np.ndarray, bool]:
    """Replace non-finite or degenerate action parts by the current state."""
    ok = True
    pos = np.asarray(pos, dtype=float).reshape(-1)
    quat = np.asarray(quat, dtype=float).reshape(-1)
    fingers = np.asarray(fingers, dtype=float).reshape(-1)
    if pos.shape != (3,) or quat.shape != (4,) or fingers.shape != (2,):
        raise ValueError(
            f"action must be pos (3,), quat (4,), fingers (2,); got {pos.shape}, "
            f"{quat.shape}, {fingers.shape}"
        )
    if not np.isfinite(pos).all():
        pos, ok = np.array(cur_pos, dtype=float), False
    n = np.linalg.norm(quat)
    if not np.isfinite(quat).all() or n < 1e-6:
        quat, ok = np.array(cur_quat, dtype=float), False
    else:
        quat = quat / n
    if not np.isfinite(fingers).all():
        fingers, ok = np.array(cur_fing, dtype=float), False
    return pos, quat, np.clip(fingers, 0.0, FINGER_MAX), ok


class Robot:
    """Common interface of the robots; bind one to a compiled model by name.

    Attributes:
        name: ``"gripper"``, ``"franka"``, a builtin arm's name (``"ur6"``) or, for an
            arm's file, ``"arm:"`` and the file's stem.
        model: the compiled scene model.
        ee_site_id: id of the ``robot/ee`` site (an arm's own ``ee`` site, prefixed).
        joint_names: names of the robot's joints in proprio order.
        qpos_adr, dof_adr: ``(J,)`` addresses of those joints.
        base_body_id: the body reported as ``base_pos`` in :meth:`proprio`.
        last_action_valid: ``False`` when the last action had non-finite parts (they were
            replaced by the current state).
    """

    name: str = "robot"

    def __init__(
        self, model: mujoco.MjModel, joint_names: list[str], base_body: str, ee_site: str = "ee"
    ):
        self.model = model
        self.ee_site_id = self._id(mujoco.mjtObj.mjOBJ_SITE, ee_site)
        self.joint_names = list(joint_names)
        jids = [self._id(mujoco.mjtObj.mjOBJ_JOINT, j) for j in joint_names]
        self.joint_ids = np.array(jids)
        self.qpos_adr = model.jnt_qposadr[self.joint_ids].copy()
        self.dof_adr = model.jnt_dofadr[self.joint_ids].copy()
        self.base_body_id = self._id(mujoco.mjtObj.mjOBJ_BODY, base_body)
        self.finger_qpos_adr = self.qpos_adr[-2:]
        self.last_action_valid = True
        body_ids = [b for b in range(model.nbody) if (model.body(b).name or "").startswith(PREFIX)]
        self.body_ids = np.array(body_ids, dtype=np.int32)

    def _id(self, kind: mujoco.mjtObj, name: str) -> int:
        i = mujoco.mj_name2id(self.model, kind, PREFIX + name)
        if i < 0:
            raise ValueError(f"robot element {PREFIX + name!r} not found in the model")
        return int(i)

    def _act(self, name: str) -> int:
        return self._id(mujoco.mjtObj.mjOBJ_ACTUATOR, name)

    # -- state -----------------------------------------------------------------------
    def ee_pose(self, data: mujoco.MjData) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the ``ee`` site: ``pos (3,)``, ``quat (4,)`` wxyz."""
        pos = data.site_xpos[self.ee_site_id].copy()
        return pos, site_quat(data.site_xmat[self.ee_site_id])

    def finger_opening(self, data: mujoco.MjData) -> np.ndarray:
        """``(2,)`` opening of finger 0 (+y side) and finger 1 (-y side) in metres."""
        return data.qpos[self.finger_qpos_adr].copy()

    def proprio_names(self) -> list[str]:
        """Names of the :meth:`proprio` dimensions, in order."""
        short = [j.split(":")[-1] for j in self.joint_names]
        return (
            [f"qpos/{j}" for j in short]
            + [f"qvel/{j}" for j in short]
            + ["base_pos/x", "base_pos/y", "base_pos/z"]
            + ["ee_pos/x", "ee_pos/y", "ee_pos/z"]
            + ["ee_quat/w", "ee_quat/x", "ee_quat/y", "ee_quat/z"]
        )

    def proprio(self, data: mujoco.MjData) -> np.ndarray:
        """Proprioception ``(2 J + 10,)`` float32: joint positions ``(J,)`` (m / rad),
        joint velocities ``(J,)``, base position ``(3,)``, end-effector position ``(3,)``
        and quaternion ``(4,)`` wxyz (sign fixed to ``w >= 0``). See :meth:`proprio_names`.
        """
        out = np.empty(self.proprio_dim, np.float32)
        self.proprio_into(data, out)
        return out

    def proprio_into(self, data: mujoco.MjData, out: np.ndarray) -> None:
        """Write :meth:`proprio` into ``out[:2 J + 10]`` (the environment's observation row)."""
        j, sid = len(self.joint_names), self.ee_site_id
        out[:j] = data.qpos[self.qpos_adr]
        out[j : 2 * j] = data.qvel[self.dof_adr]
        out[2 * j : 2 * j + 3] = data.xpos[self.base_body_id]
        out[2 * j + 3 : 2 * j + 6] = data.site_xpos[sid]
        out[2 * j + 6 : 2 * j + 10] = site_quat(data.site_xmat[sid])

    @property
    def proprio_dim(self) -> int:
        return 2 * len(self.joint_names) + 10

    # -- control ---------------------------------------------------------------------
    def apply_action(
        self, data: mujoco.MjData, pos: np.ndarray, quat: np.ndarray, fingers: np.ndarray
    ) -> bool:
        """Set ``data.ctrl`` from a world-frame target pose and finger openings.

        Args:
            data: the scene's data (kinematics of the current state must be computed,
                as they are after ``mj_step`` / ``mj_forward``).
            pos: ``(3,)`` target ``ee`` position.
            quat: ``(4,)`` target ``ee`` orientation, wxyz (normalised here).
            fingers: ``(2,)`` target openings, clipped to ``[0, 0.04]``.

        Returns:
            ``True`` when the action was finite; otherwise non-finite parts were replaced
            by the current state and ``False`` is returned (never raises on values).
        """
        cur_p, cur_q = self.ee_pose(data)
        pos, quat, fingers, ok = sanitize_action(
            pos, quat, fingers, cur_p, cur_q, self.finger_opening(data)
        )
        self.last_action_valid = ok
        self.set_targets(data, pos, quat, fingers)
        return ok

    def set_targets(
        self, data: mujoco.MjData, pos: np.ndarray, quat: np.ndarray, fingers: np.ndarray
    ) -> None:
        """:meth:`apply_action` for an action already checked: ``pos`` finite, ``quat``
        a unit quaternion, ``fingers`` within ``[0, FINGER_MAX]`` (as the environment's
        own action check leaves them)."""
        raise NotImplementedError

    def reset(self, data: mujoco.MjData, rng: np.random.Generator | None = None) -> None:
        """Put the robot in its ready configuration (qpos, qvel = 0, ctrl holding it).

        With an ``rng`` and a config's ``home_jitter`` > 0 the start is randomised
        (Gaussian position offsets of the hand / the base, in metres); without an rng
        the reset is deterministic.
        """
        raise NotImplementedError
