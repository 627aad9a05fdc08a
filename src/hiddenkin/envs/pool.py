"""The objects an environment draws episodes from, built lazily and shared.

Procedural splits are lists of ``(seed, kind, family)`` entries; an object is built the
first time an episode draws it (building a 363-object split up front would cost seconds
per environment). ArticuRiddle objects are built together (their edits are applied to the
whole riddle list). Pools are cached per ``(splits, max_objects)`` so the ``N``
environments of a vector env share one.
"""

from __future__ import annotations

from collections.abc import Sequence
from functools import lru_cache

from hiddenkin.assets.spec import ArticulatedObject

__all__ = ["ObjectPool", "make_pool"]


class ObjectPool:
    """An indexable, lazily built list of objects.

    Args:
        loaders: one zero-argument builder per object (or the objects themselves).
        names: a label per object, for error messages and reports.
    """

    def __init__(self, loaders: Sequence, names: Sequence[str]):
        if len(loaders) == 0:
            raise ValueError("an object pool needs at least one object")
        if len(loaders) != len(names):
            raise ValueError("loaders and names must have the same length")
        self._loaders = list(loaders)
        self._names = list(names)
        self._built: dict[int, ArticulatedObject] = {}

    def __len__(self) -> int:
        return len(self._loaders)

    @property
    def names(self) -> list[str]:
        """Labels of the objects, in pool order."""
        return list(self._names)

    def __getitem__(self, i: int) -> ArticulatedObject:
        i = int(i)
        if not 0 <= i < len(self):
            raise IndexError(f"object index {i} outside the pool of {len(self)} objects")
        obj = self._built.get(i)
        if obj is None:
            ld = self._loaders[i]
            obj = ld if isinstance(ld, ArticulatedObject) else ld()
            self._built[i] = obj
        return obj

    @classmethod
    def from_objects(cls, objects: Sequence[ArticulatedObject]) -> ObjectPool:
        """A pool of already built objects."""
        return cls(list(objects), [o.name for o in objects])


def _entry_loader(entry: tuple[int, str, int]):
    from hiddenkin.assets.splits import load_entry

    return lambda: load_entry(entry)


@lru_cache(maxsize=16)
def _split_pool(splits: tuple[str, ...], max_objects: int | None) -> ObjectPool:
    from hiddenkin.assets.split_table import DERIVED_SPLITS
    from hiddenkin.assets.splits import load_split, split_entries

    loaders: list = []
    names: list[str] = []
    for s in splits:
        if s in DERIVED_SPLITS:
            objs = load_split(s, limit=max_objects)
            loaders += objs
            names += [o.name for o in objs]
        else:
            entries = split_entries(s)
            if max_objects is not None:
                entries = entries[:max_objects]
            loaders += [_entry_loader(e) for e in entries]
            names += [f"{s}/{e[0]}" for e in entries]
    return ObjectPool(loaders, names)


def make_pool(
    splits: Sequence[str],
    objects: Sequence[ArticulatedObject] | None = None,
    max_objects: int | None = None,
) -> ObjectPool:
    """The pool of a configuration: explicit objects, else the concatenated splits.

    Episodes draw uniformly over the pool, so a split named twice is drawn from twice as
    often (how a small split is weighted up in training).

    Args:
        splits: split names (``hiddenkin.assets.splits.split_names()``).
        objects: explicit objects (take precedence over ``splits``).
        max_objects: keep only the first this many objects of each split (or of the
            explicit list).
    """
    if objects is not None:
        objs = list(objects)[:max_objects] if max_objects is not None else list(objects)
        return ObjectPool.from_objects(objs)
    return _split_pool(tuple(splits), max_objects)
