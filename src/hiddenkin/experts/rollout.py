"""Episodes of the privileged experts in a bare scene (no observation, no reward).

``rollout(scene, ScriptedExpert(scene))`` runs the scripted expert,
``teacher_rollout(scene, StateTeacher())`` the state teacher, both through the one
episode loop (:func:`hiddenkin.envs.episode.run_episode`) from the scene's current
state. With ``clip`` every action is bounded to a delta of the measured hand pose
(:func:`~hiddenkin.experts.scripted.clip_action`: the student's action space).

The summary dict (also the per-object entries of ``python -m hiddenkin.experts.evaluate``):
``success`` (bool), ``steps`` (control steps until the stop rule, a fault or the budget),
``q`` (final joint coordinate), ``fault`` (bool), ``phase`` (the last phase), and for the
teacher ``phases`` (the phase of every step).
"""

from __future__ import annotations

import numpy as np

from hiddenkin.envs.episode import Episode, run_episode, scene_steps
from hiddenkin.experts.scripted import ScriptedExpert, clip_action, open_goal, success
from hiddenkin.experts.teacher import StateTeacher
from hiddenkin.sim.scene import Scene

__all__ = ["rollout", "teacher_rollout"]


def _clipped(scene: Scene, action: np.ndarray, max_lin: float, max_ang: float) -> np.ndarray:
    """``action`` bounded to a delta of the hand's measured pose."""
    p, q = scene.robot.ee_pose(scene.data)
    return clip_action(action, p, q, max_lin, max_ang)


def _summary(scene: Scene, ep: Episode, phase: str) -> dict:
    return dict(success=ep.success, steps=ep.steps, q=scene.target_q(), fault=ep.fault, phase=phase)


def rollout(
    scene: Scene,
    expert: ScriptedExpert,
    max_steps: int = 250,
    clip: bool = False,
    max_lin: float = 0.06,
    max_ang: float = 0.2,
) -> dict:
    """Run the scripted expert from the scene's current state; returns the summary dict.

    The episode stops once the part is open past the success line and the expert is done.

    Args:
        scene: the scene, at the episode's start state.
        expert: the expert (reset for this episode).
        max_steps: control step budget.
        clip: bound each action to a delta of the measured pose (:func:`clip_action`).
        max_lin, max_ang: the bounds (m, rad).
    """

    def act(_obs) -> np.ndarray:
        a = np.concatenate(expert.act())
        return _clipped(scene, a, max_lin, max_ang) if clip else a

    ep = run_episode(
        scene_steps(scene, success),
        act,
        max_steps,
        stop=lambda s: s.success and expert.phase == "done",
    )
    return _summary(scene, ep, expert.phase)


def teacher_rollout(
    scene: Scene,
    teacher: StateTeacher,
    max_steps: int = 300,
    clip: bool = True,
    max_lin: float = 0.06,
    max_ang: float = 0.2,
) -> dict:
    """Run the teacher from the scene's current state; returns the summary dict.

    The episode stops once the part is open past the success line and the teacher's goal
    (the ``done`` phase).

    Args:
        scene: the scene, at the episode's start state.
        teacher: the teacher.
        max_steps: control step budget.
        clip: bound each action to a delta of the measured pose (:func:`clip_action`).
        max_lin, max_ang: the bounds (m, rad).
    """
    phases: list[str] = []

    def act(_obs) -> np.ndarray:
        lab = teacher.label(scene)
        phases.append(lab.phase)
        return _clipped(scene, lab.action, max_lin, max_ang) if clip else lab.action

    goal = open_goal(scene, teacher.config)
    ep = run_episode(
        scene_steps(scene, success), act, max_steps, stop=lambda s: s.success and s.q >= goal
    )
    return {**_summary(scene, ep, phases[-1] if phases else ""), "phases": phases}
