"""The student on a real robot: RGB-D frames and proprioception in, hand targets out.

``hiddenkin.deploy`` imports no simulator: :class:`Deployment` (:mod:`~hiddenkin.deploy.
loop`) segments the part once from a handle pixel or a mask, tracks it by ICP through
every frame (:mod:`hiddenkin.perception.stream`), keeps the particle belief over its
joint, assembles the student's observation and returns a safe end-effector target and a
gripper command (:mod:`~hiddenkin.deploy.safety`). A :class:`RunRecorder`
(:mod:`~hiddenkin.deploy.record`) writes every step to a run folder that :func:`replay`
(``hiddenkin replay RUN/``) reproduces bit for bit. docs/deploy.md shows the loop.
"""

from hiddenkin.deploy.loop import Command, DeployConfig, Deployment, StepState
from hiddenkin.deploy.record import ReplayResult, RunRecorder, replay
from hiddenkin.deploy.safety import SafetyConfig, SafetyLayer

__all__ = [
    "Command",
    "DeployConfig",
    "Deployment",
    "StepState",
    "ReplayResult",
    "RunRecorder",
    "replay",
    "SafetyConfig",
    "SafetyLayer",
]
