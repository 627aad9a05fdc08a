"""The teachers that label the states the student reaches (DAgger's labels, PPO's
regulariser): the state teacher, the belief's state teacher, or the scripted expert's
phase machine.

The belief's state teacher (``"belief"``) is the state teacher with one thing it does not
know: the joint. While it holds the handle it opens along the student's own belief's
estimate among the moving joints (:func:`belief_joints`), not along the true joint; the
grasp, the approach, the retreat and the success line read the true state as before. Its
label is therefore a function of what the belief says wherever the belief and the truth
part ways: on the paper's objects the look of a part predicts the state teacher's pull as
well as the flow does, so a student distilled from it has no reason to read its flow
(docs/studies/acting_on_belief.md); from this teacher it has one. A pull along a wrong
estimate that moves nothing is what the still-pull evidence reads
(``BeliefSettings.still_pulls``), so the belief, and with it the teacher's pull, turns
to the joints that explain it.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Any

import numpy as np
import torch

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.articulation.metrics import point_estimate
from hiddenkin.assets.spec import JointSpec
from hiddenkin.experts.teacher import TeacherParams

__all__ = ["make_teacher", "teacher_action", "belief_joints", "reads_belief"]


def make_teacher(kind: str = "state", turn_after: float = 0.0):
    """The teacher that labels the states the student reaches.

    ``"state"``: :class:`hiddenkin.experts.teacher.StateTeacher` (its label is a function of
    the privileged state alone; ``turn_after`` is its ``TeacherParams.turn_after``);
    ``"belief"``: the same teacher opening along the belief's estimate while it holds the
    handle (module docstring); ``"scripted"``: the scripted expert's phase machine run
    along the episode (it labels its own trajectory well, the student's less so).
    """
    if kind in ("state", "belief"):
        from hiddenkin.experts.teacher import StateTeacher

        params = TeacherParams(turn_after=turn_after)
        return StateTeacher(params=params) if kind == "state" else _BeliefTeacher(params)
    if turn_after:
        raise ValueError("turn_after is a parameter of the 'state' and 'belief' teachers")
    if kind == "scripted":
        return _ScriptedTeacher()
    raise ValueError(f"unknown teacher {kind!r}; choose 'state', 'belief' or 'scripted'")


class _BeliefTeacher:
    """The state teacher, told the joint to open along (:func:`teacher_action`)."""

    reads_belief = True

    def __init__(self, params: TeacherParams) -> None:
        from hiddenkin.experts.teacher import StateTeacher

        self._teacher = StateTeacher(params=params)

    def label(self, scene, joint: JointSpec | None = None):
        return self._teacher.label(scene, joint)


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


def reads_belief(teacher) -> bool:
    """Whether ``teacher`` opens along a belief's joints (:func:`teacher_action`'s
    ``joint``)."""
    return bool(getattr(teacher, "reads_belief", False))


def teacher_action(teacher, scene, joint: JointSpec | None = None) -> np.ndarray:
    """A teacher's absolute action ``(9,)`` for the scene's current state; ``joint``: the
    joint a belief-reading teacher opens along (ignored by the others)."""
    out = teacher.label(scene, joint) if reads_belief(teacher) else teacher.label(scene)
    return np.asarray(getattr(out, "action", out), dtype=np.float64)


def belief_joints(h: Hypotheses) -> list[JointSpec]:
    """Per environment, the belief's estimate among its moving joints: the point estimate
    (MAP type, its branch's mean axis and pivot) of the particles that are not ``fixed``.
    A belief whose mass is all on ``fixed`` gives the prismatic joint along its
    highest-weight particle's axis.

    Args:
        h: ``(N, K)`` particles (world frame).

    Returns:
        ``N`` joints, world frame, limits unset (0, 0).
    """
    moving = (h.types != int(JointType.FIXED)) & torch.isfinite(h.log_weights)
    none = ~moving.any(-1)
    lw = torch.where(moving | none[:, None], h.log_weights, -torch.inf)
    lw = lw - torch.logsumexp(lw, dim=-1, keepdim=True)
    est = point_estimate(replace(h, log_weights=lw))
    out = []
    for i in range(h.types.shape[0]):
        t = int(est.type[i])
        if t == int(JointType.FIXED):
            t = int(JointType.PRISMATIC)
        out.append(
            JointSpec(
                JointType(t),
                est.axis[i].double().numpy().copy(),
                est.pivot[i].double().numpy().copy(),
                0.0,
                0.0,
            )
        )
    return out
