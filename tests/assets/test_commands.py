"""Smoke runs of ``hiddenkin assets generate|show|list`` with tiny budgets."""

from __future__ import annotations

import json
from pathlib import Path

import mujoco
import pytest

from hiddenkin.assets import load_urdf_folder
from hiddenkin.cli import main


@pytest.mark.parametrize("split", ["train_drawer", "riddle"])
def test_generate(split: str, tmp_path: Path, capsys) -> None:
    preview = ["--preview", "1"] if split == "riddle" else []
    assert (
        main(
            [
                "assets",
                "generate",
                "--split",
                split,
                "--out",
                str(tmp_path),
                "--limit",
                "2",
                *preview,
            ]
        )
        == 0
    )
    index = json.loads((tmp_path / "index.json").read_text())
    assert index["split"] == split and len(index["objects"]) == 2
    for entry in index["objects"]:
        folder = tmp_path / entry["name"]
        m = mujoco.MjModel.from_xml_path(str(folder / "object.xml"))
        meta = json.loads((folder / "meta.json").read_text())
        assert m.joint(meta["target_joint"]).id >= 0
        back = load_urdf_folder(folder / "urdf", meta["target_link"])
        assert back.joint.type.name.lower() == meta["joint"]["type"]
    assert "2/2" in capsys.readouterr().err


@pytest.mark.parametrize("backend", ["matplotlib", "auto"])
def test_show(backend: str, tmp_path: Path) -> None:
    # "auto" renders offscreen when MUJOCO_GL=egl was set before mujoco's import (make
    # test does), and falls back to matplotlib otherwise; both must write a PNG.
    out = tmp_path / "pic.png"
    assert (
        main(
            [
                "assets",
                "show",
                "--split",
                "riddle",
                "--index",
                "55",
                "--out",
                str(out),
                "--backend",
                backend,
            ]
        )
        == 0
    )
    assert out.read_bytes()[:4] == b"\x89PNG"


def test_show_bad_index(tmp_path: Path) -> None:
    assert (
        main(
            [
                "assets",
                "show",
                "--split",
                "val_door",
                "--index",
                "63",
                "--out",
                str(tmp_path / "x.png"),
            ]
        )
        == 2
    )


def test_list(capsys) -> None:
    assert main(["assets", "list", "--split", "val_drawer"]) == 0
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 40
    assert json.loads(lines[0])["kind"] == "drawer"


def test_stats(tmp_path: Path, capsys) -> None:
    assert (
        main(["assets", "stats", "--split", "riddle", "--out", str(tmp_path), "--limit", "60"]) == 0
    )
    st = json.loads((tmp_path / "stats.json").read_text())
    assert st["objects"] == 60 and sum(st["edits"].values()) == 60
    assert sum(st["joint_types"].values()) == 60
    assert (tmp_path / "stats.png").read_bytes()[:4] == b"\x89PNG"
