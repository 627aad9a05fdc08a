"""Smoke runs of `hiddenkin demo` and `hiddenkin env check` with tiny budgets."""

import json

from hiddenkin.cli import main


def test_demo_smoke(tmp_path, capsys):
    out = tmp_path / "demo"
    rc = main(
        [
            "demo",
            "--out",
            str(out),
            "--steps",
            "6",
            "--points",
            "256",
            "--particles",
            "12",
            "--belief-every",
            "3",
        ]
    )
    assert rc == 0
    summary = json.loads((out / "summary.json").read_text())
    assert set(summary["objects"]) == {"original", "edited"}
    o, e = summary["objects"]["original"], summary["objects"]["edited"]
    assert o["looks"] == e["looks"] and o["name"] != e["name"]
    for entry in (o, e):
        assert len(entry["q_curve"]) == 7 and isinstance(entry["success"], bool)
        assert len(entry["belief"]["entropy"]) == 7
        assert len(entry["belief"]["type_probs"][0]) == 3
    for f in summary["files"]:
        assert (out / f).stat().st_size > 0
    assert str(out) in capsys.readouterr().out


def test_demo_without_belief(tmp_path):
    out = tmp_path / "d"
    assert (
        main(
            [
                "demo",
                "--out",
                str(out),
                "--steps",
                "3",
                "--points",
                "128",
                "--no-belief",
                "--robot",
                "franka",
                "--seed",
                "3",
            ]
        )
        == 0
    )
    summary = json.loads((out / "summary.json").read_text())
    assert "belief" not in summary["objects"]["edited"]
    assert "belief.png" not in summary["files"]


def test_env_check_command(capsys):
    # every id is checked in test_registry; here the command itself, on one id
    assert main(["env", "check", "--id", "hiddenkin/OpenDrawer-v0"]) == 0
    out = capsys.readouterr().out
    assert "2/2 environment checks passed" in out
    assert main(["env", "check", "--id", "hiddenkin/Nope-v0"]) == 2
