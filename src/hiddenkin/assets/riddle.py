"""ArticuRiddle: benchmark objects whose appearance suggests the wrong articulation.

One hundred objects, each derived from an object of the procedural splits:

- 50 *handle edits* move or change the target's handle while the joint stays: a vertical
  bar on a drawer, a horizontal bar on a side door, a handle on the hinge side, a knob
  where a bar was (or a bar where a knob was), a drawer handle pushed to one corner.
- 50 *joint edits* leave the closed appearance untouched and change what the part does:
  a drawer front that hinges (its box stays in the carcass, like a sink front), a door
  that slides sideways or pulls out, a hinge on the other side, a door that hinges at the
  bottom like a flap, a flap that slides out, a flap that hinges at a side.

``kind`` keeps what the part looks like; ``joint`` says what it does. The edit is recorded
in ``params["edit"] = {"group", "kind", "original"}``. ``riddle_pairs`` gives each edited
object with the benchmark object it came from; for joint edits the two have the same
geoms at the same closed poses, sizes and colours.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import lru_cache

import numpy as np

from hiddenkin.assets.procedural import (
    _FACE_KEEP_OUT,
    _clip_handle_height,
    _front_rect,
    _handle_height_ok,
    build_object,
    sample_params,
)
from hiddenkin.assets.spec import ArticulatedObject
from hiddenkin.assets.split_table import procedural_entries

__all__ = [
    "RiddleEntry",
    "HANDLE_EDITS",
    "JOINT_EDITS",
    "riddle_entries",
    "articuriddle",
    "riddle_object",
    "riddle_pairs",
    "apply_edit",
    "SLIDER_SOURCE_SPLIT",
    "slider_entries",
    "training_sliders",
    "EDIT_SOURCE_SPLITS",
    "edit_entries",
    "training_edits",
]

_POOL_SPLITS = ("train_door", "val_door", "train_drawer", "val_drawer")
_POOL_SEED = 20_240_601

Edit = Callable[[dict], dict | None]


def _target(p: dict) -> dict:
    return p["parts"][p["target"]]


def _side_door(p: dict) -> bool:
    t = _target(p)
    return t["look"] == "door" and t["motion"].get("edge") in ("left", "right")


def _flap(p: dict) -> bool:
    t = _target(p)
    return t["look"] == "flap" and t["motion"]["type"] == "revolute"


def _front_size(p: dict) -> tuple[float, float]:
    t = _target(p)
    y0, y1, z0, z1 = _front_rect(p, t["row"], t["col"])
    return y1 - y0, z1 - z0


def _set_bar(h: dict, orient: str, length: float) -> None:
    for k in ("neck_radius", "neck_length", "head_radius", "head_half", "thickness", "protrusion"):
        h.pop(k, None)
    h["kind"] = "bar"
    h["orient"] = orient
    h["radius"] = h.get("radius", 0.008)
    h["standoff"] = h.get("standoff", 0.035)
    h["length"] = round(float(length), 4)


def _finish_handle(p: dict) -> dict | None:
    """Keep the edited handle on its front and in the reachable band."""
    t = _target(p)
    h = t["handle"]
    y0, y1, z0, z1 = _front_rect(p, t["row"], t["col"])
    yh = h["length"] / 2 if h["orient"] == "horizontal" else 0.02
    zh = h["length"] / 2 if h["orient"] == "vertical" else 0.02
    if y1 - y0 < 2 * (yh + _FACE_KEEP_OUT) or z1 - z0 < 2 * (zh + _FACE_KEEP_OUT):
        return None
    h["y"] = round(float(np.clip(h["y"], y0 + yh + _FACE_KEEP_OUT, y1 - yh - _FACE_KEEP_OUT)), 4)
    h["z"] = round(float(np.clip(h["z"], z0 + zh + _FACE_KEEP_OUT, z1 - zh - _FACE_KEEP_OUT)), 4)
    if not _handle_height_ok(p, t):
        return None
    _clip_handle_height(p, t)
    return p


# ----------------------------------------------------------------------- handle edits


def _vertical_bar_on_drawer(p: dict) -> dict | None:
    t = _target(p)
    if t["look"] != "drawer":
        return None
    _, fh = _front_size(p)
    length = min(0.16, fh - 2 * _FACE_KEEP_OUT - 0.01)
    if length < 0.06:
        return None
    _set_bar(t["handle"], "vertical", length)
    y0, y1, z0, z1 = _front_rect(p, t["row"], t["col"])
    t["handle"]["z"] = (z0 + z1) / 2
    return _finish_handle(p)


def _horizontal_bar_on_door(p: dict) -> dict | None:
    if not _side_door(p):
        return None
    t = _target(p)
    fw, _ = _front_size(p)
    length = min(0.25, 0.5 * fw)
    if length < 0.08:
        return None
    _set_bar(t["handle"], "horizontal", length)
    y0, y1, _, _ = _front_rect(p, t["row"], t["col"])
    free_right = t["motion"]["edge"] == "left"
    inset = _FACE_KEEP_OUT + length / 2 + 0.01
    t["handle"]["y"] = y1 - inset if free_right else y0 + inset
    return _finish_handle(p)


def _handle_on_hinge_side(p: dict) -> dict | None:
    t = _target(p)
    if t["look"] not in ("door", "flap"):
        return None
    y0, y1, z0, z1 = _front_rect(p, t["row"], t["col"])
    h = t["handle"]
    edge = t["motion"]["edge"]
    if edge in ("left", "right"):
        h["y"] = y0 + y1 - h["y"]  # mirror across the front's vertical centre line
    else:
        h["z"] = z0 + z1 - h["z"]
        lo, hi = 0.25, 1.0
        if not lo <= h["z"] <= hi:
            return None
    out = _finish_handle(p)
    if out is None:
        return None
    # _finish_handle may pull the handle back to the middle; insist on the hinge half.
    hh = _target(out)["handle"]
    mid_y, mid_z = (y0 + y1) / 2, (z0 + z1) / 2
    on_hinge = {
        "left": hh["y"] < mid_y,
        "right": hh["y"] > mid_y,
        "bottom": hh["z"] < mid_z,
        "top": hh["z"] > mid_z,
    }[edge]
    return out if on_hinge else None


def _swap_knob_bar(p: dict) -> dict | None:
    t = _target(p)
    h = t["handle"]
    if h["kind"] != "knob":
        for k in ("radius", "standoff", "thickness", "protrusion"):
            h.pop(k, None)
        h.update(
            {
                "kind": "knob",
                "neck_radius": 0.006,
                "neck_length": 0.03,
                "head_radius": 0.018,
                "head_half": 0.009,
                "length": 0.036,
            }
        )
    else:
        fw, fh = _front_size(p)
        orient = "vertical" if t["look"] == "drawer" else "horizontal"
        span = fh if orient == "vertical" else fw
        length = min(0.2, span - 2 * _FACE_KEEP_OUT - 0.02)
        if length < 0.06:
            return None
        _set_bar(h, orient, length)
    return _finish_handle(p)


def _drawer_handle_in_corner(p: dict) -> dict | None:
    t = _target(p)
    if t["look"] != "drawer":
        return None
    y0, y1, _, _ = _front_rect(p, t["row"], t["col"])
    h = t["handle"]
    if h["kind"] == "bar" and h["orient"] == "horizontal":
        h["orient"] = "vertical"
        _, fh = _front_size(p)
        h["length"] = round(min(h["length"], fh - 2 * _FACE_KEEP_OUT - 0.01), 4)
        if h["length"] < 0.05:
            return None
    h["y"] = y1 - 0.06 if (p["seed"] % 2) else y0 + 0.06
    return _finish_handle(p)


HANDLE_EDITS: dict[str, Edit] = {
    "vertical_bar_on_drawer": _vertical_bar_on_drawer,
    "horizontal_bar_on_door": _horizontal_bar_on_door,
    "handle_on_hinge_side": _handle_on_hinge_side,
    "swap_knob_bar": _swap_knob_bar,
    "drawer_handle_in_corner": _drawer_handle_in_corner,
}
"""Handle edits: appearance changes, the joint stays."""


# ------------------------------------------------------------------------ joint edits


def _revolute(edge: str, upper_deg: float) -> dict:
    upper = math.ceil(math.radians(upper_deg) * 1e4) / 1e4  # never rounds below the spec
    return {"type": "revolute", "edge": edge, "upper": upper, "damping": 0.5, "frictionloss": 0.15}


def _prismatic(direction: tuple[float, float, float], upper: float) -> dict:
    return {
        "type": "prismatic",
        "dir": list(direction),
        "upper": round(float(upper), 4),
        "damping": 2.0,
        "frictionloss": 1.0,
    }


def _drawer_hinges(p: dict) -> dict | None:
    t = _target(p)
    if t["look"] != "drawer":
        return None
    y0, y1, z0, z1 = _front_rect(p, t["row"], t["col"])
    h = t["handle"]
    if h["orient"] == "vertical" or y1 - y0 < z1 - z0:
        edge = "left" if h["y"] > (y0 + y1) / 2 else "right"
    elif z0 >= 0.2 * (z1 - z0) + 0.05:
        edge = "bottom"  # a tip-out front
    else:
        edge = "left" if p["seed"] % 2 else "right"
    t["motion"] = _revolute(edge, 105.0)
    t["box_fixed"] = True
    return p


def _door_slides(p: dict) -> dict | None:
    if not _side_door(p):
        return None
    t = _target(p)
    fw, _ = _front_size(p)
    if 0.85 * fw >= 0.27:
        # slide towards the hinge side, away from the handle
        d = (0.0, -1.0, 0.0) if t["motion"]["edge"] == "left" else (0.0, 1.0, 0.0)
        t["motion"] = _prismatic(d, min(0.6, 0.85 * fw))
    else:
        t["motion"] = _prismatic((1.0, 0.0, 0.0), 0.35)
    return p


def _hinge_other_side(p: dict) -> dict | None:
    t = _target(p)
    if t["motion"]["type"] != "revolute":
        return None
    swap = {"left": "right", "right": "left", "bottom": "top", "top": "bottom"}
    edge = swap[t["motion"]["edge"]]
    if edge == "bottom":
        _, _, z0, z1 = _front_rect(p, t["row"], t["col"])
        if z0 < 0.2 * (z1 - z0) + 0.05:
            return None
    t["motion"] = dict(t["motion"], edge=edge)
    return p


def _door_becomes_flap(p: dict) -> dict | None:
    if not _side_door(p):
        return None
    t = _target(p)
    _, _, z0, z1 = _front_rect(p, t["row"], t["col"])
    edge = "bottom" if z0 >= 0.2 * (z1 - z0) + 0.05 else "top"
    t["motion"] = _revolute(edge, 100.0)
    return p


def _flap_slides(p: dict) -> dict | None:
    if not _flap(p):
        return None
    _target(p)["motion"] = _prismatic((1.0, 0.0, 0.0), 0.35)
    return p


def _flap_becomes_side_door(p: dict) -> dict | None:
    if not _flap(p):
        return None
    t = _target(p)
    t["motion"] = _revolute("left" if p["seed"] % 2 else "right", 105.0)
    return p


JOINT_EDITS: dict[str, Edit] = {
    "drawer_hinges": _drawer_hinges,
    "door_slides": _door_slides,
    "hinge_other_side": _hinge_other_side,
    "door_becomes_flap": _door_becomes_flap,
    "flap_slides": _flap_slides,
    "flap_becomes_side_door": _flap_becomes_side_door,
}
"""Joint edits: the closed appearance stays, the motion changes."""

# How many riddles of each edit (sums to 50 per group). Flap edits are fewer because few
# benchmark targets are flaps; their shortfall is filled by the edit listed after them.
_QUOTA = {
    "vertical_bar_on_drawer": 10,
    "horizontal_bar_on_door": 10,
    "handle_on_hinge_side": 10,
    "swap_knob_bar": 10,
    "drawer_handle_in_corner": 10,
    "drawer_hinges": 14,
    "door_slides": 10,
    "hinge_other_side": 10,
    "door_becomes_flap": 8,
    "flap_slides": 4,
    "flap_becomes_side_door": 4,
}


@dataclass(frozen=True)
class RiddleEntry:
    """One ArticuRiddle object, before building.

    Attributes:
        index: position in the riddle split (0..99).
        group: ``"handle"`` or ``"joint"``.
        edit: edit name (a key of ``HANDLE_EDITS`` or ``JOINT_EDITS``).
        original: ``(seed, kind, family)`` of the benchmark object it derives from.
    """

    index: int
    group: str
    edit: str
    original: tuple[int, str, int]

    @property
    def name(self) -> str:
        """The built object's name. Neutral: the edit is in its params, not in anything a
        scene exposes."""
        return f"riddle_{self.index:03d}"


def apply_edit(params: dict, edit: str, name: str) -> dict | None:
    """Edited copy of an object description, or None when the edit does not apply.

    Args:
        params: description from ``sample_params``.
        edit: a key of ``HANDLE_EDITS`` or ``JOINT_EDITS``.
        name: name of the edited object.
    """
    fn = HANDLE_EDITS.get(edit) or JOINT_EDITS.get(edit)
    if fn is None:
        raise ValueError(f"unknown edit {edit!r}")
    out = fn(copy.deepcopy(params))
    if out is None:
        return None
    group = "handle" if edit in HANDLE_EDITS else "joint"
    out["edit"] = {"group": group, "kind": edit, "original": params["name"]}
    out["name"] = name
    return out


def _assign_edits(
    pool: list[tuple[int, str, int]], quota: dict[str, int]
) -> list[tuple[str, str, tuple[int, str, int]]]:
    """``(group, edit, original)`` per edited object: for each edit in turn, the first
    unused objects of ``pool`` the edit applies to, ``quota[edit]`` of them (a shortfall
    is carried to the next edit of the group)."""
    used: set[tuple[int, str, int]] = set()
    cache: dict[tuple[int, str, int], dict] = {}
    out: list[tuple[str, str, tuple[int, str, int]]] = []
    for group, edits in (("handle", HANDLE_EDITS), ("joint", JOINT_EDITS)):
        names = list(edits)
        carry = 0
        for ei, edit in enumerate(names):
            want = quota[edit] + carry
            got = 0
            for e in pool:
                if got == want:
                    break
                if e in used:
                    continue
                if e not in cache:
                    cache[e] = sample_params(*e)
                if apply_edit(cache[e], edit, "probe") is None:
                    continue
                used.add(e)
                out.append((group, edit, e))
                got += 1
            carry = want - got
            if carry and ei == len(names) - 1:
                raise RuntimeError(f"not enough source objects for the edit {edit!r}")
    return out


_ENTRIES: list[RiddleEntry] | None = None


def riddle_entries() -> list[RiddleEntry]:
    """The 100 riddle entries (deterministic; cached)."""
    global _ENTRIES
    if _ENTRIES is not None:
        return list(_ENTRIES)
    pool = [e for s in _POOL_SPLITS for e in procedural_entries(s)]
    order = np.random.default_rng(_POOL_SEED).permutation(len(pool))
    pool = [pool[i] for i in order]
    _ENTRIES = [
        RiddleEntry(i, group, edit, e)
        for i, (group, edit, e) in enumerate(_assign_edits(pool, _QUOTA))
    ]
    return list(_ENTRIES)


def _build(entry: RiddleEntry) -> tuple[ArticulatedObject, ArticulatedObject]:
    orig = sample_params(*entry.original)
    edited = apply_edit(orig, entry.edit, entry.name)
    assert edited is not None
    return build_object(orig), build_object(edited)


def riddle_object(index: int) -> ArticulatedObject:
    """Build one ArticuRiddle object (``articuriddle()[index]`` without the others)."""
    entries = riddle_entries()
    if not 0 <= index < len(entries):
        raise ValueError(f"riddle index must be in 0..{len(entries) - 1}, got {index}")
    return _build(entries[index])[1]


def articuriddle(limit: int | None = None) -> list[ArticulatedObject]:
    """The ArticuRiddle objects (50 handle edits, then 50 joint edits).

    Args:
        limit: build only the first ``limit`` objects.
    """
    entries = riddle_entries()[:limit] if limit is not None else riddle_entries()
    return [_build(e)[1] for e in entries]


def riddle_pairs(limit: int | None = None) -> list[tuple[ArticulatedObject, ArticulatedObject]]:
    """``(original, edited)`` for every riddle object, in riddle order.

    Args:
        limit: build only the first ``limit`` pairs.
    """
    entries = riddle_entries()[:limit] if limit is not None else riddle_entries()
    return [_build(e) for e in entries]


SLIDER_SOURCE_SPLIT = "train_door"
"""The split whose doors ``training_sliders`` turns into sideways sliders."""


def slider_entries(n: int) -> list[tuple[int, str, int]]:
    """The first ``n`` doors of ``SLIDER_SOURCE_SPLIT`` that are no ArticuRiddle object's
    original and that the ``door_slides`` edit makes slide sideways (not pull out).

    Raises:
        ValueError: fewer than ``n`` doors qualify.
    """
    return list(_slider_entries(n))


@lru_cache(maxsize=4)
def _slider_entries(n: int) -> tuple[tuple[int, str, int], ...]:
    used = {e.original for e in riddle_entries()}
    out: list[tuple[int, str, int]] = []
    for e in procedural_entries(SLIDER_SOURCE_SPLIT):
        if len(out) == n:
            break
        if e in used:
            continue
        p = apply_edit(sample_params(*e), "door_slides", "probe")
        if p is not None and abs(_target(p)["motion"]["dir"][1]) > 0.5:
            out.append(e)
    if len(out) < n:
        raise ValueError(f"only {len(out)} training doors can slide sideways, {n} asked")
    return tuple(out)


def training_sliders(n: int, limit: int | None = None) -> list[ArticulatedObject]:
    """Training doors that slide sideways in their own plane: ``slider_entries(n)`` with
    the ``door_slides`` edit, named ``train_slider_<seed>``.

    Not in the paper's protocol: these are ArticuRiddle's ``door_slides`` joint edit made
    on training shapes, so a policy trained on them has seen the kind of surprise that
    riddle family tests (never the riddle objects or their originals themselves).

    Args:
        n: size of the split.
        limit: build only the first ``limit`` objects.
    """
    entries = slider_entries(n)[:limit]
    out = []
    for e in entries:
        p = apply_edit(sample_params(*e), "door_slides", f"train_slider_{e[0]}")
        assert p is not None
        out.append(build_object(p))
    return out


EDIT_SOURCE_SPLITS = ("train_door", "train_drawer")
"""The splits whose objects ``training_edits`` edits."""
_EDIT_SEED = 20_261_224


def edit_entries() -> list[RiddleEntry]:
    """The ``train_edit`` split before building: ArticuRiddle's eleven edits, in its
    quotas (50 handle, 50 joint edits), made on training objects that are no ArticuRiddle
    object's original (deterministic; cached). ``index`` counts within this split."""
    return list(_edit_entries())


@lru_cache(maxsize=1)
def _edit_entries() -> tuple[RiddleEntry, ...]:
    used = {e.original for e in riddle_entries()}
    pool = [e for s in EDIT_SOURCE_SPLITS for e in procedural_entries(s) if e not in used]
    order = np.random.default_rng(_EDIT_SEED).permutation(len(pool))
    pool = [pool[i] for i in order]
    return tuple(
        RiddleEntry(i, group, edit, e)
        for i, (group, edit, e) in enumerate(_assign_edits(pool, _QUOTA))
    )


def training_edits(limit: int | None = None) -> list[ArticulatedObject]:
    """The ``train_edit`` split: ``edit_entries()`` built, named ``train_edit_<index>``.

    Not in the paper's protocol: a policy trained on them has seen every kind of surprise
    ArticuRiddle tests, on training shapes only (never a riddle object, its original, or
    a validation object).

    Args:
        limit: build only the first ``limit`` objects.
    """
    entries = edit_entries()[:limit] if limit is not None else edit_entries()
    out = []
    for en in entries:
        p = apply_edit(sample_params(*en.original), en.edit, f"train_edit_{en.index:03d}")
        assert p is not None
        out.append(build_object(p))
    return out
