"""MJCF / URDF export and URDF import: the loaded joint equals the original joint."""

from __future__ import annotations

import json
import tempfile
from pathlib import Path

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets import generate_object, load_urdf_folder, to_mjcf, to_urdf
from hiddenkin.assets.riddle import articuriddle

OBJS = [generate_object(s, k) for s in range(3) for k in ("door", "drawer")]
OBJS += [o for o in articuriddle() if o.params["edit"]["group"] == "joint"][::10]


@pytest.mark.parametrize("obj", OBJS, ids=lambda o: o.name)
def test_urdf_round_trip(obj, tmp_path: Path) -> None:
    urdf = to_urdf(obj, tmp_path / "obj")
    assert urdf.name == "mobility.urdf"
    meta = json.loads((tmp_path / "obj" / "meta.json").read_text())
    assert meta["target_link"] == obj.target_body.split("/", 1)[1]
    back = load_urdf_folder(tmp_path / "obj", meta["target_link"])
    assert back.joint.type == obj.joint.type
    np.testing.assert_allclose(back.joint.axis, obj.joint.axis, atol=2e-5)
    np.testing.assert_allclose(back.joint.pivot, obj.joint.pivot, atol=2e-5)
    assert back.joint.lower == pytest.approx(obj.joint.lower, abs=2e-5)
    assert back.joint.upper == pytest.approx(obj.joint.upper, abs=2e-5)
    np.testing.assert_allclose(back.part_center, obj.part_center, atol=2e-5)
    np.testing.assert_allclose(back.part_extent, obj.part_extent, atol=2e-5)
    np.testing.assert_allclose(back.handle.pos, obj.handle.pos, atol=2e-5)
    assert back.handle.kind == obj.handle.kind
    assert (back.name, back.kind, back.family) == (obj.name, obj.kind, obj.family)
    assert (back.target_body, back.target_joint) == (obj.target_body, obj.target_joint)
    ma = mujoco.MjModel.from_xml_string(obj.mjcf)
    mb = mujoco.MjModel.from_xml_string(back.mjcf)
    assert ma.ngeom == mb.ngeom
    assert ma.body_mass.sum() == pytest.approx(mb.body_mass.sum(), rel=1e-5)
    jb = mb.joint(back.target_joint).id
    ja = ma.joint(obj.target_joint).id
    assert mb.dof_damping[mb.jnt_dofadr[jb]] == pytest.approx(ma.dof_damping[ma.jnt_dofadr[ja]])


def test_to_mjcf_writes_loadable_file(tmp_path: Path) -> None:
    obj = OBJS[0]
    path = to_mjcf(obj, tmp_path / "a" / "object.xml")
    m = mujoco.MjModel.from_xml_path(str(path))
    assert m.body(obj.target_body).id > 0


HAND_URDF = """<?xml version="1.0"?>
<robot name="box_with_lid">
  <link name="base">
    <visual><geometry><box size="0.4 0.4 0.4"/></geometry></visual>
    <collision><origin xyz="0 0 0.2"/><geometry><box size="0.4 0.4 0.4"/></geometry></collision>
  </link>
  <link name="lid">
    <collision><origin xyz="0.01 0.2 0"/><geometry><box size="0.02 0.4 0.4"/></geometry>
    </collision>
  </link>
  <link name="knob">
    <collision><origin xyz="0.03 0 0" rpy="0 1.5707963 0"/>
      <geometry><cylinder radius="0.01" length="0.04"/></geometry></collision>
  </link>
  <joint name="hinge" type="revolute">
    <parent link="base"/><child link="lid"/>
    <origin xyz="0.2 -0.2 0.2" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
    <limit lower="-1.9" upper="0" effort="1" velocity="1"/>
  </joint>
  <joint name="knob_fixed" type="fixed">
    <parent link="lid"/><child link="knob"/><origin xyz="0.02 0.35 0"/>
  </joint>
</robot>
"""


def test_load_hand_written_urdf(tmp_path: Path) -> None:
    (tmp_path / "mobility.urdf").write_text(HAND_URDF)
    obj = load_urdf_folder(tmp_path, "lid", name="lidbox")
    # the range lies below zero, so the axis is flipped to make positive open
    assert obj.joint.type == JointType.REVOLUTE
    np.testing.assert_allclose(obj.joint.axis, [0, 0, -1], atol=1e-9)
    assert (obj.joint.lower, obj.joint.upper) == pytest.approx((0.0, 1.9))
    np.testing.assert_allclose(obj.joint.pivot, [0.2, -0.2, 0.2], atol=1e-9)
    assert obj.kind == "door"
    # the fixed knob link is merged into the lid body
    m = mujoco.MjModel.from_xml_string(obj.mjcf)
    assert m.nbody == 3
    np.testing.assert_allclose(obj.part_center, [0.235, 0.0, 0.2], atol=1e-6)
    # opening (positive) swings the lid's free edge towards +x
    d = mujoco.MjData(m)
    d.qpos[m.jnt_qposadr[m.joint(obj.target_joint).id]] = 0.5
    mujoco.mj_forward(m, d)
    lid = m.body("lidbox/lid").id
    g = next(i for i in range(m.ngeom) if m.geom_bodyid[i] == lid and m.geom_type[i] == 6)
    assert d.geom_xpos[g][0] > 0.22


def test_bad_target_link(tmp_path: Path) -> None:
    (tmp_path / "mobility.urdf").write_text(HAND_URDF)
    with pytest.raises(ValueError, match="no link"):
        load_urdf_folder(tmp_path, "door")
    with pytest.raises(ValueError, match="must hang on"):
        load_urdf_folder(tmp_path, "knob")
    with pytest.raises(FileNotFoundError):
        load_urdf_folder(tmp_path / "missing", "lid")


CUBE_OBJ = """v -0.5 -0.5 -0.5
v 0.5 -0.5 -0.5
v 0.5 0.5 -0.5
v -0.5 0.5 -0.5
v -0.5 -0.5 0.5
v 0.5 -0.5 0.5
v 0.5 0.5 0.5
v -0.5 0.5 0.5
f 1 3 2
f 1 4 3
f 5 6 7
f 5 7 8
f 1 2 6
f 1 6 5
f 2 3 7
f 2 7 6
f 3 4 8
f 3 8 7
f 4 1 5
f 4 5 8
"""

MESH_URDF = """<?xml version="1.0"?>
<robot name="mesh_drawer">
  <link name="base">
    <inertial><mass value="5"/><inertia ixx="0.1" iyy="0.1" izz="0.1" ixy="0" ixz="0" iyz="0"/>
    </inertial>
    <visual><geometry><mesh filename="textured_objs/cube.obj" scale="0.5 0.6 0.5"/></geometry>
    </visual>
  </link>
  <link name="link_0">
    <visual name="v0"><origin xyz="0 0 0"/>
      <geometry><mesh filename="textured_objs/cube.obj" scale="0.02 0.5 0.2"/></geometry>
      <material name="red"><color rgba="0.8 0.1 0.1 1"/></material></visual>
  </link>
  <joint name="joint_0" type="prismatic">
    <parent link="base"/><child link="link_0"/>
    <origin xyz="0.26 0 0.3"/><axis xyz="1 0 0"/>
    <limit lower="0" upper="0.4"/>
  </joint>
</robot>
"""


def test_load_mesh_urdf(tmp_path: Path) -> None:
    (tmp_path / "textured_objs").mkdir()
    (tmp_path / "textured_objs" / "cube.obj").write_text(CUBE_OBJ)
    (tmp_path / "mobility.urdf").write_text(MESH_URDF)
    obj = load_urdf_folder(tmp_path, "link_0")
    assert obj.kind == "drawer" and obj.joint.type == JointType.PRISMATIC
    np.testing.assert_allclose(obj.joint.axis, [1, 0, 0], atol=1e-9)
    assert obj.joint.upper == pytest.approx(0.4)
    np.testing.assert_allclose(obj.part_center, [0.26, 0.0, 0.3], atol=1e-6)
    np.testing.assert_allclose(obj.part_extent, [0.01, 0.25, 0.1], atol=1e-6)
    # no handle geom: the guess sits on the part's front face
    assert obj.handle.pos[0] == pytest.approx(0.27, abs=1e-6)
    m = mujoco.MjModel.from_xml_string(obj.mjcf)
    assert m.nmesh == 2
    g = next(i for i in range(m.ngeom) if m.geom_bodyid[i] == m.body(obj.target_body).id)
    np.testing.assert_allclose(m.geom_rgba[g], [0.8, 0.1, 0.1, 1])
    assert m.body(obj.root_body).mass[0] == pytest.approx(5.0)


@settings(max_examples=8, deadline=None)
@given(
    seed=st.integers(0, 10**6), kind=st.sampled_from(["door", "drawer"]), family=st.integers(0, 999)
)
def test_urdf_round_trip_any_seed(seed: int, kind: str, family: int) -> None:
    obj = generate_object(seed, kind, family)
    with tempfile.TemporaryDirectory() as td:
        to_urdf(obj, td)
        back = load_urdf_folder(td, obj.target_body.split("/", 1)[1])
    assert back.joint.type == obj.joint.type
    np.testing.assert_allclose(back.joint.axis, obj.joint.axis, atol=2e-5)
    np.testing.assert_allclose(back.joint.pivot, obj.joint.pivot, atol=2e-5)
    assert (back.joint.lower, back.joint.upper) == pytest.approx(
        (obj.joint.lower, obj.joint.upper), abs=2e-5
    )
