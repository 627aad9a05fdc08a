"""The split table: split names, sizes, shape families and seeds (no object is built here).

It sits below both :mod:`hiddenkin.assets.splits` (which builds a split's objects) and
:mod:`hiddenkin.assets.riddle` (whose edits start from objects of the procedural splits),
so that neither has to import the other lazily. Every other module that needs the split
names (``hiddenkin.envs.config``, ``hiddenkin.priors.data``) takes them from here.
"""

from __future__ import annotations

__all__ = [
    "SPLITS",
    "SPLIT_SIZES",
    "SPLIT_FAMILIES",
    "DERIVED_SPLITS",
    "procedural_entries",
]

SPLIT_SIZES = {
    "train_door": 363,
    "val_door": 63,
    "train_drawer": 200,
    "val_drawer": 40,
    "riddle": 100,
    "train_slider": 60,
    "train_edit": 100,
}
"""Number of objects per split (the paper's PartManip sizes and ArticuRiddle, then
``train_slider``: training doors that slide sideways, an opt-in training split outside
the paper's protocol; see :func:`hiddenkin.assets.riddle.training_sliders`; and
``train_edit``: ArticuRiddle's edits made on other training objects, also opt-in, see
:func:`hiddenkin.assets.riddle.training_edits`)."""

DERIVED_SPLITS: tuple[str, ...] = ("riddle", "train_slider", "train_edit")
"""Splits whose objects are edits of procedural objects (built by ``load_split``, not
from their entries)."""

SPLITS: tuple[str, ...] = tuple(SPLIT_SIZES)
"""Every split name, in the order of ``SPLIT_SIZES``."""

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


def procedural_entries(name: str) -> list[tuple[int, str, int]]:
    """The ``(seed, kind, family)`` triples of a procedural split (not ``"riddle"``)."""
    if name not in SPLIT_FAMILIES:
        raise ValueError(
            f"{name!r} is not a procedural split; choose one of {list(SPLIT_FAMILIES)}"
        )
    kind = name.split("_")[1]
    fams = SPLIT_FAMILIES[name]
    base = _SPLIT_SEED_BASE[name]
    return [(base + i, kind, fams[i % len(fams)]) for i in range(SPLIT_SIZES[name])]
