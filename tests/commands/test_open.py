"""``hiddenkin open`` end to end with tiny budgets (expert, flow-following, the shipped
student), its bad input, and ``eval manipulation --objects-file``."""

import json
import re
import shlex
from pathlib import Path

import pytest

from hiddenkin.cli import main
from hiddenkin.commands.own_object import JSON_KEYS

ROOT = Path(__file__).parents[2]
DATA = ROOT / "tests" / "data" / "user"
CABINET = str(DATA / "cabinet.xml")


def _run(capsys, *argv: str) -> tuple[int, str, str]:
    try:
        rc = main(list(argv))
    except SystemExit as e:  # argparse usage errors
        rc = int(e.code)
    cap = capsys.readouterr()
    return rc, cap.out, cap.err


def _lines(out: str) -> list[dict]:
    return [json.loads(line) for line in out.splitlines() if line.startswith("{")]


def test_expert_opens_the_cabinet_door(capsys, tmp_path):
    out = tmp_path / "report"
    rc, stdout, err = _run(
        capsys, "open", CABINET, "--joint", "door_hinge", "--method", "expert",
        "--seeds", "2", "--steps", "150", "--out", str(out), "--json",
    )  # fmt: skip
    assert rc == 0, err
    lines = _lines(stdout)
    assert [r["seed"] for r in lines] == [0, 1]
    assert all(tuple(r) == JSON_KEYS for r in lines)
    assert all(r["success"] and r["type"] == "revolute" for r in lines), lines
    assert lines[0]["object"] == "cabinet-door_hinge" and lines[0]["method"] == "expert"
    assert "door_bar" in err  # the handle it chose is said
    names = sorted(p.name for p in out.iterdir())
    assert names == ["cloud_s0.png", "cloud_s1.png", "opening.csv", "opening.png", "summary.json"]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["object"]["handle"] == "door_bar"
    assert summary["estimation"]["success_rate"] == 1.0
    assert summary["estimation"]["type_accuracy"] == 1.0
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".")]  # no leftovers


def test_flow_following_and_the_student_run_on_a_drawer(capsys, tmp_path):
    for method in ("flow-following", "ours"):
        rc, stdout, err = _run(
            capsys, "open", str(DATA / "side_drawer.xml"), "--joint", "tray_slide",
            "--method", method, "--steps", "6", "--out", str(tmp_path / method), "--json",
        )  # fmt: skip
        assert rc == 0, err
        (line,) = _lines(stdout)
        assert line["method"] == method and line["steps"] == 6
        assert line["opening_range"] == pytest.approx(0.35)
        assert len(line["type_probs"]) == 3
        assert (tmp_path / method / "summary.json").exists()


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--joint", "nope"], r"no joint 'nope'; its hinge and slide joints"),
        (["--joint", "float"], "is a free joint"),
        (["--joint", "door_hinge", "--handle", "drawer_pull"], "not in the subtree"),
        (["--joint", "door_hinge", "--pose", "3,0,0,3.14"], "out of reach"),
        (["--joint", "door_hinge", "--pose", "1,2"], "x,y,z,yaw"),
        (["--joint", "door_hinge", "--rerun", "x.rrd"], "rerun-sdk"),
    ],
)
def test_bad_input_is_one_line_and_writes_nothing(capsys, tmp_path, argv, message):
    pytest.importorskip("mujoco")
    if "--rerun" in argv:
        try:
            import rerun  # noqa: F401

            pytest.skip("rerun-sdk is installed")
        except ImportError:
            pass
    out = tmp_path / "report"
    rc, _, err = _run(capsys, "open", CABINET, *argv, "--out", str(out), "--steps", "2")
    assert rc == 2
    assert re.search(message, err), err
    assert len(err.strip().splitlines()) == 1, err
    assert list(tmp_path.iterdir()) == []


def test_a_file_that_does_not_parse(capsys, tmp_path):
    bad = tmp_path / "bad.xml"
    bad.write_text("<mujoco><worldbody><body></worldbody></mujoco>")
    rc, _, err = _run(capsys, "open", str(bad), "--joint", "j", "--out", str(tmp_path / "r"))
    assert rc == 2 and "not a valid MJCF file" in err and len(err.strip().splitlines()) == 1
    assert not (tmp_path / "r").exists()


def test_eval_manipulation_objects_file(capsys, tmp_path):
    rc, _, err = _run(
        capsys, "eval", "manipulation", "--objects-file", str(DATA / "objects.json"),
        "--methods", "expert", "--seeds", "1", "--steps", "150", "--out", str(tmp_path),
    )  # fmt: skip
    assert rc == 0, err
    table = (tmp_path / "own_objects.md").read_text()
    assert "| expert | 100.0 | 100.0 | 100.0 | 100.0 | 3 |" in table
    for name in ("cabinet-door_hinge", "cabinet-drawer_slide", "side_drawer-tray_slide"):
        assert f"| {name} | 1/1 |" in table
    recs = [
        json.loads(line)
        for p in sorted((tmp_path / "episodes" / "expert").glob("*.jsonl"))
        for line in p.read_text().splitlines()
    ]
    assert {r["split"] for r in recs} == {"own"}
    rc, _, err = _run(capsys, "eval", "manipulation", "--split", "own", "--out", str(tmp_path))
    assert rc == 2 and "--objects-file" in err


def test_readme_example_command_runs(capsys, tmp_path):
    text = (ROOT / "README.md").read_text()
    section = text.split("## Your own object", 1)[1].split("\n## ", 1)[0]
    xml = re.search(r"```xml\n(.*?)```", section, re.S).group(1)
    cmd = shlex.split(re.search(r"^hiddenkin open .*$", section, re.M).group(0), comments=True)
    path = tmp_path / cmd[2]
    path.write_text(xml)
    argv = [str(path) if a == cmd[2] else a for a in cmd[1:]]
    rc, stdout, err = _run(capsys, *argv, "--method", "expert", "--steps", "150",
                           "--out", str(tmp_path / "r"))  # fmt: skip
    assert rc == 0, err
    assert re.search(r"opened (\d)/\1;", stdout), stdout


def test_a_urdf_folder_opens_with_a_named_handle(capsys, tmp_path):
    from hiddenkin.assets import load_split
    from hiddenkin.assets.io import to_urdf

    src = load_split("train_drawer", 1)[0]
    to_urdf(src, tmp_path / "drawer")
    joint = src.target_joint.split("/", 1)[1]
    handle = src.handle_geom.split("/", 1)[1]
    rc, stdout, err = _run(
        capsys, "open", str(tmp_path / "drawer"), "--joint", joint, "--handle", handle,
        "--method", "expert", "--steps", "150", "--out", str(tmp_path / "r"), "--json",
    )  # fmt: skip
    assert rc == 0, err
    (line,) = _lines(stdout)
    assert line["success"] and line["type"] == "prismatic"
    assert f"named: drawer/{handle}" in err


def test_open_with_the_ur6_and_its_student_check(capsys, tmp_path):
    """An arm opens the cabinet with the expert; the shipped (Franka) student is refused
    on it with one line naming both robots; a bad arm file is one line too."""
    argv = ["open", CABINET, "--joint", "door_hinge", "--robot", "ur6", "--steps", "150"]
    rc, stdout, err = _run(
        capsys, *argv, "--method", "expert", "--out", str(tmp_path / "a"), "--json"
    )
    assert rc == 0, err
    assert _lines(stdout)[0]["success"]
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["robot"] == "ur6"
    rc, _, err = _run(capsys, *argv, "--out", str(tmp_path / "b"))
    assert rc == 2 and "trained on robot franka, not ur6" in err
    rc, _, err = _run(capsys, *argv[:-4], "--robot", str(tmp_path / "none.xml"))
    assert rc == 2 and err.count("\n") == 1 and "does not exist" in err
