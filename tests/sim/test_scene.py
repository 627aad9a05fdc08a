import mujoco
import numpy as np
import pytest

from hiddenkin.articulation.joints import JointType
from hiddenkin.sim.demo_objects import simple_cabinet
from hiddenkin.sim.placement import Placement
from hiddenkin.sim.scene import build_scene
from hiddenkin.sim.transforms import quat_angle


@pytest.mark.parametrize("robot", ["gripper", "franka"])
@pytest.mark.parametrize("kind", ["door", "drawer"])
def test_scene_builds_with_named_accessors(robot, kind):
    sc = build_scene(simple_cabinet(kind), robot, Placement((0.6, 0.1, 0.0), 3.0))
    m = sc.model
    assert m.body(sc.target_body_id).name == "obj/cab_part"
    assert sc.target_q() == 0.0
    jw = sc.joint_world()
    assert jw.type == (JointType.REVOLUTE if kind == "door" else JointType.PRISMATIC)
    assert np.isclose(np.linalg.norm(jw.axis), 1.0)
    # the world joint axis equals MuJoCo's joint axis in the world
    assert np.allclose(sc.data.xaxis[sc.target_joint_id], jw.axis, atol=1e-9)
    if kind == "door":  # the pivot lies on MuJoCo's joint line
        d = sc.data.xanchor[sc.target_joint_id] - jw.pivot
        assert np.linalg.norm(d - (d @ jw.axis) * jw.axis) < 1e-9
    p = sc.robot.proprio(sc.data)
    assert p.shape == (sc.robot.proprio_dim,) == (len(sc.robot.proprio_names()),)
    assert p.dtype == np.float32 and np.isfinite(p).all()


def test_handle_world_moves_with_part(door_gripper):
    sc = door_gripper
    sc.reset()
    hp0, hq0 = sc.handle_world()
    # closed handle equals the metadata placed in the world
    assert np.allclose(hp0, sc.placement.point_to_world(sc.obj.handle.pos), atol=1e-9)
    sc.reset(q_object=0.5)
    hp, hq = sc.handle_world()
    j = sc.joint_world()
    # brute force: rotate the closed handle about the true joint by 0.5 rad
    from hiddenkin.sim.transforms import quat_from_axis_angle, quat_mul, rotate

    r = quat_from_axis_angle(j.axis, 0.5)
    assert np.allclose(hp, j.pivot + rotate(r, hp0 - j.pivot), atol=1e-6)
    assert quat_angle(hq, quat_mul(r, hq0)) < 1e-6
    assert sc.target_q() == pytest.approx(0.5)
    with pytest.raises(ValueError, match="outside the joint range"):
        sc.reset(q_object=5.0)
    sc.reset()


def test_bad_object_is_a_clear_error():
    obj = simple_cabinet("door")
    from dataclasses import replace

    with pytest.raises(ValueError, match="body"):
        build_scene(replace(obj, target_body="nope"), "gripper")
    with pytest.raises(ValueError, match="invalid MJCF"):
        build_scene(replace(obj, mjcf="<mujoco><worldbody><bad"), "gripper")
    with pytest.raises(ValueError, match="robot must be"):
        build_scene(obj, "ufo")


def test_fault_flags_never_raise(door_gripper):
    sc = door_gripper
    sc.reset()
    p, q = sc.robot.ee_pose(sc.data)
    # absurd but finite action: clipped, no fault
    assert sc.apply_action(p + 1e6, q * 1e-3, [5.0, -5.0]) is True
    for _ in range(3):
        sc.step()
    # non-finite action: sanitised, reported, no raise
    assert sc.apply_action(np.full(3, np.nan), np.full(4, np.inf), [np.nan, 0.0]) is False
    sc.step()
    # a corrupted state returns the flag
    sc.reset()
    sc.data.qvel[:] = np.nan
    assert sc.step() is True and "non-finite" in sc.last_fault
    sc.reset()
    sc.data.qvel[sc.target_dof_adr] = 1e12
    assert sc.step() is True
    sc.reset()
    assert sc.step() is False and sc.last_fault == ""


def test_step_is_deterministic(door_gripper):
    sc = door_gripper
    out = []
    for _ in range(2):
        sc.reset()
        p, q = sc.robot.ee_pose(sc.data)
        for _ in range(5):
            sc.apply_action(p + [0.05, 0.0, 0.02], q, [0.01, 0.01])
            sc.step()
        out.append(sc.data.qpos.copy())
    assert np.array_equal(out[0], out[1])
    assert sc.control_dt == pytest.approx(0.02)
    assert mujoco.mj_name2id(sc.model, mujoco.mjtObj.mjOBJ_CAMERA, "cam/left0") >= 0
