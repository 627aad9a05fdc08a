import numpy as np
import pytest

from hiddenkin.articulation.synthetic import random_panel
from hiddenkin.articulation.tracks import Tracks, load_tracks
from hiddenkin.benchmarks.perception import _truth_points, track_errors
from hiddenkin.estimate import estimate_from_tracks
from hiddenkin.perception.segment import MaskFile
from hiddenkin.perception.sequence import open_sequence
from hiddenkin.perception.synthetic import synthetic_sequence
from hiddenkin.perception.track import TrackConfig, track_sequence

CFG = TrackConfig(points=600)


def _estimate(res):
    return estimate_from_tracks(
        Tracks(res.points, res.part_points, registration_sigma=res.registration_sigma)
    )


def test_door_tracks_and_estimate(door_folder):
    seq = open_sequence(door_folder)
    res = track_sequence(seq, MaskFile().segment(seq), CFG)
    assert res.points.shape == (6, 600, 3)
    assert not any(r.lost for r in res.reports)
    import json

    truth = json.loads((door_folder / "truth.json").read_text())
    err = track_errors(res.points, _truth_points(truth, res.points[0]))
    assert np.nanmax(err) < 0.015  # on a 50 cm door swung 0.5 rad, 2 mm depth noise at 1 m
    est = _estimate(res)
    assert est.type == "revolute"
    u = np.array(est.axis)
    assert np.degrees(np.arccos(min(1.0, abs(u @ truth["axis"])))) < 5


def test_occluded_and_off_image_points_are_nan():
    seq, _ = synthetic_sequence("revolute", total=0.5, frames=4, size=(160, 120), hand=True)
    res = track_sequence(seq, MaskFile().segment(seq), CFG)
    assert np.isfinite(res.points[0]).all()
    later = np.isnan(res.points[1:, :, 0])
    assert later.any() and later.mean() < 0.5  # the hand hides part of the handle / panel


def test_still_part_with_biased_registration_is_fixed():
    """A still part whose registered tracks carry a steady 0.77 mm offset from frame 1 on
    (2000 points moved by one shared transform) is fixed once the likelihood knows the
    error is shared, and prismatic with certainty when it treats the points as
    independent."""
    rng = np.random.default_rng(0)
    part, _ = random_panel(rng, 2000)
    pts = np.repeat(part[None], 21, 0)
    off = rng.normal(size=3)
    pts[1:] += off * 0.00077 / np.linalg.norm(off)
    shared = estimate_from_tracks(Tracks(pts, part, registration_sigma=0.001))
    assert shared.type == "fixed" and shared.type_probs["fixed"] > 0.9
    independent = estimate_from_tracks(Tracks(pts, part))
    assert independent.type == "prismatic"


@pytest.mark.parametrize(
    "motion,expected", [("fixed", "fixed"), ("slide", "prismatic"), ("prismatic", "prismatic")]
)
def test_rendered_traps(motion, expected):
    """End to end on rendered depth: a still part (with a 0.77 mm bias of the rendered part
    from frame 1 on) is fixed; a panel sliding 20 cm in its own plane is prismatic."""
    seq, truth = synthetic_sequence(
        motion, frames=6, size=(160, 120), bias=0.00077 if motion == "fixed" else 0.0
    )
    res = track_sequence(seq, MaskFile().segment(seq), CFG)
    est = _estimate(res)
    assert est.type == expected
    if expected == "prismatic":
        u = np.array(est.axis)
        assert np.degrees(np.arccos(min(1.0, abs(u @ truth["axis"])))) < 10


def test_tracks_file_roundtrip(door_folder, tmp_path):
    seq = open_sequence(door_folder)
    res = track_sequence(seq, MaskFile().segment(seq), CFG, handle_pixel=(80, 60))
    res.save(tmp_path / "t.npz")
    tr = load_tracks(tmp_path / "t.npz")
    assert tr.registration_sigma == pytest.approx(res.registration_sigma, rel=1e-5)
    assert tr.points.shape == res.points.shape and tr.object_points is not None


@pytest.mark.parametrize("motion,bound_mm", [("slide", 20.0), ("prismatic", 12.0)])
def test_an_occluder_that_reaches_in_does_not_pull_the_registration(motion, bound_mm):
    """A still box that hides half the panel from frame 1 on (an arm that reached in):
    candidate poses are compared on the points neither hides, so none wins by sliding the
    hidden points out from under it. Pricing a hidden point at a fixed 0.5 instead tracked
    the sliding panel 118 mm off and the drawer 16 mm off."""
    seq, truth = synthetic_sequence(motion, frames=8, size=(160, 120), occluder=True)
    res = track_sequence(seq, MaskFile().segment(seq), CFG)
    err = track_errors(res.points, _truth_points(truth, res.points[0]))
    assert np.nanmax(err) * 1000 < bound_mm
    assert np.isfinite(res.points[1:, :, 0]).mean() > 0.1  # still tracked, not all NaN
    assert _estimate(res).type == "prismatic"


def test_registration_sigma_is_the_fits_standard_error_floored():
    """The shared error the tracks file reports is the rigid fit's standard error (inlier
    RMSE over the root of the inlier count), not the RMSE, which is per-point depth noise;
    floored at ``TrackConfig.shared_floor``."""
    from dataclasses import replace

    seq, _ = synthetic_sequence("revolute", total=0.5, frames=5, size=(160, 120))
    res = track_sequence(seq, MaskFile().segment(seq), CFG)
    rmse = np.median([r.rmse for r in res.reports if not r.lost])
    assert res.registration_sigma == pytest.approx(CFG.shared_floor)
    assert res.registration_sigma < rmse
    low = replace(CFG, shared_floor=1e-6)
    res = track_sequence(seq, MaskFile().segment(seq), low)
    se = np.median([r.rmse / np.sqrt(r.fitness * 600) for r in res.reports if not r.lost])
    assert res.registration_sigma == pytest.approx(se, rel=1e-6)
    with pytest.raises(ValueError, match="shared_floor"):
        TrackConfig(shared_floor=0.0)


def test_the_photometric_cost_ignores_a_change_of_the_parts_brightness():
    """A face that turns changes its shading, not its alignment: with the part 60% darker
    in the last frame, the true pose's colour cost stays at the noise floor (one offset per
    channel is lighting); compared colour for colour it saturates, and on recorded flaps
    at 2.4 m that made a pose 8 cm down the face look better than the true one."""
    from hiddenkin.perception.synthetic import _scene
    from hiddenkin.perception.track import PartTracker, _Cost

    seq, truth = synthetic_sequence("revolute", frames=6, size=(160, 120), shading=0.6, seed=1)
    t = len(seq) - 1
    true_pose = _scene("revolute", True).transform(truth["q"][t])
    cols = {}
    for offset in (True, False):
        cfg = TrackConfig(points=600, colour_offset=offset)
        tr = PartTracker(seq, seq.mask(0), cfg)
        cost = _Cost(tr.src, tr.src_n, tr.src_c, seq.depth_m(t), seq.color(t), seq.intrinsics, cfg)
        _, col, uninformative = cost.points(true_pose)
        cols[offset] = float(col[~uninformative].mean())
    assert cols[True] < 0.2 and cols[False] > 0.5, cols
