"""Training the manipulation table's students: ``hiddenkin eval manipulation --train DIR``.

One DAgger run per (learned row, evaluation seed), the row's recipe
(:mod:`hiddenkin.learning.recipes`), into ``DIR/ROW_sSEED`` through
:func:`hiddenkin.learning.runner.train_run` (a finished run is reused, a killed one
resumed), ``workers`` at a time, each logging to its ``train.log``.
"""

from __future__ import annotations

import os
import time
from typing import TextIO

from hiddenkin.eval.workers import Progress, fmt_duration, run_jobs

__all__ = ["train_students"]


def _train_job(job: tuple) -> tuple[str, str, float]:
    """Train (or resume, or reuse) one student run (a worker process's job); returns its
    ``policy.pt``, what was done and the seconds it took."""
    from hiddenkin.learning.recipes import get_recipe, recipe_config
    from hiddenkin.learning.runner import train_run

    name, seed, run, robot, preset_name, overrides = job
    over = {k: dict(v) if isinstance(v, dict) else v for k, v in overrides.items()}
    over["env"] = {**over.get("env", {}), "robot": robot}
    recipe = get_recipe(name)
    if recipe.stage != "dagger":
        raise ValueError(
            f"--train trains DAgger recipes; {name!r} fine-tunes {recipe.parent!r}: train it "
            f"with hiddenkin train --recipe {name} and pass --checkpoint"
        )
    cfg = recipe_config(recipe, seed, preset_name=preset_name, overrides=over)
    os.makedirs(run, exist_ok=True)
    t0 = time.perf_counter()
    with open(os.path.join(run, "train.log"), "a") as log:
        path, what = train_run(cfg, run, stream=log)
    return str(path), what, time.perf_counter() - t0


def train_students(
    todo: list[tuple[str, int]],
    train_dir: str,
    robot: str,
    preset_name: str = "cpu",
    overrides: dict | None = None,
    workers: int = 1,
    stream: TextIO | None = None,
) -> dict[tuple[str, int], str]:
    """Train every ``(method, seed)`` of ``todo`` into ``train_dir/METHOD_sSEED`` (finished
    runs reused, killed ones resumed; ``workers`` at a time, each logging to its
    ``train.log``) and return their ``policy.pt`` paths."""
    jobs = [
        (m, s, os.path.join(train_dir, f"{m}_s{s}"), robot, preset_name, dict(overrides or {}))
        for m, s in todo
    ]
    paths: dict[tuple[str, int], str] = {}
    if not jobs:
        return paths
    progress = Progress("train", len(jobs), stream)
    progress.say(
        f"{len(jobs)} student run(s) into {train_dir} ({preset_name} preset, {robot}) "
        f"on {workers} worker(s); progress in each run's train.log"
    )

    def note(i: int, job: tuple, res: tuple) -> None:
        paths[(job[0], job[1])] = res[0]
        progress(i, f"{res[1]}: {job[2]} ({fmt_duration(res[2])})")

    run_jobs(_train_job, jobs, workers, note)
    return paths
