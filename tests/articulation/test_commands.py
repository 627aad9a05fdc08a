"""End-to-end smoke runs of the articulation commands with tiny budgets."""

import json

import numpy as np
import pytest

from hiddenkin.cli import main


def test_synth_then_estimate(tmp_path, capsys):
    tracks = tmp_path / "t.npz"
    assert (
        main(
            [
                "synth-tracks",
                "--out",
                str(tracks),
                "--type",
                "revolute",
                "--steps",
                "8",
                "--points",
                "150",
                "--seed",
                "3",
            ]
        )
        == 0
    )
    capsys.readouterr()
    plot = tmp_path / "est.png"
    assert main(["estimate", str(tracks), "--particles", "60", "--plot", str(plot)]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"type", "type_probs", "axis", "pivot", "entropy", "steps"} <= set(out)
    assert out["type"] == "revolute" and out["steps"] == 8 and len(out["entropy"]) == 9
    assert out["status"] == "ok" and out["frames_used"] == 8 and out["points_used"] > 50
    assert plot.stat().st_size > 1000
    assert abs(sum(out["type_probs"].values()) - 1) < 1e-5


def test_estimate_reports_bad_input(tmp_path, capsys):
    assert main(["estimate", str(tmp_path / "missing.npz")]) == 2
    assert "no tracks file" in capsys.readouterr().err
    bad = tmp_path / "bad.npz"
    np.savez(bad, points=np.zeros((5, 3)))
    assert main(["estimate", str(bad)]) == 2
    assert "(T+1, M, 3)" in capsys.readouterr().err
    inf = tmp_path / "inf.npz"
    pts = np.random.default_rng(0).normal(size=(3, 20, 3))
    pts[1, 0, 0] = np.inf
    np.savez(inf, points=pts)
    assert main(["estimate", str(inf)]) == 2
    assert "NaN" in capsys.readouterr().err
    wrong = tmp_path / "w.npz"
    np.savez(wrong, other=np.zeros(3))
    assert main(["estimate", str(wrong)]) == 2
    assert "'points'" in capsys.readouterr().err


def test_estimate_all_missing_frames_keep_the_prior(tmp_path, capsys):
    rng = np.random.default_rng(1)
    pts = rng.normal(size=(4, 30, 3))
    pts[1:] = np.nan
    f = tmp_path / "m.npz"
    np.savez(f, points=pts)
    assert main(["estimate", str(f), "--particles", "30"]) == 3
    out = json.loads(capsys.readouterr().out)
    assert out["entropy"][0] == pytest.approx(out["entropy"][-1])
    assert out["status"] == "insufficient_points" and out["type"] is None


def test_estimate_uses_object_points_and_handle_cue_for_the_prior(tmp_path, capsys):
    from hiddenkin.articulation.synthetic import SyntheticJoint, TrackNoise, make_tracks
    from hiddenkin.priors.synthetic import synthetic_part

    part = synthetic_part("drawer", seed=4)
    pts = part.obs.part_points[0].double().numpy()
    joint = SyntheticJoint(part.type, part.axis, part.pivot)
    rng = np.random.default_rng(0)
    tracks = make_tracks(pts, joint, np.linspace(0, 0.05, 6), TrackNoise(sigma=0.001), rng)
    f = tmp_path / "drawer.npz"
    np.savez(
        f,
        points=tracks,
        part_points=pts,
        object_points=part.obs.object_points[0].numpy(),
        handle_pos=part.obs.handle_pos[0].numpy(),
        handle_dir=part.obs.handle_dir[0].numpy(),
    )
    assert main(["estimate", str(f), "--prior", "geometric", "--particles", "100"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["type"] == "prismatic"
    axis = np.asarray(out["axis"])
    assert float(axis @ part.axis) > np.cos(np.radians(2))
    bad = tmp_path / "bad.npz"
    np.savez(bad, points=tracks, handle_pos=np.zeros(2))
    assert main(["estimate", str(bad)]) == 2
    assert "handle_pos" in capsys.readouterr().err
