"""The mujoco-free joint tables agree with the compiled robots."""

import pytest

from hiddenkin.envs.layout import num_joints
from hiddenkin.sim.joint_tables import BUILTIN_JOINTS, FINGER_MAX


@pytest.mark.parametrize("kind", sorted(BUILTIN_JOINTS))
def test_tables_are_the_compiled_robots_joints(kind):
    from hiddenkin.sim.robots import joint_names

    assert joint_names(kind) == BUILTIN_JOINTS[kind]
    assert num_joints(kind) == len(BUILTIN_JOINTS[kind])


def test_finger_travel_is_the_robots():
    from hiddenkin.sim import robots

    assert robots.FINGER_MAX == FINGER_MAX == 0.04
