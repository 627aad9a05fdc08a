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
_U = TINY.index("--updates")
TINY_PPO = TINY[:_U] + TINY[_U + 2 :]
"""``TINY`` without the DAgger-only ``--updates`` (refused with ``--stage ppo``)."""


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


def test_train_splits_and_stall_memory_flags(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--out", str(run), "--iterations", "1", *TINY]
    assert main([*args, "--splits", "train_slider,train_drawer", "--stall-memory", "3"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["env"]["splits"] == ["train_slider", "train_drawer"]
    assert cfg["env"]["stall_memory"] == 3
    with pytest.raises(SystemExit):
        main([*args, "--splits", "train_door,test_door"])
    assert "unknown split(s) ['test_door']" in capsys.readouterr().err


def test_train_action_weights_flag(tmp_path, capsys):
    run = tmp_path / "run"
    args = ["train", "--out", str(run), "--iterations", "1", *TINY]
    assert main([*args, "--action-weights", "1,1,1,4,4,4,1"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["dagger"]["action_weights"] == [1, 1, 1, 4, 4, 4, 1]
    with pytest.raises(SystemExit):
        main([*args, "--action-weights", "1,1,1"])
    assert "expected 7 comma-separated weights" in capsys.readouterr().err
    ppo = [
        "train",
        "--stage",
        "ppo",
        "--init",
        str(run / "policy.pt"),
        "--out",
        str(tmp_path / "p"),
    ]
    assert main([*ppo, "--action-weights", "1,1,1,4,4,4,1", *TINY_PPO]) == 2
    assert "--action-weights is for --stage dagger" in capsys.readouterr().err


def test_train_teacher_turn_after_flag(tmp_path, capsys):
    """``--teacher-turn-after`` reaches the run's config and the teacher that labels."""
    from hiddenkin.learning.config import config_from_dict
    from hiddenkin.learning.wrapper import BeliefVecEnv

    run = tmp_path / "run"
    args = ["train", "--out", str(run), "--iterations", "1", *TINY, "--teacher", "state"]
    assert main([*args, "--teacher-turn-after", "0.2"]) == 0
    cfg = json.loads((run / "config.json").read_text())
    assert cfg["teacher_turn_after"] == 0.2
    conf = config_from_dict(cfg)
    env = BeliefVecEnv(conf, seed=0, teacher="config")
    try:
        assert env.teacher.params.turn_after == 0.2
    finally:
        env.close()
    assert main([*args, "--teacher-turn-after", "-1", "--out", str(tmp_path / "b")]) == 2
    assert "teacher_turn_after must be >= 0" in capsys.readouterr().err
    bad = [*args, "--teacher", "scripted", "--teacher-turn-after", "0.2"]
    assert main([*bad, "--out", str(tmp_path / "c")]) == 2
    assert "parameter of the 'state' teacher" in capsys.readouterr().err


def test_train_stage_ppo_fine_tunes_a_distilled_student(tmp_path, capsys):
    """``--stage ppo --init``: the fine-tuned policy, the reward terms in its progress, a
    resume; ``--init`` without ``--stage ppo`` and a student of another method refused."""
    dag = tmp_path / "dagger"
    assert main(["train", "--out", str(dag), "--iterations", "1", *TINY]) == 0
    ppo = tmp_path / "ppo"
    args = ["train", "--stage", "ppo", "--init", str(dag / "policy.pt"), "--out", str(ppo)]
    args += ["--reward-scale", "0.01"]
    assert main([*args, "--iterations", "1", *TINY_PPO]) == 0
    assert main([*args, "--iterations", "2", "--resume", *TINY_PPO]) == 0
    assert "trained 2 iterations" in capsys.readouterr().out
    rows = [json.loads(r) for r in (ppo / "progress.jsonl").read_text().splitlines()]
    assert len(rows) == 2 and {"reward", "Reward/info_gain", "value"} <= set(rows[-1])
    meta = json.loads((ppo / "meta.json").read_text())
    assert meta["init"]["path"].endswith("policy.pt")
    saved = json.loads((ppo / "config.json").read_text())
    assert saved["stage"] == "ppo" and saved["ppo"]["reward_scale"] == 0.01
    assert main(["train", "--out", str(tmp_path / "x"), "--init", "shipped", *TINY]) == 2
    assert "for --stage ppo" in capsys.readouterr().err
    bad = ["train", "--stage", "ppo", "--method", "partmanip", "--init", str(dag / "policy.pt")]
    assert main([*bad, "--out", str(tmp_path / "y"), "--iterations", "1", *TINY_PPO]) == 2
    assert "method='ours'" in capsys.readouterr().err


def test_bench_train_measures_both_wrappers():
    from hiddenkin.benchmarks.train import measure

    r = measure(num_envs=2, steps=6, chunks=1)
    assert r["belief_step_ms"] > 0 and r["no_belief_step_ms"] > 0
    assert "belief_overhead" in r


def test_eval_manipulation_trains_its_students(tmp_path, capsys):
    """``--train DIR``: the learned rows are trained first (one run per seed), reused on a
    rerun, and a folder holding another method's run is refused."""
    out, runs = tmp_path / "manip", tmp_path / "runs"
    argv = [
        "eval",
        "manipulation",
        "--methods",
        "partmanip",
        "--split",
        "val_drawer",
        "--seeds",
        "1",
        "--limit",
        "1",
        "--robot",
        "gripper",
        "--steps",
        "4",
        "--out",
        str(out),
        "--train",
        str(runs),
        "--train-iterations",
        "1",
        "--train-workers",
        "1",
    ]
    assert main(argv) == 0
    text = capsys.readouterr().out
    assert "1/1 trained" in text and "trainings" in text
    assert (runs / "partmanip_s0" / "policy.pt").is_file()
    assert (runs / "partmanip_s0" / "train.log").read_text().count("it 1/1") == 1
    recs = [json.loads(x) for f in out.rglob("*.jsonl") for x in f.read_text().splitlines()]
    assert recs and {r["method"] for r in recs} == {"partmanip"}
    assert main(argv) == 0
    assert "1/1 reused" in capsys.readouterr().out
    # a folder that holds another method's run is not silently reused for this one
    (runs / "partmanip_s0").rename(runs / "ours_s0")
    argv[argv.index("partmanip")] = "ours"
    assert main(argv) == 2
    assert "holds a run with method='partmanip'" in capsys.readouterr().err
