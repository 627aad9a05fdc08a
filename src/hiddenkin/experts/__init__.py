"""Privileged experts: the scripted grasp-and-open expert and its evaluation.

``ScriptedExpert(scene).act() -> (pos, quat, fingers)``; ``rollout(scene, expert)`` runs
one episode; ``python -m hiddenkin.experts.evaluate`` measures success rates per split.
"""

from hiddenkin.experts.scripted import ExpertConfig, ScriptedExpert, rollout, success

__all__ = ["ExpertConfig", "ScriptedExpert", "rollout", "success"]
