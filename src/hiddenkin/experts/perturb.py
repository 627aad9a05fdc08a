"""Perturbed episode starts: the states a student reaches that an expert's own run avoids.

Each perturbation puts a scene into a state by driving the robot (the part at a chosen
opening), so the state is physically consistent (contacts, velocities settle):

- ``half_open``: the part partly open, the robot at home (the hand away from the part).
- ``grasp_lost``: the part partly open, the hand near the handle (in front of it) with its
  fingers closed on nothing.
- ``wrong_pull``: the handle grasped, then pulled the wrong way (across the true joint's
  motion) until the grasp slips or the pull stops.
- ``off_handle``: the hand close to the front beside the handle, misaligned, fingers open.
- ``random_pose``: a random hand pose and finger opening in front of the object.
- ``closed_mid_approach``: halfway along the approach onto the handle, the fingers closed.
"""

from __future__ import annotations

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.experts.scripted import clip_action, open_goal
from hiddenkin.experts.teacher import StateTeacher
from hiddenkin.sim.robots import FINGER_MAX
from hiddenkin.sim.scene import Scene
from hiddenkin.sim.transforms import quat_from_axis_angle, quat_mul, rotate

__all__ = ["PERTURBATIONS", "drive_hand", "perturbed_start"]

PERTURBATIONS = (
    "half_open",
    "grasp_lost",
    "wrong_pull",
    "off_handle",
    "random_pose",
    "closed_mid_approach",
)


def drive_hand(
    scene: Scene,
    pos: np.ndarray,
    quat: np.ndarray,
    fingers: np.ndarray | float,
    max_steps: int = 60,
    tol: float = 0.005,
) -> int:
    """Command one hand target (clipped per step) until it is reached or the budget ends.

    Args:
        scene: the scene.
        pos, quat: target ``ee`` pose ``(3,)``, ``(4,)``.
        fingers: finger openings ``(2,)`` or one value for both.
        max_steps: control step budget.
        tol: position tolerance (m); the fingers must also have settled.

    Returns:
        The number of steps run.
    """
    f = np.broadcast_to(np.asarray(fingers, dtype=float), (2,))
    target = np.concatenate([pos, quat, f])
    for t in range(max_steps):
        p, q = scene.robot.ee_pose(scene.data)
        fing = scene.robot.finger_opening(scene.data)
        fv = scene.data.qvel[scene.robot.dof_adr[-2:]]
        if (
            t > 2
            and np.linalg.norm(p - pos) < tol
            and np.abs(fv).max() < 0.01
            and (np.abs(fing - f).max() < 0.002 or f.max() < 1e-3)
        ):
            return t
        a = clip_action(target, p, q)
        scene.apply_action(a[:3], a[3:7], a[7:9])
        if scene.step():
            return t + 1
    return max_steps


def _random_rotation(rng: np.random.Generator, max_angle: float) -> np.ndarray:
    axis = rng.normal(size=3)
    axis /= np.linalg.norm(axis)
    return quat_from_axis_angle(axis, rng.uniform(0.0, max_angle))


def _frame(scene: Scene, teacher: StateTeacher) -> tuple[np.ndarray, ...]:
    """Grasp pose, approach axis, outward normal and a lateral axis of the current handle."""
    gp, gq = teacher.grasp_pose(scene)
    a = rotate(gq, np.array([0.0, 0.0, 1.0]))
    n = scene.front_normal_world()
    side = rotate(gq, np.array([0.0, 1.0, 0.0]))  # the closing axis, across the handle
    return gp, gq, a, n, side


def perturbed_start(
    scene: Scene,
    kind: str,
    rng: np.random.Generator,
    teacher: StateTeacher | None = None,
) -> None:
    """Reset the scene and drive it into a perturbed state (see module docstring).

    Args:
        scene: the scene (reset here).
        kind: one of :data:`PERTURBATIONS`.
        rng: the randomness of the perturbation.
        teacher: the teacher whose grasp geometry places the hand (default parameters).
    """
    if kind not in PERTURBATIONS:
        raise ValueError(f"unknown perturbation {kind!r}; choose one of {PERTURBATIONS}")
    teacher = teacher or StateTeacher()
    goal = open_goal(scene, teacher.config)
    if kind in ("half_open", "grasp_lost", "off_handle"):
        scene.reset(q_object=float(rng.uniform(0.25, 0.6) * goal))
    else:
        scene.reset()
    if kind == "half_open":
        return
    if kind == "grasp_lost":
        gp, gq, a, n, side = _frame(scene, teacher)
        stand = gp - a * teacher.config.pregrasp_dist
        drive_hand(scene, stand, gq, FINGER_MAX)
        gp, gq, a, n, side = _frame(scene, teacher)
        p = gp + n * rng.uniform(0.03, 0.06) + side * rng.uniform(-0.04, 0.04)
        drive_hand(scene, p, quat_mul(_random_rotation(rng, 0.3), gq), 0.0)
        return
    if kind == "off_handle":
        gp, gq, a, n, side = _frame(scene, teacher)
        lat = side * rng.choice([-1.0, 1.0]) * rng.uniform(0.08, 0.15)
        drive_hand(scene, gp - a * 0.15 + lat, gq, FINGER_MAX)
        gp, gq, a, n, side = _frame(scene, teacher)
        p = gp + n * rng.uniform(0.0, 0.05) + lat
        drive_hand(scene, p, quat_mul(_random_rotation(rng, 0.6), gq), FINGER_MAX)
        return
    if kind == "random_pose":
        gp, gq, a, n, side = _frame(scene, teacher)
        up = np.cross(n, side)
        p = (
            gp
            + n * rng.uniform(0.06, 0.35)
            + side * rng.uniform(-0.3, 0.3)
            + up * rng.uniform(-0.2, 0.2)
        )
        drive_hand(
            scene, p, quat_mul(_random_rotation(rng, 0.8), gq), rng.uniform(0.0, FINGER_MAX, 2)
        )
        return
    if kind == "closed_mid_approach":
        depth_stop = rng.uniform(0.03, 0.08)
        for _ in range(200):
            lab = teacher.label(scene)
            gp, gq, a, n, side = _frame(scene, teacher)
            p, q = scene.robot.ee_pose(scene.data)
            if lab.phase == "approach" and float((gp - p) @ a) < depth_stop:
                break
            act = clip_action(lab.action, p, q)
            scene.apply_action(act[:3], act[3:7], act[7:9])
            if scene.step():
                return
        p, q = scene.robot.ee_pose(scene.data)
        drive_hand(scene, p, q, 0.0, max_steps=8)
        return
    # wrong_pull: grasp with the teacher, then pull across the joint's motion
    held = 0
    for _ in range(250):
        lab = teacher.label(scene)
        held = held + 1 if lab.phase == "holding" else 0
        if held >= 3:
            break
        p, q = scene.robot.ee_pose(scene.data)
        act = clip_action(lab.action, p, q)
        scene.apply_action(act[:3], act[3:7], act[7:9])
        if scene.step():
            return
    gp, gq, a, n, side = _frame(scene, teacher)
    j = scene.joint_world()
    # a door pulled along its hinge, a drawer sideways
    along = j.axis if j.type == JointType.REVOLUTE else side
    sign = rng.choice([-1.0, 1.0])
    for _ in range(int(rng.integers(8, 20))):
        p, q = scene.robot.ee_pose(scene.data)
        scene.apply_action(p + sign * along * 0.04 + n * 0.01, q, np.zeros(2))
        if scene.step():
            return
