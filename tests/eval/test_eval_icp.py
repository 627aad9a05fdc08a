"""``hiddenkin eval estimation --tracker icp``: the harness on tracks of the RGB-D path."""

from __future__ import annotations

import json

import numpy as np
import pytest

pytest.importorskip("mujoco")
pytest.importorskip("small_gicp")


def _needs_rendering():
    from hiddenkin.envs.task import rendering_available

    if not rendering_available():
        pytest.skip("needs MUJOCO_GL=egl/osmesa or a display")


def test_rendered_tracks_follow_the_part():
    """Tracks from the rendered depth move with the drawer as its joint is set."""
    _needs_rendering()
    from hiddenkin.eval.harness import HarnessConfig, _make_env, split_objects
    from hiddenkin.perception.live import LiveTrackConfig, RenderedTracks
    from hiddenkin.perception.record import RecordConfig
    from hiddenkin.perception.track import TrackConfig

    env = _make_env(split_objects("train", "drawer", 1), HarnessConfig(steps=5))
    src = RenderedTracks(LiveTrackConfig(RecordConfig(width=160, height=120), TrackConfig(80)))
    try:
        env.reset(seed=0, options={"object_index": 0})
        first = src.start(env, np.random.default_rng(0))
        assert first.shape == (80, 3) and np.isfinite(first).all()
        scene = env.scene
        jw = scene.joint_world()
        for q in (0.02, 0.05, 0.08):
            scene.data.qpos[scene.target_qpos_adr] = q
            scene.forward()
            now = src.step(env)
        ok = np.isfinite(now).all(1)
        assert ok.mean() > 0.5
        shift = np.median(now[ok] - first[ok], 0)
        # within 1.5 cm of 8 cm along the true axis (depth noise, calibration bias)
        assert np.linalg.norm(shift - 0.08 * np.asarray(jw.axis)) < 0.015
        assert 0 < src.registration_sigma < 0.01
    finally:
        src.close()
        env.close()


def test_eval_estimation_icp_end_to_end(tmp_path, capsys):
    _needs_rendering()
    from hiddenkin.cli import main

    argv = ["eval", "estimation", "--split", "train", "--objects", "drawer", "--seeds", "1"]
    argv += ["--methods", "ours", "--limit", "1", "--steps", "12", "--workers", "1"]
    argv += ["--tracker", "icp", "--icp-size", "160x120", "--icp-points", "100"]
    assert main([*argv, "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    assert "1/1 episodes" in out
    path = tmp_path / "ours_train_drawer_s0_icp.jsonl"
    (rec,) = [json.loads(x) for x in path.read_text().splitlines()]
    assert rec["tracker"] == "icp" and rec["steps"] == 12
    assert rec["estimate"]["type"] in ("revolute", "prismatic", "fixed")
    assert not (tmp_path / "ours_train_drawer_s0.jsonl").exists()
    md = (tmp_path / "table.md").read_text()
    assert "| Drawer | Ours (icp tracks) |" in md
    # a bad tracker and a bad image size are errors naming the flag
    with pytest.raises(SystemExit):
        main([*argv[:-6], "--tracker", "nope", "--out", str(tmp_path)])
    assert "--tracker" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main([*argv[:-4], "--icp-size", "8x8", "--out", str(tmp_path)])
    assert "--icp-size" in capsys.readouterr().err


def test_harness_refuses_a_tracker_without_a_source(tmp_path):
    from hiddenkin.eval.harness import run_estimation

    with pytest.raises(ValueError, match="--tracker icp needs a track source"):
        run_estimation("wang", "train", "drawer", 0, limit=1, out_dir=tmp_path, tracker="icp")
    with pytest.raises(ValueError, match="--tracker must be one of"):
        run_estimation("wang", "train", "drawer", 0, limit=1, out_dir=tmp_path, tracker="x")


def test_table_keeps_tracker_rows_apart(tmp_path):
    from hiddenkin.eval.harness import row_name
    from hiddenkin.eval.table import aggregate, to_markdown

    base = {"kind": "door", "method": "ours", "split": "val", "seed": 0, "asr20": True}
    recs = [
        {**base, "type_correct": True, "asr10": True},
        {**base, "type_correct": False, "asr10": False, "tracker": "icp"},
    ]
    assert [row_name(r) for r in recs] == ["ours", "ours (icp tracks)"]
    cells = aggregate(recs)
    assert cells[("door", "ours", "val", "type_correct")].mean == 100.0
    assert cells[("door", "ours (icp tracks)", "val", "type_correct")].mean == 0.0
    md = to_markdown(cells)
    assert md.index("| Door | Ours |") < md.index("| Door | Ours (icp tracks) |")


def test_a_camera_that_does_not_see_the_part_gives_nan_tracks(monkeypatch):
    """A placed camera that sees none of the target part in the first frame: the episode's
    tracks are all NaN (no evidence) instead of the run stopping."""
    _needs_rendering()
    import hiddenkin.perception.live as live
    from hiddenkin.eval.harness import HarnessConfig, _make_env, split_objects
    from hiddenkin.perception.record import RecordConfig
    from hiddenkin.perception.track import TrackConfig

    monkeypatch.setattr(live, "render_mask", lambda seg, model, ids: np.zeros(seg.shape[:2], bool))
    env = _make_env(split_objects("train", "drawer", 1), HarnessConfig(steps=3))
    src = live.RenderedTracks(
        live.LiveTrackConfig(RecordConfig(width=160, height=120), TrackConfig(50))
    )
    try:
        env.reset(seed=0, options={"object_index": 0})
        first = src.start(env, np.random.default_rng(0))
        assert src.blind and first.shape == (50, 3) and np.isnan(first).all()
        assert np.isnan(src.step(env)).all() and src.registration_sigma == 0.0
    finally:
        src.close()
        env.close()


def test_eval_estimation_depth_sensor_flag(tmp_path, capsys):
    """``--depth-sensor`` reaches the ICP path's camera; elsewhere, or misnamed, it is an
    error naming the problem."""
    from hiddenkin.cli import main
    from hiddenkin.commands.eval import icp_tracks
    from hiddenkin.sim.depth_sensor import DepthSensorModel

    src = icp_tracks((160, 120), 50, "gripper", "d455")
    assert src.config.camera.sensor == DepthSensorModel.d455()
    argv = ["eval", "estimation", "--split", "train", "--objects", "drawer", "--seeds", "1"]
    argv += ["--methods", "ours", "--limit", "1", "--workers", "1", "--out", str(tmp_path)]
    assert main([*argv, "--depth-sensor", "d455"]) == 2
    assert "--depth-sensor is for --tracker icp" in capsys.readouterr().err
    assert main([*argv, "--tracker", "icp", "--depth-sensor", "kinect"]) == 2
    assert "unknown depth sensor preset 'kinect'" in capsys.readouterr().err
