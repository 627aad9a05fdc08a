import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hiddenkin.sim.transforms import (
    mat_to_quat,
    quat_angle,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    quat_to_mat,
    rotate,
    rotation_error,
)

quats = (
    arrays(np.float64, 4, elements=st.floats(-1, 1))
    .filter(lambda q: np.linalg.norm(q) > 0.1)
    .map(lambda q: q / np.linalg.norm(q))
)
vecs = arrays(np.float64, 3, elements=st.floats(-2, 2))


@settings(max_examples=60, deadline=None)
@given(q=quats)
def test_quat_mat_roundtrip(q):
    r = quat_to_mat(q)
    assert np.allclose(r @ r.T, np.eye(3), atol=1e-9)
    assert np.isclose(np.linalg.det(r), 1.0)
    q2 = mat_to_quat(r)
    assert np.allclose(q2, q if q[0] >= 0 else -q, atol=1e-6) or quat_angle(q, q2) < 1e-6


@settings(max_examples=60, deadline=None)
@given(a=quats, b=quats, v=vecs)
def test_product_composes_rotations(a, b, v):
    assert np.allclose(rotate(quat_mul(a, b), v), rotate(a, rotate(b, v)), atol=1e-9)
    assert np.allclose(rotate(quat_mul(a, quat_conj(a)), v), v, atol=1e-9)


@settings(max_examples=60, deadline=None)
@given(a=quats, b=quats)
def test_rotation_error_moves_current_onto_target(a, b):
    e = rotation_error(a, b)
    ang = np.linalg.norm(e)
    assert ang <= np.pi + 1e-9
    assert np.isclose(ang, quat_angle(a, b), atol=1e-6)
    if ang > 1e-9:
        step = quat_from_axis_angle(e / ang, ang)
        assert quat_angle(quat_mul(step, b), a) < 1e-6
