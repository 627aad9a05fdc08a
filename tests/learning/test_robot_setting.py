"""Training and evaluating a student on another arm: ``--recipe ours-ur6``, ``--robot
PATH.xml``, and a student refused on a robot it was not trained on."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.cli import main  # noqa: E402
from hiddenkin.learning.config import EnvSettings  # noqa: E402
from hiddenkin.learning.recipes import get_recipe, recipe_config  # noqa: E402

TINY = [
    "--envs",
    "2",
    "--points",
    "64",
    "--particles",
    "20",
    "--max-objects",
    "1",
    "--episode-length",
    "8",
    "--steps-per-env",
    "4",
    "--updates",
    "1",
    "--save-interval",
    "1",
]


def test_the_recipe_names_the_ur6():
    r = get_recipe("ours-ur6")
    assert r.protocol == "extended" and r.stage == "dagger"
    assert recipe_config(r, 0).env.robot == "ur6"


def test_env_settings_check_the_robot_by_its_string():
    assert EnvSettings(robot="/some/arm.xml?ee_site=tool").robot.endswith("tool")
    with pytest.raises(ValueError, match="franka, gripper, ur6 or an MJCF file"):
        EnvSettings(robot="kuka")


def test_train_two_iterations_on_the_ur6_then_evaluate_on_its_own_robot_only(tmp_path, capsys):
    run = tmp_path / "run"
    argv = ["train", "--recipe", "ours-ur6", "--seed", "0", "--iterations", "2"]
    assert main([*argv, "--out", str(run), *TINY]) == 0
    assert "trained 2 iterations" in capsys.readouterr().out
    assert json.loads((run / "config.json").read_text())["env"]["robot"] == "ur6"
    ev = [
        "eval",
        "manipulation",
        "--methods",
        "ours",
        "--checkpoint",
        f"ours={run / 'policy.pt'}",
        "--split",
        "val_drawer",
        "--seeds",
        "1",
        "--limit",
        "1",
        "--steps",
        "3",
        "--workers",
        "1",
    ]
    assert main([*ev, "--robot", "ur6", "--out", str(tmp_path / "ok")]) == 0
    recs = [json.loads(x) for f in (tmp_path / "ok").rglob("*.jsonl") for x in f.open()]
    assert recs and {r["robot"] for r in recs} == {"ur6"}
    capsys.readouterr()
    assert main([*ev, "--robot", "franka", "--out", str(tmp_path / "no")]) == 2
    err = capsys.readouterr().err
    assert "trained on robot ur6, not franka: a student acts only on its own robot" in err


def test_train_takes_an_arm_file_with_its_site_and_gripper(tmp_path, capsys):
    assert main(["assets", "robot", "--out", str(tmp_path)]) == 0
    path = tmp_path / "ur6.xml"
    run = tmp_path / "run"
    arm = ["--robot", str(path), "--ee-site", "ee", "--gripper-actuators", "finger0,finger1"]
    assert main(["train", "--iterations", "1", "--out", str(run), *arm, *TINY]) == 0
    robot = json.loads((run / "config.json").read_text())["env"]["robot"]
    assert robot == f"{path}?gripper=finger0,finger1"
    capsys.readouterr()
    bad = ["train", "--iterations", "1", "--out", str(tmp_path / "x"), *TINY]
    assert main([*bad, "--robot", str(path), "--ee-site", "tool0"]) == 2
    assert "has no site 'tool0' (its sites: ee)" in capsys.readouterr().err
    assert main([*bad, "--ee-site", "ee"]) == 2
    assert "give --robot PATH.xml" in capsys.readouterr().err
