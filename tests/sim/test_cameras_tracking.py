import mujoco
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hiddenkin.sim.cameras import (
    CameraNoise,
    CameraSpec,
    downsample,
    randomize_cameras,
    render_point_cloud,
)
from hiddenkin.sim.scene import build_scene
from hiddenkin.sim.tracking import PointTracker, TrackerConfig


def test_point_cloud_shapes_and_segmentation(drawer_gripper):
    sc = drawer_gripper
    sc.reset()
    rng = np.random.default_rng(0)
    pc = render_point_cloud(sc.model, sc.data, sc.cameras, rng, CameraNoise.none())
    xyz, rgb, body = pc
    q = len(pc)
    assert q > 1000
    assert xyz.shape == (q, 3) and rgb.shape == (q, 3) and body.shape == (q,)
    assert xyz.dtype == np.float32 and rgb.dtype == np.float32 and body.dtype == np.int32
    assert rgb.min() >= 0 and rgb.max() <= 1
    seg = np.isin(body, sc.target_body_ids)
    assert seg.sum() > 100
    # brute force: every target point lies on one of the target geoms (exact boxes/capsules)
    m, d = sc.model, sc.data
    pts = xyz[seg].astype(float)
    best = np.full(len(pts), np.inf)
    for g in np.flatnonzero(np.isin(m.geom_bodyid, sc.target_body_ids)):
        loc = (pts - d.geom_xpos[g]) @ d.geom_xmat[g].reshape(3, 3)
        s = m.geom_size[g]
        if m.geom_type[g] == mujoco.mjtGeom.mjGEOM_BOX:
            out = np.abs(loc) - s
            dist = np.linalg.norm(np.maximum(out, 0), axis=1) + np.minimum(out.max(1), 0)
        elif m.geom_type[g] == mujoco.mjtGeom.mjGEOM_CAPSULE:
            z = np.clip(loc[:, 2], -s[1], s[1])
            dist = np.linalg.norm(loc - np.stack([0 * z, 0 * z, z], 1), axis=1) - s[0]
        else:
            continue
        best = np.minimum(best, np.abs(dist))
    assert np.quantile(best, 0.99) < 1e-3
    # the rest is not the target
    assert not np.isin(body[~seg], sc.target_body_ids).any()


def test_depth_noise_and_calibration_bias(drawer_gripper):
    sc = drawer_gripper
    sc.reset()
    rng = np.random.default_rng(1)
    clean = render_point_cloud(sc.model, sc.data, sc.cameras)
    noisy = render_point_cloud(sc.model, sc.data, sc.cameras, rng, CameraNoise(depth_sigma=0.003))
    assert len(clean) == len(noisy)
    err = np.linalg.norm(clean.xyz - noisy.xyz, axis=1)
    assert 1e-4 < np.median(err) < 0.02
    with pytest.raises(ValueError, match="rng"):
        render_point_cloud(sc.model, sc.data, sc.cameras, None, CameraNoise())
    cams = randomize_cameras(sc.cameras, rng, CameraNoise())
    assert all(np.any(c.bias_pos != 0) for c in cams)
    shifted = render_point_cloud(sc.model, sc.data, cams)
    assert len(shifted) > 0.5 * len(clean)


def test_camera_spec_validation():
    with pytest.raises(ValueError, match="lookat"):
        CameraSpec((0, 0, 1), (0, 0, 1))
    with pytest.raises(ValueError, match="fovy"):
        CameraSpec((0, 0, 1), (1, 0, 1), fovy=0.0)
    with pytest.raises(ValueError, match="pos"):
        CameraSpec((0, np.nan, 1), (1, 0, 1))


@settings(max_examples=30, deadline=None)
@given(
    q=st.integers(1, 300),
    p=st.integers(1, 400),
    method=st.sampled_from(["random", "voxel", "fps"]),
    seed=st.integers(0, 10),
)
def test_downsample_fixed_size_and_index_map(q, p, method, seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(size=(q, 3)).astype(np.float32)
    idx = downsample(pts, p, rng, method=method, voxel=0.3)
    assert idx.shape == (p,) and idx.dtype == np.int64
    assert idx.min() >= 0 and idx.max() < q
    if method == "random":
        # every point is used before any repeats
        assert len(np.unique(idx)) == min(p, q)


def test_downsample_errors():
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="empty"):
        downsample(np.zeros((0, 3)), 10, rng)
    with pytest.raises(ValueError, match="unknown method"):
        downsample(np.zeros((5, 3)), 10, rng, method="magic")


def test_exact_tracker_follows_the_part(door_gripper):
    sc = door_gripper
    sc.reset()
    rng = np.random.default_rng(0)
    tr = PointTracker.for_scene(sc, TrackerConfig.exact(128)).reset(sc.model, sc.data, rng)
    x0 = tr.observe(sc.data, rng).astype(float)
    assert x0.shape == (128, 3) and np.isfinite(x0).all()
    # points start on the target part (the visible front / handle)
    assert np.isin(tr.point_body, sc.target_body_ids).all()
    bp0, bq0 = sc.body_pose(sc.target_body_id)
    sc.reset(q_object=0.6)
    x1 = tr.observe(sc.data, rng).astype(float)
    bp1, bq1 = sc.body_pose(sc.target_body_id)
    # brute force: the rigid motion of the body applied to the first-frame points
    from hiddenkin.sim.transforms import quat_to_mat

    r0, r1 = quat_to_mat(bq0), quat_to_mat(bq1)
    expect = (x0 - bp0) @ r0 @ r1.T + bp1
    assert np.abs(x1 - expect).max() < 1e-5
    sc.reset()


def test_noisy_tracker_statistics(door_gripper):
    sc = door_gripper
    sc.reset()
    rng = np.random.default_rng(3)
    cfg = TrackerConfig(num_points=256)
    tr = PointTracker.for_scene(sc, cfg).reset(sc.model, sc.data, rng)
    truth = tr.true_positions(sc.data)
    obs = np.stack([tr.observe(sc.data, rng) for _ in range(20)])
    assert obs.shape == (20, 256, 3) and obs.dtype == np.float32
    miss = np.isnan(obs).any(-1)
    assert 0.12 < miss.mean() < 0.3
    err = np.linalg.norm(obs - truth, axis=-1)[~miss]
    assert 0.001 < np.median(err) < 0.004  # ~1.5 mm per axis
    assert 0.02 < (err > 0.02).mean() < 0.09  # glitches


def test_occluded_points_are_missing(door_gripper):
    sc = door_gripper
    sc.reset()
    rng = np.random.default_rng(0)
    cfg = TrackerConfig(num_points=64, noise_sigma=0, glitch_prob=0, missing_prob=0)
    tr = PointTracker.for_scene(sc, cfg).reset(sc.model, sc.data, rng)
    assert np.isfinite(tr.observe(sc.data, rng)).all()
    # move the points behind the back wall of the carcass: nobody sees them there
    tr.local = tr.local + np.array([-0.3, 0.0, 0.0]) @ np.eye(3)
    hidden = tr.visible(sc.model, sc.data, tr.true_positions(sc.data))
    assert hidden.mean() < 0.5


def test_franka_is_seen_through_proxies(door_franka):
    sc = door_franka
    sc.reset()
    pc = render_point_cloud(sc.model, sc.data, sc.cameras)
    on_robot = np.isin(pc.body_id, sc.robot.body_ids)
    assert on_robot.sum() > 50
    # proxies are invisible to physics: no contact type/affinity
    m = sc.model
    proxies = np.flatnonzero((m.geom_group == 1) & np.isin(m.geom_bodyid, sc.robot.body_ids))
    assert proxies.size >= 8
    assert (m.geom_contype[proxies] == 0).all() and (m.geom_conaffinity[proxies] == 0).all()


def test_bench_smoke():
    from hiddenkin.benchmarks.sim import main, run

    res = run(repeats=3, robots=("gripper",))
    r = res["gripper"]
    assert r["raw_physics_ms"] > 0 and r["state_step_ratio"] > 0 and r["cloud_ms"] > 0
    assert main(["--repeats", "0"]) == 2


def _frames(sc, rng, n: int, opens_from: int, edit_at: int, step: float):
    """Frames of a scene: every third one nothing moves, otherwise the robot jitters and,
    from ``opens_from`` on, the part opens; at ``edit_at`` the model is edited so that
    the scenery moves. Yields ``(t, still)`` with kinematics computed; restores the scene."""
    m, d = sc.model, sc.data
    sc.reset()
    robot_adr = np.asarray(sc.robot.qpos_adr)
    root = sc.object_root_id
    root_pos = m.body_pos[root].copy()
    try:
        for t in range(n):
            still = t % 3 == 2
            if not still:
                d.qpos[robot_adr] += rng.normal(0, step, robot_adr.size)
                if t >= opens_from:
                    d.qpos[sc.target_qpos_adr] += step + 0.02
            if t == edit_at:
                m.body_pos[root] = root_pos + np.array([0.0, 0.02, 0.0])
            mujoco.mj_forward(m, d)
            yield t, still
    finally:
        m.body_pos[root] = root_pos
        sc.reset()


@pytest.mark.parametrize("scene_name", ["door_franka", "drawer_gripper"])
def test_incremental_caster_equals_the_full_cast(scene_name, request):
    from hiddenkin.sim.cameras import IncrementalCaster, _cast

    sc = request.getfixturevalue(scene_name)
    m, d = sc.model, sc.data
    caster = IncrementalCaster(sc.cameras, tol=0.0)
    recast = []
    for _ in _frames(sc, np.random.default_rng(3), 12, opens_from=4, edit_at=9, step=0.02):
        got = caster.cast(m, d)
        recast.append(caster.last_recast)
        for cam, (g1, d1) in zip(sc.cameras, got, strict=True):
            g2, d2 = _cast(m, d, cam, 5.0)
            np.testing.assert_array_equal(g1, g2)
            np.testing.assert_array_equal(d1[g2 >= 0], d2[g2 >= 0])
    n_rays = sum(c.width * c.height for c in sc.cameras)
    assert recast[0] == n_rays and recast[9] == n_rays
    assert recast[2] == 0 and recast[5] == 0  # frames where nothing moved
    assert 0 < max(recast[1], recast[3]) < n_rays / 2  # the robot alone: a fraction


def test_incremental_caster_render_matches_and_validates(drawer_gripper):
    from hiddenkin.sim.cameras import IncrementalCaster

    sc = drawer_gripper
    sc.reset()
    noise = CameraNoise(depth_sigma=0.003)
    caster = IncrementalCaster(sc.cameras)
    for _ in range(2):  # the first frame (full cast) and a cached one
        a = caster.render(sc.model, sc.data, np.random.default_rng(5), noise)
        b = render_point_cloud(sc.model, sc.data, sc.cameras, np.random.default_rng(5), noise)
        np.testing.assert_array_equal(a.xyz, b.xyz)
        np.testing.assert_array_equal(a.body_id, b.body_id)
    with pytest.raises(ValueError, match="rng"):
        caster.render(sc.model, sc.data, None, noise)
    with pytest.raises(ValueError, match="tol"):
        IncrementalCaster(sc.cameras, tol=-1.0)
    with pytest.raises(ValueError, match="cutoff"):
        IncrementalCaster(sc.cameras, cutoff=float("nan"))


@pytest.fixture(scope="module")
def generated_door_franka():
    from hiddenkin.assets.splits import load_split

    return build_scene(load_split("train_door", 1)[0], "franka")


@pytest.mark.parametrize("scene_name", ["door_franka", "drawer_gripper", "generated_door_franka"])
def test_visibility_cache_equals_casting_every_ray(scene_name, request):
    """The cached visibility answers as a full cast, frame after frame, while the robot
    moves, the part opens, nothing moves, and the scenery is edited; it casts few rays
    when only the robot moves and none when nothing does."""
    from hiddenkin.sim.tracking import VisibilityCache

    sc = request.getfixturevalue(scene_name)
    m, d = sc.model, sc.data
    rng = np.random.default_rng(5)
    sc.reset()
    tracker = PointTracker.for_scene(sc, TrackerConfig.exact(200)).reset(m, d, rng)
    tol = tracker.config.visibility_tol
    cache = VisibilityCache(200, len(sc.cameras), tol=0.0)
    cast = []
    for _, still in _frames(sc, rng, 14, opens_from=6, edit_at=11, step=0.03):
        pts = tracker.true_positions(d)
        if not still:  # a fifth missing, as the tracker asks (the same set when nothing
            want = rng.random(200) < 0.8  # moved: then nothing is cast)
        got = cache.query(m, d, sc.cameras, pts, want, tol)
        cast.append(cache.last_cast)
        ref = np.zeros(200, dtype=bool)
        ref[want] = tracker.visible(m, d, pts[want])
        np.testing.assert_array_equal(got, ref)
    # the demo cabinet has capsules (mj_multiRay / mj_ray); generated objects do not
    assert cache._compiled_cast == scene_name.startswith("generated")
    assert cast[0] >= 160  # the first frame casts every point asked about
    assert cast[2] == 0 and cast[5] == 0  # nothing moved
    assert max(cast[1], cast[3], cast[4]) < cast[0] / 2  # only the robot moved
    assert cast[11] >= 160


def test_incremental_tracker_observes_as_the_full_one(door_franka):
    """Same noise, misses and visibility with and without the cache (same seed)."""
    sc = door_franka
    outs = []
    for inc in (True, False):
        sc.reset()
        cfg = TrackerConfig(num_points=128, incremental_visibility=inc)
        tr = PointTracker.for_scene(sc, cfg).reset(sc.model, sc.data, np.random.default_rng(0))
        rng = np.random.default_rng(1)
        frames = []
        for t in range(8):
            sc.data.qpos[sc.target_qpos_adr] = 0.05 * max(t - 3, 0)
            mujoco.mj_forward(sc.model, sc.data)
            frames.append(tr.observe(sc.data, rng))
        outs.append(np.stack(frames))
    sc.reset()
    np.testing.assert_array_equal(outs[0], outs[1])
    assert np.isnan(outs[0]).any() and np.isfinite(outs[0]).any()


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**31 - 1))
def test_exact_occluder_tests_agree_with_mj_ray(seed):
    """The cache's box, cylinder and sphere tests say 'hit before reach' exactly when
    mj_ray does."""
    from hiddenkin.sim.tracking import _blocks

    rng = np.random.default_rng(seed)
    quat = rng.normal(size=4)
    quat /= np.linalg.norm(quat)
    size = rng.uniform(0.05, 0.3, 3)
    kind, name = [(1, "box"), (2, "cylinder"), (3, "sphere")][seed % 3]
    xml = f"""<mujoco><worldbody><body pos="0.1 -0.2 0.3" quat="{" ".join(map(str, quat))}">
      <geom type="{name}" size="{" ".join(map(str, size))}"/></body></worldbody></mujoco>"""
    m = mujoco.MjModel.from_xml_string(xml)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    gid = np.zeros(1, dtype=np.int32)
    for _ in range(50):
        origin = rng.normal(0, 1.0, 3) * 1.5
        target = np.array([0.1, -0.2, 0.3]) + rng.normal(0, 0.3, 3)
        u = (target - origin) / np.linalg.norm(target - origin)
        reach = rng.uniform(0.2, 3.0)
        dist = mujoco.mj_ray(m, d, origin, u, None, 1, -1, gid)
        expect = dist >= 0 and dist < reach
        if dist >= 0 and abs(dist - reach) < 1e-9:
            continue  # a tie
        got = _blocks(kind, origin, u, reach, d.geom_xpos[0], d.geom_xmat[0], m.geom_size[0])
        assert got == expect, (name, origin, u, reach, dist)
