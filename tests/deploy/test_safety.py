"""The safety layer: per-step limits from the measured pose, smoothing, the workspace."""

import re

import numpy as np
import pytest

from hiddenkin.deploy.safety import SafetyConfig, SafetyLayer, quat_multiply

I = np.array([1.0, 0.0, 0.0, 0.0])


def _about_z(a):
    return np.array([np.cos(a / 2), 0.0, 0.0, np.sin(a / 2)])


def _angle(q, r):
    d = quat_multiply(q, r * np.array([1, -1, -1, -1]))
    return 2 * np.arctan2(np.linalg.norm(d[1:]), abs(d[0]))


def test_translation_is_cut_to_a_ball_and_rotation_about_its_axis():
    layer = SafetyLayer(SafetyConfig(max_translation=0.03, max_rotation=0.1, smoothing=0.0))
    ee = np.array([0.5, 0.0, 0.3])
    pos, quat = layer(ee + [0.06, 0.06, 0.0], _about_z(0.5), ee, I)
    assert np.linalg.norm(pos - ee) == pytest.approx(0.03)
    np.testing.assert_allclose((pos - ee) / 0.03, [2**-0.5, 2**-0.5, 0.0])
    assert _angle(quat, I) == pytest.approx(0.1) and layer.clipped
    np.testing.assert_allclose(quat, _about_z(0.1), atol=1e-12)
    pos, quat = layer(ee + [0.01, 0.0, 0.0], _about_z(0.05), ee, I)  # within the limits
    np.testing.assert_allclose(pos, ee + [0.01, 0, 0])
    assert not layer.clipped


def test_smoothing_blends_with_the_previous_target():
    layer = SafetyLayer(SafetyConfig(max_translation=1.0, max_rotation=3.0, smoothing=0.5))
    ee = np.zeros(3)
    p1, _ = layer(np.array([0.1, 0, 0]), I, ee, I)
    np.testing.assert_allclose(p1, [0.1, 0, 0])  # the first step has nothing to blend
    p2, q2 = layer(np.array([0.0, 0.1, 0]), _about_z(0.4), ee, I)
    np.testing.assert_allclose(p2, [0.05, 0.05, 0])
    assert _angle(q2, I) == pytest.approx(0.2, abs=1e-3)
    layer.reset()
    p3, _ = layer(np.array([0.0, 0.1, 0]), I, ee, I)
    np.testing.assert_allclose(p3, [0.0, 0.1, 0])


def test_workspace_box():
    layer = SafetyLayer(SafetyConfig(smoothing=0.0, workspace=((0, -1, 0.1), (1, 1, 1))))
    pos, _ = layer(np.array([0.5, 0.0, 0.05]), I, np.array([0.5, 0.0, 0.11]), I)
    np.testing.assert_allclose(pos, [0.5, 0.0, 0.1])
    assert layer.clipped


@pytest.mark.parametrize(
    "kw, message",
    [
        ({"max_translation": 0.0}, "max_translation must be finite and > 0"),
        ({"max_rotation": float("nan")}, "max_rotation must be finite and > 0"),
        ({"smoothing": 1.0}, "smoothing must be in [0, 1)"),
        ({"workspace": ((0, 0, 0), (1, 1, 0))}, "workspace must be"),
    ],
)
def test_config_errors(kw, message):
    with pytest.raises(ValueError, match=re.escape(message)):
        SafetyConfig(**kw)


def test_json_round_trip():
    c = SafetyConfig(0.02, 0.1, 0.2, ((0, 0, 0), (1, 1, 1)))
    assert SafetyConfig.from_json(c.to_json()) == c
