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
