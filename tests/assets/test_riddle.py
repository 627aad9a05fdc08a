"""ArticuRiddle: 50 handle edits, 50 joint edits; joint-edit pairs look identical."""

from __future__ import annotations

import collections

import mujoco
import numpy as np
import pytest

from assets.helpers import compile_obj, geom_table
from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.riddle import (
    HANDLE_EDITS,
    JOINT_EDITS,
    articuriddle,
    riddle_entries,
    riddle_pairs,
)
from hiddenkin.assets.splits import split_entries

PAIRS = riddle_pairs()


def test_counts_and_groups() -> None:
    e = riddle_entries()
    assert len(e) == 100
    groups = collections.Counter(x.group for x in e)
    assert groups == {"handle": 50, "joint": 50}
    assert {x.edit for x in e if x.group == "handle"} <= set(HANDLE_EDITS)
    assert {x.edit for x in e if x.group == "joint"} == set(JOINT_EDITS)
    # originals are benchmark objects, each used once
    bench = {
        t
        for s in ("train_door", "val_door", "train_drawer", "val_drawer")
        for t in split_entries(s)
    }
    assert all(x.original in bench for x in e)
    assert len({x.original for x in e}) == 100
    objs = articuriddle()
    assert [o.name for o in objs] == [b.name for _, b in PAIRS]
    assert len({o.name for o in objs}) == 100


def test_kind_is_appearance_and_edit_recorded() -> None:
    for a, b in PAIRS:
        assert b.kind == a.kind
        assert b.family == a.family
        assert b.params["edit"]["original"] == a.name
        assert b.params["edit"]["group"] in ("handle", "joint")


def _moved_points(obj, m, d, names, dq):
    j = m.joint(obj.target_joint)
    d.qpos[:] = 0
    d.qpos[m.jnt_qposadr[j.id]] = dq
    mujoco.mj_forward(m, d)
    pts = []
    for n in names:
        g = m.geom(obj.name + "/" + n)
        # the 8 corners of each geom's box
        half = m.geom_aabb[g.id, 3:]
        s = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
        pts.append(d.geom_xpos[g.id] + (s * half) @ d.geom_xmat[g.id].reshape(3, 3).T)
    return np.concatenate(pts)


def _displacement(obj) -> float:
    return 0.5 if obj.joint.type == JointType.REVOLUTE else 0.15


JOINT_PAIRS = [(a, b) for a, b in PAIRS if b.params["edit"]["group"] == "joint"]


@pytest.mark.parametrize("pair", JOINT_PAIRS, ids=lambda p: p[1].params["edit"]["kind"])
def test_joint_edit_looks_identical_and_moves_differently(pair) -> None:
    a, b = pair
    ma, da = compile_obj(a)
    mb, db = compile_obj(b)
    ta, tb = geom_table(ma, da, a.name + "/"), geom_table(mb, db, b.name + "/")
    assert ta.keys() == tb.keys()
    for k in ta:
        for x, y in zip(ta[k], tb[k], strict=True):
            np.testing.assert_allclose(x, y, atol=1e-9, err_msg=k)
    # the joint differs ...
    same_type = a.joint.type == b.joint.type
    assert not (
        same_type
        and np.allclose(a.joint.axis, b.joint.axis)
        and np.allclose(a.joint.pivot, b.joint.pivot)
    )
    # ... and so does the motion of the visible target part
    names = [
        ma.geom(i).name[len(a.name) + 1 :]
        for i in range(ma.ngeom)
        if ma.geom_bodyid[i] == ma.body(a.target_body).id and "box_" not in ma.geom(i).name
    ]
    pa = _moved_points(a, ma, da, names, _displacement(a))
    pb = _moved_points(b, mb, db, names, _displacement(b))
    assert np.linalg.norm(pa - pb, axis=1).max() > 0.05


HANDLE_PAIRS = [(a, b) for a, b in PAIRS if b.params["edit"]["group"] == "handle"]


@pytest.mark.parametrize("pair", HANDLE_PAIRS, ids=lambda p: p[1].params["edit"]["kind"])
def test_handle_edit_keeps_joint_changes_handle(pair) -> None:
    a, b = pair
    assert a.joint.type == b.joint.type
    np.testing.assert_allclose(a.joint.axis, b.joint.axis)
    np.testing.assert_allclose(a.joint.pivot, b.joint.pivot, atol=0.03)
    changed = (
        a.handle.kind != b.handle.kind
        or not np.allclose(a.handle.pos, b.handle.pos, atol=1e-3)
        or not np.allclose(a.handle.quat, b.handle.quat)
    )
    assert changed
    mb, db = compile_obj(b)
    np.testing.assert_allclose(db.geom(b.handle_geom).xpos, b.handle.pos, atol=1e-9)
    assert 0.25 - 1e-9 <= b.handle.pos[2] <= 1.0 + 1e-9


def test_riddle_object_matches_split() -> None:
    from hiddenkin.assets import riddle_object

    objs = articuriddle()
    for i in (0, 49, 50, 99):
        assert riddle_object(i).mjcf == objs[i].mjcf
    with pytest.raises(ValueError, match="riddle index"):
        riddle_object(100)
