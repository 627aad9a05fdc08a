"""The estimation grid (``hiddenkin eval estimation``): every method on every split, kind and
seed, then the tables and plots.

One run per (method, split, kind, seed), each its own JSONL (resumed when rerun) through
:func:`hiddenkin.eval.harness.run_estimation`; the runs go to worker processes longest
first (:func:`hiddenkin.eval.workers.run_jobs`). Then ``table.md`` and ``table.tex`` from
every JSONL in the folder (:mod:`hiddenkin.eval.table`), ``convergence.md``
(:mod:`hiddenkin.eval.convergence`) and one PNG per run (entropy and axis error against
the step, :mod:`hiddenkin.eval.plots`).
"""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any, TextIO

from hiddenkin.eval.workers import Progress, run_jobs

__all__ = ["run_table"]

# Rough relative cost of one episode per method (measured on the gripper, 80 steps), used
# only to start the longest runs first so that parallel workers finish together.
_COST = {"ours": 2.3, "hsaur": 1.6, "akm": 1.1, "wang": 1.0, "prior-only": 0.8}


def _run_one(job: tuple, report: Callable[..., None]) -> str:
    """One (method, split, kind, seed) run; ``report(done, total, brief record or None)``
    after each episode."""
    from hiddenkin.eval.harness import run_estimation

    m, s, k, seed, limit, out, robot, steps, tracker, track_source = job

    def cb(done: int, n: int, rec: dict | None) -> None:
        report(done, n, None if rec is None else _brief(rec))

    path = run_estimation(
        m,
        s,
        k,
        seed,
        limit=limit,
        out_dir=out,
        robot=robot,
        steps=steps,
        progress=cb,
        tracker=tracker,
        track_source=track_source,
    )
    return str(path)


def _run_files(job: tuple) -> list[str]:
    """The JSONL of a run, relative to its output folder (what a Ray task resumes from)."""
    from hiddenkin.eval.harness import jsonl_path

    m, s, k, seed, _limit, _out, _robot, _steps, tracker, _source = job
    return [jsonl_path("", m, s, k, seed, tracker).as_posix()]


def _brief(rec: dict) -> dict:
    """The fields of an episode record that the progress line shows."""
    return {k: rec[k] for k in ("object", "estimate", "type_correct", "asr10", "opening", "wall_s")}


def _episode_line(rec: dict | None) -> str:
    if rec is None:
        return ""
    if rec["opening"] is None:
        return f"; {rec['object']}: fault"
    return (
        f"; {rec['object']}: {rec['estimate']['type']} "
        f"({'ok' if rec['type_correct'] else 'wrong'}), "
        f"asr10={int(rec['asr10'])}, open={rec['opening']:.2f}"
    )


def run_table(
    splits: list[str],
    kinds: list[str],
    seeds: int,
    methods: list[str],
    limit: int | None,
    out: str,
    steps: int = 80,
    robot: str = "gripper",
    stream: TextIO | None = None,
    workers: int = 1,
    tracker: str = "sim",
    track_source: Callable[[], Any] | None = None,
    backend: Any = None,
) -> dict:
    """Run the grid, then build the tables and plots; returns paths and timing.

    With ``workers > 1`` the runs (one per method, split, kind and seed: each its own JSONL)
    go to that many worker processes, longest first; the episodes and their results are the
    same as in one process, since every episode is seeded by its object and seed alone.

    ``tracker`` other than ``"sim"`` gives every method the tracks of ``track_source()``
    (a :class:`hiddenkin.eval.harness.TrackSource` per run; picklable for the workers)
    instead of the simulated point tracker's: ``hiddenkin eval estimation --tracker icp``
    passes the RGB-D path (:class:`hiddenkin.perception.live.RenderedTracks`).

    ``backend`` (a :class:`hiddenkin.eval.ray_backend.RayBackend`) runs the runs as Ray
    tasks, ``workers`` at a time; the records are the same.
    """
    # Looked up at call time: a default bound at import would outlive a replaced stdout.
    stream = stream if stream is not None else sys.stdout
    from hiddenkin.baselines.registry import METHODS
    from hiddenkin.eval.convergence import write_convergence
    from hiddenkin.eval.harness import SPLITS, TRACKERS, jsonl_path, read_jsonl, split_objects
    from hiddenkin.eval.plots import plot_run
    from hiddenkin.eval.table import write_tables

    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    for s in splits:
        if s not in SPLITS:
            raise ValueError(f"unknown split {s!r}; choose from {', '.join(SPLITS)}")
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    if tracker not in TRACKERS:
        raise ValueError(f"--tracker must be one of {', '.join(TRACKERS)}, got {tracker!r}")
    runs = [
        (m, s, k, seed) for seed in range(seeds) for s in splits for k in kinds for m in methods
    ]
    sizes = {(s, k): len(split_objects(s, k, limit)) for s in splits for k in kinds}
    progress = Progress("eval", sum(sizes[(s, k)] for _, s, k, _ in runs), stream)
    done_per_run = {r: 0 for r in runs}
    ran = {"episodes": 0}

    def on_episode(job: tuple, done: int, _n: int, rec: dict | None) -> None:
        done_per_run[job[:4]] = done
        if rec is not None:
            ran["episodes"] += 1
        progress(
            sum(done_per_run.values()),
            "episodes" + _episode_line(rec),
            spent_on=ran["episodes"],
        )

    def plot(_i: int, job: tuple, path: str) -> None:
        m, s, k, seed = job[:4]
        tag = "" if tracker == "sim" else f"  ({tracker} tracks)"
        plot_run(
            read_jsonl(path),
            Path(path).with_suffix(".png"),
            title=f"{m}  {s} {k}  seed {seed}{tag}",
        )

    order = sorted(runs, key=lambda r: -sizes[(r[1], r[2])] * _COST.get(r[0], 1.0))
    workers = min(workers, len(runs))
    if backend is not None:
        progress.say(f"{len(runs)} runs as Ray tasks, {workers} at a time")
    elif workers > 1:
        progress.say(f"{len(runs)} runs on {workers} worker processes")
    else:
        order = runs  # in one process: in grid order
        progress.say(f"{len(runs)} runs in this process")
    rest = (limit, out, robot, steps, tracker, track_source)
    run_jobs(
        _run_one,
        [(*r, *rest) for r in order],
        workers,
        plot,
        progress=on_episode,
        backend=backend,
        out_index=5,
        files=_run_files,
    )
    md, tex = write_tables(out)
    conv = write_convergence(out)
    wall = progress.elapsed
    print(Path(md).read_text(), file=stream)
    n = ran["episodes"]
    progress.say(
        f"tables: {md}, {tex}, {conv}; wall {wall:.1f} s "
        f"({n} episodes run, {progress.total - n} found written)"
    )
    return {
        "table_md": str(md),
        "table_tex": str(tex),
        "convergence": str(conv),
        "wall_s": wall,
        "episodes_run": n,
        "jsonl": [str(jsonl_path(out, *r, tracker)) for r in runs],
    }
