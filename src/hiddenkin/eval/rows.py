"""The rows of the manipulation table by name: every use of a row's name goes through here.

- ``expert``: the privileged scripted expert (reads the true joint: an upper bound);
- ``flow-following``: the belief-driven flow-following controller (no learning);
- ``wang``, ``hsaur``, ``akm``: the baselines, each with its own controller;
- ``partmanip``, ``nap-wo-post``, ``obs-flow``, ``latent``, ``ours``: the point-cloud
  student of each variant, from checkpoints (``ours`` defaults to the shipped one);
- a training recipe's name (``ours-ppo-dh``, ``ours-pull``: ``hiddenkin recipes``): that
  recipe's student, from its committed checkpoints (``results/manifest.json``, one per
  seed) unless ``--checkpoint`` names others; the five learned rows are recipes too;
- ``ROW@true-joint``, ``ROW@zero-flow``, ``ROW@still-pulls`` and ``ROW@hold``, a learned
  row or recipe evaluated another way (:data:`DIAGNOSTICS`): its checkpoints with every
  particle the true joint, with the policy's belief inputs zeroed, with a belief that
  also reads the hand's failed pulls (``BeliefSettings.still_pulls``), or with the
  fingers kept closed while they hold the handle (``DeltaActionConfig.hold_grip``);
- ``METHOD@NAME``: another training of a learned row (``ours@ppo-dq``: the ``ours``
  student fine-tuned with the ``dq`` reward), from ``--checkpoint METHOD@NAME=...``;
- ``ROW@rgbd`` (:data:`SENSORS`), a learned row, a recipe or ``flow-following`` on
  RGB-D in the loop (:mod:`hiddenkin.eval.rgbd`): the cloud and the tracks from a
  camera's rendered depth (``hiddenkin eval manipulation --sensor rgbd``).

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
    "DIAGNOSTICS",
    "SENSORS",
    "base_method",
    "check_row",
    "diagnostic",
    "recipe_of",
    "sensor",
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


DIAGNOSTICS = {
    "true-joint": "every particle the true joint from the first frame (the oracle prior)",
    "zero-flow": "the policy's belief inputs zeroed (flow channels, motion at the hand)",
    "still-pulls": "the belief also reads the hand's pulls that moved nothing",
    "hold": "the fingers kept closed while they hold the handle (the hold rule)",
}
"""The diagnostics a learned row can be evaluated under, ``ROW@NAME``."""


SENSORS = {
    "rgbd": "the cloud and the tracks from a camera's rendered RGB-D frames (the part "
    "segmented from the handle pixel, ICP), through the real-robot loop",
}
"""The sensors a row can be evaluated on besides the simulator's, ``ROW@NAME``."""

SENSOR_ROWS = ("flow-following",)
"""The non-learned rows with a ``@rgbd`` variant."""


def _recipes() -> tuple[str, ...]:
    from hiddenkin.learning.recipes import recipe_names

    return recipe_names()


def recipe_of(row: str) -> str | None:
    """The training recipe a row's checkpoints come from when none is given: its name
    before any ``@`` if that is a recipe (``ours@zero-flow``: ``ours``), else ``None``."""
    base = row.partition("@")[0]
    return base if base in _recipes() else None


def diagnostic(row: str) -> str | None:
    """The diagnostic a row runs under (:data:`DIAGNOSTICS`), or ``None``."""
    variant = row.partition("@")[2]
    return variant if variant in DIAGNOSTICS else None


def sensor(row: str) -> str | None:
    """The sensor a row runs on (:data:`SENSORS`), or ``None`` (the simulator's)."""
    variant = row.partition("@")[2]
    return variant if variant in SENSORS else None


def check_row(row: str) -> None:
    """Raise ``ValueError`` unless ``row`` is a row of the table, a recipe, or a learned
    row's (or recipe's) variant (``BASE@NAME``, ``NAME`` of letters, digits, ``-``,
    ``_``, ``.``)."""
    base, at, variant = row.partition("@")
    if base not in ROWS and base not in _recipes():
        raise ValueError(
            f"unknown method {row!r}; choose from {', '.join(ROWS)} or a recipe "
            f"({', '.join(r for r in _recipes() if r not in ROWS)})"
        )
    learned = base in LEARNED or base in _recipes()
    if at and variant in SENSORS and base in SENSOR_ROWS:
        return
    if at and variant in SENSORS and not learned:
        raise ValueError(
            f"{row!r}: {base} has no @{variant} row; on {variant} run "
            f"{', '.join(SENSOR_ROWS)}, a learned row or a recipe"
        )
    if at and (not learned or not re.fullmatch(r"[A-Za-z0-9._-]+", variant)):
        raise ValueError(
            f"bad row {row!r}: a variant is LEARNED@NAME (NAME of letters, digits, '-', '_', "
            f"'.'), LEARNED one of {', '.join(LEARNED)} or a recipe"
        )


def base_method(row: str) -> str:
    """The method of a row: ``ours@ppo-dq`` and the recipe ``ours-ppo-dh`` are ``ours``
    students (``ours`` itself)."""
    base = row.split("@", 1)[0]
    if base in ROWS:
        return base
    if base in _recipes():
        from hiddenkin.learning.recipes import get_recipe

        return str(get_recipe(base).config.get("method", "ours"))
    return base


def is_learned(row: str) -> bool:
    """Whether the row is a student (a learned row or one of its variants)."""
    return base_method(row) in LEARNED


def harness_method(row: str) -> str:
    """The estimation-harness method a non-learned row runs (``flow-following``: ``ours``)."""
    if sensor(row) and row.partition("@")[0] in SENSOR_ROWS:
        row = row.partition("@")[0]
    if row not in SCRIPTED:
        raise ValueError(f"{row!r} is not a non-learned row ({', '.join(SCRIPTED)})")
    return SCRIPTED[row]


def label(row: str) -> str:
    """A row's name in the tables: ``Ours``, ``Ours [ppo-dq]``, ``Ours [ours-ppo-dh]``,
    ``Ours [ours-pull@zero-flow]``."""
    base, _, variant = row.partition("@")
    if base in LABELS:
        name = LABELS[base]
        return f"{name} [{variant}]" if variant else name
    name = LABELS.get(base_method(row), base)
    return f"{name} [{row}]"
