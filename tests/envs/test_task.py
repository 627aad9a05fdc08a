"""OpenPartEnv: observations against the scene's ground truth, randomisation, faults."""

import math

import mujoco
import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import JointType, apply_joint_motion
from hiddenkin.envs.config import RandomizationConfig
from hiddenkin.envs.task import PRIVILEGED_NAMES, OpenPartEnv
from hiddenkin.sim.placement import default_placement
from hiddenkin.sim.scene import build_scene
from hiddenkin.sim.tracking import TrackerConfig

SMALL = dict(
    robot="gripper",
    max_objects=2,
    num_points=512,
    num_tracks=32,
    camera_size=40,
    episode_length=6,
    tracker=TrackerConfig.exact(32),
)


@pytest.fixture(scope="module", params=["train_door", "train_drawer"])
def env(request):
    e = OpenPartEnv(splits=(request.param,), **SMALL)
    yield e
    e.close()


def hold_action(obs, j):
    """Stay where the gripper is (target = current ee pose), fingers open."""
    p = obs["proprio"]
    return np.concatenate([p[2 * j + 3 : 2 * j + 10], [0.04, 0.04]]).astype(np.float32)


def test_observation_matches_ground_truth(env):
    obs, info = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    s = env.scene
    jw = s.joint_world()
    priv = obs["privileged"]
    assert priv.shape == (len(PRIVILEGED_NAMES),)
    assert priv[int(jw.type)] == 1 and priv[:3].sum() == 1
    np.testing.assert_allclose(priv[3:6], jw.axis, atol=1e-6)
    np.testing.assert_allclose(priv[6:9], jw.pivot, atol=1e-5)
    np.testing.assert_allclose(priv[11:14], s.handle_world()[0], atol=1e-5)
    np.testing.assert_allclose(obs["proprio"][-3:], s.part_center_world(), atol=1e-5)
    np.testing.assert_allclose(obs["proprio"][:-3], s.robot.proprio(s.data), atol=1e-5)
    assert len(env.proprio_names) == obs["proprio"].shape[0] == 29
    assert info["joint_type"] == int(jw.type)
    np.testing.assert_array_equal(obs["tracks"], obs["tracks_initial"])
    # segmentation: masked points lie on the target part (within its closed box)
    m = obs["pointcloud_mask"].astype(bool)
    assert 0 < m.sum() < m.size
    ext = np.linalg.norm(s.obj.part_extent) + 0.1
    d = np.linalg.norm(obs["pointcloud"][m, :3] - s.part_center_world(), axis=1)
    assert np.all(d < ext)
    assert np.all((obs["pointcloud"][:, 3:] >= 0) & (obs["pointcloud"][:, 3:] <= 1))


def test_tracks_follow_the_true_joint(env):
    obs, _ = env.reset(seed=5)
    s = env.scene
    jw = s.joint_world()
    dq = 0.4 if jw.type == JointType.REVOLUTE else 0.1
    s.data.qpos[s.target_qpos_adr] = dq
    mujoco.mj_forward(s.model, s.data)
    tracks = env._observe()["tracks"]
    x0 = torch.as_tensor(obs["tracks_initial"], dtype=torch.float64)
    ref = apply_joint_motion(
        torch.tensor(int(jw.type)),
        torch.as_tensor(jw.axis),
        torch.as_tensor(jw.pivot),
        torch.tensor(dq, dtype=torch.float64),
        x0,
    ).numpy()
    seen = ~np.isnan(tracks).any(1)
    assert seen.mean() > 0.5
    np.testing.assert_allclose(tracks[seen], ref[seen], atol=2e-3)
    assert np.linalg.norm(tracks[seen] - obs["tracks_initial"][seen], axis=1).min() > 1e-3


def test_moved_scene_equals_a_fresh_build(env):
    env.reset(seed=11)
    s = env.scene
    assert not np.allclose(s.placement.pos, default_placement().pos)
    fresh = build_scene(s.obj, "gripper", s.placement)
    fresh.reset(None, 0.0)
    obj_geoms = np.isin(s.model.geom_bodyid, s.object_body_ids)
    np.testing.assert_allclose(
        s.data.geom_xpos[obj_geoms], fresh.data.geom_xpos[obj_geoms], atol=1e-9
    )
    np.testing.assert_allclose(
        s.data.geom_xmat[obj_geoms], fresh.data.geom_xmat[obj_geoms], atol=1e-9
    )


def test_placement_randomisation_within_ranges():
    e = OpenPartEnv(**SMALL)
    nom = default_placement()
    offs, yaws = [], []
    for seed in range(12):
        e.reset(seed=seed)
        offs.append(e.scene.placement.pos - nom.pos)
        yaws.append(e.scene.placement.yaw - nom.yaw)
    offs, yaws = np.array(offs), np.array(yaws)
    assert np.abs(offs[:, :2]).max() <= 0.05 + 1e-12 and np.abs(offs[:, 2]).max() == 0
    assert np.abs(yaws).max() <= math.radians(15) + 1e-12
    assert np.abs(offs[:, :2]).max() > 0.02 and np.abs(yaws).max() > math.radians(5)
    e2 = OpenPartEnv(randomization=RandomizationConfig.none(), **SMALL)
    e2.reset(seed=0)
    np.testing.assert_allclose(e2.scene.placement.pos, nom.pos)


def test_seeding_is_deterministic(env):
    a, _ = env.reset(seed=7)
    act = hold_action(a, 8)
    a1 = env.step(act)[0]
    b, _ = env.reset(seed=7)
    b1 = env.step(act)[0]
    c, _ = env.reset(seed=8)
    for k in a:
        np.testing.assert_array_equal(a[k], b[k])
        np.testing.assert_array_equal(a1[k], b1[k])
    assert not np.array_equal(a["pointcloud"], c["pointcloud"])


def test_incremental_cast_gives_the_full_cast_cloud():
    kw = dict(SMALL, splits=("train_door",), episode_length=20)
    envs = [OpenPartEnv(incremental_cast=flag, **kw) for flag in (True, False)]
    try:
        obs = [e.reset(seed=3)[0] for e in envs]
        rng = np.random.default_rng(0)
        for _ in range(5):  # the hand moves between frames
            act = hold_action(obs[0], 8)
            act[:3] += rng.normal(0, 0.02, 3).astype(np.float32)
            obs = [e.step(act)[0] for e in envs]
            np.testing.assert_array_equal(obs[0]["pointcloud"], obs[1]["pointcloud"])
            np.testing.assert_array_equal(obs[0]["pointcloud_mask"], obs[1]["pointcloud_mask"])
        assert envs[0]._caster.last_recast < sum(c.width * c.height for c in envs[0].cameras)
    finally:
        for e in envs:
            e.close()


def test_noisy_tracks_have_nans_and_stay_close_and_deterministic():
    e = OpenPartEnv(**{**SMALL, "tracker": None, "num_tracks": 64})
    o, _ = e.reset(seed=1)
    o2, _ = e.reset(seed=1)
    np.testing.assert_array_equal(o["tracks"], o2["tracks"])  # NaN-aware equality
    s = e.scene
    seen = ~np.isnan(o["tracks"]).any(1)
    assert 0.5 < seen.mean() < 0.95  # 20% missing per frame, plus occlusion
    err = np.linalg.norm(o["tracks"][seen] - e.tracker.true_positions(s.data)[seen], axis=1)
    assert np.median(err) < 0.01
    assert e.observation_space.contains(o)


def test_bad_actions_raise_clear_errors(env):
    with pytest.raises(RuntimeError, match="reset"):
        OpenPartEnv(**SMALL).step(np.zeros(9))
    obs, _ = env.reset(seed=0)
    act = hold_action(obs, 8)
    with pytest.raises(ValueError, match="9 values"):
        env.step(act[:8])
    bad = act.copy()
    bad[0] = np.nan
    with pytest.raises(ValueError, match="finite"):
        env.step(bad)
    bad = act.copy()
    bad[3:7] = 0
    with pytest.raises(ValueError, match="quaternion"):
        env.step(bad)


def test_physics_fault_ends_the_episode(env):
    obs, _ = env.reset(seed=0)
    s = env.scene
    s.data.qvel[s.target_dof_adr] = np.nan
    o, r, term, trunc, info = env.step(hold_action(obs, 8))
    assert term and not trunc and info["fault"] and r == 0.0
    assert env.observation_space.contains(o)
    with pytest.raises(RuntimeError):
        env.step(hold_action(obs, 8))
    obs, _ = env.reset(seed=1)
    assert env.observation_space.contains(obs)


def test_success_and_bonus_once(env):
    obs, _ = env.reset(seed=2)
    s = env.scene
    revolute = env.joint_type == JointType.REVOLUTE
    q = 0.8 if revolute else min(0.3, 0.98 * s.obj.joint.upper)
    s.data.qpos[s.target_qpos_adr] = q
    mujoco.mj_forward(s.model, s.data)
    _, r1, _, _, i1 = env.step(hold_action(obs, 8))
    _, r2, _, _, i2 = env.step(hold_action(obs, 8))
    assert i1["success"] and i2["success"]
    assert i1["reward_succ"] == 1.0 and i2["reward_succ"] == 0.0
    assert r1 - r2 > 90
    for i in (i1, i2):
        cfg = env.config.reward
        total = cfg.lambda_rot * i["reward_rot"] + cfg.lambda_dist * i["reward_dist"]
        total += cfg.lambda_succ * i["reward_succ"]
        assert abs(total - (r1 if i is i1 else r2)) < 1e-9


def test_truncation_at_episode_length(env):
    obs, _ = env.reset(seed=4)
    act = hold_action(obs, 8)
    flags = [env.step(act)[3] for _ in range(env.config.episode_length)]
    assert flags == [False] * (env.config.episode_length - 1) + [True]


def test_franka_proprio_and_state_mode():
    e = OpenPartEnv(**{**SMALL, "robot": "franka", "obs_mode": "state", "max_objects": 1})
    obs, _ = e.reset(seed=0)
    assert set(obs) == {"proprio", "privileged", "tracks", "tracks_initial"}
    assert obs["proprio"].shape == (35,) and e.observation_space.contains(obs)
    o, *_ = e.step(hold_action(obs, 11))
    assert e.observation_space.contains(o)


def test_tracker_size_must_match():
    with pytest.raises(ValueError, match="num_tracks"):
        OpenPartEnv(**{**SMALL, "num_tracks": 8})


def test_initial_opening_and_part_frame():
    e = OpenPartEnv(**{**SMALL, "randomization": RandomizationConfig(initial_q_range=0.5)})
    qs = []
    for seed in range(4):
        obs, info = e.reset(seed=seed)
        qs.append(info["q"])
        assert 0 <= info["q"] <= 0.5 * e.scene.obj.joint.upper + 1e-9
        np.testing.assert_allclose(obs["privileged"][9], info["q"], atol=1e-6)
        handle, normal = e.part_frame()
        np.testing.assert_allclose(handle, e.scene.handle_world()[0], atol=1e-9)
        np.testing.assert_allclose(normal, e.scene.front_normal_world(), atol=1e-9)
    assert max(qs) > 0.01


def test_unknown_override_is_named():
    with pytest.raises(ValueError, match="num_pointz"):
        OpenPartEnv(num_pointz=3)


@pytest.mark.parametrize("robot,split", [("gripper", "train_door"), ("franka", "riddle")])
def test_cached_visibility_gives_the_same_tracks_while_the_part_opens(robot, split):
    """Whole expert episodes (approach, grasp, opening) on several objects: the tracker
    with cached, compiled visibility reports exactly what casting every ray reports."""
    from hiddenkin.experts.scripted import ScriptedExpert

    kw = dict(
        robot=robot,
        splits=(split,),
        max_objects=3,
        obs_mode="state",
        num_tracks=64,
        episode_length=150,
        terminate_on_success=False,
    )
    envs = [
        OpenPartEnv(**kw, tracker=TrackerConfig(num_points=64, incremental_visibility=v))
        for v in (True, False)
    ]
    moved = 0.0
    for seed in range(2):
        obs = [e.reset(seed=seed, options={"object_index": seed})[0] for e in envs]
        assert envs[0].tracker._cache._compiled_cast
        expert = ScriptedExpert(envs[0].scene)
        for _ in range(150):
            a = np.concatenate(expert.act())
            obs = [e.step(a)[0] for e in envs]
            np.testing.assert_array_equal(obs[0]["tracks"], obs[1]["tracks"])
        moved = max(moved, abs(envs[0].scene.target_q()))
    assert moved > 0.1  # the part did open in at least one episode
