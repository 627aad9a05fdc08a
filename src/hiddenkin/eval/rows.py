"""The rows of the manipulation table by name: every use of a row's name goes through here.

- ``expert``: the privileged scripted expert (reads the true joint: an upper bound);
- ``flow-following``: the belief-driven flow-following controller (no learning);
- ``wang``, ``hsaur``, ``akm``: the baselines, each with its own controller;
- ``partmanip``, ``nap-wo-post``, ``obs-flow``, ``latent``, ``ours``: the point-cloud
  student of each variant, from checkpoints (``ours`` defaults to the shipped one);
- ``METHOD@NAME``: another training of a learned row (``ours@ppo-dq``: the ``ours``
  student fine-tuned with the ``dq`` reward), always from ``--checkpoint METHOD@NAME=...``.

A row's episode records carry its name as ``method`` (``flow-following``,
``ours@ppo-dq``) and are kept in ``OUT/episodes/ROW/``; the non-learned rows run an
estimation-harness method (:func:`harness_method`: the flow-following row is the
harness's ``ours``), the learned ones a student of their :func:`base_method`.
"""

from __future__ import annotations

import re

__all__ = [
    "LABELS",
    "LEARNED",
    "ROWS",
    "SCRIPTED",
    "base_method",
    "check_row",
    "harness_method",
    "is_learned",
    "label",
]

SCRIPTED = {
    "expert": "expert",
    "flow-following": "ours",
    "wang": "wang",
    "hsaur": "hsaur",
    "akm": "akm",
}
"""Non-learned rows and their estimation-harness method names."""
LEARNED = ("partmanip", "nap-wo-post", "obs-flow", "latent", "ours")
"""Learned rows: the student's ``method`` (``hiddenkin.learning.config``)."""
ROWS = (*SCRIPTED, *LEARNED)
LABELS = {
    "expert": "Privileged expert (upper bound)",
    "flow-following": "Belief-driven flow following",
    "wang": "Wang et al.",
    "hsaur": "H-SAUR",
    "akm": "AKM*",
    "partmanip": "PartManip",
    "nap-wo-post": "NAP w/o post.",
    "obs-flow": "Obs-flow",
    "latent": "Latent",
    "ours": "Ours",
}


def check_row(row: str) -> None:
    """Raise ``ValueError`` unless ``row`` is a row of the table or a learned row's
    variant (``METHOD@NAME``, ``NAME`` of letters, digits, ``-``, ``_``, ``.``)."""
    base, at, variant = row.partition("@")
    if base not in ROWS:
        raise ValueError(f"unknown method {row!r}; choose from {', '.join(ROWS)}")
    if at and (base not in LEARNED or not re.fullmatch(r"[A-Za-z0-9._-]+", variant)):
        raise ValueError(
            f"bad row {row!r}: a variant is LEARNED@NAME (NAME of letters, digits, '-', '_', "
            f"'.'), LEARNED one of {', '.join(LEARNED)}"
        )


def base_method(row: str) -> str:
    """The method of a row: ``ours@ppo-dq`` is an ``ours`` student (``ours`` itself)."""
    return row.split("@", 1)[0]


def is_learned(row: str) -> bool:
    """Whether the row is a student (a learned row or one of its variants)."""
    return base_method(row) in LEARNED


def harness_method(row: str) -> str:
    """The estimation-harness method a non-learned row runs (``flow-following``: ``ours``)."""
    if row not in SCRIPTED:
        raise ValueError(f"{row!r} is not a non-learned row ({', '.join(SCRIPTED)})")
    return SCRIPTED[row]


def label(row: str) -> str:
    """A row's name in the tables: ``Ours``, ``Ours [ppo-dq]``."""
    base, _, variant = row.partition("@")
    name = LABELS.get(base, base)
    return f"{name} [{variant}]" if variant else name
