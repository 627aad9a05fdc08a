import json

import numpy as np
import pytest

from hiddenkin.cli import main
from hiddenkin.perception.bag import DEFAULT_TOPICS, open_bag, write_bag
from hiddenkin.perception.sequence import SequenceError, open_sequence


def test_track_and_estimate_folder(door_folder, tmp_path, capsys):
    out = tmp_path / "tracks.npz"
    assert (
        main(
            [
                "track",
                str(door_folder),
                "--out",
                str(out),
                "--points",
                "500",
                "--plot",
                str(tmp_path / "t.png"),
            ]
        )
        == 0
    )
    text = capsys.readouterr().out
    assert "fitness" in text and "inlier rmse" in text and out.exists()
    assert (tmp_path / "t.png").exists()
    assert main(["estimate", str(door_folder), "--particles", "100"]) == 0
    est = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert est["type"] == "revolute"


def test_cli_errors(door_folder, tmp_path, capsys):
    assert main(["track", str(tmp_path / "nope"), "--out", str(tmp_path / "t.npz")]) == 2
    assert "no sequence folder" in capsys.readouterr().err
    assert (
        main(
            [
                "track",
                str(door_folder),
                "--out",
                str(tmp_path / "t.npz"),
                "--mask-from",
                "handle-pixel",
                "abc",
            ]
        )
        == 2
    )
    assert "--mask-from handle-pixel expects X,Y" in capsys.readouterr().err
    assert (
        main(
            [
                "track",
                str(door_folder),
                "--out",
                str(tmp_path / "t.npz"),
                "--mask-from",
                "sam2",
                "80,60",
            ]
        )
        == 2
    )
    assert "--sam2-checkpoint" in capsys.readouterr().err


def test_bag_roundtrip_and_missing_topic(door_folder, tmp_path, capsys):
    pytest.importorskip("rosbags")
    seq = open_sequence(door_folder)
    path = write_bag(seq, tmp_path / "door.bag")
    bag = open_bag(path, *DEFAULT_TOPICS)
    assert len(bag) == len(seq)
    assert bag.intrinsics == seq.intrinsics
    assert np.allclose(bag.camera_pose, seq.camera_pose, atol=1e-6)
    for t in (0, 5):
        assert (bag.color(t) == seq.color(t)).all()
        assert (bag.depth_raw(t) == seq.depth_raw(t)).all()
    assert (bag.mask(0) == seq.mask(0)).all()
    with pytest.raises(SequenceError, match="--depth-topic"):
        open_bag(path, DEFAULT_TOPICS[0], "/depth", DEFAULT_TOPICS[2])
    assert (
        main(
            [
                "track",
                str(path),
                "--out",
                str(tmp_path / "t.npz"),
                "--points",
                "300",
                "--color-topic",
                "/rgb",
            ]
        )
        == 2
    )
    assert "no topic '/rgb' (--color-topic)" in capsys.readouterr().err
    assert main(["track", str(path), "--out", str(tmp_path / "t.npz"), "--points", "300"]) == 0
