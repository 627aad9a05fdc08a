"""Procedural cabinets: compile, metadata matches the compiled model, determinism."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets import generate_object

SAMPLE = [(s, k) for s in range(12) for k in ("door", "drawer")]


@pytest.mark.parametrize("seed,kind", SAMPLE)
def test_metadata_matches_compiled_model(seed: int, kind: str) -> None:
    obj = generate_object(seed, kind)
    m = mujoco.MjModel.from_xml_string(obj.mjcf)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    j = m.joint(obj.target_joint)
    assert int(m.jnt_bodyid[j.id]) == m.body(obj.target_body).id
    np.testing.assert_allclose(d.xaxis[j.id], obj.joint.axis, atol=1e-9)
    want = mujoco.mjtJoint.mjJNT_HINGE if obj.joint.type == JointType.REVOLUTE else (
        mujoco.mjtJoint.mjJNT_SLIDE)
    assert int(m.jnt_type[j.id]) == int(want)
    if obj.joint.type == JointType.REVOLUTE:
        # the anchor lies on the metadata line, and the pivot is canonical
        off = d.xanchor[j.id] - obj.joint.pivot
        np.testing.assert_allclose(np.cross(off, obj.joint.axis), 0.0, atol=1e-9)
        assert abs(np.dot(obj.part_center - obj.joint.pivot, obj.joint.axis)) < 1e-9
    np.testing.assert_allclose(m.jnt_range[j.id], [obj.joint.lower, obj.joint.upper])
    np.testing.assert_allclose(d.geom(obj.handle_geom).xpos, obj.handle.pos, atol=1e-9)
    lo, hi = 0.25, 1.0
    assert lo - 1e-9 <= obj.handle.pos[2] <= hi + 1e-9
    assert obj.kind == kind
    assert obj.name.startswith("cab_")
    for i in range(m.ngeom):
        assert m.geom(i).name.startswith(obj.name + "/")


def test_deterministic() -> None:
    for seed, kind in SAMPLE[:6]:
        assert generate_object(seed, kind).mjcf == generate_object(seed, kind).mjcf
    assert generate_object(1, "door").mjcf != generate_object(2, "door").mjcf
