"""Every ArticuRiddle door of the ``door_slides`` edit (nine slide sideways, one pulls
out): the episodes each row's students open past 0.2 m and those whose final estimate has
the right joint type, one evaluation seed per training (seed s runs training s), Franka,
200 steps, through the table's harness (:func:`hiddenkin.eval.manipulation.run_learned`).

Rows are recipe names (``experiments.sliders.rows.ROWS``, default all of them): ours'
students against those trained with ``train_slider`` in the pool, their PPO fine-tunings,
the stall-memory students and PartManip's. Run from the repository root::

    MUJOCO_GL=egl python -m experiments.sliders.focus [ROW ...] \\
        [--checkpoint ROW=PATH[,PATH...]] [--episodes DIR] [--out FILE]

Episodes go to ``--episodes`` (default ``runs/slider_focus``; finished ones are reused);
the table to ``--out`` (default ``results/manipulation_cpu/sliders/focus.md``), and to
stdout. A row is named in the table by its harness row (``ours-stall8``: ``ours@stall8``).
"""

from __future__ import annotations

import argparse
from pathlib import Path

from experiments.common import RESULTS, RUNS, parse_row_checkpoints, row_checkpoints
from experiments.sliders.rows import ROWS, door_slides_doors, rows_named
from hiddenkin.eval.harness import read_jsonl
from hiddenkin.eval.manipulation import run_learned

OUT = RESULTS / "sliders" / "focus.md"
EPISODES = RUNS / "slider_focus"


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.sliders.focus", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("rows", nargs="*", help="rows by recipe name (default: every row of ROWS)")
    p.add_argument(
        "--checkpoint",
        action="append",
        default=[],
        metavar="ROW=PATH[,PATH...]",
        help="a row's students, one per seed (policy.pt, run folder or 'shipped'), "
        "instead of its recipe's committed ones",
    )
    p.add_argument("--episodes", type=Path, default=EPISODES, help="episode folder")
    p.add_argument("--out", type=Path, default=OUT, help="the table (markdown)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    rows = rows_named(args.rows) if args.rows else list(ROWS)
    checkpoints = row_checkpoints(rows, parse_row_checkpoints(args.checkpoint))
    objs = door_slides_doors()
    lines = [
        "Every `door_slides` ArticuRiddle door (9 sideways, 1 pull-out), Franka, 200 steps,",
        "one evaluation seed per training (seed s runs training s): episodes opened past",
        "0.2 m / whose final estimate has the right joint type.",
        "",
        "| Row | seed 0 | seed 1 | seed 2 | all |",
        "|---|---|---|---|---|",
    ]
    for row in rows:
        cks = checkpoints[row.name]
        cells, opened, typed = [], 0, 0
        for seed, ck in enumerate(cks):
            p = run_learned(
                row.harness, ck, "riddle", "door", seed, None, args.episodes, "franka", objects=objs
            )
            recs = read_jsonl(p)
            o, t = sum(r["success"] for r in recs), sum(r["type_correct"] for r in recs)
            opened, typed = opened + o, typed + t
            cells.append(f"{o} / {t} of {len(recs)}")
        lines.append(
            f"| {row.harness} | {' | '.join(cells)} | {opened} / {typed} of "
            f"{len(objs) * len(cks)} |"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
