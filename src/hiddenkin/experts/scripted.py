"""A privileged scripted expert: grasp the handle, then open along the true joint.

It reads ground truth from a :class:`~hiddenkin.sim.scene.Scene` (the true joint in the
world, the handle pose at the current configuration, the joint coordinate, the robot's
end-effector pose) and outputs the robots' action ``(pos (3,), quat (4,), fingers (2,))``.

Phases:

1. ``pregrasp``: move (speed-limited) to a point in front of the handle, fingers open,
   in the grasp orientation: approach axis into the front, closing axis across the
   handle's long direction (bars), horizontal for knobs. Of the two equivalent parallel
   -jaw orientations the one nearer the current hand is taken; low handles are reached
   with the approach tilted down (the Franka's wrist cannot hold a horizontal hand low).
2. ``approach``: slide along the approach axis onto the handle.
3. ``close``: close the fingers for a few steps.
4. ``open``: closed loop on the current handle pose: a commanded opening advances by
   ``dtheta`` (revolute) or ``dstep`` (prismatic) per step, never more than a lead ahead
   of the measured one; the desired handle pose is the current one moved along the true
   joint (rotated about the true axis, or translated along it) by the difference, and
   the hand target keeps the grasp offset measured at grasp time. If the hand loses the
   handle it lets go and starts again (a limited number of times).
5. ``done``: hold once the joint reaches the goal opening.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.sim.robots import FINGER_MAX
from hiddenkin.sim.scene import Scene
from hiddenkin.sim.transforms import (
    mat_to_quat,
    quat_angle,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    rotate,
    rotation_error,
)

__all__ = [
    "ExpertConfig",
    "ScriptedExpert",
    "Action",
    "success",
    "limit_step",
    "clip_action",
    "probe_front_depth",
    "approach_tilt",
    "grasp_pose",
    "rot_follow",
    "open_goal",
]

Action = tuple[np.ndarray, np.ndarray, np.ndarray]

PHASES = ("pregrasp", "approach", "close", "open", "done")

# fingertip reach beyond the ee site and half width of the pads along the hand x (m)
_FINGER_GEOMETRY = {"gripper": (0.02, 0.011), "franka": (0.02, 0.0185)}


def success(scene: Scene, door_angle: float = np.deg2rad(30.0), drawer_dist: float = 0.2) -> bool:
    """The paper's success: a door beyond 30 degrees, a drawer beyond 0.2 m."""
    q = scene.target_q()
    if scene.obj.joint.type == JointType.REVOLUTE:
        return q > door_angle
    return q > drawer_dist


@dataclass(frozen=True)
class ExpertConfig:
    """Scripted expert parameters (per control step where a rate is given)."""

    pregrasp_dist: float = 0.12
    """Stand-off of the pre-grasp point in front of the handle (m)."""
    grasp_depth: float = 0.0
    """Extra depth of the grasp point beyond the handle centre along the approach (m)."""
    max_lin_step: float = 0.05
    """Largest hand displacement commanded per step while reaching (m)."""
    max_ang_step: float = 0.15
    """Largest hand rotation commanded per step while reaching (rad)."""
    approach_step: float = 0.015
    """Depth advanced per step along the approach axis onto the handle (m)."""
    pos_tol: float = 0.012
    """Reach tolerance of the pre-grasp point (m)."""
    grasp_tol: float = 0.008
    """Reach tolerance of the grasp point (m)."""
    ang_tol: float = np.deg2rad(6.0)
    """Orientation tolerance before grasping (rad)."""
    close_steps: int = 12
    """Steps spent closing the fingers."""
    dtheta: float = 0.05
    """Revolute opening step (rad per control step)."""
    dstep: float = 0.015
    """Prismatic opening step (m per control step)."""
    max_lead_angle: float = 0.15
    """Largest lead of the commanded door angle over the measured one (rad)."""
    max_lead_dist: float = 0.045
    """Largest lead of the commanded drawer opening over the measured one (m)."""
    door_goal: float = 0.75
    """Stop opening a door at this angle (rad), or at the joint limit."""
    drawer_goal: float = 0.28
    """Stop opening a drawer at this distance (m), or at the joint limit."""
    lost_dist: float = 0.05
    """Grasp declared lost when the hand is this far from where the grasp should be (m)."""
    max_retries: int = 2
    """Regrasp attempts after a lost grasp."""
    reach_timeout: int = 60
    """Steps allowed for each reaching phase before moving on anyway."""
    tilt_max: float = 0.4
    """Largest downward tilt of the approach axis for low handles (rad)."""
    tilt_full_below: float = 0.25
    """Handle height above the arm base at which the full tilt applies (m)."""
    tilt_none_above: float = 0.6
    """Handle height above the arm base from which the approach is horizontal (m)."""

    bar_turn_follow: dict = field(default_factory=lambda: {"franka": 0.5})
    """Per robot, the share of a door's rotation the hand follows when the door turns about
    the bar's own axis (the round bar can turn between the pads); the Franka's wrist
    cannot follow a flap door or a side door fully."""

    def __post_init__(self) -> None:
        pos = (
            "pregrasp_dist",
            "approach_step",
            "max_lin_step",
            "max_ang_step",
            "pos_tol",
            "grasp_tol",
            "ang_tol",
            "dtheta",
            "dstep",
            "door_goal",
            "drawer_goal",
            "lost_dist",
            "max_lead_angle",
            "max_lead_dist",
        )
        for f in pos:
            if not getattr(self, f) > 0:
                raise ValueError(f"ExpertConfig.{f} must be > 0")
        if self.close_steps < 1 or self.reach_timeout < 1 or self.max_retries < 0:
            raise ValueError("ExpertConfig: close_steps, reach_timeout >= 1, max_retries >= 0")
        if not self.tilt_full_below < self.tilt_none_above:
            raise ValueError("ExpertConfig: tilt_full_below must be < tilt_none_above")


def limit_step(
    cur_p: np.ndarray,
    cur_q: np.ndarray,
    goal_p: np.ndarray,
    goal_q: np.ndarray,
    lin: float,
    ang: float,
) -> tuple[np.ndarray, np.ndarray]:
    """A pose at most ``lin`` (m) and ``ang`` (rad) from the current one towards a goal.

    Args:
        cur_p, cur_q: current position ``(3,)`` and orientation ``(4,)`` wxyz.
        goal_p, goal_q: goal position and orientation.
        lin, ang: largest translation and rotation.

    Returns:
        The limited target ``pos (3,)``, ``quat (4,)``.
    """
    d = goal_p - cur_p
    n = np.linalg.norm(d)
    p = goal_p if n <= lin else cur_p + d * (lin / n)
    e = rotation_error(goal_q, cur_q)
    a = np.linalg.norm(e)
    if a <= ang:
        return p, goal_q
    return p, quat_mul(quat_from_axis_angle(e / a, ang), cur_q)


def clip_action(
    action: np.ndarray,
    ee_pos: np.ndarray,
    ee_quat: np.ndarray,
    max_lin: float = 0.06,
    max_ang: float = 0.2,
) -> np.ndarray:
    """Bound an absolute action to a delta of the measured hand pose.

    The translation is clipped by norm to ``max_lin``, the rotation (axis-angle of
    ``target * current^-1``) to ``max_ang``; the fingers are unchanged.

    Args:
        action: ``(9,)`` absolute target ``(pos, quat wxyz, fingers)``.
        ee_pos, ee_quat: measured hand pose ``(3,)``, ``(4,)``.
        max_lin: largest translation (m).
        max_ang: largest rotation (rad).

    Returns:
        ``(9,)`` the clipped absolute target.
    """
    a = np.asarray(action, dtype=float)
    q = a[3:7] / np.linalg.norm(a[3:7])
    p, q = limit_step(
        np.asarray(ee_pos, float), np.asarray(ee_quat, float), a[:3], q, max_lin, max_ang
    )
    return np.concatenate([p, q, a[7:9]])


# -- grasp geometry shared by the experts (pure functions of the scene's state) ------------
def probe_front_depth(scene: Scene, data=None) -> float:
    """Distance from the handle centre back to the part's front surface (m).

    Ray casts towards the front beside the handle: the farthest hit on the target part is
    the front, nearer hits are the handle; 0.05 when nothing is hit.

    Args:
        scene: the scene (its handle and front at the state of ``data``).
        data: the ``MjData`` to cast in (default ``scene.data``); its kinematics must be
            computed.
    """
    import mujoco

    sc = scene
    d = sc.data if data is None else data
    hp, hq = sc.handle_world()
    n = sc.front_normal_world()
    if data is not None:  # the handle and front carried from the scene's state to data's
        bp, bq = sc.body_pose(sc.target_body_id)
        inv = quat_conj(bq)
        bid = sc.target_body_id
        dp, dq = d.xpos[bid].copy(), d.xquat[bid].copy()
        hp = dp + rotate(dq, rotate(inv, hp - bp))
        hq = quat_mul(dq, quat_mul(inv, hq))
        n = rotate(dq, rotate(inv, n))
    long_dir = rotate(hq, np.array([0.0, 0.0, 1.0]))
    side = np.cross(n, long_dir)
    if np.linalg.norm(side) < 1e-6:
        side = np.cross(n, np.array([0.0, 0.0, 1.0]))
    side /= np.linalg.norm(side)
    up = np.cross(side, n)
    best = None
    gid = np.zeros(1, dtype=np.int32)
    for off in (0.035, 0.05):
        for v in (side, -side, up, -up):
            start = hp + n * 0.2 + v * off
            dist = mujoco.mj_ray(sc.model, d, start, -n, None, 1, -1, gid)
            if dist >= 0 and int(sc.model.geom_bodyid[gid[0]]) in sc.target_body_ids:
                best = dist - 0.2 if best is None else max(best, dist - 0.2)
    return 0.05 if best is None else float(best)


def approach_tilt(scene: Scene, config: ExpertConfig, handle_z: float) -> float:
    """Downward tilt of the approach axis for a handle at height ``handle_z`` (rad).

    Only the Franka tilts: its wrist cannot hold a horizontal hand low above its base.
    """
    sc, c = scene, config
    if sc.robot.name != "franka":
        return 0.0
    base_z = float(sc.data.xpos[sc.robot.base_body_id][2])
    rel = handle_z - base_z - sc.robot.config.mount_height
    f = (c.tilt_none_above - rel) / (c.tilt_none_above - c.tilt_full_below)
    return float(np.clip(f, 0.0, 1.0) * c.tilt_max)


def grasp_pose(
    scene: Scene, config: ExpertConfig, front_depth: float, cur_quat: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """World pose of the ``ee`` site that grasps the handle now.

    Approach axis into the front (tilted down for low handles on the Franka), closing
    axis across a bar's long direction (horizontal for knobs); of the two equivalent
    parallel-jaw orientations the one nearer ``cur_quat`` is returned; the grasp point
    stays far enough from the front for the fingertips.

    Args:
        scene: the scene (handle and front read at its current state).
        config: expert parameters (``grasp_depth`` and the tilt).
        front_depth: :func:`probe_front_depth` of the part (m).
        cur_quat: ``(4,)`` current hand orientation (picks one of the two grasps).

    Returns:
        ``pos (3,)``, ``quat (4,)`` wxyz.
    """
    sc = scene
    hp, hq = sc.handle_world()
    n = sc.front_normal_world()
    a = -n
    kind = sc.obj.handle.kind
    if kind == "knob":
        long_dir = np.array([0.0, 0.0, 1.0])
    else:
        long_dir = rotate(hq, np.array([0.0, 0.0, 1.0]))
    c = np.cross(a, long_dir)
    if np.linalg.norm(c) < 1e-6:  # bar along the approach: close horizontally
        c = np.cross(a, np.array([0.0, 0.0, 1.0]))
    c /= np.linalg.norm(c)
    tilt = approach_tilt(sc, config, hp[2])
    if tilt > 0:
        k = np.cross(a, np.array([0.0, 0.0, -1.0]))
        if np.linalg.norm(k) > 1e-6:
            rq = quat_from_axis_angle(k / np.linalg.norm(k), tilt)
            a, c = rotate(rq, a), rotate(rq, c)
    r = np.stack([np.cross(c, a), c, a], 1)
    # keep the fingertips (TIP beyond the ee, pads W wide along the hand x) off the front
    tip, w = _FINGER_GEOMETRY.get(sc.robot.name, (0.02, 0.015))
    room = front_depth - 0.004 - w * np.sin(tilt)
    depth = min(config.grasp_depth, room / max(np.cos(tilt), 0.3) - tip)
    q1 = mat_to_quat(r)
    q2 = mat_to_quat(r @ np.diag([-1.0, -1.0, 1.0]))  # same grasp, fingers swapped
    q = q1 if quat_angle(q1, cur_quat) <= quat_angle(q2, cur_quat) else q2
    return hp + a * depth, q


def rot_follow(scene: Scene, config: ExpertConfig, axis: np.ndarray, hq: np.ndarray) -> float:
    """Share of the door's rotation about ``axis`` the hand follows (1 = rigidly).

    Less than 1 for a round bar turning about its own axis (``bar_turn_follow``).
    """
    bar = rotate(hq, np.array([0.0, 0.0, 1.0]))
    if scene.obj.handle.kind == "bar" and abs(float(bar @ axis)) > 0.9:
        return config.bar_turn_follow.get(scene.robot.name, 1.0)
    return 1.0


def open_goal(scene: Scene, config: ExpertConfig) -> float:
    """Opening at which the experts stop: the door / drawer goal or just below the limit."""
    j = scene.obj.joint
    g = config.door_goal if j.type == JointType.REVOLUTE else config.drawer_goal
    return min(g, j.upper - 0.02 * (j.upper - j.lower))


class ScriptedExpert:
    """Privileged state machine for one scene (see module docstring).

    Args:
        scene: the scene it acts in (ground truth is read from it every step).
        config: parameters.
    """

    def __init__(self, scene: Scene, config: ExpertConfig | None = None):
        self.scene = scene
        self.config = config or ExpertConfig()
        self.reset()

    def reset(self) -> None:
        """Start a new episode (call after ``scene.reset``)."""
        self.phase = "pregrasp"
        self.t_phase = 0
        self.retries = 0
        self.grasp_offset: tuple[np.ndarray, np.ndarray] | None = None
        self.grasp_q: tuple[float, np.ndarray] | None = None
        self.q_cmd: float | None = None
        self.hold: tuple[np.ndarray, np.ndarray] | None = None
        self._front_depth: float | None = None

    def front_depth(self) -> float:
        """Distance from the handle centre back to the part's front surface (m).

        Probed once per episode (:func:`probe_front_depth`).
        """
        if self._front_depth is None:
            self._front_depth = probe_front_depth(self.scene)
        return self._front_depth

    # -- grasp geometry ------------------------------------------------------------------
    def _tilt(self, handle_z: float) -> float:
        return approach_tilt(self.scene, self.config, handle_z)

    def grasp_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """World pose of the ``ee`` site that grasps the handle now: ``pos``, ``quat``."""
        _, cur_q = self.scene.robot.ee_pose(self.scene.data)
        return grasp_pose(self.scene, self.config, self.front_depth(), cur_q)

    # -- policy --------------------------------------------------------------------------
    def act(self) -> Action:
        """The action for the current state; advances the phase machine."""
        sc, c = self.scene, self.config
        cur_p, cur_q = sc.robot.ee_pose(sc.data)
        opened = np.full(2, FINGER_MAX)
        closed = np.zeros(2)
        self.t_phase += 1
        if self.phase != "done" and sc.target_q() >= self._goal():
            self.hold = (cur_p, cur_q)  # open enough (whatever the phase): stop here
            self.goto("done")
        if self.phase in ("pregrasp", "approach"):
            gp, gq = self.grasp_pose()
            a = rotate(gq, np.array([0.0, 0.0, 1.0]))
            if self.phase == "pregrasp":
                goal = gp - a * c.pregrasp_dist
                tol = c.pos_tol
                p, q = limit_step(cur_p, cur_q, goal, gq, c.max_lin_step, c.max_ang_step)
            else:
                # stay on the approach line: lateral error corrected at once, depth in steps
                goal, tol = gp, c.grasp_tol
                depth = float((gp - cur_p) @ a)
                p = gp - a * max(depth - c.approach_step, 0.0)
                p, q = limit_step(cur_p, cur_q, p, gq, c.max_lin_step, c.max_ang_step)
            err = np.linalg.norm(goal - cur_p)
            aerr = quat_angle(gq, cur_q)
            if (err < tol and aerr < c.ang_tol) or self.t_phase > c.reach_timeout:
                self.goto("approach" if self.phase == "pregrasp" else "close")
            return p, q, opened
        if self.phase == "close":
            gp, gq = self.grasp_pose()
            if self.t_phase >= c.close_steps:
                hp, hq = sc.handle_world()
                inv = quat_conj(hq)
                self.grasp_offset = (rotate(inv, cur_p - hp), quat_mul(inv, cur_q))
                self.grasp_q = (sc.target_q(), cur_q)
                self.q_cmd = None
                self.goto("open")
            return gp, gq, closed
        if self.phase == "open":
            return self._open_step(cur_p, cur_q)
        # done: hold the last target with closed fingers
        p, q = self.hold if self.hold is not None else (cur_p, cur_q)
        return p, q, closed

    def goto(self, phase: str) -> None:
        """Enter ``phase`` now (the grasp primitive restarts at ``"pregrasp"`` to regrasp)."""
        self.phase = phase
        self.t_phase = 0

    def _rot_follow(self, axis: np.ndarray, hq: np.ndarray) -> float:
        """Share of the door's rotation the hand follows (1 = rigidly)."""
        return rot_follow(self.scene, self.config, axis, hq)

    def _goal(self) -> float:
        return open_goal(self.scene, self.config)

    def _open_step(self, cur_p: np.ndarray, cur_q: np.ndarray) -> Action:
        sc, c = self.scene, self.config
        closed = np.zeros(2)
        hp, hq = sc.handle_world()
        op, oq = self.grasp_offset
        want_p = hp + rotate(hq, op)
        if np.linalg.norm(want_p - cur_p) > c.lost_dist:
            if self.retries < c.max_retries:
                self.retries += 1
                self.goto("pregrasp")
                return cur_p, cur_q, np.full(2, FINGER_MAX)
            self.goto("done")
        q_now = sc.target_q()
        if q_now >= self._goal():
            self.hold = (cur_p, cur_q)
            self.goto("done")
            return cur_p, cur_q, closed
        j = sc.joint_world()
        rev = j.type == JointType.REVOLUTE
        # the commanded opening advances at a fixed rate, at most `lead` ahead of the part
        lead = c.max_lead_angle if rev else c.max_lead_dist
        rate = c.dtheta if rev else c.dstep
        q_cmd = q_now if self.q_cmd is None else self.q_cmd
        q_cmd = min(max(q_cmd, q_now) + rate, q_now + lead, self._goal() + (0.05 if rev else 0.02))
        self.q_cmd = q_cmd
        if rev:
            step = q_cmd - q_now
            rq = quat_from_axis_angle(j.axis, step)
            hp2 = j.pivot + rotate(rq, hp - j.pivot)
            hq2 = quat_mul(rq, hq)
            f = self._rot_follow(j.axis, hq)
            if f < 1.0:  # the round bar turns between the pads; the hand turns less
                q0, eq0 = self.grasp_q
                turn = quat_from_axis_angle(j.axis, f * (q_now + step - q0))
                return hp2 + rotate(hq2, op), quat_mul(turn, eq0), closed
        else:
            hp2, hq2 = hp + j.axis * (q_cmd - q_now), hq
        return hp2 + rotate(hq2, op), quat_mul(hq2, oq), closed
