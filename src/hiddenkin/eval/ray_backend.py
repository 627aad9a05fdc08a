"""The evaluation grids' jobs as Ray tasks (``hiddenkin eval ... --backend ray``).

The unit of work is the local workers' (one run: a (method, split, kind, seed) JSONL): one
Ray task each. A task runs its job in a scratch folder of its own node, seeded with the
records the driver already holds for it (so it skips them, as a resumed local run does),
and hands back the lines it appended; the driver writes them into the run's JSONL, once
each (keyed by object, whatever a retried task sends again). Nothing is shared but the
package and the checkpoints the jobs name: a cluster's nodes need not share a disk.

A task whose worker process dies (killed, out of memory, a lost node) is run again
(``max_retries``); an exception inside the job is not (it is raised in the driver, as the
local backend does). Progress reports go from the tasks to the driver through a Ray
actor (not waited for by the tasks, sent together at most once a second), so the progress
lines and the ETA are the local backend's.

Ray is an optional dependency (``pip install 'hiddenkin[dist]'``), imported only here and
only when this backend runs.
"""

from __future__ import annotations

import json
import os
import shutil
import tempfile
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["RayBackend", "require_ray", "INSTALL_HINT"]

INSTALL_HINT = "--backend ray needs Ray: pip install 'hiddenkin[dist]'"
MAX_RETRIES = 3
"""Runs of a task again after its worker died (Ray's ``max_retries``)."""


def require_ray():
    """The ``ray`` module, or a ``ValueError`` saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ValueError(INSTALL_HINT) from None
    return ray


@dataclass(frozen=True)
class RayBackend:
    """Where the Ray tasks run.

    Attributes:
        address: ``None`` starts a local Ray (``workers`` CPUs) unless one is already
            initialised in this process; ``"auto"`` joins the cluster this machine belongs
            to; ``"HOST:PORT"`` the cluster of that head node.
        max_retries: runs of a task again after its worker died.
    """

    address: str | None = None
    max_retries: int = MAX_RETRIES

    def run(
        self,
        fn: Callable[..., Any],
        jobs: Sequence[tuple],
        workers: int,
        note: Callable[[int, tuple, Any], None],
        progress: Callable[..., None] | None,
        out_index: int,
        files: Callable[[tuple], list[str]],
    ) -> None:
        """:func:`hiddenkin.eval.workers.run_jobs` on Ray: see there, and
        :func:`run_on_ray` for ``out_index`` and ``files``."""
        run_on_ray(self, fn, jobs, workers, note, progress, out_index, files)


class _Inbox:
    """The driver's mailbox for the tasks' progress reports (a Ray actor, no CPU).

    A task's ``put`` is not waited for (a blocking round trip per episode stalled the
    workers of a loaded machine: measured 10-14% slower episodes); the driver ``take``s
    everything that arrived in one call. Calls from one task run in the order sent, so a
    task's ``flush`` returns once all its reports are in.
    """

    def __init__(self) -> None:
        self.items: list[tuple[int, tuple]] = []

    def put(self, items: list[tuple[int, tuple]]) -> None:
        self.items.extend(items)

    def flush(self) -> None:
        return None

    def take(self) -> list[tuple[int, tuple]]:
        items, self.items = self.items, []
        return items


REPORT_EVERY_S = 1.0
"""A task sends its progress reports to the driver's inbox at most this often (the
reports in between travel together): one actor call a second per task instead of one per
episode. The inbox's own CPU hardly moved with it (1.5 s and 1.3 s on a 300-episode grid:
mostly its process's own threads); what freed the workers was ``gc.freeze`` in
:func:`_task`."""


@dataclass
class _QueueReport:
    """A task's progress callback: ``report(*args)`` keeps ``(job index, args)`` and sends
    what it holds to the driver's inbox, without waiting, once ``REPORT_EVERY_S`` has passed
    since its last send (the first report goes at once)."""

    inbox: Any
    index: int
    every_s: float = REPORT_EVERY_S
    _held: list = field(default_factory=list, repr=False)
    _sent_at: float = field(default=float("-inf"), repr=False)

    def __call__(self, *args: Any) -> None:
        self._held.append((self.index, args))
        now = time.monotonic()
        if now - self._sent_at >= self.every_s:
            self._send(now)

    def _send(self, now: float) -> None:
        if self._held:
            self.inbox.put.remote(self._held)
            self._held = []
        self._sent_at = now

    def flush(self) -> None:
        """Send what is held and wait until every report sent so far is in the inbox."""
        import ray

        self._send(time.monotonic())
        ray.get(self.inbox.flush.remote())


def _record_key(line: str) -> str | None:
    """The key a JSONL line is written once under (its ``object``), ``None`` if torn."""
    try:
        return str(json.loads(line)["object"])
    except (json.JSONDecodeError, KeyError, TypeError):
        return None


def _task(
    fn: Callable[..., Any],
    job: tuple,
    out_index: int,
    seeds: dict[str, str],
    report: _QueueReport | None,
) -> dict:
    """The body of one Ray task: ``fn`` on ``job`` in a scratch output folder.

    Returns ``{"result": fn's result (a path inside the scratch folder made relative,
    marked by a leading ``@``), "files": {relative path: new text}}``.
    """
    import torch

    torch.set_num_threads(1)  # as the local workers: small tensors, one thread each
    import gc

    # A worker holds about 216,000 long-lived objects (the project's modules, torch's,
    # MuJoCo's and Ray's, which add 27,000) that every full collection during the
    # episodes walks again. Frozen, the collector skips them (measured on the estimation
    # grid, docs/distributed.md: the Ray workers' CPU 306 s unfrozen, 267 s frozen, a
    # local worker pair's 276 s).
    gc.freeze()
    tmp = Path(tempfile.mkdtemp(prefix="hiddenkin-ray-"))
    try:
        for rel, text in seeds.items():
            p = tmp / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
        local = (*job[:out_index], str(tmp), *job[out_index + 1 :])
        res = fn(local) if report is None else fn(local, report)
        if report is not None:
            report.flush()
        if isinstance(res, str | os.PathLike) and Path(res).is_relative_to(tmp):
            res = "@" + str(Path(res).relative_to(tmp))
        out: dict[str, str] = {}
        for p in sorted(tmp.rglob("*")):
            if not p.is_file():
                continue
            rel = str(p.relative_to(tmp))
            text = p.read_text()
            seed = seeds.get(rel, "")
            if text.startswith(seed) and rel.endswith(".jsonl"):
                text = text[len(seed) :]
            if text:
                out[rel] = text
        return {"result": res, "files": out}
    finally:
        shutil.rmtree(tmp, ignore_errors=True)


def _seed_files(out: Path, rels: list[str]) -> dict[str, str]:
    """The complete lines of the driver's files ``rels`` (those that exist)."""
    seeds = {}
    for rel in rels:
        p = out / rel
        if p.exists():
            lines = [ln for ln in p.read_text().splitlines() if _record_key(ln) is not None]
            if lines:
                seeds[rel] = "\n".join(lines) + "\n"
    return seeds


def write_back(out: Path, files: dict[str, str]) -> int:
    """Merge a task's files into the driver's folder: JSONL lines appended unless their
    key is already there (fsynced), other files replaced. Returns the lines appended."""
    from hiddenkin.eval.harness import read_jsonl, repair_jsonl

    added = 0
    for rel, text in files.items():
        p = out / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        if not rel.endswith(".jsonl"):
            p.write_text(text)
            continue
        repair_jsonl(p)
        have = {str(r.get("object")) for r in read_jsonl(p)}
        new = []
        for line in text.splitlines():
            key = _record_key(line)
            if key is None or key in have:
                continue
            have.add(key)
            new.append(line + "\n")
        if new:
            with open(p, "a") as f:
                f.writelines(new)
                f.flush()
                os.fsync(f.fileno())
            added += len(new)
    return added


def run_on_ray(
    backend: RayBackend,
    fn: Callable[..., Any],
    jobs: Sequence[tuple],
    workers: int,
    note: Callable[[int, tuple, Any], None],
    progress: Callable[..., None] | None,
    out_index: int,
    files: Callable[[tuple], list[str]],
) -> None:
    """Every job as a Ray task, at most ``workers`` at a time, in the order given.

    Args:
        fn, jobs, note, progress: as :func:`hiddenkin.eval.workers.run_jobs`.
        workers: tasks in flight at most (a local Ray is started with as many CPUs).
        out_index: the position of the output folder in a job tuple (the task replaces
            it by its scratch folder; the driver writes the records under the original).
        files: ``files(job)``: the job's files relative to its output folder (the JSONL
            it resumes from), sent with the task so that it skips what is written.
    """
    ray = require_ray()

    started = False
    if not ray.is_initialized():
        kw: dict[str, Any] = {"include_dashboard": False, "log_to_driver": True}
        if backend.address is None:
            kw["num_cpus"] = max(1, workers)
            # Ray nices its workers to 15 by default: on a machine with other work, the
            # episodes would wait behind it (measured: 16-27% slower per episode)
            kw["_system_config"] = {"worker_niceness": 0}
        else:
            kw["address"] = backend.address
        # the workers inherit this process's environment (MUJOCO_GL, PYTHONPATH)
        ray.init(**kw)
        started = True
    try:
        remote = ray.remote(num_cpus=1, max_retries=backend.max_retries)(_task)
        inbox = ray.remote(num_cpus=0, enable_task_events=False)(_Inbox)
        q = None if progress is None else inbox.remote()
        pending: dict[Any, int] = {}
        nxt, finished = 0, 0

        def submit(i: int) -> None:
            job = jobs[i]
            out = Path(job[out_index])
            seeds = _seed_files(out, files(job))
            report = None if q is None else _QueueReport(q, i)
            pending[remote.remote(fn, job, out_index, seeds, report)] = i

        def drain() -> None:
            if q is None:
                return
            for index, args in ray.get(q.take.remote()):
                progress(jobs[index], *args)

        while nxt < len(jobs) and len(pending) < max(1, workers):
            submit(nxt)
            nxt += 1
        while pending:
            done, _ = ray.wait(list(pending), num_returns=1, timeout=0.5)
            drain()
            for ref in done:
                i = pending.pop(ref)
                try:
                    res = ray.get(ref)
                except ray.exceptions.RayTaskError as e:
                    raise e.as_instanceof_cause() from None
                out = Path(jobs[i][out_index])
                write_back(out, res["files"])
                r = res["result"]
                if isinstance(r, str) and r.startswith("@"):
                    r = str(out / r[1:])
                drain()
                finished += 1
                note(finished, jobs[i], r)
                if nxt < len(jobs):
                    submit(nxt)
                    nxt += 1
        drain()
    finally:
        if started:
            ray.shutdown()
