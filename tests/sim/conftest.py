import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from hiddenkin.sim.demo_objects import simple_cabinet  # noqa: E402
from hiddenkin.sim.scene import build_scene  # noqa: E402


@pytest.fixture(scope="session")
def door_gripper():
    return build_scene(simple_cabinet("door"), "gripper")


@pytest.fixture(scope="session")
def drawer_gripper():
    return build_scene(simple_cabinet("drawer"), "gripper")


@pytest.fixture(scope="session")
def door_franka():
    return build_scene(simple_cabinet("door"), "franka")
