"""What the stream's scene cloud and handle frame hold on a camera in a z-up world: the
floor out, the mask's flying pixels out, the views' outline kept near the part, the
handle frame snapped upright, the clicked pixel placing the handle with a mask."""

import numpy as np
import pytest

from hiddenkin.perception.segment import MaskFile
from hiddenkin.perception.stream import RGBDStream, StreamConfig
from hiddenkin.perception.synthetic import synthetic_sequence
from hiddenkin.perception.track import TrackConfig

CFG = StreamConfig(track=TrackConfig(points=300), part_points=250, cloud_points=200)
UP = np.array([0.0, 0.0, 1.0])


def _pose(roll_deg: float = 0.0, height: float = 1.0) -> np.ndarray:
    """Camera-to-world (OpenCV axes) of a level camera looking along the world's +y, at
    ``height``, rolled about its optical axis by ``roll_deg``."""
    r0 = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
    a = np.deg2rad(roll_deg)
    roll = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0, 0, 1.0]])
    pose = np.eye(4)
    pose[:3, :3] = r0 @ roll
    pose[:3, 3] = [0.0, 0.0, height]
    return pose


def _handle_axes(stream: RGBDStream) -> tuple[np.ndarray, np.ndarray]:
    from hiddenkin.deploy.loop import _quat_to_mat

    r = _quat_to_mat(stream.handle_pose()[1])
    return r[:, 0], r[:, 2]


@pytest.fixture(scope="module")
def frame0():
    seq, _ = synthetic_sequence("revolute", frames=1, size=(160, 120), hand=False)
    return seq.color(0), seq.depth_raw(0), MaskFile().segment(seq), seq.intrinsics


def test_a_tilted_bar_is_snapped_upright(frame0):
    """The noisy depth tilts a bar's estimated direction (here the camera is rolled 8
    degrees instead): an upright front's handle frame is the vertical bar's, exactly; a
    bar 82 degrees round is horizontal, z = up x the outward normal."""
    rgb, depth, mask, intr = frame0
    for upright in (True, False):
        s = RGBDStream(StreamConfig(**{**CFG.__dict__, "upright": upright}))
        s.start(rgb, depth, mask, intr, _pose(8.0))
        x, z = _handle_axes(s)
        if upright:
            assert abs(z @ UP) > 1 - 1e-9 and abs(x @ UP) < 1e-9
        else:  # the bar's own direction: 8 degrees off
            assert abs(z @ UP) < np.cos(np.deg2rad(6.0))
    s = RGBDStream(CFG)
    s.start(rgb, depth, mask, intr, _pose(82.0))
    x, z = _handle_axes(s)
    assert x @ np.array([0.0, -1.0, 0.0]) > 0.999  # toward the camera
    np.testing.assert_allclose(z, np.cross(UP, x), atol=1e-9)


def test_the_floor_leaves_the_scene_cloud(frame0):
    rgb, depth, mask, intr = frame0
    pose = _pose(height=1.0)  # the cabinet spans 0.65-1.35 m, the wall lower and higher
    full = RGBDStream(CFG).start(rgb, depth, mask, intr, pose)
    cut = RGBDStream(StreamConfig(**{**CFG.__dict__, "min_height": 0.9}))
    f = cut.start(rgb, depth, mask, intr, pose)
    rest_full, rest = full.cloud[~full.cloud_mask], f.cloud[~f.cloud_mask]
    assert (rest_full[:, 2] < 0.9).mean() > 0.2
    assert len(rest) and rest[:, 2].min() >= 0.9
    np.testing.assert_array_equal(f.cloud[f.cloud_mask], full.cloud[full.cloud_mask])


def test_flying_pixels_of_the_mask_stay_out_of_the_part(frame0):
    """The mask's outline read between the front (1.175 m) and the wall behind (a stereo
    camera's flying pixels): the farthest-point sampling would pick them first."""
    rgb, depth, mask, intr = frame0
    inner = mask.copy()
    for ax in (0, 1):
        for sh in (-1, 1):
            inner &= np.roll(mask, sh, ax)
    outline = mask & ~inner
    bad = depth.copy()
    bad[outline] = np.uint16(round(1.6 / intr.depth_scale))
    f = RGBDStream(CFG).start(rgb, bad, mask, intr, np.eye(4))
    part = f.cloud[f.cloud_mask, :3]
    assert part[:, 2].max() < 1.175 + 0.03  # none of the 1.6 m readings


def test_a_views_outline_is_the_part_only_near_it(frame0):
    """A second camera whose pixels just outside the part's outline see 30 cm behind it
    (past the part's edge): they are the scene's, not the part's."""
    rgb, depth, mask, intr = frame0
    grown = mask.copy()
    for dr in range(-2, 3):
        for dc in range(-2, 3):
            grown |= np.roll(np.roll(mask, dr, 0), dc, 1)
    ring = grown & ~mask
    vd = depth.copy()
    vd[ring] = np.uint16(round(1.5 / intr.depth_scale))
    f = RGBDStream(CFG).start(rgb, depth, mask, intr, np.eye(4), [(rgb, vd, intr, np.eye(4))])
    part = f.cloud[f.cloud_mask, :3]
    assert part[:, 2].max() < 1.3
    rest = f.cloud[~f.cloud_mask, :3]
    assert (np.abs(rest[:, 2] - 1.5) < 0.05).any()  # the ring went to the scene


def test_a_mask_with_the_clicked_pixel_places_the_handle_there(frame0):
    rgb, depth, mask, intr = frame0
    x = int(round(intr.fx * 0.16 / 1.155 + intr.cx))
    y = int(round(intr.cy))
    by_pixel = RGBDStream(CFG)
    by_pixel.start(rgb, depth, (x, y), intr, np.eye(4))
    both = RGBDStream(CFG)
    both.start(rgb, depth, mask, intr, np.eye(4), handle_pixel=(x, y))
    assert both.handle_pixel == (x, y)
    np.testing.assert_array_equal(both.handle_pose()[0], by_pixel.handle_pose()[0])
    with pytest.raises(ValueError, match=r"handle pixel \(500, 10\) is outside"):
        RGBDStream(CFG).start(rgb, depth, mask, intr, np.eye(4), handle_pixel=(500, 10))


@pytest.mark.parametrize("observed", [False, True])
def test_what_stands_before_the_part_is_the_scene(observed):
    """An arm that reached in before the panel after frame 0: its points in front of the
    part are the scene cloud's (the fingers at a handle stay in view). With
    ``observed_part`` the part's points are those the frame sees where the registered
    part lies, not the registered first-frame points: none behind the arm."""
    seq, _ = synthetic_sequence(
        "revolute", total=0.0, frames=2, size=(160, 120), hand=False, occluder=True
    )
    cfg = StreamConfig(**{**CFG.__dict__, "observed_part": observed})
    s = RGBDStream(cfg)
    mask = MaskFile().segment(seq)
    s.start(seq.color(0), seq.depth_raw(0), mask, seq.intrinsics, np.eye(4))
    f = s.step(seq.color(1), seq.depth_raw(1))
    rest, part = f.cloud[~f.cloud_mask, :3], f.cloud[f.cloud_mask, :3]
    before = (rest[:, 2] < 1.05) & (np.abs(rest[:, :2]) < 0.2).all(1)
    assert before.sum() >= 5
    hidden = (part[:, 0] < -0.02) & (np.abs(part[:, 1]) < 0.2)  # behind the arm
    if observed:
        assert not hidden.any() and np.abs(part[:, 2] - 1.17).max() < 0.05
    else:
        assert hidden.sum() > 20  # the registration's points, seen or not
