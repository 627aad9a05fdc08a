"""Privileged experts: the scripted grasp-and-open expert, the state teacher, evaluation.

``ScriptedExpert(scene).act() -> (pos, quat, fingers)``; ``rollout(scene, expert)`` runs
one episode. ``StateTeacher().label(scene) -> TeacherLabel(action (9,), phase)`` labels any
state (DAgger); ``teacher_rollout(scene, teacher)`` runs it, ``perturbed_start`` makes the
states a student reaches. Both rollouts go through the one episode loop
(:func:`hiddenkin.envs.episode.run_episode`). ``python -m hiddenkin.experts.evaluate``
measures success rates per split.
"""

from hiddenkin.experts.rollout import rollout, teacher_rollout
from hiddenkin.experts.scripted import ExpertConfig, ScriptedExpert, clip_action, success
from hiddenkin.experts.teacher import StateTeacher, TeacherLabel, TeacherParams

__all__ = [
    "ExpertConfig",
    "ScriptedExpert",
    "StateTeacher",
    "TeacherLabel",
    "TeacherParams",
    "clip_action",
    "rollout",
    "success",
    "teacher_rollout",
]
