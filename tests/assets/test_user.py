"""User objects: MJCF files (includes, meshes, textures) and URDF folders read back with
the right ground truth, the handle found, the object placed; bad input fails in one line."""

import math
import re
from pathlib import Path

import mujoco
import numpy as np
import pytest

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets import load_split
from hiddenkin.assets.io import to_mjcf, to_urdf
from hiddenkin.assets.user import (
    HANDLE_X,
    NOMINAL,
    ROOT_BODY,
    load_objects_file,
    load_user_object,
    parse_pose,
    success_threshold,
)

DATA = Path(__file__).parents[1] / "data" / "user"
CABINET = DATA / "cabinet.xml"
SIDE = DATA / "side_drawer.xml"
IDENTITY = (*NOMINAL[0], NOMINAL[1])  # the file frame is the object frame


@pytest.fixture(scope="module")
def generated():
    return load_split("train_door", 4) + load_split("train_drawer", 4)


def test_nominal_pose_is_the_environments_default_placement():
    from hiddenkin.sim.placement import default_placement

    p = default_placement()
    assert np.allclose(NOMINAL[0], p.pos) and NOMINAL[1] == pytest.approx(p.yaw)


def test_exported_objects_load_back_with_the_generators_ground_truth(generated, tmp_path):
    for src in generated:
        path = to_mjcf(src, tmp_path / f"{src.name}.xml")
        u = load_user_object(path, src.target_joint, pose=IDENTITY)
        assert u.handle_geom == src.handle_geom, src.name  # found automatically
        assert u.joint.type == src.joint.type
        for a, b in (
            (u.joint.axis, src.joint.axis),
            (u.joint.pivot, src.joint.pivot),
            (u.handle.pos, src.handle.pos),
            (u.part_center, src.part_center),
            (u.part_extent, src.part_extent),
        ):
            np.testing.assert_allclose(a, b, atol=2e-5, err_msg=src.name)
        assert u.joint.lower == pytest.approx(src.joint.lower, abs=1e-5)
        assert u.joint.upper == pytest.approx(src.joint.upper, abs=1e-5)
        assert u.handle.kind in ("bar", "knob")
        assert u.params["front_yaw"] == pytest.approx(0.0, abs=1e-9)


def test_automatic_placement_moves_the_handle_in_front_and_keeps_the_joint(generated, tmp_path):
    src = generated[0]
    path = to_mjcf(src, tmp_path / "door.xml")
    u = load_user_object(path, src.target_joint)
    shift = u.handle.pos - src.handle.pos
    assert u.handle.pos[:2] == pytest.approx([HANDLE_X, 0.0], abs=1e-5)
    assert shift[2] == pytest.approx(0.0, abs=1e-6)  # it already stood on the floor
    np.testing.assert_allclose(u.joint.axis, src.joint.axis, atol=1e-6)
    np.testing.assert_allclose(u.joint.pivot - shift, src.joint.pivot, atol=2e-5)


def test_exported_urdf_folder_loads_through_the_same_path(generated, tmp_path):
    src = generated[-1]
    to_urdf(src, tmp_path / "drawer")
    joint = src.target_joint.split("/", 1)[1]
    u = load_user_object(tmp_path / "drawer", joint, pose=IDENTITY)
    assert u.joint.type == JointType.PRISMATIC
    np.testing.assert_allclose(u.joint.axis, src.joint.axis, atol=1e-5)
    np.testing.assert_allclose(u.handle.pos, src.handle.pos, atol=1e-4)


def test_hand_written_cabinet_include_mesh_texture(tmp_path):
    u = load_user_object(CABINET, "door_hinge")
    # assets resolved relative to the file (include, meshdir, texturedir), written absolute
    files = re.findall(r'file="([^"]+)"', u.mjcf)
    assert {Path(f).name for f in files} == {"bar.obj", "wood.png"}
    assert all(Path(f).is_absolute() and Path(f).exists() for f in files)
    m = mujoco.MjModel.from_xml_string(u.mjcf)
    assert m.nmesh == 1 and m.ntex == 1
    # the free joint, the other joint, the actuator and the ground plane are gone
    assert m.njnt == 1 and m.joint(0).name == "door_hinge" and m.nu == 0
    assert m.body(1).name == ROOT_BODY and m.body_jntnum[1] == 0
    assert all(int(t) != int(mujoco.mjtGeom.mjGEOM_PLANE) for t in m.geom_type)
    assert u.params["handle"] == "door_bar" and u.params["handle_how"].startswith("automatic")
    assert u.handle.kind == "bar"
    assert u.joint.type == JointType.REVOLUTE
    assert u.joint.upper == pytest.approx(math.radians(110), abs=1e-5)
    assert u.params["success_threshold"] == pytest.approx(math.radians(30))
    # front on +x: the handle stands out of the closed door toward +x
    assert u.handle.pos[0] > u.part_center[0]
    # the scene compiles it from the string (absolute asset paths)
    from hiddenkin.sim.scene import build_scene

    scene = build_scene(u)
    assert scene.target_q() == 0.0


def test_named_handle_body_or_geom_and_loose_joints():
    by_geom = load_user_object(CABINET, "drawer_slide", "drawer_pull")
    by_body = load_user_object(CABINET, "drawer_slide", "drawer")
    auto = load_user_object(CABINET, "drawer_slide")
    assert by_geom.handle_geom == auto.handle_geom == "drawer_pull"
    assert by_body.handle_geom == "drawer_pull"  # the body's most protruding geom
    assert by_geom.params["handle_how"] == "named: drawer_pull"
    loose = load_user_object(CABINET, "drawer_slide", hold_others=False)
    m = mujoco.MjModel.from_xml_string(loose.mjcf)
    assert sorted(m.joint(j).name for j in range(m.njnt)) == ["door_hinge", "drawer_slide"]


def test_negative_range_is_flipped_and_the_front_turned_to_x():
    u = load_user_object(SIDE, "tray_slide")  # opens toward -y in its file
    assert u.params["open_direction"] == -1
    assert u.joint.lower == pytest.approx(0.0) and u.joint.upper == pytest.approx(0.35)
    np.testing.assert_allclose(u.joint.axis, [1.0, 0.0, 0.0], atol=1e-6)
    assert u.handle.kind == "knob" and u.handle_geom == "tray_knob"
    assert u.params["success_threshold"] == pytest.approx(0.2)


def test_explicit_pose_sets_the_front_yaw():
    x, y, z, yaw = 0.5, 0.1, 0.0, -math.pi / 2  # the file's front (-y) then faces -x
    u = load_user_object(SIDE, "tray_slide", pose=(x, y, z, yaw))
    assert u.params["front_yaw"] == pytest.approx(0.0, abs=1e-9)
    v = load_user_object(SIDE, "tray_slide", pose=(0.6, 0.0, 0.0, -math.pi / 2 + 0.3))
    assert v.params["front_yaw"] == pytest.approx(0.3, abs=1e-9)


def test_success_threshold_is_the_smaller_of_the_line_and_70_percent():
    assert success_threshold(JointType.REVOLUTE, 2.0) == pytest.approx(math.radians(30))
    assert success_threshold(JointType.REVOLUTE, 0.5) == pytest.approx(0.35)
    assert success_threshold(JointType.PRISMATIC, 0.2) == pytest.approx(0.14)
    assert parse_pose("0.5,0,0,3.14") == (0.5, 0.0, 0.0, 3.14)
    with pytest.raises(ValueError, match="x,y,z,yaw"):
        parse_pose("1,2,3")


def _cabinet_variant(tmp_path, old: str, new: str, name: str = "variant.xml") -> Path:
    (tmp_path / "assets.xml").write_text((DATA / "assets.xml").read_text())
    (tmp_path / "meshes").mkdir(exist_ok=True)
    (tmp_path / "textures").mkdir(exist_ok=True)
    (tmp_path / "meshes" / "bar.obj").write_text((DATA / "meshes" / "bar.obj").read_text())
    (tmp_path / "textures" / "wood.png").write_bytes((DATA / "textures" / "wood.png").read_bytes())
    text = CABINET.read_text()
    if old:
        assert old in text
        text = text.replace(old, new)
    p = tmp_path / name
    p.write_text(text)
    return p


BAD = [
    ("<worldbody>", "<worldbody><body>", "door_hinge", None, "not a valid MJCF"),
    ("", "", "float", None, "is a free joint"),
    ("", "", "nope", None, r"no joint 'nope'; its hinge and slide joints: \['door_hinge'"),
    ('type="hinge" axis="0 0 -1" range="0 110"', 'type="ball"', "door_hinge", None, "is a ball"),
    ('range="0 110"', "", "door_hinge", None, "no opening range"),
    ('range="0 0.4"', 'range="0.1 0.4"', "drawer_slide", None, "does not contain"),
    ("", "", "door_hinge", "drawer_pull", "not in the subtree of the target body 'door'"),
    ("", "", "door_hinge", "nothing", "no body or geom named 'nothing'"),
    (
        'size="0.3 0.32 0.01" pos="0 0 0.81"',
        'size="0.3 3 0.01" pos="0 0 0.81"',
        "door_hinge",
        None,
        "too large",
    ),
    ('pos="0.31 -0.3 0.55"', 'pos="0.31 -0.3 1.6"', "door_hinge", None, "out of reach"),
]


@pytest.mark.parametrize("old,new,joint,handle,message", BAD)
def test_bad_input_is_one_line_naming_the_problem(tmp_path, old, new, joint, handle, message):
    path = _cabinet_variant(tmp_path, old, new)
    with pytest.raises((ValueError, FileNotFoundError), match=message) as info:
        load_user_object(path, joint, handle)
    assert "\n" not in str(info.value)


def test_a_missing_mesh_is_named(tmp_path):
    path = _cabinet_variant(tmp_path, "", "")
    (tmp_path / "meshes" / "bar.obj").unlink()
    with pytest.raises(FileNotFoundError, match=r"mesh 'bar': file .*bar.obj does not exist"):
        load_user_object(path, "door_hinge")


def test_the_zero_side_of_a_range_cannot_open(tmp_path):
    with pytest.raises(ValueError, match="opening range is zero"):
        load_user_object(CABINET, "drawer_slide", open_direction=-1)
    with pytest.raises(ValueError, match=r"\+1 or -1"):
        load_user_object(CABINET, "drawer_slide", open_direction=2)


def test_poses_out_of_reach_or_facing_away_are_refused():
    with pytest.raises(ValueError, match="out of reach"):
        load_user_object(CABINET, "door_hinge", pose=(2.5, 0.0, 0.0, math.pi))
    with pytest.raises(ValueError, match="opens away from the robot"):
        load_user_object(CABINET, "door_hinge", pose=(0.3, 0.0, 0.0, 0.0))


def test_missing_file_and_objects_file(tmp_path):
    with pytest.raises(FileNotFoundError, match="no such file"):
        load_user_object(tmp_path / "none.xml", "j")
    objs = load_objects_file(DATA / "objects.json")
    assert [o.name for o in objs] == [
        "cabinet-door_hinge",
        "cabinet-drawer_slide",
        "side_drawer-tray_slide",
    ]
    bad = tmp_path / "bad.json"
    bad.write_text('[{"path": "x.xml"}]')
    with pytest.raises(ValueError, match="needs 'path' and 'joint'"):
        load_objects_file(bad)
    bad.write_text("[")
    with pytest.raises(ValueError, match="not JSON"):
        load_objects_file(bad)


def test_registered_id_opens_a_user_object():
    import gymnasium as gym

    import hiddenkin.envs  # noqa: F401 (registers the ids)
    from hiddenkin.envs.registry import OWN_OBJECT_ID

    env = gym.make(
        OWN_OBJECT_ID,
        path=str(SIDE),
        joint="tray_slide",
        robot="gripper",
        obs_mode="state",
        num_tracks=8,
        episode_length=3,
    ).unwrapped
    obs, info = env.reset(seed=0)
    assert info["object_name"] == "side_drawer-tray_slide"
    assert env.success_threshold == pytest.approx(0.2)
    env.close()
    with pytest.raises(ValueError, match="give path="):
        gym.make(OWN_OBJECT_ID)


def test_a_handle_too_wide_for_the_fingers_is_refused(tmp_path):
    path = _cabinet_variant(
        tmp_path,
        '<geom name="door_bar" type="mesh" mesh="bar" pos="0.05 0.52 0"/>',
        '<geom name="door_bar" type="box" size="0.03 0.05 0.06" pos="0.05 0.52 0"/>',
    )
    with pytest.raises(ValueError, match="cm across where the fingers close"):
        load_user_object(path, "door_hinge")


def test_a_low_handle_lifts_the_object_and_says_so(tmp_path):
    text = SIDE.read_text().replace(
        '<body name="tray" pos="0 -0.24 0.3">', '<body name="tray" pos="0 -0.24 0.09">'
    )
    path = tmp_path / "low.xml"
    path.write_text(text)
    u = load_user_object(path, "tray_slide")
    assert any("lifted" in n for n in u.params["notes"])
    assert u.handle.pos[2] == pytest.approx(0.45, abs=1e-6)


LID = """<mujoco><worldbody><body name="chest">
  <geom type="box" size="0.2 0.3 0.2" pos="0 0 0.2"/>
  <body name="lid" pos="-0.2 0 0.41">
    <joint name="lid_hinge" axis="0 -1 0" range="0 90"/>
    <geom name="lid_panel" type="box" size="0.2 0.3 0.01" pos="0.2 0 0"/>
    <geom name="lid_grip" type="box" size="0.015 0.06 0.01" pos="0.415 0 0"/>
  </body>
</body></worldbody></mujoco>
"""


def test_a_lid_faces_its_handle_side(tmp_path):
    path = tmp_path / "chest.xml"
    path.write_text(LID)
    u = load_user_object(path, "lid_hinge")
    assert u.handle_geom == "lid_grip"
    assert any("opens upward" in n for n in u.params["notes"])
    assert u.handle.pos[0] == pytest.approx(HANDLE_X, abs=1e-6)  # the grip toward +x


def test_the_own_object_id_passes_the_env_checker():
    import warnings

    import gymnasium as gym
    from gymnasium.utils.env_checker import check_env

    import hiddenkin.envs  # noqa: F401
    from hiddenkin.envs.registry import OWN_OBJECT_ID
    from hiddenkin.sim.tracking import TrackerConfig

    env = gym.make(
        OWN_OBJECT_ID,
        path=str(CABINET),
        joint="door_hinge",
        robot="gripper",
        num_points=128,
        num_tracks=8,
        camera_size=32,
        episode_length=4,
        tracker=TrackerConfig.exact(8),
    )
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message=".*symmetric and normalized space.*")
        check_env(env.unwrapped)
