"""Rollout workers (``hiddenkin train --rollout-workers N --backend ray``): one worker is
the in-process run bit for bit; several run reproducibly; a killed worker is replaced."""

import json
import os
import signal
import sys

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.cli import main  # noqa: E402
from hiddenkin.learning.rollout import RolloutSpec, split_rows  # noqa: E402

try:
    import ray
except ImportError:
    ray = None

needs_ray = pytest.mark.skipif(
    ray is None, reason="Ray is not installed (pip install 'hiddenkin[dist]')"
)


def test_rows_are_split_evenly():
    assert split_rows(8, 3) == [(0, 3), (3, 5), (5, 8)]
    assert split_rows(2, 2) == [(0, 1), (1, 2)]
    with pytest.raises(ValueError, match="between 1 and num_envs"):
        split_rows(2, 3)


def test_rollout_workers_need_backend_ray(tmp_path, capsys):
    rc = main(["train", "--rollout-workers", "2", "--out", str(tmp_path / "r")])
    assert rc == 2
    assert "--rollout-workers needs --backend ray" in capsys.readouterr().err


def test_backend_ray_without_ray_says_how_to_install_it(tmp_path, capsys, monkeypatch):
    monkeypatch.setitem(sys.modules, "ray", None)
    rc = main(["train", "--rollout-workers", "1", "--backend", "ray", "--out", str(tmp_path)])
    assert rc == 2
    assert "pip install 'hiddenkin[dist]'" in capsys.readouterr().err


@pytest.fixture(scope="module")
def local_ray():
    ray.init(num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def _tiny(iterations=2):
    from tests.learning.test_wrapper_runner import tiny

    cfg = tiny("ours")
    import dataclasses

    return dataclasses.replace(cfg, dagger=dataclasses.replace(cfg.dagger, iterations=iterations))


def _weights(path):
    from hiddenkin.learning.checkpoint import load_checkpoint

    return load_checkpoint(path)["student_state_dict"]


def _run(cfg, out, rollout=None):
    from hiddenkin.learning.runner import DaggerRunner

    r = DaggerRunner(cfg, out, rollout=rollout)
    r.learn()
    r.close()
    return _weights(out / "policy.pt"), [
        json.loads(x) for x in (out / "progress.jsonl").read_text().splitlines()
    ]


@needs_ray
def test_one_worker_is_the_in_process_run(tmp_path, local_ray):
    cfg = _tiny()
    a, rows_a = _run(cfg, tmp_path / "a")
    b, rows_b = _run(cfg, tmp_path / "b", RolloutSpec(workers=1))
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert [r["behavior"] for r in rows_a] == [r["behavior"] for r in rows_b]


@needs_ray
def test_two_workers_are_reproducible(tmp_path, local_ray):
    cfg = _tiny()
    a, rows_a = _run(cfg, tmp_path / "a", RolloutSpec(workers=2))
    b, rows_b = _run(cfg, tmp_path / "b", RolloutSpec(workers=2))
    for k in a:
        assert torch.equal(a[k], b[k]), k
    assert len(rows_a) == 2 and all(r["behavior"] > 0 for r in rows_a)


@needs_ray
def test_a_killed_worker_is_replaced_and_the_run_goes_on(tmp_path, local_ray):
    from hiddenkin.learning.runner import DaggerRunner

    r = DaggerRunner(_tiny(iterations=3), tmp_path / "run", rollout=RolloutSpec(workers=2))
    r.learn(iterations=1)
    pid = r.env.worker_pids()[1]
    os.kill(pid, signal.SIGKILL)
    r.learn()  # the next step finds the worker dead: restarted, its slice started over
    assert r.env.restarts == 1
    assert r.iteration == 3
    assert r.env.worker_pids()[1] != pid
    r.close()
    rows = (tmp_path / "run" / "progress.jsonl").read_text().splitlines()
    assert len(rows) == 3
