"""The student-beside-teacher diagnostic: its phases, its sums, and a tiny CLI run."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hiddenkin.eval.imitation import (
    PHASES,
    _accumulate,
    _empty,
    phase_of,
    summarise,
)


def test_phases_follow_the_teachers_gripper():
    assert phase_of(0.5, False) == "reach"
    assert phase_of(-0.5, False) == "held"
    assert phase_of(-0.5, True) == "held"
    assert phase_of(0.5, True) == "retake"


def test_sums_against_a_direct_computation():
    rng = np.random.default_rng(0)
    labels = rng.uniform(-1, 1, (50, 7))
    acts = labels + rng.normal(0, 0.08, (50, 7))
    acc = _empty()
    for lab, a in zip(labels, acts, strict=True):
        _accumulate(acc, lab, a)
    rec = {"phases": {p: (acc if p == "held" else _empty()) for p in PHASES}, "success": True}
    s = summarise([rec])["held"]
    err = acts - labels
    assert s["steps"] == 50
    assert math.isclose(s["mse"], float(np.mean(err**2)), rel_tol=1e-9)
    assert math.isclose(s["mse_t"], float(np.mean(err[:, :3] ** 2)), rel_tol=1e-9)
    assert math.isclose(s["agree"], 100 * float(np.mean(np.all(np.abs(err) <= 0.1, 1))))
    assert math.isclose(s["grip"], 100 * float(np.mean((acts[:, 6] > 0) == (labels[:, 6] > 0))))
    moving = np.linalg.norm(labels[:, :3], axis=1) >= 0.1
    cos = np.sum(labels[:, :3] * acts[:, :3], 1) / (
        np.linalg.norm(labels[:, :3], axis=1) * np.linalg.norm(acts[:, :3], axis=1)
    )
    assert math.isclose(s["cos"], float(cos[moving].mean()), rel_tol=1e-9)
    # a phase without a step is NaN, never a number that could be read as a result
    assert math.isnan(summarise([rec])["reach"]["mse"])


def test_a_perfect_student_agrees_everywhere():
    acc = _empty()
    lab = np.array([0.5, -0.2, 0.1, 0.0, 0.0, 0.3, -1.0])
    _accumulate(acc, lab, lab.copy())
    s = summarise([{"phases": {"reach": _empty(), "held": acc, "retake": _empty()}, "success": 1}])
    assert s["held"]["agree"] == 100 and s["held"]["mse"] == 0 and math.isclose(s["held"]["cos"], 1)


def test_cli_tiny_run(tmp_path, capsys):
    from hiddenkin.cli import main

    out = tmp_path / "imit"
    tiny = ["eval", "imitation", "--split", "val_drawer", "--limit", "1", "--steps", "12"]
    assert main([*tiny, "--executor", "teacher,student", "--out", str(out)]) == 0
    table = (out / "table.md").read_text()
    assert "| ours | teacher | val drawers | 1 |" in table
    assert "| ours | student | val drawers | 1 |" in table
    assert (out / "imitation.png").stat().st_size > 1000
    # resumable: a rerun runs nothing again
    before = sorted(p.read_text() for p in (out / "episodes").glob("*.jsonl"))
    assert main([*tiny, "--out", str(out)]) == 0
    assert sorted(p.read_text() for p in (out / "episodes").glob("*.jsonl")) == before


def test_a_diagnostic_row_and_bad_executor(tmp_path):
    from hiddenkin.cli import main
    from hiddenkin.eval.imitation import run_imitation

    out = tmp_path / "imit"
    tiny = ["eval", "imitation", "--split", "val_drawer", "--limit", "1", "--steps", "8"]
    row = ["--methods", "ours@true-joint", "--executor", "teacher"]
    assert main([*tiny, *row, "--out", str(out)]) == 0
    assert "| ours@true-joint | teacher | val drawers | 1 |" in (out / "table.md").read_text()
    # the belief's teacher's student, labelled and driven by the state teacher
    out2 = tmp_path / "imit_state"
    row = ["--methods", "ours-bt", "--executor", "teacher", "--teacher", "state"]
    assert main([*tiny, *row, "--out", str(out2)]) == 0
    recs = [json.loads(x) for f in (out2 / "episodes").glob("*.jsonl") for x in f.open()]
    assert recs and all(r["teacher"] == "state" and r["row"] == "ours-bt" for r in recs)
    with pytest.raises(ValueError, match="--executor"):
        run_imitation(["ours"], ["val_drawer"], 1, 1, tmp_path / "x", ["expert"])
