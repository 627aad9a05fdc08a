"""MJCF / URDF export and URDF import: the loaded joint equals the original joint."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import numpy as np
import pytest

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
