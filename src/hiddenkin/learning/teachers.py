"""The teachers that label the states the student reaches (DAgger's labels, PPO's
regulariser): the state teacher or the scripted expert's phase machine."""

from __future__ import annotations

from typing import Any

import numpy as np

from hiddenkin.experts.teacher import TeacherParams

__all__ = ["make_teacher", "teacher_action"]


def make_teacher(kind: str = "state", turn_after: float = 0.0):
    """The teacher that labels the states the student reaches.

    ``"state"``: :class:`hiddenkin.experts.teacher.StateTeacher` (its label is a function of
    the privileged state alone; ``turn_after`` is its ``TeacherParams.turn_after``);
    ``"scripted"``: the scripted expert's phase machine run along the episode (it labels its
    own trajectory well, the student's less so).
    """
    if kind == "state":
        from hiddenkin.experts.teacher import StateTeacher

        return StateTeacher(params=TeacherParams(turn_after=turn_after))
    if turn_after:
        raise ValueError("turn_after is a parameter of the 'state' teacher")
    if kind == "scripted":
        return _ScriptedTeacher()
    raise ValueError(f"unknown teacher {kind!r}; choose 'state' or 'scripted'")


class _ScriptedTeacher:
    """The scripted expert's phase machine, one per scene (restarted on a new episode)."""

    def __init__(self) -> None:
        self._experts: dict[int, Any] = {}

    def restart(self, scene) -> None:
        from hiddenkin.experts.scripted import ScriptedExpert

        self._experts[id(scene)] = ScriptedExpert(scene)

    def label(self, scene):
        ex = self._experts.get(id(scene))
        if ex is None or ex.scene is not scene:
            self.restart(scene)
            ex = self._experts[id(scene)]
        p, q, f = ex.act()
        return np.concatenate([p, q, f])


def teacher_action(teacher, scene) -> np.ndarray:
    """A teacher's absolute action ``(9,)`` for the scene's current state."""
    out = teacher.label(scene)
    return np.asarray(getattr(out, "action", out), dtype=np.float64)
