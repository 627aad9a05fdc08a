"""Running the evaluation grids' jobs: in this process or in a pool of worker processes,
with one kind of progress line.

A job is a picklable tuple and its function a module-level function (the workers are
spawned: fresh interpreters, no forked torch or MuJoCo state, each with one torch thread).
Every episode is seeded by its object and evaluation seed alone, so the results do not
depend on how the jobs are spread over the workers. ``backend`` runs the same jobs as Ray
tasks instead (:mod:`hiddenkin.eval.ray_backend`, ``--backend ray``).
"""

from __future__ import annotations

import os
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any, TextIO

__all__ = ["Progress", "default_workers", "fmt_duration", "run_jobs"]


def default_workers() -> int:
    """Worker processes for a grid: one per CPU core."""
    return max(1, os.cpu_count() or 1)


def fmt_duration(seconds: float) -> str:
    """``H:MM:SS``."""
    s = int(max(seconds, 0))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


class Progress:
    """Progress lines ``[TAG elapsed, ETA left] done/total what`` on a stream.

    Args:
        tag: the line's tag (``eval``, ``manip``, ``train``).
        total: the items to do.
        stream: where the lines go (default: ``sys.stdout`` at the call).
    """

    def __init__(self, tag: str, total: int, stream: TextIO | None = None) -> None:
        self.tag, self.total = tag, total
        self.stream = stream if stream is not None else sys.stdout
        self.t0 = time.perf_counter()

    @property
    def elapsed(self) -> float:
        """Seconds since the start."""
        return time.perf_counter() - self.t0

    def say(self, text: str) -> None:
        """A line ``[TAG] text``."""
        print(f"[{self.tag}] {text}", file=self.stream, flush=True)

    def __call__(self, done: int, what: str, spent_on: int | None = None) -> None:
        """The line after ``done`` items. The ETA is the items left at the time so far per
        item it was spent on (``spent_on``, default ``done``; ``0``: not known yet, ``?``).
        """
        el = self.elapsed
        per = done if spent_on is None else spent_on
        eta = fmt_duration((self.total - done) * el / per) if per else "?"
        print(
            f"[{self.tag} {fmt_duration(el)}, ETA {eta}] {done}/{self.total} {what}",
            file=self.stream,
            flush=True,
        )


def _one_thread() -> None:
    """Worker initialiser: the tensors are small, extra OpenMP threads only spin against
    the other workers. A worker also ends when its driver does (:func:`_exit_with_parent`),
    so a killed ``eval`` leaves no process appending to its records."""
    import torch

    torch.set_num_threads(1)
    _exit_with_parent()


def _exit_with_parent(period: float = 1.0) -> None:
    """Exit this process within ``period`` seconds of its parent's end (a daemon thread
    that watches the parent's pid: an orphan is handed to another parent)."""
    import os
    import threading
    import time

    parent = os.getppid()

    def watch() -> None:
        while True:
            time.sleep(period)
            if os.getppid() != parent:
                os._exit(1)

    threading.Thread(target=watch, name="exit-with-parent", daemon=True).start()


@dataclass(frozen=True)
class _Report:
    """A worker's progress callback: ``report(*args)`` queues ``(job index, args)``."""

    queue: Any
    index: int

    def __call__(self, *args: Any) -> None:
        self.queue.put((self.index, args))


def run_jobs(
    fn: Callable[..., Any],
    jobs: Sequence[tuple],
    workers: int,
    note: Callable[[int, tuple, Any], None],
    progress: Callable[..., None] | None = None,
    *,
    backend: Any = None,
    out_index: int | None = None,
    files: Callable[[tuple], list[str]] | None = None,
) -> None:
    """``fn(job)`` for every job, in this process (``workers <= 1`` or one job) or in
    ``workers`` spawned processes, in the order given (put the longest first).

    Args:
        fn: a module-level function of one job (picklable).
        jobs: the jobs.
        workers: processes at most.
        note: ``note(i, job, result)`` in this process after the ``i``-th job to finish
            (re-raises a worker's error there).
        progress: with it, jobs run as ``fn(job, report)``, and ``report(*args)`` in a job
            calls ``progress(job, *args)`` in this process (through a queue from a worker).
        backend: ``None`` (these processes) or a
            :class:`hiddenkin.eval.ray_backend.RayBackend`: then every job is a Ray task
            (``workers`` in flight), ``out_index`` is the position of the output folder in
            a job and ``files(job)`` its JSONL files relative to that folder (the records
            the task resumes from; this process writes what the task returns).
    """
    if backend is not None:
        if out_index is None or files is None:
            raise ValueError("run_jobs on a backend needs out_index and files")
        backend.run(fn, jobs, workers, note, progress, out_index, files)
        return
    if workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs, 1):
            if progress is None:
                res = fn(job)
            else:
                res = fn(job, lambda *args, job=job: progress(job, *args))
            note(i, job, res)
        return
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from contextlib import ExitStack

    ctx = mp.get_context("spawn")
    with ExitStack() as stack:
        q = None if progress is None else stack.enter_context(ctx.Manager()).Queue()
        pool = stack.enter_context(
            ProcessPoolExecutor(min(workers, len(jobs)), mp_context=ctx, initializer=_one_thread)
        )
        futs = {
            (pool.submit(fn, j) if q is None else pool.submit(fn, j, _Report(q, i))): j
            for i, j in enumerate(jobs)
        }

        def drain(block: bool) -> None:
            while q is not None:
                try:
                    index, args = q.get(timeout=0.5) if block else q.get_nowait()
                except queue_mod.Empty:
                    return
                block = False
                progress(jobs[index], *args)

        finished, pending = 0, set(futs)
        while pending:
            drain(block=True)
            # without progress to show, wait for the next job; with it, poll between drains
            done, pending = wait(
                pending, timeout=None if q is None else 0, return_when=FIRST_COMPLETED
            )
            for f in done:
                finished += 1
                note(finished, futs[f], f.result())
        drain(block=False)
