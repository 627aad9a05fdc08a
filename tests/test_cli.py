"""The command line: every sub-command is registered; the ones wired here run."""

import json
import subprocess
import sys

import pytest

from hiddenkin.cli import build_parser, main

COMMANDS = {
    "estimate",
    "synth-tracks",
    "assets",
    "demo",
    "env",
    "expert-eval",
    "prior",
    "eval",
    "bench",
}


def test_every_command_is_registered():
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    assert COMMANDS <= set(sub.choices)


def test_no_command_prints_help(capsys):
    assert main([]) == 2
    assert "COMMAND" in capsys.readouterr().out


def test_expert_eval_smoke(tmp_path):
    out = tmp_path / "expert.json"
    assert (
        main(
            [
                "expert-eval",
                "--split",
                "train_drawer",
                "--limit",
                "1",
                "--max-steps",
                "200",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert out.exists()


def bench_json(target: str, *extra: str) -> dict:
    """``hiddenkin bench TARGET --quick --json`` in a fresh process; its JSON line."""
    proc = subprocess.run(
        [sys.executable, "-m", "hiddenkin.cli", "bench", target, "--quick", "--json", *extra],
        capture_output=True,
        text=True,
        timeout=600,
        check=True,
    )
    return json.loads(proc.stdout.strip().splitlines()[-1])


def test_bench_sim_quick():
    assert {"gripper", "franka"} <= set(bench_json("sim"))


def test_bench_belief_quick():
    res = bench_json("belief")
    for key in (
        "update_ms",
        "naive_ms",
        "speedup",
        "entropy_ms",
        "flow_ms",
        "batched_per_env_ms",
        "step_ratio",
        "update_torch_ms",
        "batched_torch_per_env_ms",
    ):
        assert res[key] > 0
    assert res["backend"] == "fused"


@pytest.mark.bench
def test_bench_belief_speed():
    res = bench_json("belief")
    assert res["speedup"] > 10
    # The compiled kernels must beat the batched torch path they replace on a CPU.
    assert res["fused_over_torch_update"] > 2


def test_bench_accuracy_quick(tmp_path):
    rows = bench_json("accuracy", "--out", str(tmp_path))["rows"]
    assert len(rows) == 4 and all(r["type_accuracy"] >= 0.9 for r in rows)
    assert (tmp_path / "coverage.png").stat().st_size > 1000
