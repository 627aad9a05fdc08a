"""Benchmark splits, sized like the paper's PartManip splits, plus ArticuRiddle.

Shape families are partitioned once: validation objects come from families that no
training split ever uses (neither the door nor the drawer training split). Entries are
``(seed, kind, family)`` triples; building an object from an entry is deterministic.
"""

from __future__ import annotations

from hiddenkin.assets.procedural import generate_object
from hiddenkin.assets.riddle import (
    articuriddle,
    edit_entries,
    riddle_entries,
    slider_entries,
    training_edits,
    training_sliders,
)
from hiddenkin.assets.spec import ArticulatedObject
from hiddenkin.assets.split_table import (
    SPLIT_FAMILIES,
    SPLIT_SIZES,
    SPLITS,
    procedural_entries,
)

__all__ = [
    "SPLITS",
    "SPLIT_SIZES",
    "SPLIT_FAMILIES",
    "split_names",
    "split_entries",
    "load_split",
    "load_entry",
]


_DERIVED = {
    "riddle": (lambda: [e.original for e in riddle_entries()], articuriddle),
    "train_slider": (
        lambda: slider_entries(SPLIT_SIZES["train_slider"]),
        lambda limit: training_sliders(SPLIT_SIZES["train_slider"], limit),
    ),
    "train_edit": (lambda: [e.original for e in edit_entries()], training_edits),
}
"""Per derived split (``DERIVED_SPLITS``, tested to match): the originals' entries, and
the builder (``limit``: the first ``limit`` objects)."""


def split_names() -> list[str]:
    """Names accepted by ``split_entries`` and ``load_split``."""
    return list(SPLITS)


def _check(name: str) -> None:
    if name not in SPLIT_SIZES:
        raise ValueError(f"unknown split {name!r}; choose one of {split_names()}")


def split_entries(name: str) -> list[tuple[int, str, int]]:
    """The ``(seed, kind, family)`` of every object of a split, without building any.

    For ``"riddle"``, ``"train_slider"`` and ``"train_edit"`` the triples are those of the
    benchmark objects each object derives from: ``load_entry`` on them builds the
    *unedited* original. Build
    them with ``load_split`` (or ``hiddenkin.assets.riddle.riddle_object(i)``; the riddle
    edits are listed by ``riddle_entries``).

    Args:
        name: split name.

    Returns:
        One triple per object, in split order.
    """
    _check(name)
    if name in _DERIVED:
        return _DERIVED[name][0]()
    return procedural_entries(name)


def load_entry(entry: tuple[int, str, int]) -> ArticulatedObject:
    """Build the object of one ``(seed, kind, family)`` entry."""
    seed, kind, family = entry
    return generate_object(seed, kind, family)  # type: ignore[arg-type]


def load_split(name: str, limit: int | None = None) -> list[ArticulatedObject]:
    """Build the objects of a split (metadata and MJCF text; nothing is compiled).

    Args:
        name: split name.
        limit: build only the first ``limit`` objects.

    Returns:
        The objects in split order.
    """
    _check(name)
    if limit is not None and limit < 0:
        raise ValueError(f"limit must be >= 0, got {limit}")
    if name in _DERIVED:
        return _DERIVED[name][1](limit)
    entries = split_entries(name)
    if limit is not None:
        entries = entries[:limit]
    return [load_entry(e) for e in entries]
