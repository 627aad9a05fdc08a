import json

import numpy as np
import pytest

pytest.importorskip("mujoco")


def test_record_one_sequence(tmp_path):
    from hiddenkin.envs.task import rendering_available

    if not rendering_available():
        pytest.skip("needs MUJOCO_GL=egl/osmesa or a display")
    from hiddenkin.perception.record import RecordConfig, record_split
    from hiddenkin.perception.sequence import open_sequence

    cfg = RecordConfig(width=96, height=72, steps=100, every=10)
    (folder,) = record_split("val_drawer", tmp_path, 1, cfg, log=lambda s: None)
    seq = open_sequence(folder)
    assert len(seq) >= 2 and seq.intrinsics.width == 96
    truth = json.loads((folder / "truth.json").read_text())
    assert truth["joint"]["type"] == "prismatic" and len(truth["q"]) == len(seq)
    assert seq.mask(0).any() and np.isfinite(seq.depth_m(0)).any()
    sim = np.load(folder / "sim_tracks.npz")["points"]
    assert sim.shape[0] == len(seq)


def test_capture_with_a_depth_sensor_model():
    """``RecordConfig.sensor`` puts the depth camera's errors on the rendered depth: fewer
    readings, those it keeps near the exact ones; off, the frame of before."""
    from hiddenkin.envs.task import rendering_available

    if not rendering_available():
        pytest.skip("needs MUJOCO_GL=egl/osmesa or a display")
    from hiddenkin.perception.record import RecordConfig, place_camera
    from hiddenkin.sim.demo_objects import simple_cabinet
    from hiddenkin.sim.depth_sensor import DepthSensorModel
    from hiddenkin.sim.scene import build_scene

    scene = build_scene(simple_cabinet("door"), "gripper")
    frames = {}
    for name in (None, "d455"):
        cfg = RecordConfig(width=96, height=72, depth_noise=0.0, sensor=name)
        cam = place_camera(scene, cfg, np.random.default_rng(0))
        try:
            frames[name] = cam.capture(scene.data, np.random.default_rng(1))[1]
        finally:
            cam.close()
    exact, sensed = frames[None].astype(float), frames["d455"].astype(float)
    both = (exact > 0) & (sensed > 0)
    assert 0 < (sensed > 0).sum() < (exact > 0).sum()
    assert np.median(np.abs(sensed[both] - exact[both])) < 10  # mm
    assert RecordConfig(sensor="d455").sensor == DepthSensorModel.d455()
    with pytest.raises(ValueError, match="unknown depth sensor preset"):
        RecordConfig(sensor="kinect")


def test_capture_without_shadows_or_segmentation():
    """Without shadows the colours change and the depth does not; a capture without the
    segmentation image (the loop's every frame) gives the same colour and depth."""
    from hiddenkin.envs.task import rendering_available

    if not rendering_available():
        pytest.skip("needs MUJOCO_GL=egl/osmesa or a display")
    from hiddenkin.perception.record import RecordConfig, place_camera
    from hiddenkin.sim.demo_objects import simple_cabinet
    from hiddenkin.sim.scene import build_scene

    scene = build_scene(simple_cabinet("door"), "gripper")
    shots = {}
    for shadows in (True, False):
        cfg = RecordConfig(width=96, height=72, depth_noise=0.0, shadows=shadows)
        cam = place_camera(scene, cfg, np.random.default_rng(0))
        try:
            shots[shadows] = cam.render(scene.data)
            if not shadows:
                rgb, depth, seg = cam.render(scene.data, segmentation=False)
                assert seg is None
                np.testing.assert_array_equal(rgb, shots[False][0])
                np.testing.assert_array_equal(depth, shots[False][1])
                assert cam.capture(scene.data, np.random.default_rng(1), False)[2] is None
        finally:
            cam.close()
    np.testing.assert_array_equal(shots[True][1], shots[False][1])
    np.testing.assert_array_equal(shots[True][2], shots[False][2])
    assert not np.array_equal(shots[True][0], shots[False][0])
