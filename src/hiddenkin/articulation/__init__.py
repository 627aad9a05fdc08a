"""The articulation belief: joint hypotheses, closed-form fits, the particle filter,
entropy, flow and metrics. Imports neither MuJoCo nor a learning library."""

from hiddenkin.articulation.belief import (
    ArticulationBelief,
    BeliefConfig,
    BeliefState,
    UpdateInfo,
    init_belief,
    update_belief,
)
from hiddenkin.articulation.entropy import belief_entropy, belief_kl, info_gain
from hiddenkin.articulation.flow import belief_flow
from hiddenkin.articulation.joints import Hypotheses, JointType, apply_joint_motion
from hiddenkin.articulation.metrics import (
    JointEstimate,
    asr,
    axis_angle_error,
    credible_set_contains,
    pivot_line_distance,
    point_estimate,
)

__all__ = [
    "ArticulationBelief",
    "BeliefConfig",
    "BeliefState",
    "UpdateInfo",
    "init_belief",
    "update_belief",
    "belief_entropy",
    "belief_kl",
    "info_gain",
    "belief_flow",
    "Hypotheses",
    "JointType",
    "apply_joint_motion",
    "JointEstimate",
    "asr",
    "axis_angle_error",
    "credible_set_contains",
    "pivot_line_distance",
    "point_estimate",
]
