"""Smoke runs of `hiddenkin train` (and --resume), `hiddenkin demo --policy`, `bench train`."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.cli import main  # noqa: E402

TINY = [
    "--robot",
    "gripper",
    "--envs",
    "2",
    "--points",
    "64",
    "--particles",
    "20",
    "--max-objects",
    "2",
    "--episode-length",
    "10",
    "--steps-per-env",
    "4",
    "--updates",
    "1",
    "--save-interval",
    "1",
    "--teacher",
    "scripted",
]


def test_train_resume_and_policy_demo(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "--out", str(run), "--iterations", "1", *TINY]) == 0
    assert main(["train", "--out", str(run), "--iterations", "2", "--resume", *TINY]) == 0
    assert "trained 2 iterations" in capsys.readouterr().out
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["method"] == "ours" and cfg["env"]["robot"] == "gripper"
    meta = json.loads((run / "meta.json").read_text())
    assert meta["git"] and meta["torch"]
    assert len((run / "progress.jsonl").read_text().splitlines()) == 2
    assert any((run / "tb").iterdir())
    # a second run into the same folder without --resume is refused with a clear message
    assert main(["train", "--out", str(run), "--iterations", "1", *TINY]) == 2
    assert "already holds a run" in capsys.readouterr().err
    out = tmp_path / "demo"
    assert (
        main(
            [
                "demo",
                "--out",
                str(out),
                "--steps",
                "5",
                "--points",
                "128",
                "--no-belief",
                "--policy",
                str(run / "policy.pt"),
            ]
        )
        == 0
    )
    for f in ("policy_opening.png", "policy_flow.png", "policy_summary.json"):
        assert (out / f).stat().st_size > 0
    s = json.loads((out / "policy_summary.json").read_text())
    assert set(s["objects"]) == {"original", "edited"}
    assert s["objects"]["original"]["name"] != s["objects"]["edited"]["name"]


def test_bench_train_measures_both_wrappers():
    from hiddenkin.benchmarks.train import measure

    r = measure(num_envs=2, steps=6, chunks=1)
    assert r["belief_step_ms"] > 0 and r["no_belief_step_ms"] > 0
    assert "belief_overhead" in r
