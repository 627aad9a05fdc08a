"""Controllers: what acts on the part from observations, and the belief-driven method.

- :mod:`hiddenkin.controllers.grasp`: the grasp primitive every method shares
  (``GraspPrimitive``, ``FAST_GRASP``).
- :mod:`hiddenkin.controllers.motion`: the grasp-probe-follow loop (``MotionFollower``,
  ``MotionLoopConfig``) and its helpers (``part_motion``, ``follow_action``,
  ``initial_part_observation``, ``probe_directions``).
- :mod:`hiddenkin.controllers.flow_following`: the method without learning, following the
  articulation belief's flow (``FlowFollowingController``, ``FlowFollowingConfig``).

The baselines (``hiddenkin.baselines``) subclass ``MotionFollower``. The privileged
scripted expert, which reads the true joint, stays in ``hiddenkin.experts``; the learned
student is ``hiddenkin.learning``.
"""

from hiddenkin.controllers.flow_following import FlowFollowingConfig, FlowFollowingController
from hiddenkin.controllers.grasp import FAST_GRASP, GraspPrimitive
from hiddenkin.controllers.motion import (
    MotionFollower,
    MotionLoopConfig,
    PartMotion,
    follow_action,
    initial_part_observation,
    part_motion,
    probe_directions,
)

__all__ = [
    "FAST_GRASP",
    "GraspPrimitive",
    "PartMotion",
    "part_motion",
    "initial_part_observation",
    "follow_action",
    "probe_directions",
    "MotionFollower",
    "MotionLoopConfig",
    "FlowFollowingConfig",
    "FlowFollowingController",
]
