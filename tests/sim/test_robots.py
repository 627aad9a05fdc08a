import numpy as np
import pytest

from hiddenkin.sim.robots import FINGER_MAX
from hiddenkin.sim.transforms import quat_angle, quat_from_axis_angle, quat_mul, quat_to_mat


def _drive(sc, pos, quat, fingers, steps):
    for _ in range(steps):
        sc.apply_action(pos, quat, fingers)
        assert not sc.step(), sc.last_fault
    return sc.robot.ee_pose(sc.data)


@pytest.mark.parametrize("robot_fixture", ["door_gripper", "door_franka"])
def test_reaches_target_pose(robot_fixture, request):
    sc = request.getfixturevalue(robot_fixture)
    sc.reset()
    p0, q0 = sc.robot.ee_pose(sc.data)
    z = np.array([0, 0, 1.0])
    targets = [
        (p0 + [-0.05, 0.08, 0.05], quat_mul(quat_from_axis_angle(z, 0.3), q0)),
        (p0 + [-0.08, -0.05, 0.1], quat_mul(q0, quat_from_axis_angle(z, 0.8))),
    ]
    for tp, tq in targets:
        p, q = _drive(sc, tp, tq, [0.02, 0.02], 80)
        assert np.linalg.norm(p - tp) < 0.005, (p, tp)
        assert np.degrees(quat_angle(q, tq)) < 3.0
    f = sc.robot.finger_opening(sc.data)
    assert np.allclose(f, 0.02, atol=0.002)


@pytest.mark.parametrize("robot_fixture", ["door_gripper", "door_franka"])
def test_frame_convention(robot_fixture, request):
    """Finger 0 sits on the +y side of the ee frame, z points to the fingertips."""
    sc = request.getfixturevalue(robot_fixture)
    sc.reset()
    import mujoco

    mujoco.mj_forward(sc.model, sc.data)
    p, q = sc.robot.ee_pose(sc.data)
    r = quat_to_mat(q)
    fingers = [b for b in sc.robot.body_ids if "finger" in sc.model.body(b).name]
    names = [sc.model.body(b).name for b in fingers]
    f0 = [b for b, n in zip(fingers, names, strict=True) if "finger0" in n or "leftfinger" in n]
    f1 = [b for b, n in zip(fingers, names, strict=True) if "finger1" in n or "rightfinger" in n]
    y0 = (sc.data.xipos[f0[0]] - p) @ r[:, 1]
    y1 = (sc.data.xipos[f1[0]] - p) @ r[:, 1]
    assert y0 > 0.005 and y1 < -0.005
    # finger centres of mass sit behind the ee (towards the palm): z < 0 in the ee frame
    assert (sc.data.xipos[f0[0]] - p) @ r[:, 2] < 0.0
    assert np.allclose(sc.robot.finger_opening(sc.data), FINGER_MAX)


def test_proprio_names_match_layout(door_franka):
    r = door_franka.robot
    names = r.proprio_names()
    assert names[0] == "qpos/base_x" and names[-1] == "ee_quat/z"
    assert len(set(names)) == len(names) == r.proprio_dim == 32


@pytest.mark.parametrize("robot", ["gripper", "franka"])
def test_home_jitter_is_seeded(robot):
    from hiddenkin.sim.demo_objects import simple_cabinet
    from hiddenkin.sim.robots import FrankaConfig, GripperConfig
    from hiddenkin.sim.scene import build_scene

    cfg = GripperConfig(home_jitter=0.03) if robot == "gripper" else FrankaConfig(home_jitter=0.03)
    sc = build_scene(simple_cabinet("door"), robot, robot_config=cfg)
    poses = []
    for seed in (0, 0, 1):
        sc.reset(np.random.default_rng(seed))
        poses.append(sc.robot.ee_pose(sc.data)[0])
    assert np.allclose(poses[0], poses[1]) and not np.allclose(poses[0], poses[2])
    sc.reset()
    p_a = sc.robot.ee_pose(sc.data)[0]
    sc.reset()
    assert np.allclose(p_a, sc.robot.ee_pose(sc.data)[0])
    with pytest.raises(ValueError, match="home_jitter"):
        GripperConfig(home_jitter=-1.0)
