"""``--rerun FILE.rrd`` on ``track`` and ``estimate``: the recording read back."""

import builtins
import json

import numpy as np
import pytest

from hiddenkin.cli import main

ENTITIES_TRACK = {"/world/cloud", "/world/tracks"}
ENTITIES_BELIEF = {
    "/world/tracks",
    "/world/hypotheses",
    "/world/flow",
    "/belief/entropy",
    "/belief/p_revolute",
    "/belief/p_prismatic",
    "/belief/p_fixed",
}


def _frames(rows):
    return sorted(r["frame"] for r in rows if r.get("frame") is not None)


def test_track_and_estimate_write_recordings(door_folder, tmp_path, capsys):
    pytest.importorskip("rerun")
    from hiddenkin.perception.viz import read_recording

    rrd = tmp_path / "track.rrd"
    args = ["track", str(door_folder), "--out", str(tmp_path / "t.npz"), "--points", "300"]
    assert main([*args, "--rerun", str(rrd)]) == 0
    assert f"wrote {rrd}" in capsys.readouterr().out
    rec = read_recording(rrd)
    assert ENTITIES_TRACK <= set(rec)
    assert _frames(rec["/world/cloud"]) == list(range(6))
    cloud = rec["/world/cloud"][0]
    assert len(cloud["Points3D:positions"]) == len(cloud["Points3D:colors"]) > 500
    assert len(rec["/world/tracks"][0]["Points3D:positions"]) == 300  # frame 0: all seen

    rrd = tmp_path / "est.rrd"
    assert main(["estimate", str(door_folder), "--particles", "60", "--rerun", str(rrd)]) == 0
    est = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    rec = read_recording(rrd)
    assert ENTITIES_TRACK | ENTITIES_BELIEF <= set(rec)
    for e in ENTITIES_BELIEF:
        assert _frames(rec[e]) == list(range(6)), e
    ent = [r["Scalars:scalars"][0] for r in rec["/belief/entropy"]]
    assert ent[-1] == pytest.approx(est["entropy"][-1], rel=1e-6)
    last = {t: rec[f"/belief/p_{t}"][-1]["Scalars:scalars"][0] for t in est["type_probs"]}
    assert last == pytest.approx(est["type_probs"], abs=1e-6)
    hyp = rec["/world/hypotheses"][-1]
    assert 0 < len(hyp["Arrows3D:origins"]) <= 60
    alpha = np.array([c & 0xFF for c in hyp["Arrows3D:colors"]])  # RGBA packed in a u32
    assert alpha.max() == 255 and alpha.min() < 255  # the heaviest opaque, lighter fainter
    flow = np.array(rec["/world/flow"][-1]["Arrows3D:vectors"])
    assert np.isfinite(flow).all() and np.linalg.norm(flow, axis=1).mean() > 0.01


def test_estimate_tracks_file_recording(tmp_path, capsys):
    pytest.importorskip("rerun")
    from hiddenkin.perception.viz import read_recording

    tracks = tmp_path / "t.npz"
    synth = ["synth-tracks", "--out", str(tracks), "--type", "prismatic", "--steps", "4"]
    assert main([*synth, "--points", "80"]) == 0
    rrd = tmp_path / "sub" / "e.rrd"
    assert main(["estimate", str(tracks), "--particles", "30", "--rerun", str(rrd)]) == 0
    capsys.readouterr()
    rec = read_recording(rrd)
    assert "/world/part" in rec and "/world/cloud" not in rec
    assert ENTITIES_BELIEF <= set(rec)
    assert _frames(rec["/belief/entropy"]) == list(range(5))


def test_rerun_flag_errors(door_folder, tmp_path, capsys, monkeypatch):
    tracks = tmp_path / "t.npz"
    out = str(tmp_path / "o.npz")
    assert main(["synth-tracks", "--out", str(tracks), "--steps", "2", "--points", "20"]) == 0
    capsys.readouterr()
    assert main(["estimate", str(tracks), "--rerun", str(tmp_path / "x.txt")]) == 2
    assert "--rerun expects a FILE.rrd" in capsys.readouterr().err
    real_import = builtins.__import__

    def no_rerun(name, *args, **kw):
        if name == "rerun" or name.startswith("rerun."):
            raise ImportError(f"No module named {name!r}")
        return real_import(name, *args, **kw)

    monkeypatch.setattr(builtins, "__import__", no_rerun)
    for argv in (
        ["estimate", str(tracks), "--rerun", str(tmp_path / "x.rrd")],
        ["track", str(door_folder), "--out", out, "--rerun", str(tmp_path / "x.rrd")],
    ):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip()
        assert len(err.splitlines()) == 1 and "pip install 'hiddenkin[viz]'" in err
        assert not (tmp_path / "x.rrd").exists()
    assert not (tmp_path / "o.npz").exists()  # failed before any tracking


def test_demo_writes_a_recording_of_both_episodes(tmp_path, capsys):
    """``hiddenkin demo --rerun``: both episodes of the riddle pair, each under its role,
    with every step's cloud and tracks and the belief after each update."""
    pytest.importorskip("rerun")
    from hiddenkin.perception.viz import read_recording

    out = tmp_path / "demo"
    rrd = out / "demo.rrd"
    argv = ["demo", "--out", str(out), "--steps", "6", "--points", "256"]
    assert main([*argv, "--particles", "12", "--belief-every", "3", "--rerun", str(rrd)]) == 0
    assert "Rerun recording" in capsys.readouterr().out
    summary = json.loads((out / "summary.json").read_text())
    assert "demo.rrd" in summary["files"]
    rec = read_recording(rrd)
    for role in ("original", "edited"):
        steps = len(summary["objects"][role]["q_curve"])
        cloud = rec[f"/{role}/world/cloud"]
        assert _frames(cloud) == list(range(steps))
        assert len(cloud[0]["Points3D:positions"]) == 256
        assert _frames(rec[f"/{role}/world/tracks"]) == list(range(steps))
        # the belief after the prior and after each update (every 3rd frame and the last)
        assert _frames(rec[f"/{role}/belief/entropy"]) == [0, 3, 6]
        ent = [r["Scalars:scalars"][0] for r in rec[f"/{role}/belief/entropy"]]
        want = summary["objects"][role]["belief"]["entropy"]
        assert ent == pytest.approx([want[0], want[3], want[6]], rel=1e-6)
        assert f"/{role}/world/hypotheses" in rec and f"/{role}/world/flow" in rec
