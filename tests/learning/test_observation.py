"""The observation's pure parts (learning/observation.py); the groups themselves are
tested through BeliefVecEnv in test_wrapper_runner.py."""

import numpy as np

from hiddenkin.learning.observation import OBSERVED_FLOW_SCALE, median_distance, observed_flow


def test_observed_flow_gives_each_part_point_its_nearest_tracks_motion():
    prev = np.array([[[0.0, 0, 0], [1.0, 0, 0], [2.0, 0, 0]]])
    tracks = prev + np.array([[[0.01, 0, 0], [0.0, 0.02, 0], [np.nan, np.nan, np.nan]]])
    pts = np.array([[[0.1, 0, 0], [0.9, 0, 0], [1.9, 0, 0], [5.0, 0, 0]]])
    mask = np.array([[True, True, True, False]])
    flow = observed_flow(pts, mask, prev, tracks)
    want = np.array([[[1.0, 0, 0], [0, 2.0, 0], [0, 2.0, 0], [0, 0, 0]]])
    np.testing.assert_allclose(flow, want, atol=1e-12)  # the unseen track gives no motion
    fast = observed_flow(pts, mask, prev, prev + 0.1)  # 10 cm per step reads 10: clipped
    np.testing.assert_array_equal(fast[0, :3], np.full((3, 3), 3.0))
    assert not observed_flow(pts, mask, None, tracks).any()  # no previous step
    assert OBSERVED_FLOW_SCALE == 0.01


def test_median_distance_skips_unseen_tracks():
    ref = np.zeros((2, 3, 3))
    tracks = np.array(
        [
            [[0.01, 0, 0], [0.0, 0.03, 0], [np.nan, 0, 0]],
            [[np.nan, 0, 0], [np.nan, 0, 0], [np.nan, 0, 0]],
        ]
    )
    np.testing.assert_allclose(median_distance(tracks, ref), [0.02, 0.0])
