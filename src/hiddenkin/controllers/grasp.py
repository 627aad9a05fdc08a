"""The grasp primitive every acting method shares: take the handle, report when held.

It runs the scripted expert's ``pregrasp``, ``approach`` and ``close`` phases
(:class:`hiddenkin.experts.scripted.ScriptedExpert`), which read the handle pose and the
front normal (the same privileged grasp every method gets), never the joint.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from hiddenkin.experts.scripted import ExpertConfig, ScriptedExpert
from hiddenkin.experts.teacher import StateTeacher
from hiddenkin.sim.robots import FINGER_MAX
from hiddenkin.sim.transforms import rotate

__all__ = ["FAST_GRASP", "GraspPrimitive", "closed_on_nothing", "scene_gripping"]

FAST_GRASP = ExpertConfig(
    pregrasp_dist=0.08,
    max_lin_step=0.08,
    approach_step=0.03,
    pos_tol=0.015,
    close_steps=6,
    reach_timeout=25,
)
"""Grasp primitive settings shared by every method (a quicker reach than the expert's)."""


class GraspPrimitive:
    """Take the handle with the scripted expert's reach phases; report when it holds it.

    Only the expert's ``pregrasp``, ``approach`` and ``close`` phases run; they read the
    handle pose and the front normal from the scene. The joint is never read.

    Args:
        scene: the episode's scene (``env.scene``).
        config: reach settings.
    """

    def __init__(self, scene: Any, config: ExpertConfig = FAST_GRASP):
        self.expert = ScriptedExpert(scene, config)
        self.scene = scene
        self.normal0 = np.asarray(scene.front_normal_world(), float)
        hp, hq = scene.handle_world()
        self._teacher: StateTeacher | None = None  # its contact test (gripping)
        self.handle_pos0 = np.asarray(hp, float)
        self.handle_dir0 = np.asarray(rotate(hq, np.array([0.0, 0.0, 1.0])), float)

    @property
    def holding(self) -> bool:
        """Whether the fingers have closed on the handle (the expert reached ``open``)."""
        return self.expert.phase not in ("pregrasp", "approach", "close")

    def gripping(self) -> bool:
        """Whether the fingers are closed on the handle with contact now
        (:func:`scene_gripping`)."""
        if self._teacher is None:
            self._teacher = StateTeacher()
        return scene_gripping(self.scene, self._teacher)

    def closed_empty(self) -> bool:
        """Whether the fingers are closed all the way (``TeacherParams.grip_min``): nothing
        is between them, whatever they touch."""
        if self._teacher is None:
            self._teacher = StateTeacher()
        return closed_on_nothing(self.scene, self._teacher)

    def act(self) -> np.ndarray:
        """The reach action ``(9,)``."""
        p, q, f = self.expert.act()
        return np.concatenate([p, q, f])

    def regrasp(self) -> None:
        """Let go and take the handle again from its current pose."""
        self.expert.goto("pregrasp")

    def ee_pose(self) -> tuple[np.ndarray, np.ndarray]:
        """Current ``ee`` position ``(3,)`` and quaternion ``(4,)``."""
        return self.scene.robot.ee_pose(self.scene.data)


def scene_gripping(scene, teacher: StateTeacher) -> bool:
    """Whether the fingers are closed on the handle with contact now: no longer closing,
    not closed all the way (fingers that close on nothing can still touch a knob in front
    of them), and both touch it, or one does while the fingers are partly closed (the
    state teacher's test of a hand that holds: ``TeacherParams.hold_finger_speed``,
    ``grip_max``, ``grip_min``). What a pull the hand makes is
    transmitted through; read from the scene's contacts, as a gripper's contact or force
    sensors would give it."""
    tp = teacher.params
    d = scene.data
    if np.abs(d.qvel[scene.robot.dof_adr[-2:]]).max() > tp.hold_finger_speed:
        return False  # the fingers are still closing: no grip yet
    touch = teacher.finger_contacts(scene)
    if not (touch[0] or touch[1]):
        return False
    if closed_on_nothing(scene, teacher):
        return False  # nothing is between the fingers, whatever they touch
    fing = scene.robot.finger_opening(scene.data)
    return bool((touch[0] and touch[1]) or np.all(fing < tp.grip_max * FINGER_MAX))


def closed_on_nothing(scene, teacher: StateTeacher) -> bool:
    """Whether the fingers are closed all the way (``TeacherParams.grip_min``): nothing is
    between them, whatever they touch."""
    return bool(scene.robot.finger_opening(scene.data).sum() <= teacher.params.grip_min)
