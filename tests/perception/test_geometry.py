import numpy as np
import pytest

from hiddenkin.perception.geometry import (
    backproject,
    farthest_point_sampling,
    front_face,
    project,
    voxel_downsample,
)
from hiddenkin.perception.sequence import Intrinsics


def test_backproject_project_roundtrip():
    intr = Intrinsics.from_fov(64, 48, 58.0)
    depth = np.full((48, 64), 1.5, np.float32)
    depth[0, 0] = np.nan
    xyz = backproject(depth, intr)
    assert np.isnan(xyz[0, 0]).all()
    pts = xyz.reshape(-1, 3)[1:]
    rows, cols, inside = project(pts.astype(np.float64), intr)
    assert inside.all()
    v, u = np.divmod(np.arange(1, 64 * 48), 64)
    assert (rows == v).all() and (cols == u).all()


def test_fps_spreads_points():
    rng = np.random.default_rng(0)
    pts = np.concatenate([rng.normal(0, 0.01, (2000, 3)), rng.normal(1, 0.01, (20, 3))])
    idx = farthest_point_sampling(pts, 10)
    assert len(np.unique(idx)) == 10
    assert (idx >= 2000).any()  # the far cluster is sampled despite holding 1% of the points
    assert len(farthest_point_sampling(pts[:5], 10)) == 5


def test_front_face_drops_box_sides():
    rng = np.random.default_rng(1)
    front = np.c_[rng.uniform(-0.2, 0.2, (500, 2)), np.full(500, 1.0)]
    side = np.c_[np.full(200, 0.2), rng.uniform(-0.2, 0.2, 200), rng.uniform(1.0, 1.3, 200)]
    pts = np.concatenate([front, side])
    normals = np.concatenate([np.tile([0, 0, -1.0], (500, 1)), np.tile([-1.0, 0, 0], (200, 1))])
    plane, keep = front_face(pts, normals)
    assert np.allclose(plane.normal, [0, 0, -1], atol=1e-6)
    assert keep[:500].all() and keep[500:].mean() < 0.1


def test_voxel_downsample():
    pts = np.array([[0.001, 0, 0], [0.002, 0, 0], [0.5, 0, 0]])
    out = voxel_downsample(pts, 0.01)
    assert len(out) == 2


@pytest.mark.parametrize("seed", range(5))
def test_within_radius_equals_the_full_distance_matrix(seed):
    from hiddenkin.perception.geometry import within_radius

    rng = np.random.default_rng(seed)
    pts = rng.uniform(-0.2, 0.2, (400, 3))
    ref = rng.uniform(-0.1, 0.1, (int(rng.integers(1, 300)), 3))
    r = float(rng.uniform(0.005, 0.05))
    d2 = ((pts[:, None] - ref[None]) ** 2).sum(-1).min(1)
    np.testing.assert_array_equal(within_radius(pts, ref, r), d2 <= r * r)
    assert within_radius(pts[:0], ref, r).shape == (0,)
    assert not within_radius(pts, ref[:0], r).any()
