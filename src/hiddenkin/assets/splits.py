"""Benchmark splits, sized like the paper's PartManip splits, plus ArticuRiddle.

Shape families are partitioned once: validation objects come from families that no
training split ever uses (neither the door nor the drawer training split). Entries are
``(seed, kind, family)`` triples; building an object from an entry is deterministic.
"""

from __future__ import annotations

from hiddenkin.assets.procedural import generate_object
from hiddenkin.assets.spec import ArticulatedObject

__all__ = [
    "SPLIT_SIZES",
    "SPLIT_FAMILIES",
    "split_names",
    "split_entries",
    "load_split",
    "load_entry",
]

SPLIT_SIZES = {
    "train_door": 363,
    "val_door": 63,
    "train_drawer": 200,
    "val_drawer": 40,
    "riddle": 100,
}
"""Number of objects per split (the paper's PartManip sizes and ArticuRiddle)."""

SPLIT_FAMILIES: dict[str, tuple[int, ...]] = {
    "train_door": tuple(range(0, 40)),
    "val_door": tuple(range(40, 50)),
    "train_drawer": tuple(range(50, 70)),
    "val_drawer": tuple(range(70, 80)),
}
"""Shape families of each procedural split (pairwise disjoint)."""

_SPLIT_SEED_BASE = {
    "train_door": 0,
    "val_door": 100_000,
    "train_drawer": 200_000,
    "val_drawer": 300_000,
}


def split_names() -> list[str]:
    """Names accepted by ``split_entries`` and ``load_split``."""
    return list(SPLIT_SIZES)


def _check(name: str) -> None:
    if name not in SPLIT_SIZES:
        raise ValueError(f"unknown split {name!r}; choose one of {split_names()}")


def split_entries(name: str) -> list[tuple[int, str, int]]:
    """The ``(seed, kind, family)`` of every object of a split, without building any.

    For ``"riddle"`` the triples are those of the benchmark objects each riddle derives
    from: ``load_entry`` on them builds the *unedited* original. Build riddles with
    ``load_split("riddle")`` or ``hiddenkin.assets.riddle.riddle_object(i)`` (the edits are
    listed by ``riddle_entries``).

    Args:
        name: split name.

    Returns:
        One triple per object, in split order.
    """
    _check(name)
    if name == "riddle":
        from hiddenkin.assets.riddle import riddle_entries

        return [e.original for e in riddle_entries()]
    kind = name.split("_")[1]
    fams = SPLIT_FAMILIES[name]
    base = _SPLIT_SEED_BASE[name]
    return [(base + i, kind, fams[i % len(fams)]) for i in range(SPLIT_SIZES[name])]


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
    if name == "riddle":
        from hiddenkin.assets.riddle import articuriddle

        return articuriddle(limit)
    entries = split_entries(name)
    if limit is not None:
        entries = entries[:limit]
    return [load_entry(e) for e in entries]
