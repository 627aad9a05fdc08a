"""The builtin robots' joints in proprio order and the fingers' travel, without MuJoCo.

A robot's proprioception is ``2 J + 10`` values for its ``J`` joints
(:meth:`hiddenkin.sim.robots.Robot.proprio`), so the student's observation layout depends
on ``J`` alone. A deployment reads it from here and imports no simulator; only an arm
given by its MJCF file needs the file compiled (:func:`hiddenkin.sim.robots.joint_names`;
:func:`hiddenkin.envs.layout.num_joints` picks).
"""

from __future__ import annotations

__all__ = [
    "BUILTIN_JOINTS",
    "FINGER_MAX",
    "FRANKA_JOINTS",
    "GRIPPER_JOINTS",
    "UR6_PROPRIO_JOINTS",
]

FINGER_MAX = 0.04
"""Metres of travel per finger (every robot's gripper)."""

GRIPPER_JOINTS = ("x", "y", "z", "yaw", "pitch", "roll", "finger0", "finger1")
"""The floating gripper's: its carriage's slides and z-y-x hinges, then the fingers."""

FRANKA_JOINTS = (
    "base_x",
    "base_y",
    *(f"robot:panda0_joint{i}" for i in range(1, 8)),
    "robot:panda0_finger_joint1",
    "robot:panda0_finger_joint2",
)
"""The Franka's: its sliding base, the arm's seven, the two fingers."""

UR6_PROPRIO_JOINTS = (
    "base_x",
    "base_y",
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_1",
    "wrist_2",
    "wrist_3",
    "finger0",
    "finger1",
)
"""The project's 6-DoF arm (:mod:`hiddenkin.sim.ur6`) on its sliding base."""

BUILTIN_JOINTS: dict[str, tuple[str, ...]] = {
    "gripper": GRIPPER_JOINTS,
    "franka": FRANKA_JOINTS,
    "ur6": UR6_PROPRIO_JOINTS,
}
