"""The evaluation grids on Ray (``--backend ray``): the same records as the local backend,
resumed, a killed worker's task run again without losing or doubling an episode."""

from __future__ import annotations

import json
import os
import signal
import sys
from pathlib import Path

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from hiddenkin.cli import main  # noqa: E402

# timings differ between any two runs; everything else in a record must not
_TIMES = {"wall_s", "cpu_s"}


def _records(folder: Path) -> dict[str, list[dict]]:
    out = {}
    for p in sorted(folder.rglob("*.jsonl")):
        recs = [json.loads(line) for line in p.read_text().splitlines()]
        out[str(p.relative_to(folder))] = [
            {k: v for k, v in r.items() if k not in _TIMES} for r in recs
        ]
    return out


def test_backend_ray_without_ray_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)  # import ray raises ImportError
    rc = main(
        ["eval", "estimation", "--methods", "wang", "--limit", "1", "--out", str(tmp_path)]
        + ["--backend", "ray"]
    )
    assert rc == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "pip install 'hiddenkin[dist]'" in err[0]


def test_address_needs_backend_ray(tmp_path, capsys):
    rc = main(["eval", "estimation", "--address", "auto", "--out", str(tmp_path)])
    assert rc == 2
    assert "--address needs --backend ray" in capsys.readouterr().err


try:
    import ray
except ImportError:
    ray = None

needs_ray = pytest.mark.skipif(
    ray is None, reason="Ray is not installed (pip install 'hiddenkin[dist]')"
)


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    # this module's job functions travel by value (the workers need not import tests/)
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield
    ray.shutdown()


_GRID = [
    "eval",
    "estimation",
    "--split",
    "train",
    "--objects",
    "drawer",
    "--seeds",
    "1",
    "--methods",
    "wang,prior-only",
    "--limit",
    "2",
    "--steps",
    "4",
]


@needs_ray
def test_estimation_on_ray_writes_the_local_records(tmp_path, local_ray, capsys):
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert main([*_GRID, "--workers", "1", "--out", str(local)]) == 0
    capsys.readouterr()
    assert main([*_GRID, "--workers", "2", "--backend", "ray", "--out", str(remote)]) == 0
    out = capsys.readouterr().out
    assert "2 runs as Ray tasks, 2 at a time" in out
    assert "4/4 episodes" in out and "ETA" in out
    a, b = _records(local), _records(remote)
    assert set(a) == {"wang_train_drawer_s0.jsonl", "prior-only_train_drawer_s0.jsonl"}
    assert a == b
    for name in a:
        assert (remote / name).with_suffix(".png").exists()
    assert (local / "table.md").read_text() == (remote / "table.md").read_text()

    # resumed: a lost last record is run again, nothing else, and written once
    p = remote / "wang_train_drawer_s0.jsonl"
    lines = p.read_text().splitlines(keepends=True)
    p.write_text("".join(lines[:-1]))
    assert main([*_GRID, "--workers", "2", "--backend", "ray", "--out", str(remote)]) == 0
    assert "1 episodes run, 3 found written" in capsys.readouterr().out
    assert _records(remote) == a


@needs_ray
def test_manipulation_on_ray_writes_the_local_records(tmp_path, local_ray, capsys):
    grid = ["eval", "manipulation", "--methods", "expert,wang", "--split", "train_drawer"]
    grid += ["--seeds", "1", "--limit", "1", "--robot", "gripper", "--steps", "6"]
    local, remote = tmp_path / "local", tmp_path / "ray"
    assert main([*grid, "--out", str(local)]) == 0
    assert main([*grid, "--backend", "ray", "--workers", "2", "--out", str(remote)]) == 0
    assert "as Ray tasks, 2 at a time" in capsys.readouterr().out
    a = _records(local / "episodes")
    assert len(a) == 2 and a == _records(remote / "episodes")


def _dying_job(job: tuple) -> str:
    """Writes ``n`` records to ``OUT/KEY.jsonl`` (skipping those there); on its first
    attempt (no marker file yet) its worker process dies after the first record."""
    key, n, marker, out = job
    path = Path(out) / f"{key}.jsonl"
    have = (
        {json.loads(x)["object"] for x in path.read_text().splitlines()} if path.exists() else set()
    )
    for i in range(n):
        if f"o{i}" in have:
            continue
        with open(path, "a") as f:
            f.write(json.dumps({"object": f"o{i}", "key": key}) + "\n")
        if not Path(marker).exists():
            Path(marker).write_text(str(os.getpid()))
            os.kill(os.getpid(), signal.SIGKILL)
    return str(path)


@needs_ray
def test_a_task_whose_worker_dies_is_run_again_and_no_record_is_lost_or_doubled(
    tmp_path, local_ray
):
    from hiddenkin.eval.ray_backend import RayBackend
    from hiddenkin.eval.workers import run_jobs

    out = tmp_path / "out"
    out.mkdir()
    (out / "b.jsonl").write_text(json.dumps({"object": "o0", "key": "b"}) + "\n")
    jobs = [("a", 3, str(tmp_path / "marker"), str(out)), ("b", 3, str(tmp_path / "m2"), str(out))]
    (tmp_path / "m2").write_text("")  # job b never dies
    notes = []
    run_jobs(
        _dying_job,
        jobs,
        2,
        lambda i, job, res: notes.append((job[0], res)),
        backend=RayBackend(),
        out_index=3,
        files=lambda job: [f"{job[0]}.jsonl"],
    )
    assert (tmp_path / "marker").exists()  # the first attempt of job a did die
    assert sorted(notes) == [("a", str(out / "a.jsonl")), ("b", str(out / "b.jsonl"))]
    for key in "ab":
        recs = [json.loads(x) for x in (out / f"{key}.jsonl").read_text().splitlines()]
        assert [r["object"] for r in recs] == ["o0", "o1", "o2"]


@needs_ray
def test_a_jobs_error_is_raised_in_the_driver(tmp_path, local_ray):
    from hiddenkin.eval.ray_backend import RayBackend
    from hiddenkin.eval.workers import run_jobs

    with pytest.raises(ZeroDivisionError):
        run_jobs(
            _failing_job,
            [(str(tmp_path),)],
            1,
            lambda *a: None,
            backend=RayBackend(),
            out_index=0,
            files=lambda job: [],
        )


def _failing_job(job: tuple) -> str:
    return str(1 / 0)


def test_a_tasks_progress_reports_travel_together(monkeypatch):
    """``_QueueReport``: the first report is sent at once, the next ones wait until
    ``every_s`` has passed and then travel in one call, in order, with the job's index."""
    from hiddenkin.eval import ray_backend

    sent = []

    class Put:
        def remote(self, items):
            sent.append(list(items))

    class Inbox:
        put = Put()

    clock = [100.0]
    monkeypatch.setattr(ray_backend.time, "monotonic", lambda: clock[0])
    report = ray_backend._QueueReport(Inbox(), index=3, every_s=1.0)
    report("a")
    assert sent == [[(3, ("a",))]]
    clock[0] += 0.4
    report("b")
    clock[0] += 0.4
    report("c", 1)
    assert len(sent) == 1  # held: less than a second since the last send
    clock[0] += 0.3
    report("d")
    assert sent[1] == [(3, ("b",)), (3, ("c", 1)), (3, ("d",))]
    report._send(clock[0])  # what flush sends before it waits: nothing is left
    assert len(sent) == 2
