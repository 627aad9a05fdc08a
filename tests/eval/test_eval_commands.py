"""CLI smoke test: hiddenkin eval estimation with one object, one seed, short episodes."""

from __future__ import annotations

import json

from hiddenkin.cli import main


def test_eval_estimation_smoke(tmp_path, capsys):
    rc = main(
        [
            "eval",
            "estimation",
            "--split",
            "train",
            "--objects",
            "drawer",
            "--seeds",
            "1",
            "--methods",
            "wang",
            "--limit",
            "1",
            "--steps",
            "6",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "1/1 episodes" in out and "ETA" in out
    assert (tmp_path / "wang_train_drawer_s0.jsonl").exists()
    assert (tmp_path / "wang_train_drawer_s0.png").exists()
    md = (tmp_path / "table.md").read_text()
    assert "| Drawer | Wang et al." in md
    assert (tmp_path / "table.tex").read_text().startswith(r"\begin{table*}")


def test_eval_estimation_on_an_arm(tmp_path, capsys):
    argv = ["eval", "estimation", "--split", "val", "--objects", "drawer", "--seeds", "1"]
    argv += ["--methods", "ours", "--limit", "1", "--steps", "40", "--robot", "ur6"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    rec = json.loads((tmp_path / "ours_val_drawer_s0.jsonl").read_text().splitlines()[0])
    assert rec["robot"] == "ur6"
    capsys.readouterr()
    bad = [*argv[:-2], "--robot", "ur6", "--ee-site", "tool0", "--out", str(tmp_path / "x")]
    assert main(bad) == 2
    assert "has no site 'tool0'" in capsys.readouterr().err


def test_eval_estimation_bad_method(tmp_path, capsys):
    rc = main(["eval", "estimation", "--methods", "nope", "--limit", "1", "--out", str(tmp_path)])
    assert rc == 2
    assert "unknown method" in capsys.readouterr().err


def test_eval_estimation_parallel_workers(tmp_path, capsys):
    rc = main(
        [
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
            "1",
            "--steps",
            "4",
            "--workers",
            "2",
            "--out",
            str(tmp_path),
        ]
    )
    assert rc == 0
    out = capsys.readouterr().out
    assert "2 runs on 2 worker processes" in out and "2/2 episodes" in out
    for m in ("wang", "prior-only"):
        assert (tmp_path / f"{m}_train_drawer_s0.jsonl").exists()
        assert (tmp_path / f"{m}_train_drawer_s0.png").exists()
    assert "| Drawer | Wang et al." in (tmp_path / "table.md").read_text()
