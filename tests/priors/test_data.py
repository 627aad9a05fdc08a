"""Prior observations of benchmark objects."""

import numpy as np
import pytest

from hiddenkin.articulation.joints import JointType
from hiddenkin.priors.data import ViewConfig, load_objects, observe_object


@pytest.fixture(scope="module")
def objs():
    return load_objects("train_door", 2) + load_objects("train_drawer", 2)


def test_observation_is_on_the_part_and_placed(objs):
    for i, obj in enumerate(objs):
        s = observe_object(obj, seed=i)
        pts = s.part_points[np.isfinite(s.part_points).all(-1)]
        assert len(pts) >= 100
        assert np.isfinite(s.object_points).all(-1).sum() >= 100
        # Points lie within the (placed) part box grown by the handle, noise and placement.
        centre = np.asarray(obj.part_center)
        r = np.linalg.norm(np.asarray(obj.part_extent)) + 0.2
        assert np.linalg.norm(pts - centre, axis=-1).max() < r
        assert abs(np.linalg.norm(s.axis) - 1) < 1e-9
        if s.type == JointType.REVOLUTE:
            # The hinge line passes along the edge of what is seen.
            d = pts - s.pivot
            d = d - (d @ s.axis)[:, None] * s.axis
            assert np.linalg.norm(d, axis=-1).min() < 0.01


def test_same_seed_same_view(objs):
    a = observe_object(objs[0], seed=3)
    b = observe_object(objs[0], seed=3)
    c = observe_object(objs[0], seed=4)
    np.testing.assert_array_equal(a.part_points, b.part_points)
    assert not np.array_equal(np.nan_to_num(a.part_points), np.nan_to_num(c.part_points))


def test_unknown_split_and_bad_config():
    with pytest.raises(ValueError, match="unknown split"):
        load_objects("test_door")
    with pytest.raises(ValueError, match="distance"):
        ViewConfig(distance=(0.0, 1.0))
