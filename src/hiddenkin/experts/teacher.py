"""A privileged teacher that labels any state: the action is a function of the state alone.

DAgger asks the teacher what to do in the states the *student* reaches (the hand off the
handle, the part half open, the grasp lost), so :class:`StateTeacher` keeps no memory of
a trajectory: at every call it reads the ground truth of a
:class:`~hiddenkin.sim.scene.Scene` (the true joint, the handle pose, the joint coordinate,
the hand pose and velocity, the finger openings and contacts), decides the phase from it
and returns an absolute target in the environment's action format ``(pos (3,), quat wxyz
(4,), fingers (2,))``. The grasp geometry is the scripted expert's
(:mod:`hiddenkin.experts.scripted`).

Phases, checked in this order:

1. ``done``: the part is open past the goal: hold the current pose, fingers closed.
2. ``holding``: the fingers are closed on the handle (both touch it, or one does while
   the fingers are closed and the hand stays at the grasp), they no longer close fast,
   and the hand is where a grasp of the current handle puts it: the grasp pose moved
   along the true joint by a lead ahead of the current opening (rotated about the true
   axis through the pivot, or translated along it), fingers closed.
3. ``closing``: the hand is at the grasp pose and the fingers are open, or closing and
   not yet closed on nothing: the grasp pose, fingers closed.
4. ``approach``: fingers open, the hand on the approach line in front of the handle and
   aligned with the grasp: slide onto the handle along the approach axis.
5. ``retreat``: the hand is close to the part's front and its fingers are not open or it
   is misaligned: open the fingers (without moving while closed fingers touch the
   handle), then back off along the outward normal, so that the next move does not sweep
   through the part (an open finger caught on the handle backs out along the approach
   line instead).
6. ``pregrasp``: otherwise a speed-limited move to the stand-off point in front of the
   handle, fingers open.

Only geometry is cached, per scene: the front depth behind the handle and the handle's
geoms (found in a scratch copy with the part closed and the robot at home), and the finger
bodies. So two teachers, or one teacher asked twice, give the same label for the same
state.
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import mujoco
import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.spec import JointSpec
from hiddenkin.experts.scripted import (
    ExpertConfig,
    grasp_pose,
    limit_step,
    open_goal,
    probe_front_depth,
    rot_follow,
)
from hiddenkin.sim.robots import FINGER_MAX
from hiddenkin.sim.scene import Scene
from hiddenkin.sim.transforms import (
    quat_angle,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_to_mat,
    rotate,
    rotation_error,
)

__all__ = [
    "TeacherParams",
    "TeacherLabel",
    "StateTeacher",
    "TEACHER_PHASES",
]

TEACHER_PHASES = ("done", "holding", "closing", "approach", "retreat", "pregrasp")


@dataclass(frozen=True)
class TeacherParams:
    """Thresholds of the state classification and the opening lead of the teacher."""

    canonical_grasp: bool = True
    """Reach for the canonical one of the two parallel-jaw grasps (``grasp_pose``), not
    the one nearer the hand; the hand that holds the handle keeps the nearer one either way.
    """
    lead_angle: float = 0.15
    """Lead of the commanded door angle over the current one while holding (rad)."""
    lead_dist: float = 0.045
    """Lead of the commanded drawer opening over the current one while holding (m)."""
    lead_dist_robot: dict = field(default_factory=lambda: {"gripper": 0.03})
    """Per robot, a drawer lead replacing ``lead_dist``: the floating gripper's pads slip
    under the longer lead's pull on a drawer at rest."""
    open_frac: float = 0.75
    """Fingers count as open when both openings exceed this share of ``FINGER_MAX``."""
    grip_max: float = 0.75
    """With one finger on the handle, both openings must be below this share of
    ``FINGER_MAX`` to count as a grip ..."""
    grip_min: float = 0.002
    """... and their sum above this (not closed on nothing) (m), with the hand within
    ``close_keep_tol`` of the grasp pose."""
    hold_finger_speed: float = 0.3
    """Fingers faster than this (m/s) are still closing: no pull yet."""
    hold_tol: float = 0.05
    """Largest distance of the hand from the grasp point while holding (m; along a bar
    only the part beyond the bar's half length counts)."""
    hold_offset: float = 0.015
    """Largest offset of the hand from the grasp point (across a bar) kept while opening;
    a larger one is pulled back to this (m)."""
    hold_twist: float = 0.15
    """Largest rotation of the hand from the grasp orientation kept while opening; a larger
    one is turned back to this (rad)."""
    turn_after: float = 0.0
    """Door angle (rad) over which the holding label's lead of the hand's turn grows from
    none to ``lead_angle``: at a door that has not moved the hand pulls along the door's
    arc at the current grasp orientation, as the belief-driven controller's probe pulls
    before the tracks show motion. ``0`` (the default) leads the turn from the first step:
    ``lead_angle`` of turn at a door that has not moved, which a student, unable to tell a
    hinged door from a sliding panel of the same look, copies on the panel and loses the
    grip (``experiments/sliders/probe.py``)."""
    close_start_tol: float = 0.015
    """Distance to the grasp pose at which open fingers start closing (m)."""
    close_still_tol: float = 0.02
    """The same for a hand at rest (the approach cannot get closer) (m)."""
    close_ang_tol: float = 0.2
    """Orientation error within which open fingers start closing (rad; twice that keeps
    closing fingers closing). The scripted expert closes within 8 mm and 6 deg; labels that
    sharp left students stuck a centimetre off the grasp with open fingers, the label
    flipping between "close" and "slide in" as the blocked hand jittered about the
    at-rest speed (docs/measurements.md). The looser box still opens every perturbed start
    (``tests/experts/test_teacher.py --run-slow``)."""
    hand_still: float = 0.02
    """A hand slower than this relative to the handle counts as at rest (m/s)."""
    close_keep_tol: float = 0.025
    """Distance to the grasp pose within which closing fingers keep closing (m)."""
    lat_tol: float = 0.02
    """Largest distance from the approach line to slide in, at the grasp point (m)."""
    lat_slope: float = 0.1
    """Growth of that distance per metre of depth in front of the grasp point."""
    approach_ang_tol: float = 0.2
    """Largest orientation error to slide in (rad)."""
    clearance: float = 0.08
    """Height above the handle centre, along the outward normal, below which a
    misaligned or closed hand backs off before moving to the stand-off point (m)."""
    retreat_ang: float = 0.35
    """Orientation error that counts as misaligned near the part (rad)."""
    contact_dist: float = 1e-3
    """Contacts with a larger distance are ignored (m)."""
    smooth_reach: bool = True
    """Reach with one continuous funnel (:meth:`StateTeacher._reach`) instead of the
    phase switches pre-grasp / approach / retreat. The switches label neighbouring states
    with opposite motions (slide in, hold at the stand-off, back off), and a student that
    regresses the labels near a switch averages them: measured, it hovered at the
    stand-off, 10-12 cm from the handle, with a mean label error of 0.3 per component."""

    def __post_init__(self) -> None:
        for f in (
            "lead_angle",
            "lead_dist",
            "grip_max",
            "grip_min",
            "hold_finger_speed",
            "hold_tol",
            "hold_offset",
            "hold_twist",
            "close_start_tol",
            "close_still_tol",
            "hand_still",
            "close_keep_tol",
            "close_ang_tol",
            "lat_tol",
            "approach_ang_tol",
            "clearance",
            "retreat_ang",
        ):
            if not getattr(self, f) > 0:
                raise ValueError(f"TeacherParams.{f} must be > 0")
        if not (np.isfinite(self.turn_after) and self.turn_after >= 0):
            raise ValueError(f"TeacherParams.turn_after must be >= 0, got {self.turn_after!r}")
        if not all(v > 0 for v in self.lead_dist_robot.values()):
            raise ValueError("TeacherParams.lead_dist_robot values must be > 0")
        if not 0 < self.open_frac < 1:
            raise ValueError("TeacherParams.open_frac must be in (0, 1)")


@dataclass(frozen=True)
class TeacherLabel:
    """The teacher's label of one state.

    Attributes:
        action: ``(9,)`` absolute target: ``ee`` position (3, world, m), orientation
            quaternion wxyz (4), finger openings (2, m).
        phase: the phase the state was classified as (one of :data:`TEACHER_PHASES`).
    """

    action: np.ndarray
    phase: str

    @property
    def pos(self) -> np.ndarray:
        """``(3,)`` target position."""
        return self.action[:3]

    @property
    def quat(self) -> np.ndarray:
        """``(4,)`` target orientation wxyz."""
        return self.action[3:7]

    @property
    def fingers(self) -> np.ndarray:
        """``(2,)`` target finger openings."""
        return self.action[7:9]


@dataclass
class _SceneGeometry:
    """Per-scene constants that depend on the geometry only.

    Attributes:
        front_depth: distance from the handle centre back to the part's front (m).
        finger_bodies: body ids of finger 0 and of finger 1.
        handle_mask: ``(ngeom,)`` the geoms of the handle (target-part geoms inside the
            handle's box, grown by a margin, and not larger than it).
        closing_ref: ``(3,)`` unit world direction that picks one of the two parallel-jaw
            grasps before the hand holds the handle (:meth:`StateTeacher.grasp_pose`): the
            hand's closing axis at home, tipped down by ``CLOSING_TIP``.
    """

    front_depth: float
    finger_bodies: tuple[np.ndarray, np.ndarray]
    handle_mask: np.ndarray = field(repr=False)
    closing_ref: np.ndarray = field(default_factory=lambda: np.array([0.0, -1.0, 0.0]))


CLOSING_TIP = 0.5
"""Downward share added to the home closing axis in :attr:`_SceneGeometry.closing_ref`: a
horizontal bar's two grasps close vertically, both a quarter turn from the home hand
(which closes horizontally), and the tip picks the one whose +y finger is below."""


def _finger_bodies(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """Bodies of finger 0 and finger 1 (the finger joints' bodies and bodies below)."""
    m = scene.model
    out = []
    for jid in scene.robot.joint_ids[-2:]:
        root = int(m.jnt_bodyid[jid])
        ids = [root] + [b for b in range(root + 1, m.nbody) if m.body_parentid[b] == root]
        out.append(np.array(ids, dtype=np.int32))
    return out[0], out[1]


def _probe_scene(scene: Scene) -> _SceneGeometry:
    """Probe the front depth in a scratch copy: part closed, robot at home."""
    m = scene.model
    scene.bind()  # the model may be shared: this scene's object pose
    scratch = mujoco.MjData(m)
    scratch.qpos[scene.target_qpos_adr] = 0.0
    scene.robot.reset(scratch)
    mujoco.mj_forward(m, scratch)
    _, home_q = scene.robot.ee_pose(scratch)
    ref = quat_to_mat(home_q)[:, 1] - CLOSING_TIP * np.array([0.0, 0.0, 1.0])
    return _SceneGeometry(
        probe_front_depth(scene, scratch),
        _finger_bodies(scene),
        _handle_geoms(scene, scratch),
        ref / np.linalg.norm(ref),
    )


def _handle_geoms(scene: Scene, data: mujoco.MjData, margin: float = 0.03) -> np.ndarray:
    """``(ngeom,)`` mask of the handle's geoms (see :class:`_SceneGeometry`)."""
    m = scene.model
    hp, hq = scene.handle_world()
    bp, bq = scene.body_pose(scene.target_body_id)
    bid = scene.target_body_id
    # the handle frame carried from the scene's state to the scratch state
    inv = quat_conj(bq)
    dp, dq = data.xpos[bid].copy(), data.xquat[bid].copy()
    hp = dp + rotate(dq, rotate(inv, hp - bp))
    hq = quat_mul(dq, quat_mul(inv, hq))
    size = np.abs(np.asarray(scene.obj.handle.size, dtype=float))
    on_part = np.isin(m.geom_bodyid, scene.target_body_ids)
    local = rotate(quat_conj(hq), data.geom_xpos - hp)  # (ngeom, 3)
    inside = np.all(np.abs(local) <= size + margin, axis=1)
    small = m.geom_rbound <= np.linalg.norm(size) + margin
    return on_part & inside & small


class StateTeacher:
    """Labels any state of a scene with the privileged expert's action (module docstring).

    Args:
        config: the scripted expert's parameters (grasp geometry, speeds, goals).
        params: the teacher's own thresholds and lead.
    """

    def __init__(self, config: ExpertConfig | None = None, *, params: TeacherParams | None = None):
        self.config = config or ExpertConfig()
        self.params = params or TeacherParams()
        self._geometry: dict[int, tuple[weakref.ref, _SceneGeometry]] = {}

    # -- geometry ------------------------------------------------------------------------
    def geometry(self, scene: Scene) -> _SceneGeometry:
        """The scene's geometry constants (probed on first use, then cached)."""
        hit = self._geometry.get(id(scene))
        if hit is not None and hit[0]() is scene:
            return hit[1]
        g = _probe_scene(scene)
        self._geometry = {k: v for k, v in self._geometry.items() if v[0]() is not None}
        self._geometry[id(scene)] = (weakref.ref(scene), g)
        return g

    def front_depth(self, scene: Scene) -> float:
        """Distance from the handle centre back to the part's front (m)."""
        return self.geometry(scene).front_depth

    def grasp_pose(self, scene: Scene, *, canonical: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """The ``ee`` pose that grasps the current handle.

        Of the two parallel-jaw grasps (fingers swapped), the one nearer the hand's current
        orientation, or with ``canonical`` the one whose closing axis (the hand's y) points
        along the scene's ``closing_ref``. The nearer one is what a hand holding the handle
        keeps; before the grasp it makes the label flip where the two are about equally
        far (a horizontal bar seen from the home orientation: a quarter turn from either),
        and a student regressing such labels averages them. The reach phases use the
        canonical grasp, so that the label is one function of the state there.
        """
        _, cur_q = scene.robot.ee_pose(scene.data)
        gp, gq = grasp_pose(scene, self.config, self.front_depth(scene), cur_q)
        return gp, (self._canonical(scene, gq) if canonical else gq)

    def _canonical(self, scene: Scene, gq: np.ndarray) -> np.ndarray:
        """Of ``gq`` and its fingers-swapped twin, the one closing along ``closing_ref``
        (the twin is a half turn about the hand's z: same position and approach axis)."""
        if float(quat_to_mat(gq)[:, 1] @ self.geometry(scene).closing_ref) < 0:
            return quat_mul(gq, np.array([0.0, 0.0, 0.0, 1.0]))
        return gq

    def finger_contacts(self, scene: Scene) -> tuple[bool, bool]:
        """Whether finger 0 and finger 1 touch the handle now."""
        g = self.geometry(scene)
        d, m = scene.data, scene.model
        n = d.ncon
        if n == 0:
            return False, False
        con = d.contact
        near = con.dist[:n] < self.params.contact_dist
        geoms = con.geom[:n]  # (n, 2)
        b = m.geom_bodyid[geoms]
        tgt = g.handle_mask[geoms]
        out = []
        for fb in g.finger_bodies:
            f = np.isin(b, fb)
            out.append(bool(np.any(near & ((f[:, 0] & tgt[:, 1]) | (f[:, 1] & tgt[:, 0])))))
        return out[0], out[1]

    # -- labels --------------------------------------------------------------------------
    def label(self, scene: Scene, joint: JointSpec | None = None) -> TeacherLabel:
        """The teacher's action and phase for the scene's current state.

        Reads the state only (never writes to ``scene``); the kinematics and contacts of
        ``scene.data`` must be those of its state (as after ``mj_step`` or ``mj_forward``).

        Args:
            scene: the scene.
            joint: the joint (world frame) the holding label opens along, in place of the
                true one (a belief's estimate: ``hiddenkin.learning.teachers``); every other
                phase reads the true state as without it. Of another type than the true
                joint, its lead is counted from a closed part.
        """
        phase, pos, quat, fingers = self._decide(scene, joint)
        action = np.concatenate([pos, quat, fingers]).astype(np.float64)
        return TeacherLabel(action=action, phase=phase)

    def __call__(self, scene: Scene) -> TeacherLabel:
        return self.label(scene)

    def _decide(
        self, scene: Scene, joint: JointSpec | None = None
    ) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
        sc, c, tp = scene, self.config, self.params
        d = sc.data
        cur_p, cur_q = sc.robot.ee_pose(d)
        opened = np.full(2, FINGER_MAX)
        closed = np.zeros(2)
        q_now = sc.target_q()
        goal = open_goal(sc, c)
        if q_now >= goal:
            return "done", cur_p, cur_q, closed

        fing = sc.robot.finger_opening(d)
        fingers_open = bool(np.all(fing > tp.open_frac * FINGER_MAX))
        touch = self.finger_contacts(sc)

        gp, gq = self.grasp_pose(sc)
        hp, hq = sc.handle_world()
        n = sc.front_normal_world()
        a = rotate(gq, np.array([0.0, 0.0, 1.0]))
        err = cur_p - gp
        dist = float(np.linalg.norm(err))
        aerr = float(quat_angle(gq, cur_q))

        # holding: closed on the handle, where a grasp of it puts the hand; one finger off
        # the handle for a moment (a bounce, a slip) does not end the grasp
        gripped = touch[0] and touch[1]
        if not gripped and (touch[0] or touch[1]):
            gripped = bool(
                np.all(fing < tp.grip_max * FINGER_MAX)
                and fing.sum() > tp.grip_min
                and dist < tp.close_keep_tol
            )
        settling = bool(np.abs(d.qvel[sc.robot.dof_adr[-2:]]).max() > tp.hold_finger_speed)
        if gripped and not fingers_open and not settling:
            if self._grasp_dist(sc, err, hq) < tp.hold_tol:
                p, q = self._open_step(sc, cur_p, cur_q, gp, gq, hq, q_now, goal, joint)
                return "holding", p, q, closed

        # before the grasp: one of the two grasps for every state (grasp_pose)
        if self.params.canonical_grasp:  # same point and approach axis: only the roll
            gq = self._canonical(sc, gq)
            aerr = float(quat_angle(gq, cur_q))

        # closing: at the grasp pose with open fingers, or fingers still closing there
        v = self._hand_speed(sc, hp)
        if fingers_open:
            start = dist < tp.close_start_tol or (dist < tp.close_still_tol and v < tp.hand_still)
            if start and aerr < tp.close_ang_tol:
                return "closing", gp, gq, closed
        elif (
            dist < tp.close_keep_tol
            and aerr < 2 * tp.close_ang_tol
            and (fing.sum() > tp.grip_min or touch[0] or touch[1])
        ):  # fingers closed all the way, touching nothing, hold nothing
            return "closing", gp, gq, closed

        if tp.smooth_reach:
            return self._reach(sc, cur_p, cur_q, gp, gq, a, hp, n, fingers_open, touch)

        # approach: open fingers on the approach line, aligned: slide in
        depth = float((gp - cur_p) @ a)
        lat = float(np.linalg.norm((gp - cur_p) - a * depth))
        if (
            fingers_open
            and lat < tp.lat_tol + tp.lat_slope * max(depth, 0.0)
            and aerr < tp.approach_ang_tol
            and -0.01 < depth < c.pregrasp_dist + 0.03
        ):
            p = gp - a * max(depth - c.approach_step, 0.0)
            p, q = limit_step(cur_p, cur_q, p, gq, c.max_lin_step, c.max_ang_step)
            return "approach", p, q, opened

        # retreat: near the front with closed fingers or misaligned: open, then back off
        height = float((cur_p - hp) @ n)
        if height < tp.clearance and (not fingers_open or aerr > tp.retreat_ang):
            if touch[0] or touch[1]:
                if not fingers_open:  # let go before moving
                    return "retreat", cur_p, cur_q, opened
                # an open finger caught on the part: back out along the approach line,
                # turning to the grasp so that the fingers straddle the handle
                back = gp - a * (max(depth, 0.0) + c.max_lin_step)
                p, q = limit_step(cur_p, cur_q, back, gq, c.max_lin_step, c.max_ang_step)
                return "retreat", p, q, opened
            return "retreat", cur_p + n * c.max_lin_step, cur_q, opened

        # pregrasp: speed-limited move to the stand-off point
        goal_p = gp - a * c.pregrasp_dist
        p, q = limit_step(cur_p, cur_q, goal_p, gq, c.max_lin_step, c.max_ang_step)
        return "pregrasp", p, q, opened

    def _reach(
        self,
        sc: Scene,
        cur_p: np.ndarray,
        cur_q: np.ndarray,
        gp: np.ndarray,
        gq: np.ndarray,
        a: np.ndarray,
        hp: np.ndarray,
        n: np.ndarray,
        fingers_open: bool,
        touch: tuple[bool, bool],
    ) -> tuple[str, np.ndarray, np.ndarray, np.ndarray]:
        """The reach as one funnel: a target on the approach line whose stand-off shrinks
        as the hand lines up.

        ``m`` is the misalignment in units of the slide-in tolerances (lateral distance
        from the approach line over ``lat_tol + lat_slope * depth``, orientation error over
        ``approach_ang_tol``). The target's stand-off is 0 for ``m <= 0.5`` (slide in,
        ``approach_step`` per step near the handle), ``pregrasp_dist`` for ``m >= 2``, and
        linear between (a steeper ramp is as continuous but labels states a few mm apart
        centimetres apart); a hand nearer the front than its stand-off backs out to it, one
        farther moves in. Every term is continuous in the state, so neighbouring states
        get neighbouring labels. The fingers open on the way; near the part, closed fingers
        open before the hand moves, and an open finger caught on the part backs out along
        the approach line.
        """
        c, tp = self.config, self.params
        opened = np.full(2, FINGER_MAX)
        height = float((cur_p - hp) @ n)
        if height < tp.clearance and not fingers_open:  # near the part: open before moving
            return "retreat", cur_p, cur_q, opened
        depth = float((gp - cur_p) @ a)
        if (touch[0] or touch[1]) and height < tp.clearance:
            back = gp - a * (max(depth, 0.0) + c.max_lin_step)
            p, q = limit_step(cur_p, cur_q, back, gq, c.max_lin_step, c.max_ang_step)
            return "retreat", p, q, opened
        lat = float(np.linalg.norm((gp - cur_p) - a * depth))
        aerr = float(quat_angle(gq, cur_q))
        m = max(lat / (tp.lat_tol + tp.lat_slope * max(depth, 0.0)), aerr / tp.approach_ang_tol)
        stand = c.pregrasp_dist * float(np.clip((m - 0.5) / 1.5, 0.0, 1.0))
        # speed in: approach_step near the stand-off, the reach speed from far away
        far = float(np.clip((depth - c.pregrasp_dist) / 0.05, 0.0, 1.0))
        step_in = c.approach_step + (c.max_lin_step - c.approach_step) * far
        target = max(stand, depth - step_in)
        p, q = limit_step(cur_p, cur_q, gp - a * target, gq, c.max_lin_step, c.max_ang_step)
        return ("approach" if stand < 0.5 * c.pregrasp_dist else "pregrasp"), p, q, opened

    @staticmethod
    def _grasp_dist(scene: Scene, err: np.ndarray, hq: np.ndarray) -> float:
        """Distance of the hand from the grasp point, free along a bar's length."""
        h = scene.obj.handle
        if h.kind == "knob":
            return float(np.linalg.norm(err))
        long_dir = rotate(hq, np.array([0.0, 0.0, 1.0]))
        along = float(err @ long_dir)
        perp = err - long_dir * along
        excess = max(abs(along) - float(np.asarray(h.size)[2]), 0.0)
        return float(np.hypot(np.linalg.norm(perp), excess))

    @staticmethod
    def _hand_speed(scene: Scene, hp: np.ndarray) -> float:
        """Speed of the ``ee`` site relative to the handle point ``hp`` (m/s)."""
        m, d = scene.model, scene.data
        hand = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, scene.robot.ee_site_id, hand, 0)
        part = np.zeros(6)  # (angular, linear) at the body's origin, world axes
        bid = scene.target_body_id
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, bid, part, 0)
        handle = part[3:] + np.cross(part[:3], hp - d.xpos[bid])
        return float(np.linalg.norm(hand[3:] - handle))

    def _open_step(
        self,
        sc: Scene,
        cur_p: np.ndarray,
        cur_q: np.ndarray,
        gp: np.ndarray,
        gq: np.ndarray,
        hq: np.ndarray,
        q_now: float,
        goal: float,
        joint: JointSpec | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """The grasp of the current handle moved along the true joint (or ``joint``) by the
        lead.

        The hand keeps its place on the handle (along a bar freely, otherwise up to
        ``hold_offset``: a slipping grip is pulled back) and its twist from the grasp
        orientation up to ``hold_twist`` (a grip turning between the pads is turned back).
        A round bar turning about its own axis turns the hand by the share ``rot_follow``
        of the door's angle (counted from the closed door). With ``turn_after`` the hand's
        turn ahead of the door grows from none at the closed door to the full lead at
        ``turn_after`` of door angle (the position leads from the start).
        """
        j = sc.joint_world()
        if joint is not None:
            if int(joint.type) != int(j.type):
                q_now = 0.0  # its own coordinate is unknown: lead as from a closed part
            j = joint
        tp, c = self.params, self.config
        off = cur_p - gp
        along = np.zeros(3)
        if sc.obj.handle.kind != "knob":
            long_dir = rotate(hq, np.array([0.0, 0.0, 1.0]))
            along = long_dir * float(off @ long_dir)
        across = off - along
        r = float(np.linalg.norm(across))
        if r > tp.hold_offset:
            across *= tp.hold_offset / r
        anchor = gp + along + across
        rev = j.type == JointType.REVOLUTE
        f = rot_follow(sc, c, j.axis, hq) if rev else 1.0
        if f < 1.0:  # the grasp's orientation, turned back by the share not followed
            gq = quat_mul(quat_from_axis_angle(j.axis, (f - 1.0) * q_now), gq)
        twist = rotation_error(cur_q, gq)  # the grip's own twist, kept up to hold_twist
        t = float(np.linalg.norm(twist))
        anchor_q = gq
        if t > 1e-9:
            anchor_q = quat_mul(quat_from_axis_angle(twist / t, min(t, tp.hold_twist)), gq)
        if rev:
            step = min(tp.lead_angle, goal + 0.05 - q_now)
            rq = quat_from_axis_angle(j.axis, step)
            p = j.pivot + rotate(rq, anchor - j.pivot)
            # the turn's lead grows from none at the closed door to all at turn_after
            ramp = 1.0 if tp.turn_after == 0 else float(np.clip(q_now / tp.turn_after, 0, 1))
            share = ramp * min(f, 1.0)
            turn = rq if share == 1.0 else quat_from_axis_angle(j.axis, share * step)
            return p, quat_mul(turn, anchor_q)
        lead = tp.lead_dist_robot.get(sc.robot.name, tp.lead_dist)
        step = min(lead, goal + 0.02 - q_now)
        return anchor + j.axis * step, anchor_q
