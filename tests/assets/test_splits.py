"""Splits: sizes, disjoint families, determinism, reachability and drawer travel."""

from __future__ import annotations

import math

import pytest

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets.split_table import DERIVED_SPLITS
from hiddenkin.assets.splits import SPLIT_SIZES, load_split, split_entries


def test_sizes_and_disjoint_families() -> None:
    fams = {}
    for name, n in SPLIT_SIZES.items():
        e = split_entries(name)
        assert len(e) == n
        assert len(set(e)) == n, f"{name} has duplicate entries"
        fams[name] = {f for _, _, f in e}
    assert {k for _, k, _ in split_entries("train_door")} == {"door"}
    assert {k for _, k, _ in split_entries("val_drawer")} == {"drawer"}
    train = fams["train_door"] | fams["train_drawer"]
    assert not train & fams["val_door"]
    assert not train & fams["val_drawer"]
    assert not fams["val_door"] & fams["val_drawer"]


def test_split_entries_deterministic() -> None:
    for name in SPLIT_SIZES:
        assert split_entries(name) == split_entries(name)


def test_unknown_split_is_an_error() -> None:
    with pytest.raises(ValueError, match="unknown split"):
        split_entries("test_door")


@pytest.mark.parametrize("name", ["train_door", "val_drawer"])
def test_load_split_prefix(name: str) -> None:
    objs = load_split(name, limit=5)
    assert [o.params["seed"] for o in objs] == [s for s, _, _ in split_entries(name)[:5]]
    again = load_split(name, limit=5)
    assert [o.mjcf for o in objs] == [o.mjcf for o in again]


def _check_object_ranges(o) -> None:
    assert 0.25 - 1e-9 <= o.handle.pos[2] <= 1.0 + 1e-9, o.name
    h = o.params["carcass"]["height"]
    assert 0.3 - 1e-9 <= h <= 1.2 + 1e-9
    if o.joint.type == JointType.PRISMATIC:
        assert o.joint.upper > 0.25, o.name
    else:
        assert o.joint.upper >= math.radians(100) - 1e-6, o.name
    assert o.joint.lower == 0.0


def test_all_split_metadata_ranges() -> None:
    names = set()
    for name in SPLIT_SIZES:
        objs = load_split(name)
        assert len(objs) == SPLIT_SIZES[name]
        for o in objs:
            _check_object_ranges(o)
            names.add(o.name)
            if name not in DERIVED_SPLITS:
                assert o.kind == name.split("_")[1]
    assert len(names) == sum(SPLIT_SIZES.values()), "object names must be unique"


def test_every_derived_split_has_its_builder() -> None:
    from hiddenkin.assets import splits

    assert set(splits._DERIVED) == set(DERIVED_SPLITS)


def test_train_slider_doors_slide_sideways_and_are_no_riddle() -> None:
    from hiddenkin.assets.riddle import riddle_entries

    entries = split_entries("train_slider")
    originals = {e.original for e in riddle_entries()}
    train = set(split_entries("train_door"))
    assert entries and all(e in train and e not in originals for e in entries)
    objs = load_split("train_slider")
    for e, o in zip(entries, objs, strict=True):
        assert o.kind == "door" and o.params["seed"] == e[0]
        assert o.joint.type == JointType.PRISMATIC, o.name
        # in the front's plane (the front faces +x), not pulled out like a drawer
        assert abs(abs(o.joint.axis[1]) - 1.0) < 1e-9 and o.joint.axis[0] == 0.0, o.name
        assert o.params["edit"]["kind"] == "door_slides"
    assert load_split("train_slider", limit=2)[1].mjcf == objs[1].mjcf


def test_train_edit_makes_every_riddle_edit_on_training_objects_only() -> None:
    from collections import Counter

    from hiddenkin.assets.riddle import _QUOTA, edit_entries, riddle_entries

    entries = edit_entries()
    originals = {e.original for e in riddle_entries()}
    train = set(split_entries("train_door")) | set(split_entries("train_drawer"))
    assert len(entries) == len(set(e.original for e in entries)) == 100
    assert all(e.original in train and e.original not in originals for e in entries)
    assert Counter(e.edit for e in entries) == Counter(_QUOTA)
    assert split_entries("train_edit") == [e.original for e in entries]
    objs = load_split("train_edit", limit=60)
    for en, o in zip(entries, objs, strict=False):
        assert o.name == f"train_edit_{en.index:03d}"
        assert o.params["edit"]["kind"] == en.edit
    # joint edits keep the look and change the joint
    joint = [(en, o) for en, o in zip(entries, objs, strict=False) if en.group == "joint"]
    assert joint and any(
        o.kind == "drawer" and o.joint.type == JointType.REVOLUTE for _, o in joint
    )
