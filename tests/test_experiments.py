"""experiments/: every module imports without running anything, rows resolve through the
results manifest (or say how to train them), and the cheapest diagnostic runs end to end."""

import importlib
import pkgutil
from pathlib import Path

import pytest

import experiments
from experiments.common import (
    Row,
    checkpoint_path,
    harness_row,
    parse_row_checkpoints,
    row_checkpoints,
)
from hiddenkin.learning.policy import shipped_policy_path

_FOUND = list(pkgutil.walk_packages(experiments.__path__, prefix="experiments."))
MODULES = sorted(m.name for m in _FOUND)
SHARED = ("common", "rows", "episodes")
SCRIPTS = sorted(m.name for m in _FOUND if not m.ispkg and m.name.rsplit(".", 1)[1] not in SHARED)


def test_every_module_is_found():
    sliders = {"focus", "probe"}
    edge_handles = {"fit", "holdswap", "lead", "norot", "phases", "takeover", "threshold"}
    teachers = {"rate"}
    assert {m.rsplit(".", 1)[1] for m in SCRIPTS} == sliders | edge_handles | teachers
    assert "experiments.edge_handles.episodes" in MODULES


@pytest.mark.parametrize("name", MODULES)
def test_module_imports_and_has_a_main(name, capsys):
    mod = importlib.import_module(name)
    assert mod.__doc__
    if name in SCRIPTS:
        assert callable(mod.main)
    assert capsys.readouterr().out == ""  # no work at import time


@pytest.mark.parametrize("name", SCRIPTS)
def test_help(name, capsys):
    with pytest.raises(SystemExit) as e:
        importlib.import_module(name).main(["--help"])
    assert e.value.code == 0
    assert f"python -m {name}" in capsys.readouterr().out


def test_outputs_default_to_results():
    from experiments.edge_handles import holdswap
    from experiments.sliders import focus

    root = Path(__file__).resolve().parents[1]
    assert focus.OUT == root / "results/manipulation_cpu/sliders/focus.md"
    assert holdswap.OUT == root / "results/manipulation_cpu/edge_handles/holdswap.md"


def test_harness_rows():
    assert harness_row("ours") == "ours"
    assert harness_row("ours-stall8-ppo") == "ours@stall8-ppo"
    assert harness_row("nap-wo-post") == "nap-wo-post"
    assert harness_row("partmanip-sliders24") == "partmanip@sliders24"
    assert harness_row("ours@stall8") == "ours@stall8"
    with pytest.raises(ValueError):
        harness_row("stall8")


def test_rows_resolve_through_the_manifest():
    got = row_checkpoints([Row("ours"), Row("partmanip")])
    assert got["ours"][0].resolve() == shipped_policy_path().resolve()
    assert [p.name for p in got["partmanip"]] == [f"partmanip_s{s}.pt" for s in range(3)]
    assert all(p.is_file() for ps in got.values() for p in ps)


def test_a_row_without_checkpoints_names_the_training_command():
    with pytest.raises(SystemExit) as e:
        row_checkpoints([Row("ours-stall8-ppo")])
    text = str(e.value)
    assert "hiddenkin train --recipe ours-stall8 --seed N" in text
    assert "hiddenkin train --recipe ours-stall8-ppo --seed N" in text
    assert "--init runs/ours-stall8_sN/policy.pt" in text
    assert "--checkpoint ROW=" in text


def test_given_checkpoints_replace_the_recipe(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    (run / "policy.pt").write_bytes(b"")
    given = parse_row_checkpoints([f"ours@stall8={run},shipped"])
    got = row_checkpoints([Row("ours-stall8")], given, seeds=(0, 1))
    assert got["ours-stall8"] == [run / "policy.pt", shipped_policy_path()]
    with pytest.raises(SystemExit, match="no checkpoint"):
        checkpoint_path(tmp_path / "missing.pt")


def test_focus_stops_before_any_work_without_checkpoints(tmp_path):
    from experiments.sliders import focus

    out = tmp_path / "focus.md"
    with pytest.raises(SystemExit, match="hiddenkin train --recipe ours-sliders24"):
        focus.main(["ours", "ours-sliders24", "--out", str(out), "--episodes", str(tmp_path)])
    assert not out.exists()


def test_phases_end_to_end(capsys):
    """The cheapest diagnostic: the shipped student, one drawer, three steps."""
    from experiments.edge_handles import phases

    name = "cab_drawer_f070_s300010"
    phases.main(["shipped", "val_drawer", name, "0", "--steps", "3"])
    out = capsys.readouterr().out.strip().splitlines()
    assert len(out) == 1 and out[0].startswith(f"{name} edge {{")
    assert "seq" in out[0]


def test_fit_end_to_end(tmp_path):
    """fit reads a DAgger run's buffer (the resumable checkpoint's format) and its policy."""
    pytest.importorskip("rsl_rl")
    from experiments.edge_handles.fit import fit
    from hiddenkin.learning.runner import DaggerRunner
    from tests.eval.test_manipulation import _tiny_cfg

    cfg = _tiny_cfg()
    runner = DaggerRunner(cfg, tmp_path / "run")
    try:
        runner.learn()
    finally:
        runner.close()
    lines = fit(tmp_path / "run")
    assert [line.split()[0] for line in lines] == ["all", "closing", "open"]
    assert lines[0].split()[1] == "n=" and lines[0].split()[2] == "8"
    with pytest.raises(SystemExit, match="no DAgger run folder"):
        fit(tmp_path)
