"""Procedural cabinets: compile, metadata matches the compiled model, determinism."""

from __future__ import annotations

import json

import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from assets.helpers import compile_obj, opening_force
from hiddenkin.articulation.joints import JointType
from hiddenkin.assets import build_object, generate_object, sample_params
from hiddenkin.assets.splits import SPLIT_SIZES, load_split

SAMPLE = [(s, k) for s in range(12) for k in ("door", "drawer")]


def check_metadata(obj) -> None:
    """Every metadata field agrees with the compiled model at the closed configuration."""
    m, d = compile_obj(obj)
    j = m.joint(obj.target_joint)
    tb = m.body(obj.target_body).id
    assert int(m.jnt_bodyid[j.id]) == tb
    np.testing.assert_allclose(d.xaxis[j.id], obj.joint.axis, atol=1e-9)
    want = (
        mujoco.mjtJoint.mjJNT_HINGE
        if obj.joint.type == JointType.REVOLUTE
        else (mujoco.mjtJoint.mjJNT_SLIDE)
    )
    assert int(m.jnt_type[j.id]) == int(want)
    assert abs(np.linalg.norm(obj.joint.axis) - 1) < 1e-12
    if obj.joint.type == JointType.REVOLUTE:
        # the anchor lies on the metadata line, and the pivot is canonical
        off = d.xanchor[j.id] - obj.joint.pivot
        np.testing.assert_allclose(np.cross(off, obj.joint.axis), 0.0, atol=1e-9)
        assert abs(np.dot(obj.part_center - obj.joint.pivot, obj.joint.axis)) < 1e-9
    else:
        np.testing.assert_allclose(obj.joint.pivot, obj.part_center)
    np.testing.assert_allclose(m.jnt_range[j.id], [obj.joint.lower, obj.joint.upper])
    # segmentation is by body: the target's front and handle geoms are on the target body
    tpre = obj.target_body + "/"
    for g in range(m.ngeom):
        name = m.geom(g).name
        if name.startswith(tpre) and "/box_" not in name:
            assert int(m.geom_bodyid[g]) == tb, name
        if int(m.geom_bodyid[g]) == tb:
            assert name.startswith(tpre), name
    hg = m.geom(obj.handle_geom)
    assert int(m.geom_bodyid[hg.id]) == tb
    np.testing.assert_allclose(d.geom(obj.handle_geom).xpos, obj.handle.pos, atol=1e-9)
    # the part box is the box of the target body's geoms
    corners = []
    for g in np.flatnonzero(m.geom_bodyid == tb):
        rot = d.geom_xmat[g].reshape(3, 3)
        c = d.geom_xpos[g] + rot @ m.geom_aabb[g, :3]
        s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        corners.append(c + (s * m.geom_aabb[g, 3:]) @ rot.T)
    pts = np.concatenate(corners)
    np.testing.assert_allclose((pts.min(0) + pts.max(0)) / 2, obj.part_center, atol=1e-9)
    np.testing.assert_allclose((pts.max(0) - pts.min(0)) / 2, obj.part_extent, atol=1e-9)
    assert abs(np.linalg.norm(obj.handle.quat) - 1) < 1e-9
    assert (obj.handle.size > 0).all()
    assert obj.handle.pos[0] > obj.part_center[0]
    for i in range(m.ngeom):
        assert m.geom(i).name.startswith(obj.name + "/")
        assert (m.geom_contype[i], m.geom_conaffinity[i]) == (2, 1)
    for i in range(m.nbody):
        assert i == 0 or m.body(i).name.startswith(obj.name + "/")
    json.dumps(obj.params)


@pytest.mark.parametrize("seed,kind", SAMPLE)
def test_metadata_matches_compiled_model(seed: int, kind: str) -> None:
    obj = generate_object(seed, kind)
    check_metadata(obj)
    assert 0.25 - 1e-9 <= obj.handle.pos[2] <= 1.0 + 1e-9
    assert obj.kind == kind
    assert obj.name.startswith("cab_")


def test_bottom_on_floor_and_front_at_plus_x() -> None:
    for seed, kind in SAMPLE[:8]:
        obj = generate_object(seed, kind)
        m, d = compile_obj(obj)
        aabb_lo = np.min([d.geom_xpos[g] - m.geom_aabb[g, 3:] for g in range(m.ngeom)], 0)
        assert abs(aabb_lo[2]) < 1e-9, "bottom must be on z = 0"
        hx = [d.geom_xpos[g][0] for g in range(m.ngeom) if "handle" in m.geom(g).name]
        assert min(hx) > 0.0 and obj.handle.pos[0] == pytest.approx(max(hx), abs=0.03)


def test_deterministic() -> None:
    for seed, kind in SAMPLE[:6]:
        assert generate_object(seed, kind).mjcf == generate_object(seed, kind).mjcf
        assert generate_object(seed, kind, 7).mjcf == generate_object(seed, kind, 7).mjcf
    assert generate_object(1, "door").mjcf != generate_object(2, "door").mjcf


@settings(max_examples=25, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    kind=st.sampled_from(["door", "drawer"]),
    family=st.integers(0, 5000),
)
def test_any_seed_builds_valid_metadata(seed: int, kind: str, family: int) -> None:
    p = sample_params(seed, kind, family)
    obj = build_object(json.loads(json.dumps(p)))  # params survive a JSON round trip
    assert obj.mjcf == build_object(p).mjcf
    t = p["parts"][p["target"]]
    assert t["look"] in (("door", "flap") if kind == "door" else ("drawer",))
    assert 0.25 - 1e-9 <= obj.handle.pos[2] <= 1.0 + 1e-9
    h = p["carcass"]["height"]
    assert 0.3 - 1e-9 <= h <= 1.2 + 1e-9
    if obj.joint.type == JointType.PRISMATIC:
        assert obj.joint.upper > 0.25
    else:
        assert obj.joint.upper >= np.radians(100)
    check_metadata(obj)


def test_handles_are_graspable() -> None:
    for seed, kind in SAMPLE:
        p = sample_params(seed, kind)
        for part in p["parts"]:
            h = part.get("handle")
            if h is None:
                continue
            if h["kind"] == "bar":
                assert 0.01 <= 2 * h["radius"] <= 0.025
                assert 0.03 <= h["standoff"] <= 0.05
            elif h["kind"] == "knob":
                assert 2 * h["head_radius"] <= 0.05 and h["neck_radius"] < h["head_radius"]
                assert h["neck_length"] >= 0.025
            else:
                assert h["thickness"] <= 0.02 and h["protrusion"] >= 0.03


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="kind"):
        generate_object(0, "window")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="seed"):
        generate_object(-1, "door")
    p = sample_params(0, "door")
    p["target"] = 99
    with pytest.raises(ValueError, match="target"):
        build_object(p)


@pytest.mark.parametrize("seed,kind", SAMPLE[:8])
def test_opening_force_is_modest(seed: int, kind: str) -> None:
    assert 0.05 < opening_force(generate_object(seed, kind)) < 6.0


@pytest.mark.slow
@pytest.mark.parametrize("name", list(SPLIT_SIZES))
def test_all_splits_metadata_and_force(name: str) -> None:
    for obj in load_split(name):
        check_metadata(obj)
        assert 0.05 < opening_force(obj) < 6.0, obj.name


def test_same_mjcf_in_a_fresh_process() -> None:
    """No dependence on hash seeds or on what was generated before."""
    import hashlib
    import subprocess
    import sys

    code = (
        "import hashlib; from hiddenkin.assets import generate_object; "
        "print(hashlib.sha256(generate_object(5, 'door', 3).mjcf.encode()).hexdigest())"
    )
    out = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        check=True,
        env={"PYTHONHASHSEED": "123", "PATH": ""},
    ).stdout.strip()
    generate_object(9, "drawer")  # unrelated generation first must not matter
    assert out == hashlib.sha256(generate_object(5, "door", 3).mjcf.encode()).hexdigest()
