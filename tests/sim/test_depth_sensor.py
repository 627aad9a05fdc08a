"""The depth sensor model: each effect's statistics, its off state, its validation, and
the environment's clouds with it on."""

import hashlib
import math
from dataclasses import asdict

import numpy as np
import pytest

from hiddenkin.sim.depth_sensor import (
    SENSOR_PRESETS,
    DepthSensorModel,
    pixel_rays,
    sensor_preset,
)


def _flat(z: float, h: int = 200, w: int = 200) -> np.ndarray:
    return np.full((h, w), z, dtype=np.float32)


@pytest.mark.parametrize("z", [0.5, 2.0])
def test_noise_std_matches_sigma_of_depth(z):
    m = DepthSensorModel(sigma0=0.001, sigma_quad=0.004)
    out = m.apply(_flat(z), np.random.default_rng(0))
    err = out - z
    expected = 0.001 + 0.004 * z * z
    assert abs(err.mean()) < 0.05 * expected
    assert err.std() == pytest.approx(expected, rel=0.03)


def test_noise_grows_with_depth_squared():
    m = DepthSensorModel(sigma_quad=0.003)  # no floor: the std is k z^2 alone
    rng = np.random.default_rng(1)
    s = [float((m.apply(_flat(z), rng) - z).std()) for z in (0.5, 1.0, 2.0)]
    assert s[1] / s[0] == pytest.approx(4.0, rel=0.05)
    assert s[2] / s[1] == pytest.approx(4.0, rel=0.05)


@pytest.mark.parametrize("noise", [0.0, 0.003])
def test_quantised_depths_lie_on_the_disparity_grid(noise):
    q = 0.002
    m = DepthSensorModel(sigma_quad=noise, disparity_quantum=q)
    z = np.random.default_rng(2).uniform(0.4, 3.0, (64, 64)).astype(np.float32)
    out = m.apply(z, np.random.default_rng(3))
    n = 1.0 / (out.astype(np.float64) * q)  # the disparity in steps: an integer
    assert np.abs(n - np.rint(n)).max() < 1e-3
    # the step near z is ~ z^2 q, and rounding moves a depth by at most half of it
    if noise == 0.0:
        assert np.all(np.abs(out - z) <= 0.5 * m.depth_step(z) * 1.01 + 1e-6)
    exact = DepthSensorModel(disparity_quantum=q)
    far = np.unique(exact.apply(_flat(2.0, 4, 4) + np.linspace(0, 0.05, 16).reshape(4, 4), None))
    assert np.diff(far).min() == pytest.approx(4.0 * q, rel=0.05)


def test_dropout_fraction_matches_the_rate():
    m = DepthSensorModel(dropout=0.1)
    out = m.apply(_flat(1.0, 300, 300), np.random.default_rng(4))
    assert (out == 0).mean() == pytest.approx(0.1, abs=0.005)
    assert np.all(out[out > 0] == np.float32(1.0))


def _plane(tilt: float, h: int = 120, w: int = 120) -> tuple[np.ndarray, np.ndarray]:
    """Depth of a plane through (0, 0, 1) turned ``tilt`` rad about the camera y axis."""
    rays = pixel_rays(600.0, 600.0, w / 2, h / 2, h, w)  # +-5.7 deg: all rays hit
    n = np.array([math.sin(tilt), 0.0, -math.cos(tilt)])
    z = (n @ np.array([0.0, 0.0, 1.0])) / (rays @ n)
    assert np.all(z > 0)
    return z.astype(np.float32), rays


def test_grazing_incidence_drops_more():
    m = DepthSensorModel(dropout=0.05, grazing_dropout=0.6, grazing_angle=math.radians(60))
    rng = np.random.default_rng(5)
    z0, rays0 = _plane(0.0)
    z1, rays1 = _plane(math.radians(80))
    front = (m.apply(z0, rng, rays0)[1:-1, 1:-1] == 0).mean()
    grazing = (m.apply(z1, rng, rays1)[1:-1, 1:-1] == 0).mean()
    assert front == pytest.approx(0.05, abs=0.015)
    assert grazing > front + 0.2
    # without rays only the base rate applies
    assert (m.apply(z1, rng)[1:-1, 1:-1] == 0).mean() == pytest.approx(0.05, abs=0.015)


def _step_image() -> np.ndarray:
    z = np.full((40, 40), 2.0, dtype=np.float32)
    z[10:30, 10:30] = 1.0  # a box 1 m in front of a wall at 2 m
    return z


def test_flying_pixels_only_beside_edges_and_between_the_depths():
    z = _step_image()
    m = DepthSensorModel(flying_prob=0.8, edge_threshold=0.1)
    out = m.apply(z, np.random.default_rng(6))
    changed = out != z
    assert changed.sum() > 20
    grown = np.zeros_like(changed)
    grown[9:31, 9:31] = True
    shrunk = np.zeros_like(changed)
    shrunk[11:29, 11:29] = True
    edge = grown & ~shrunk  # the pixels on either side of the box's outline
    assert not changed[~edge].any()
    assert np.all((out[changed] > 1.0) & (out[changed] < 2.0))
    assert changed[10:30, 10:30].any() and changed[9].any()  # both sides of the step


def test_flying_pixels_need_a_jump_above_the_threshold():
    z = _step_image()
    m = DepthSensorModel(flying_prob=1.0, edge_threshold=1.5)  # the 1 m step is below it
    assert np.array_equal(m.apply(z, np.random.default_rng(7)), z)


def test_disabled_model_is_the_identity_and_draws_nothing():
    z = _step_image()
    z[0, 0] = 0.0
    z[0, 1] = np.nan
    rng = np.random.default_rng(8)
    state = rng.bit_generator.state
    out = DepthSensorModel.none().apply(z, rng)
    assert not DepthSensorModel.none().enabled
    assert rng.bit_generator.state == state
    assert out.dtype == np.float32
    assert out[0, 0] == 0 and out[0, 1] == 0
    mask = np.isfinite(z)
    assert np.array_equal(out[mask], z[mask])


def test_seeded_rng_reproduces():
    z = _step_image()
    m = DepthSensorModel.d455()
    a = m.apply(z, np.random.default_rng(9))
    b = m.apply(z, np.random.default_rng(9))
    c = m.apply(z, np.random.default_rng(10))
    assert np.array_equal(a, b)
    assert not np.array_equal(a, c)


def test_no_surface_stays_no_reading_and_range_limits():
    z = _step_image()
    z[:5] = 0.0
    m = DepthSensorModel(flying_prob=1.0, sigma_quad=0.01, min_depth=1.5, max_depth=2.5)
    out = m.apply(z, np.random.default_rng(11))
    assert np.all(out[:5] == 0)
    assert np.all(out[15:25, 15:25] == 0)  # the box at 1 m is nearer than min_depth
    assert np.all((out == 0) | ((out >= 1.5) & (out <= 2.5)))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("sigma0", -0.001),
        ("sigma_quad", float("nan")),
        ("disparity_quantum", -1.0),
        ("dropout", 1.5),
        ("grazing_dropout", -0.1),
        ("flying_prob", 2.0),
        ("edge_threshold", 0.0),
        ("grazing_angle", 2.0),
        ("min_depth", -0.2),
        ("max_depth", 0.0),
    ],
)
def test_bad_parameters_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"DepthSensorModel.{field}"):
        DepthSensorModel(**{field: value})


def test_presets_and_round_trip():
    assert set(SENSOR_PRESETS) == {"none", "d455"}
    d = sensor_preset("d455")
    assert d.enabled and d == DepthSensorModel.from_dict(asdict(d))
    # the documented numbers: ~1.9 mm + 0.5 mm at 1 m, steps of ~1.5 mm at 1 m
    assert float(d.sigma(1.0)) == pytest.approx(0.0024, abs=0.0002)
    assert float(d.depth_step(1.0)) == pytest.approx(0.0015, abs=0.0002)
    with pytest.raises(ValueError, match="unknown depth sensor preset"):
        sensor_preset("kinect")
    with pytest.raises(ValueError, match="unknown DepthSensorModel field"):
        DepthSensorModel.from_dict({"sigma": 1.0})
    with pytest.raises(ValueError, match=r"depth must be \(H, W\)"):
        d.apply(np.ones(5), np.random.default_rng(0))
    with pytest.raises(ValueError, match="needs an rng"):
        d.apply(np.ones((4, 4)), None)


# -- in the environment ------------------------------------------------------------------


def _episode(seed: int = 3, steps: int = 3, **kw):
    from hiddenkin.envs.task import OpenPartEnv

    env = OpenPartEnv(camera_size=24, num_points=512, max_objects=1, **kw)
    obs, _ = env.reset(seed=seed)
    env.action_space.seed(0)
    h = hashlib.sha256()
    frames = [obs]
    for _ in range(steps):
        for k in sorted(obs):
            h.update(np.ascontiguousarray(obs[k]).tobytes())
        obs, *_ = env.step(env.action_space.sample())
        frames.append(obs)
    return env, h.hexdigest(), frames


def test_env_sensor_off_is_bit_identical():
    from hiddenkin.envs.config import RandomizationConfig

    _, base, _ = _episode()
    for sensor in (None, "none", DepthSensorModel.none()):
        _, h, _ = _episode(randomization=RandomizationConfig(sensor=sensor))
        assert h == base


def test_env_sensor_on_cloud_finite_and_fewer_hits():
    from hiddenkin.envs.config import RandomizationConfig
    from hiddenkin.sim.cameras import render_point_cloud

    off, _, _ = _episode(steps=0)
    sensor = DepthSensorModel(dropout=0.3, sigma_quad=0.002)
    on, h, frames = _episode(steps=2, randomization=RandomizationConfig(sensor=sensor))
    assert all(np.isfinite(f["pointcloud"]).all() for f in frames)
    _, h2, _ = _episode(steps=2, randomization=RandomizationConfig(sensor=sensor))
    assert h == h2  # seeded
    s = off.scene
    exact = render_point_cloud(s.model, s.data, off.cameras)
    dropped = render_point_cloud(
        s.model, s.data, off.cameras, np.random.default_rng(0), sensor=sensor
    )
    assert len(dropped) / len(exact) == pytest.approx(0.7, abs=0.04)
    # the incremental caster gives the full cast's cloud with the sensor on too
    full, hf, _ = _episode(
        steps=2, incremental_cast=False, randomization=RandomizationConfig(sensor=sensor)
    )
    assert hf == h


def test_randomization_sensor_serialises():
    from hiddenkin.envs.config import RandomizationConfig
    from hiddenkin.envs.task import default_config
    from hiddenkin.envs.vector import config_dict

    cfg = default_config()
    cfg = type(cfg)(**{**cfg.__dict__, "randomization": RandomizationConfig(sensor="d455")})
    d = config_dict(cfg)["randomization"]
    assert d["sensor"] == asdict(DepthSensorModel.d455())
    assert RandomizationConfig(**d).sensor == DepthSensorModel.d455()
    with pytest.raises(ValueError, match="sensor must be None"):
        RandomizationConfig(sensor=3)
