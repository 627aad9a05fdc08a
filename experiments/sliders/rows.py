"""The rows of ``focus`` and ``probe`` and the doors they run on."""

from __future__ import annotations

from experiments.common import Row, harness_row, recipe_name

__all__ = ["ROWS", "rows_named", "door_slides_doors", "sideways"]

_SLIDERS10 = "train_door,train_drawer,train_slider"

ROWS = (
    Row("ours"),
    Row(
        "ours-sliders",
        train=f"hiddenkin train --recipe ours-sliders24 --splits {_SLIDERS10} --seed N "
        "--out runs/ours-sliders_sN (the train_slider split named once, about 10% of the pool)",
    ),
    Row("ours-sliders24"),
    Row("ours-sliders24-ppo"),
    Row("ours-stall8"),
    Row("ours-stallpart"),
    Row("ours-stall8-ppo"),
    Row("ours-stallpart-ppo"),
    Row(
        "ours-stall8-ppo600",
        train="train ours-stall8-ppo into runs/ours-stall8-ppo600_sN, then "
        "hiddenkin train --out runs/ours-stall8-ppo600_sN --resume --iterations 600",
    ),
    Row(
        "ours-stallpart-ppo600",
        train="train ours-stallpart-ppo into runs/ours-stallpart-ppo600_sN, then "
        "hiddenkin train --out runs/ours-stallpart-ppo600_sN --resume --iterations 600",
    ),
    Row("ours-stallpart-turn"),
    Row("ours-stallpart-turn-ppo"),
    Row("partmanip"),
    Row("partmanip-sliders24"),
)
"""Ours' students, those trained on pools with sideways-sliding doors (``train_slider``
named once, about 10%: ``ours-sliders``, no recipe of its own; three times, about 24%:
``ours-sliders24``), their PPO fine-tunings, the stall-memory students and theirs
(``-ppo600``: the 200-iteration fine-tunings continued to 600, no recipes of their own),
the ``part`` students distilled with the teacher's turn lead and theirs, and PartManip's
without and with the 24% pool. Each is a recipe (``hiddenkin recipes``) unless it says how
it is trained."""


def rows_named(names: list[str]) -> list[Row]:
    """The rows of these names (recipe style, or the tables' ``METHOD@VARIANT``); a recipe
    that is not in :data:`ROWS` is a row too."""
    known = {r.name: r for r in ROWS}
    rows = [known.get(recipe_name(n), Row(recipe_name(n))) for n in names]
    try:
        for r in rows:
            harness_row(r.name)  # a name the harness can run
    except ValueError as e:
        raise SystemExit(str(e)) from None
    return rows


def door_slides_doors() -> list:
    """Every ArticuRiddle door of the ``door_slides`` edit (nine slide sideways, one pulls
    out), in split order."""
    from hiddenkin.assets import load_split

    return [o for o in load_split("riddle") if o.params["edit"]["kind"] == "door_slides"]


def sideways(o) -> bool:
    """A ``door_slides`` door whose slide axis lies in its front (object x is outward)."""
    return o.params["edit"]["kind"] == "door_slides" and abs(float(o.joint.axis[0])) < 0.5
