"""Any serial arm from an MJCF file as the robot: the ur6, its path route, IK, bad files."""

import mujoco
import numpy as np
import pytest

from hiddenkin.assets import load_split
from hiddenkin.sim.arm import ArmConfig, arm_plan, parse_arm, robot_spec
from hiddenkin.sim.kinematics import chain_site_pose
from hiddenkin.sim.robots import FINGER_MAX, check_robot, joint_names, num_joints
from hiddenkin.sim.scene import build_scene
from hiddenkin.sim.transforms import quat_angle
from hiddenkin.sim.ur6 import UR6_JOINTS, ur6_xml, write_ur6


@pytest.fixture(scope="module")
def door():
    return load_split("val_door", limit=1)[0]


@pytest.fixture(scope="module")
def ur6_scene(door):
    return build_scene(door, "ur6")


def test_ur6_binds_with_the_shared_frame_and_its_joints(ur6_scene):
    r = ur6_scene.robot
    assert r.name == "ur6"
    assert r.joint_names == ["base_x", "base_y", *UR6_JOINTS, "finger0", "finger1"]
    assert num_joints("ur6") == 10 and tuple(r.joint_names) == joint_names("ur6")
    assert r.proprio(ur6_scene.data).shape == (30,)
    # the ready pose: the Franka's (hand horizontal, approach +x, closing -y, 0.76 m high)
    p, q = r.ee_pose(ur6_scene.data)
    np.testing.assert_allclose(p, [-0.004, 0.0, 0.76], atol=2e-3)
    rot = np.zeros(9)
    mujoco.mju_quat2Mat(rot, q)
    rot = rot.reshape(3, 3)
    np.testing.assert_allclose(rot[:, 2], [1, 0, 0], atol=2e-3)  # approach
    np.testing.assert_allclose(rot[:, 1], [0, -1, 0], atol=2e-3)  # closing
    np.testing.assert_allclose(r.finger_opening(ur6_scene.data), [FINGER_MAX] * 2)


def test_ik_reaches_random_reachable_poses_within_the_limits(ur6_scene):
    """Poses of random joint configurations (so reachable) are reached from the ready
    posture by iterating the per-step IK, every answer within the joint limits."""
    r, m = ur6_scene.robot, ur6_scene.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(0)
    pos_err, ang_err = [], []
    for _ in range(20):
        q = r.rest + rng.uniform(-0.6, 0.6, r.rest.shape)
        q[:2] = r.rest[:2] + rng.uniform(-0.3, 0.3, 2)
        d.qpos[:] = m.qpos0
        d.qpos[r.ik_qpos] = np.clip(q, r.lo, r.hi)
        tp, tq = chain_site_pose(r.chain, d.qpos)
        d.qpos[r.ik_qpos] = r.rest
        for _ in range(150):
            out = r.ik(d, tp, tq)
            assert np.all(out >= r.lo) and np.all(out <= r.hi)
            d.qpos[r.ik_qpos] = out
        p, qq = chain_site_pose(r.chain, d.qpos)
        pos_err.append(np.linalg.norm(p - tp))
        ang_err.append(quat_angle(qq, tq))
    assert max(pos_err) < 1e-3, pos_err
    assert np.degrees(max(ang_err)) < 0.1, ang_err


def test_ik_holds_the_joint_limits_for_an_unreachable_target(ur6_scene):
    r = ur6_scene.robot
    d = mujoco.MjData(ur6_scene.model)
    d.qpos[r.ik_qpos] = r.rest
    p, q = chain_site_pose(r.chain, d.qpos)
    for _ in range(60):
        out = r.ik(d, p + np.array([0.0, 0.0, 5.0]), q)
        assert np.all(out >= r.lo) and np.all(out <= r.hi)
        d.qpos[r.ik_qpos] = out


def test_the_path_route_gives_the_builtin_robot(tmp_path, door):
    path = write_ur6(tmp_path)
    spec = robot_spec(str(path), "ee", "finger0,finger1")
    assert check_robot(spec) == spec and spec.startswith(str(path))
    assert parse_arm(spec).gripper == ("finger0", "finger1")
    assert robot_spec(str(path)) == str(path)  # the defaults find the same site and gripper
    assert arm_plan(robot_spec(str(path))).gripper == ("finger0", "finger1")
    scenes = [build_scene(door, "ur6"), build_scene(door, spec)]
    a, b = (s.model for s in scenes)
    assert (a.nq, a.nv, a.nu, a.nbody, a.ngeom) == (b.nq, b.nv, b.nu, b.nbody, b.ngeom)
    np.testing.assert_array_equal(a.body_pos, b.body_pos)
    np.testing.assert_array_equal(a.actuator_gainprm, b.actuator_gainprm)
    assert scenes[0].robot.joint_names == scenes[1].robot.joint_names
    rows = []
    for s in scenes:
        p, q = s.robot.ee_pose(s.data)
        out = []
        for t in range(15):
            s.robot.apply_action(s.data, p + [0.01 * t, 0.0, -0.005 * t], q, [0.03, 0.02])
            s.step()
            out.append(s.robot.proprio(s.data))
        rows.append(np.array(out))
    np.testing.assert_array_equal(rows[0], rows[1])


def test_robot_strings_round_trip(tmp_path):
    p = str(tmp_path / "my arm.xml")
    spec = robot_spec(p, "tool", "left,right")
    src = parse_arm(spec)
    assert (src.path, src.ee_site, src.gripper) == (p, "tool", ("left", "right"))
    assert robot_spec(spec) == spec
    assert robot_spec("ur6", "ee", "finger0,finger1") == "ur6"
    assert robot_spec("franka") == "franka"
    with pytest.raises(ValueError, match="for arms, not the franka"):
        robot_spec("franka", "ee")
    with pytest.raises(ValueError, match="must be one of .*ur6 or an MJCF file"):
        robot_spec("kuka")
    with pytest.raises(ValueError, match="must be one of"):
        check_robot("kuka")
    with pytest.raises(ValueError, match="unknown setting 'tcp=x'"):
        parse_arm(p + "?tcp=x")
    with pytest.raises(ValueError, match="cannot be named"):
        robot_spec(p, "a,b")


_ARM = """<mujoco>
  <worldbody>
    <body name="link1" pos="0 0 0.3">
      {j1}
      <geom type="cylinder" size="0.04 0.2" pos="0 0 0.2"/>
      <body name="link2" pos="0 0 0.4">
        <joint name="j2" axis="0 1 0" range="-2 2"/>
        <geom type="box" size="0.03 0.03 0.2" pos="0 0 0.2"/>
        <body name="hand" pos="0 0 0.45">
          {site}
          <body name="f0"><joint name="f0" type="slide" axis="0 1 0" range="0 0.04" damping="2"/>
            <geom type="box" size="0.01 0.004 0.02" pos="0 0.01 0" contype="0"/></body>
          <body name="f1"><joint name="f1" type="slide" axis="0 -1 0" range="0 0.04" damping="2"/>
            <geom type="box" size="0.01 0.004 0.02" pos="0 -0.01 0" contype="0"/></body>
        </body>
      </body>
    </body>
  </worldbody>
  {extra}
  <actuator>{acts}</actuator>
</mujoco>"""

_J1 = '<joint name="j1" axis="0 0 1" range="-3 3"/>'
_SITE = '<site name="ee"/>'
_TENDON = '<tendon><fixed name="t"><joint joint="f0" coef="1"/></fixed></tendon>'
_FINGERS = '<position name="a0" joint="f0" kp="100"/><position name="a1" joint="f1" kp="100"/>'


def _arm(tmp_path, j1=_J1, site=_SITE, extra="", acts=_FINGERS) -> str:
    p = tmp_path / "arm.xml"
    p.write_text(_ARM.format(j1=j1, site=site, extra=extra, acts=acts))
    return str(p)


def test_a_plain_arm_file_gets_servos_and_its_gripper_found(tmp_path, door):
    path = _arm(tmp_path)
    plan = arm_plan(path)
    assert plan.arm_joints == ("j1", "j2") and plan.arm_actuators == (None, None)
    assert plan.gripper == ("a0", "a1") and plan.finger_joints == ("f0", "f1")
    sc = build_scene(door, path, robot_config=ArmConfig(mount_height=0.1))
    r = sc.robot
    assert r.name == "arm:arm" and r.joint_names[:4] == ["base_x", "base_y", "j1", "j2"]
    p, q = r.ee_pose(sc.data)
    for _ in range(20):
        r.apply_action(sc.data, p + [0.0, 0.05, 0.0], q, [0.01, 0.01])
        sc.step()
    assert not sc.last_fault
    np.testing.assert_allclose(r.finger_opening(sc.data), [0.01, 0.01], atol=2e-3)


@pytest.mark.parametrize(
    ("kw", "match"),
    [
        ({"site": ""}, r"has no site 'ee' \(its sites: none\); name the end-effector site"),
        ({"acts": ""}, "has no actuated gripper: every actuator drives an arm joint"),
        (
            {"acts": '<position name="a0" joint="f0"/><motor name="m" joint="j1"/>'},
            "actuator 'm' on arm joint 'j1' is not a position servo",
        ),
        ({"j1": '<joint name="j1" type="ball"/>'}, "is a ball joint; a serial arm"),
        ({"j1": '<freejoint name="j1"/>'}, "is a free joint; the arm's base must be fixed"),
        (
            {"extra": '<equality><joint joint1="j1" joint2="j2"/></equality>'},
            "an equality constraint acts on the chain .* a serial arm is needed",
        ),
        ({"acts": '<position name="a0" tendon="t"/>', "extra": _TENDON}, "does not drive a joint"),
        (
            {"acts": _FINGERS + '<position name="a2" joint="f0"/>'},
            "3 actuators drive no arm joint .* name the gripper's one or two",
        ),
    ],
)
def test_bad_arm_files_are_refused_with_one_line(tmp_path, kw, match):
    path = _arm(tmp_path, **kw)
    with pytest.raises(ValueError, match=match) as e:
        check_robot(path)
    assert "\n" not in str(e.value)


def test_missing_invalid_and_misnamed_files(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        check_robot(str(tmp_path / "none.xml"))
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></mujoco>")
    with pytest.raises(ValueError, match="invalid MJCF") as e:
        check_robot(str(bad))
    assert "\n" not in str(e.value)
    path = _arm(tmp_path)
    with pytest.raises(ValueError, match="has no site 'tool0' \\(its sites: ee\\)"):
        check_robot(robot_spec(path, "tool0"))
    with pytest.raises(ValueError, match="has no actuator 'grip'"):
        check_robot(robot_spec(path, None, "grip"))
    with pytest.raises(ValueError, match="drives arm joint 'j1'"):
        check_robot(
            robot_spec(_arm(tmp_path, acts=_FINGERS + '<position name="s" joint="j1"/>'), None, "s")
        )


def test_ur6_xml_is_standalone_and_deterministic():
    assert ur6_xml() == ur6_xml()
    m = mujoco.MjModel.from_xml_string(ur6_xml())
    assert m.nu == 8 and m.nkey == 1 and m.njnt == 8
