"""The named slices of the privileged and proprio groups (envs/layout.py) pick what the
numbered indices did, on real observations of both robots."""

import numpy as np
import pytest

from hiddenkin.envs.layout import PRIVILEGED, PRIVILEGED_NAMES, PrivilegedLayout, ProprioLayout
from hiddenkin.envs.task import OpenPartEnv
from hiddenkin.sim.robots import ROBOTS, joint_names, num_joints
from hiddenkin.sim.tracking import TrackerConfig

SMALL = dict(
    max_objects=1,
    num_points=64,
    num_tracks=16,
    camera_size=16,
    episode_length=4,
    tracker=TrackerConfig.exact(16),
)


@pytest.fixture(scope="module", params=["gripper", "franka"])
def observed(request):
    env = OpenPartEnv(robot=request.param, **SMALL)
    obs, _ = env.reset(seed=1)
    hold = np.concatenate([obs["proprio"][env.proprio_layout.ee_pose], [0.02, 0.03]])
    moved, *_ = env.step(hold.astype(np.float32))
    yield env, [obs, moved]
    env.close()


def test_privileged_slices_are_the_numbered_fields(observed):
    env, frames = observed
    for obs in frames:
        priv = obs["privileged"]
        np.testing.assert_array_equal(priv[PRIVILEGED.joint_type], priv[:3])
        np.testing.assert_array_equal(priv[PRIVILEGED.revolute], priv[:1])
        np.testing.assert_array_equal(priv[PRIVILEGED.axis], priv[3:6])
        np.testing.assert_array_equal(priv[PRIVILEGED.pivot], priv[6:9])
        np.testing.assert_array_equal(priv[PRIVILEGED.joint], priv[:9])
        assert priv[PRIVILEGED.q] == priv[9] and priv[PRIVILEGED.dq] == priv[10]
        np.testing.assert_array_equal(priv[PRIVILEGED.joint_state], priv[9:11])
        np.testing.assert_array_equal(priv[PRIVILEGED.handle_pos], priv[11:14])
        np.testing.assert_array_equal(priv[PRIVILEGED.handle_quat], priv[14:18])
        assert PRIVILEGED.size == priv.shape[0] == 18
    # and the fields of the current frame are what their names say
    priv, jw = frames[-1]["privileged"], env.scene.joint_world()
    assert priv[PRIVILEGED.joint_type][int(jw.type)] == 1
    np.testing.assert_allclose(priv[PRIVILEGED.axis], jw.axis, atol=1e-6)
    np.testing.assert_allclose(priv[PRIVILEGED.q], env.evaluate()["q"], atol=1e-6)
    np.testing.assert_allclose(priv[PRIVILEGED.handle_pos], env.part_frame()[0], atol=1e-5)


def test_privileged_slices_follow_the_names():
    for field, prefix in (
        ("joint_type", "type/"),
        ("axis", "axis/"),
        ("pivot", "pivot/"),
        ("handle_pos", "handle_pos/"),
        ("handle_quat", "handle_quat/"),
    ):
        names = PRIVILEGED_NAMES[getattr(PRIVILEGED, field)]
        assert names == [n for n in PRIVILEGED_NAMES if n.startswith(prefix)], field
    assert PRIVILEGED_NAMES[PRIVILEGED.revolute] == ["type/revolute"]
    assert PRIVILEGED_NAMES[PRIVILEGED.joint_state] == ["q", "dq"]
    shuffled = list(PRIVILEGED_NAMES)
    shuffled[4], shuffled[6] = shuffled[6], shuffled[4]  # axis/y among the pivot's
    with pytest.raises(ValueError, match="contiguous"):
        PrivilegedLayout.from_names(shuffled)


def test_proprio_slices_are_the_numbered_fields(observed):
    env, frames = observed
    j = len(env.scene.robot.joint_names)
    lay = env.proprio_layout
    assert lay == ProprioLayout.for_robot(env.config.robot) == ProprioLayout(j)
    for obs in frames:
        p = obs["proprio"]
        np.testing.assert_array_equal(p[lay.qpos], p[:j])
        np.testing.assert_array_equal(p[lay.qvel], p[j : 2 * j])
        np.testing.assert_array_equal(p[lay.fingers], p[j - 2 : j])
        np.testing.assert_array_equal(p[lay.base_pos], p[2 * j : 2 * j + 3])
        np.testing.assert_array_equal(p[lay.ee_pos], p[2 * j + 3 : 2 * j + 6])
        np.testing.assert_array_equal(p[lay.ee_quat], p[2 * j + 6 : 2 * j + 10])
        np.testing.assert_array_equal(p[lay.ee_pose], p[2 * j + 3 : 2 * j + 10])
        np.testing.assert_array_equal(p[lay.part_center], p[2 * j + 10 : 2 * j + 13])
        assert lay.size == p.shape[0] == 2 * j + 13 and lay.robot_size == 2 * j + 10
    # and the fields of the current frame are what their names say
    p, s = frames[-1]["proprio"], env.scene
    np.testing.assert_allclose(p[lay.ee_pos], s.robot.ee_pose(s.data)[0], atol=1e-6)
    np.testing.assert_allclose(p[lay.ee_quat], s.robot.ee_pose(s.data)[1], atol=1e-6)
    np.testing.assert_allclose(p[lay.fingers], s.robot.finger_opening(s.data), atol=1e-6)
    np.testing.assert_allclose(p[lay.part_center], s.part_center_world(), atol=1e-5)


def test_proprio_slices_follow_the_names(observed):
    env, _ = observed
    lay, names = env.proprio_layout, env.proprio_names
    for field in ("base_pos", "ee_pos", "ee_quat"):
        assert all(n.startswith(field + "/") for n in names[getattr(lay, field)]), field
    assert all(n.startswith("part_center/") for n in names[lay.part_center])
    assert all(n.startswith("qpos/") for n in names[lay.qpos])
    assert all(n.startswith("qvel/") for n in names[lay.qvel])
    assert [n.split("/")[1] for n in names[lay.fingers]] == [
        j.split(":")[-1] for j in env.scene.robot.joint_names[-2:]
    ]


def test_joint_counts_come_from_the_robots():
    assert ROBOTS == ("gripper", "franka", "ur6")
    assert num_joints("gripper") == 8 and num_joints("franka") == 11 and num_joints("ur6") == 10
    for robot in ROBOTS:
        assert len(joint_names(robot)) == num_joints(robot)
        assert ProprioLayout.for_robot(robot).size == 2 * num_joints(robot) + 13
    with pytest.raises(ValueError, match="robot must be"):
        num_joints("ur5")
    with pytest.raises(ValueError, match="finger"):
        ProprioLayout(1)
