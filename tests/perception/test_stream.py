"""The frame-by-frame RGB-D stream: the offline tracker's tracks, and its input checks."""

import numpy as np
import pytest

from hiddenkin.perception.segment import MaskFile
from hiddenkin.perception.stream import RGBDStream, StreamConfig
from hiddenkin.perception.synthetic import synthetic_sequence
from hiddenkin.perception.track import TrackConfig, track_sequence

CFG = StreamConfig(track=TrackConfig(points=300), part_points=250, cloud_points=200)


@pytest.mark.parametrize("motion", ["revolute", "prismatic"])
def test_stream_equals_offline_tracker(motion):
    seq, _ = synthetic_sequence(motion, frames=8, size=(160, 120))
    mask = MaskFile().segment(seq)
    offline = track_sequence(seq, mask, CFG.track)
    stream = RGBDStream(CFG)
    frames = [stream.start(seq.color(0), seq.depth_raw(0), mask, seq.intrinsics, seq.camera_pose)]
    frames += [stream.step(seq.color(t), seq.depth_raw(t)) for t in range(1, len(seq))]
    got = np.stack([f.tracks for f in frames])
    np.testing.assert_array_equal(got, offline.points)
    assert np.isfinite(got[-1]).mean() > 0.5
    f = frames[-1]
    assert 250 + 100 < len(f.cloud) <= 250 + 200 and f.cloud.shape[1] == 6
    assert f.cloud_mask[:250].all() and not f.cloud_mask[250:].any()
    assert np.isfinite(f.cloud).all() and 0 <= f.cloud[:, 3:].min() and f.cloud[:, 3:].max() <= 1
    assert set(frames[0].ms) == {"segment", "fps"} and set(f.ms) == {"icp", "fps"}
    # the scene points are off the part: farther from its points than the part's spacing
    d = np.linalg.norm(f.cloud[250:, None, :3] - f.part[None], axis=-1).min(1)
    assert np.median(d) > 0.02


def test_stream_from_handle_pixel():
    seq, _ = synthetic_sequence("revolute", total=0.1, frames=2, size=(160, 120), hand=False)
    intr = seq.intrinsics
    # the handle's centre (x = 0.16, z = 1.155 m in the camera frame)
    x = int(round(intr.fx * 0.16 / 1.155 + intr.cx))
    y = int(round(intr.cy))
    stream = RGBDStream(CFG)
    f0 = stream.start(seq.color(0), seq.depth_raw(0), (x, y), intr, seq.camera_pose)
    assert stream.handle_pixel == (x, y) and np.isfinite(f0.tracks).all()
    f1 = stream.step(seq.color(1), seq.depth_raw(1))
    assert f1.report is not None and not f1.report.lost


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda c, d, t: (c[:, :-1], d, t), "rgb must be (120, 160, 3)"),
        (lambda c, d, t: (c, d[:-1], t), "depth must be (120, 160)"),
        (lambda c, d, t: (c, np.full(d.shape, np.nan, np.float32), t), "no reading anywhere"),
        (lambda c, d, t: (c, d, (500, 10)), "outside the 160 x 120 image"),
        (
            lambda c, d, t: (c, np.where(np.arange(160) < 140, d, 0).astype(d.dtype), (155, 60)),
            "no depth reading at or near the pixel",
        ),
        (lambda c, d, t: (c, d, np.zeros((120, 160), bool)), "the mask is empty"),
    ],
)
def test_stream_bad_input(change, message):
    seq, _ = synthetic_sequence("revolute", frames=1, size=(160, 120), hand=False)
    c, d, t = change(seq.color(0), seq.depth_raw(0), (80, 60))
    with pytest.raises(ValueError, match=message.replace("(", r"\(").replace(")", r"\)")) as e:
        RGBDStream(CFG).start(c, d, t, seq.intrinsics, seq.camera_pose)
    assert "\n" not in str(e.value)


def test_views_add_to_the_cloud_not_to_the_tracks():
    """A second camera (here the first one's frames again) adds to the scene cloud, never
    to the tracks."""
    seq, _ = synthetic_sequence("revolute", frames=3, size=(160, 120))
    mask = MaskFile().segment(seq)
    plain, multi = RGBDStream(CFG), RGBDStream(CFG)
    c0, d0, intr = seq.color(0), seq.depth_raw(0), seq.intrinsics
    a = plain.start(c0, d0, mask, intr, seq.camera_pose)
    b = multi.start(c0, d0, mask, intr, seq.camera_pose, [(c0, d0, intr, seq.camera_pose)])
    np.testing.assert_array_equal(a.tracks, b.tracks)
    assert b.cloud_mask.sum() == a.cloud_mask.sum() == 250  # the part's share stays R
    for t in (1, 2):
        fa = plain.step(seq.color(t), seq.depth_raw(t))
        fb = multi.step(seq.color(t), seq.depth_raw(t), [(seq.color(t), seq.depth_raw(t))])
        np.testing.assert_array_equal(fa.tracks, fb.tracks)
    with pytest.raises(ValueError, match="expected frames of 1 views, got 0"):
        multi.step(seq.color(2), seq.depth_raw(2))
    with pytest.raises(ValueError, match="view 0: rgb must be"):
        multi.step(seq.color(2), seq.depth_raw(2), [(seq.color(2)[:-1], seq.depth_raw(2))])
