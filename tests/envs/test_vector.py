"""Vector env: stacking, auto-reset, agreement with single envs, and the rsl-rl adapter."""

import json

import numpy as np
import pytest
import torch

from hiddenkin.envs.task import OpenPartEnv
from hiddenkin.envs.vector import HiddenkinVecEnv, RslRlVecEnv, make_vec_env
from hiddenkin.sim.tracking import TrackerConfig

SMALL = dict(
    robot="gripper",
    max_objects=2,
    num_points=128,
    num_tracks=16,
    camera_size=32,
    episode_length=3,
    tracker=TrackerConfig.exact(16),
)


def hold(obs: dict[str, torch.Tensor], j: int = 8) -> torch.Tensor:
    p = obs["proprio"]
    fingers = torch.full((p.shape[0], 2), 0.04)
    return torch.cat([p[:, 2 * j + 3 : 2 * j + 10], fingers], 1)


@pytest.mark.parametrize("n", [2, 3, 4])
def test_shapes_and_auto_reset(n):
    venv = HiddenkinVecEnv(n, seed=10, **SMALL)
    obs, info = venv.reset()
    single = venv.single_observation_space
    for k, space in single.spaces.items():
        assert tuple(obs[k].shape) == (n, *space.shape), k
    assert len(info["object_name"]) == n
    for t in range(1, 7):
        obs, rew, term, trunc, info = venv.step(hold(obs))
        assert rew.shape == (n,) and rew.dtype == torch.float32
        ended = (t % 3) == 0
        assert bool(trunc.all()) == ended and not term.any()
        assert bool(info["done"].all()) == ended
        if ended:
            assert info["final_obs"] is not None and venv.episode_length_buf.eq(0).all()
            # the returned row is a fresh episode: tracks equal their initial positions
            assert torch.equal(obs["tracks"], obs["tracks_initial"])
        else:
            assert info["final_obs"] is None
            assert venv.episode_length_buf.eq(t % 3).all()
    venv.close()


def test_rows_match_single_environments():
    venv = make_vec_env(2, "hiddenkin/OpenDoor-v0", seed=4, **SMALL)
    obs, _ = venv.reset()
    act = hold(obs)
    vobs = venv.step(act)[0]
    for i in range(2):
        e = OpenPartEnv(splits=("train_door",), **SMALL)
        o, _ = e.reset(seed=4 + i)
        o1 = e.step(act[i].numpy())[0]
        for k in o:
            np.testing.assert_array_equal(vobs[k][i].numpy(), o1[k])


def test_bad_actions_and_sizes():
    with pytest.raises(ValueError, match="num_envs"):
        HiddenkinVecEnv(0, **SMALL)
    venv = HiddenkinVecEnv(2, **SMALL)
    with pytest.raises(RuntimeError):
        venv.step(torch.zeros(2, 9))
    venv.reset()
    with pytest.raises(ValueError, match=r"\(N, 9\)"):
        venv.step(torch.zeros(3, 9))
    with pytest.raises(ValueError, match="unknown env id"):
        make_vec_env(2, "hiddenkin/Nope-v0")


def test_a_fault_in_one_row_leaves_the_others_alone():
    """Lock step: a bad action anywhere raises before any environment moves; a physics
    fault in row 1 ends that row only (its last observation in final_obs, a fresh episode
    in its place), row 0 steps on."""
    venv = HiddenkinVecEnv(2, seed=3, **{**SMALL, "episode_length": 50})
    obs, _ = venv.reset()
    act = hold(obs)
    bad = act.clone()
    bad[1, 0] = float("nan")
    qpos0 = [e.scene.data.qpos.copy() for e in venv.envs]
    with pytest.raises(ValueError, match="finite"):
        venv.step(bad)
    for e, q in zip(venv.envs, qpos0, strict=True):  # nothing stepped
        np.testing.assert_array_equal(e.scene.data.qpos, q)
    before = venv.step(act)[0]
    sc = venv.envs[1].scene
    sc.data.qvel[sc.target_dof_adr] = np.nan
    obs, rew, term, trunc, info = venv.step(act)
    assert info["fault"].tolist() == [False, True] and term.tolist() == [False, True]
    assert rew[1] == 0.0 and info["done"].tolist() == [False, True]
    for k in obs:
        assert torch.equal(info["final_obs"][k][1], before[k][1]), k
    assert venv.episode_length_buf.tolist() == [2, 0]
    assert torch.equal(obs["tracks"][1], obs["tracks_initial"][1])  # a fresh episode
    assert np.isfinite(venv.envs[1].scene.data.qvel).all()


def test_external_episode_length_buf_truncates():
    venv = HiddenkinVecEnv(2, **SMALL)
    obs, _ = venv.reset()
    venv.episode_length_buf = torch.tensor([2, 0])
    _, _, _, trunc, _ = venv.step(hold(obs))
    assert trunc.tolist() == [True, False]


def test_rsl_rl_adapter_interface_and_one_ppo_iteration(tmp_path):
    pytest.importorskip("rsl_rl")
    from rsl_rl.env import VecEnv
    from rsl_rl.runners import OnPolicyRunner

    env = RslRlVecEnv(HiddenkinVecEnv(2, obs_mode="state", **{**SMALL, "episode_length": 5}))
    assert isinstance(env, VecEnv)
    assert env.num_envs == 2 and env.num_actions == 9 and env.max_episode_length == 5
    td = env.get_observations()
    assert td.batch_size == torch.Size([2])
    assert {"policy", "proprio", "privileged", "tracks", "tracks_mask"} <= set(td.keys())
    assert not any(torch.isnan(v).any() for v in td.values())
    cfg = {
        "algorithm": {"class_name": "PPO", "num_learning_epochs": 1, "num_mini_batches": 1},
        "actor": {
            "class_name": "MLPModel",
            "hidden_dims": [16],
            "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": 0.01},
        },
        "critic": {"class_name": "MLPModel", "hidden_dims": [16]},
        "obs_groups": {"actor": ["proprio"], "critic": ["proprio", "privileged"]},
        "num_steps_per_env": 6,
        "save_interval": 1000,
        "run_name": "test",
        "logger": "tensorboard",
        "multi_gpu": None,
    }
    json.dumps(env.cfg)  # the runner's loggers store it
    runner = OnPolicyRunner(env, cfg, log_dir=str(tmp_path), device="cpu")
    runner.learn(1, init_at_random_ep_len=True)
    obs, rew, dones, extras = env.step(
        torch.zeros(2, 9) + torch.tensor([0.0, 0, 0.6, 1, 0, 0, 0, 0.04, 0.04])
    )
    assert dones.dtype == torch.long and extras["time_outs"].shape == (2,)
    assert extras["time_outs"].dtype == torch.bool
    assert "/reward/rot" in extras["log"]
    # run to the time limit: the ended episodes' last observations come back as groups
    while not bool(dones.any()):
        obs, rew, dones, extras = env.step(
            torch.zeros(2, 9) + torch.tensor([0.0, 0, 0.6, 1, 0, 0, 0, 0.04, 0.04])
        )
    assert bool(extras["time_outs"][dones.bool()].all())  # ended by the time limit
    fo = extras["final_obs"]
    assert set(fo.keys()) == set(obs.keys()) and fo["proprio"].shape == obs["proprio"].shape


def test_rsl_rl_adapter_removes_nan_tracks():
    pytest.importorskip("rsl_rl")
    env = RslRlVecEnv(HiddenkinVecEnv(2, obs_mode="state", **{**SMALL, "tracker": None}))
    td = env.get_observations()
    assert not any(torch.isnan(v).any() for v in td.values())
    mask = td["tracks_mask"]
    assert 0 < mask.mean() < 1
    assert torch.all(td["tracks"][mask == 0] == 0)
