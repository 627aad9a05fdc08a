"""The articulation belief: joint hypotheses, closed-form fits, the particle filter,
entropy, flow and metrics. Imports neither MuJoCo nor a learning library.

The names below load on first use (the package itself imports nothing heavy), so that
``hiddenkin --help`` and the tracks-file checks do not pay for importing torch.
"""

from __future__ import annotations

import importlib

_EXPORTS = {
    "ArticulationBelief": "belief",
    "BeliefConfig": "config",
    "BeliefState": "state",
    "UpdateInfo": "state",
    "init_belief": "state",
    "update_belief": "update",
    "belief_entropy": "entropy",
    "belief_kl": "entropy",
    "info_gain": "entropy",
    "Evidence": "evidence",
    "EvidenceConfig": "evidence",
    "STATUSES": "evidence",
    "belief_flow": "flow",
    "Interaction": "pulls",
    "PullRecord": "pulls",
    "StillPullConfig": "config",
    "Hypotheses": "joints",
    "JointType": "joints",
    "apply_joint_motion": "joints",
    "JointEstimate": "metrics",
    "asr": "metrics",
    "axis_angle_error": "metrics",
    "credible_set_contains": "metrics",
    "pivot_line_distance": "metrics",
    "point_estimate": "metrics",
}

__all__ = list(_EXPORTS)


def __getattr__(name: str):
    mod = _EXPORTS.get(name)
    if mod is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f"{__name__}.{mod}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
