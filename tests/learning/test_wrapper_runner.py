"""Belief in the loop, the student network, and DAgger runs (tiny budgets)."""

import json
import math
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.learning.config import preset  # noqa: E402
from hiddenkin.learning.observation import CUE_DIM  # noqa: E402
from hiddenkin.learning.wrapper import BeliefVecEnv  # noqa: E402

TINY = {
    "env": {
        "robot": "gripper",
        "num_envs": 2,
        "num_points": 64,
        "camera_size": 16,
        "num_tracks": 32,
        "episode_length": 12,
        "max_objects": 2,
    },
    "belief": {"num_particles": 20},
    "network": {"point_widths": (16, 32), "proprio_widths": (16,), "head_widths": (32,)},
    "dagger": {
        "iterations": 4,
        "num_steps_per_env": 4,
        "buffer_size": 256,
        "batch_size": 16,
        "updates_per_iteration": 2,
        "save_interval": 2,
    },
}


def tiny(method="ours", **kw):
    return preset("cpu", method=method, **{"teacher": "scripted", **TINY, **kw})


def one_drawer(steps: int):
    """A tiny configuration of one environment on the first training drawer, ``steps``
    control steps an episode, 20 particles."""
    return tiny(
        belief={"num_particles": 20},
        env={
            "num_envs": 1,
            "num_points": 64,
            "camera_size": 16,
            "num_tracks": 32,
            "episode_length": steps,
            "max_objects": 1,
            "splits": ("train_drawer",),
        },
    )


@pytest.mark.parametrize("method", ["ours", "partmanip", "obs-flow", "nap-wo-post"])
def test_observation_groups_and_flow_channels(method):
    env = BeliefVecEnv(tiny(method), seed=0, teacher="scripted")
    td = env.get_observations()
    c = 6 if method == "partmanip" else 9
    assert td["points"].shape == (2, 64, c)
    assert td["proprio"].shape == (2, 29 + CUE_DIM) and td["teacher"].shape == (2, 7)
    assert bool((td["teacher"].abs() <= 1).all())
    for _ in range(14):  # past the episode length: every row resets once
        td, rew, done, extras = env.step(td["teacher"])
        assert torch.isfinite(rew).all()
        assert not any(torch.isnan(v).any() for v in td.values())
        if c == 9:
            mask = env._raw["pointcloud_mask"].astype(bool)
            flow = td["points"][..., 6:].numpy()
            assert np.all(flow[~mask] == 0)  # zero off the part
        assert {"rot", "dist", "succ", "info_gain", "kl", "dq"} <= set(extras["terms"])
        if "final_obs" in extras:
            assert extras["final_obs"]["points"].shape == td["points"].shape
        for r in extras["episodes"]:
            assert r.steps >= 1 and r.estimate.type_probs.shape == (1, 3)
            assert len(r.q_trace) == r.steps
    if method in ("ours", "nap-wo-post"):
        assert float(np.abs(td["points"][..., 6:].numpy()).max()) > 0
    env.close()


def test_handle_cue_is_the_first_frames_handle_pose_held_for_the_episode():
    env = BeliefVecEnv(tiny("partmanip"), seed=3, teacher="scripted")
    td = env.get_observations()
    j = 8  # gripper joints: proprio = 2 J joint values, base, ee, ee quat, part centre
    base = env._raw["proprio"][:, 2 * j : 2 * j + 3]
    hp0 = env._raw["privileged"][:, 11:14]
    cue = td["proprio"][:, 29:].numpy()
    np.testing.assert_allclose(cue[:, :3], hp0 - base, atol=1e-5)
    ee = env._raw["proprio"][:, 2 * j + 3 : 2 * j + 6]
    np.testing.assert_allclose(cue[:, 3:6], hp0 - ee, atol=1e-5)
    for k in (6, 9, 12, 15):  # unit axes
        np.testing.assert_allclose(np.linalg.norm(cue[:, k : k + 3], axis=1), 1, atol=1e-5)
    world = cue[:, :3] + base  # the cue in the world frame (the gripper's base moves)
    ended = False
    for _ in range(14):  # the episode length is 12: every row resets once
        td, _, done, extras = env.step(td["teacher"])
        base = env._raw["proprio"][:, 2 * j : 2 * j + 3]
        now = td["proprio"][:, 29:32].numpy() + base
        d = done.numpy().astype(bool)
        # held (not re-read) while the episode lasts, though the handle moves
        np.testing.assert_allclose(now[~d], world[~d], atol=1e-5)
        if d.any():
            ended = True
            # the new episode's cue is its own first frame's handle
            np.testing.assert_allclose(now[d], env._raw["privileged"][d, 11:14], atol=1e-5)
            world[d] = now[d]
    assert ended
    off = BeliefVecEnv(tiny("partmanip", env={**TINY["env"], "handle_cue": False}), seed=3)
    assert off.get_observations()["proprio"].shape == (2, 29)
    env.close()
    off.close()


def test_cue_axes_hidden_while_the_fingers_are_commanded_closed():
    cfg = tiny("partmanip", env={**TINY["env"], "cue_axes_while_held": False})
    env = BeliefVecEnv(cfg, seed=3)
    ref = BeliefVecEnv(tiny("partmanip"), seed=3)
    td, td_ref = env.get_observations(), ref.get_observations()
    np.testing.assert_array_equal(td["proprio"].numpy(), td_ref["proprio"].numpy())
    a = np.zeros((2, 7), np.float32)
    a[0, 6], a[1, 6] = -1.0, 1.0  # row 0 closes the fingers, row 1 keeps them open
    td, *_ = env.step(torch.as_tensor(a))
    td_ref, *_ = ref.step(torch.as_tensor(a))
    cue, cue_ref = td["proprio"][:, 29:].numpy(), td_ref["proprio"][:, 29:].numpy()
    assert np.all(cue[0, 6:12] == 0) and np.linalg.norm(cue_ref[0, 6:9]) > 0.99
    np.testing.assert_array_equal(cue[0, :6], cue_ref[0, :6])  # the handle's position stays
    np.testing.assert_array_equal(cue[0, 12:], cue_ref[0, 12:])
    np.testing.assert_array_equal(cue[1], cue_ref[1])  # open: the whole cue
    env.close()
    ref.close()


@pytest.mark.parametrize("source", ["hand", "part"])
def test_stall_memory_is_the_mean_motion_of_the_last_k_steps(source):
    from collections import deque

    from hiddenkin.learning.actions import delta_to_absolute
    from hiddenkin.learning.observation import OBSERVED_FLOW_SCALE, STALL_DIMS
    from hiddenkin.sim.robots import FINGER_MAX

    k, j, dim = 3, 8, STALL_DIMS[source]
    cfg = tiny("ours", env={**TINY["env"], "stall_memory": k, "stall_source": source})
    env = BeliefVecEnv(cfg, seed=5, teacher="scripted")
    td = env.get_observations()
    assert td["proprio"].shape == (2, 29 + CUE_DIM + dim)
    assert np.all(td["proprio"][:, -dim:].numpy() == 0)  # nothing moved yet
    empty = np.zeros(8)
    window = [deque([empty] * k, maxlen=k) for _ in range(2)]
    ended, part_moved, closed_seen = False, False, False
    for t in range(14):  # the episode length is 12: every row resets once
        ee = env._raw["proprio"][:, 2 * j + 3 : 2 * j + 6].astype(np.float64)
        quat = env._raw["proprio"][:, 2 * j + 6 : 2 * j + 10].astype(np.float64)
        tracks = env._raw["tracks"].astype(np.float64)
        a = td["teacher"].numpy().astype(np.float64)
        a[:, :3] += 0.3 * np.sin(t + np.arange(2))[:, None]  # not only the teacher's motion
        a[:, 6] = 1.0 if t % 12 < 4 else -1.0  # fingers open, then closed
        target = delta_to_absolute(a, ee, quat, cfg.actions)[:, :3]
        td, _, done, extras = env.step(torch.as_tensor(a, dtype=torch.float32))
        d = done.numpy().astype(bool)
        for i in range(2):
            if d[i]:  # the final obs carries the ended episode's window, this step included
                fin = extras["final_obs"]["proprio"][i, -dim:].numpy()
                assert np.isfinite(fin).all() and np.abs(fin).max() > 0
                window[i] = deque([empty] * k, maxlen=k)
                ended = True
                continue
            after = env._raw["proprio"][i, 2 * j + 3 : 2 * j + 6]
            disp = [
                np.linalg.norm(env._raw["tracks"][i, m] - tracks[i, m])
                for m in range(tracks.shape[1])
                if np.isfinite(tracks[i, m]).all() and np.isfinite(env._raw["tracks"][i, m]).all()
            ]
            moved = float(np.median(disp)) if disp else 0.0
            part_moved |= moved > 1e-4
            closed = float(env._raw["proprio"][i, j - 2 : j].min() < 0.75 * FINGER_MAX)
            closed_seen |= closed > 0
            window[i].append(np.concatenate([target[i] - ee[i], after - ee[i], [moved], [closed]]))
        mean = np.stack([np.mean(w, 0) for w in window])
        if source == "hand":
            want = mean[:, :6] / OBSERVED_FLOW_SCALE
        else:
            want = np.concatenate([mean[:, 6:7] / OBSERVED_FLOW_SCALE, mean[:, 7:]], 1)
        np.testing.assert_allclose(td["proprio"][:, -dim:].numpy(), want, atol=1e-3)
    assert ended and part_moved and closed_seen
    env.close()
    with pytest.raises(ValueError, match="stall_memory"):
        tiny("ours", env={**TINY["env"], "stall_memory": -1})
    with pytest.raises(ValueError, match="stall_source"):
        tiny("ours", env={**TINY["env"], "stall_memory": 2, "stall_source": "force"})


def test_frozen_prior_is_never_updated_and_posterior_is():
    long = {"env": {**TINY["env"], "episode_length": 150}}
    env_p = BeliefVecEnv(tiny("nap-wo-post", **long), seed=1, teacher="scripted")
    env_o = BeliefVecEnv(tiny("ours", **long), seed=1, teacher="scripted")
    for env in (env_p, env_o):
        td = env.get_observations()
        for _ in range(130):
            td, *_ = env.step(td["teacher"])
    assert int(env_p.belief.state.steps.max()) == 0
    assert int(env_o.belief.state.steps.max()) > 0


def test_the_oracle_diagnostic_starts_every_belief_at_the_true_joint():
    env = BeliefVecEnv(tiny("ours", belief={"num_particles": 20, "prior": "oracle"}), seed=2)
    td = env.get_observations()
    for _ in range(14):  # every row resets once: the new episodes start at their joint too
        priv = env._raw["privileged"]
        est = env.belief.estimate()
        np.testing.assert_array_equal(est.type.numpy(), priv[:, :3].argmax(1))
        for i in range(env.num_envs):
            if est.type[i] == 2:
                continue
            cos = float(np.dot(est.axis[i].numpy(), priv[i, 3:6]))
            assert cos > 1 - 1e-6  # signed: the opening direction
        flow = td["points"][..., 6:].numpy()
        mask = env._raw["pointcloud_mask"].astype(bool)
        assert np.all(flow[~mask] == 0)
        td, *_ = env.step(td["teacher"])
    env.close()
    with pytest.raises(ValueError, match="BeliefSettings.prior must be one of"):
        tiny("ours", belief={"prior": "nap"})


def test_the_latent_variant_reads_its_history_and_acts_without_the_joint(tmp_path):
    from hiddenkin.learning.policy import StudentPolicy
    from hiddenkin.learning.runner import DaggerRunner

    cfg = tiny("latent")
    env = BeliefVecEnv(cfg, seed=4, teacher="scripted")
    td = env.get_observations()
    steps = cfg.latent.history
    assert td["points"].shape == (2, 64, 6) and td["joint"].shape == (2, 9)
    d = td["proprio"].shape[1] + 7 + 9
    assert td["history"].shape == (2, steps, d)
    h = td["history"].numpy()
    np.testing.assert_array_equal(h, np.repeat(h[:, -1:], steps, 1))  # the first frame
    assert np.all(h[:, :, td["proprio"].shape[1] : -9] == 0)  # no action yet
    priv = env._raw["privileged"]
    np.testing.assert_allclose(td["joint"][:, 3:6].numpy(), priv[:, 3:6])  # the true axis
    for _ in range(14):  # every row resets once (episode length 12)
        act = td["teacher"]
        prev = td["history"].numpy()
        td, _, done, _ = env.step(act)
        h = td["history"].numpy()
        p = td["proprio"].shape[1]
        np.testing.assert_allclose(h[:, -1, :p], td["proprio"].numpy(), atol=1e-6)
        est = env.belief.estimate()
        np.testing.assert_allclose(h[:, -1, -9:-6], est.type_probs.numpy(), atol=1e-6)
        for i in range(2):
            if done[i]:  # a new episode: its first frame repeated, no previous action
                np.testing.assert_array_equal(h[i], np.repeat(h[i, -1:], steps, 0))
                assert np.all(h[i, :, p : p + 7] == 0)
            else:  # the window moved by one, the last action is the one sent
                np.testing.assert_array_equal(h[i, :-1], prev[i, 1:])
                np.testing.assert_allclose(h[i, -1, p : p + 7], act[i].numpy(), atol=1e-6)
    env.close()
    run = DaggerRunner(cfg, tmp_path / "run")
    row = run.learn()
    run.close()
    assert math.isfinite(row["latent_matching"]) and row["latent_matching"] > 0
    pol = StudentPolicy.load(tmp_path / "run" / "policy.pt")
    assert pol.model.use_true_latent is False  # evaluation: the history's latent
    env = BeliefVecEnv(cfg, seed=4, teacher=None)
    td = env.get_observations()
    a = pol.act(td)
    td["joint"] = torch.full_like(td["joint"], 1e3)
    assert torch.equal(pol.act(td), a)  # the actor never reads the privileged joint
    td["history"] = td["history"] + 1.0
    assert not torch.equal(pol.act(td), a)
    env.close()
    with pytest.raises(ValueError, match="distilled only"):
        tiny("latent", stage="ppo")


def test_actions_are_checked():
    env = BeliefVecEnv(tiny(), seed=0, teacher=None)
    env.get_observations()
    with pytest.raises(ValueError, match=r"\(N, 7\)"):
        env.step(torch.zeros(2, 9))
    with pytest.raises(ValueError, match="finite"):
        env.step(torch.full((2, 7), float("nan")))


def test_student_is_invariant_to_point_order():
    from tensordict import TensorDict

    from hiddenkin.learning.networks import PointNetModel

    obs = TensorDict(
        {"points": torch.randn(3, 50, 9), "proprio": torch.randn(3, 29)}, batch_size=[3]
    )
    m = PointNetModel(
        obs,
        {"actor": ["points", "proprio"]},
        "actor",
        7,
        hidden_dims=[16],
        point_widths=[8, 16],
        proprio_widths=[8],
        distribution_cfg={"class_name": "GaussianDistribution", "init_std": 0.2},
    )
    perm = torch.randperm(50)
    shuffled = TensorDict(
        {"points": obs["points"][:, perm], "proprio": obs["proprio"]}, batch_size=[3]
    )
    assert torch.allclose(m(obs), m(shuffled), atol=1e-6)
    assert m(obs, stochastic_output=True).shape == (3, 7)
    with pytest.raises(ValueError, match="exactly one point group"):
        PointNetModel(obs, {"actor": ["proprio"]}, "actor", 7)


def _weights(path):
    from hiddenkin.learning.checkpoint import load_checkpoint

    return load_checkpoint(path)["student_state_dict"]


@pytest.mark.parametrize("method", ["ours", "latent"])
def test_resume_after_a_kill_continues_exactly(tmp_path, method):
    """4 iterations straight == 2 iterations, the process gone, then resumed to 4."""
    from hiddenkin.learning.runner import DaggerRunner

    straight = DaggerRunner(tiny(method), tmp_path / "a")
    straight.learn()
    straight.close()
    first = DaggerRunner(tiny(method), tmp_path / "b")
    first.learn(iterations=2)  # saves at iteration 2 (save_interval) before stopping
    first.close()
    del first
    with open(tmp_path / "b" / "progress.jsonl", "a") as f:  # a row logged after the save
        f.write('{"iteration": 3, "behavior": 1.0}\n')
    resumed = DaggerRunner(tiny(method), tmp_path / "b", resume=True)
    assert resumed.iteration == 2
    resumed.learn()
    resumed.close()
    a, b = _weights(tmp_path / "a" / "policy.pt"), _weights(tmp_path / "b" / "policy.pt")
    assert a.keys() == b.keys()
    for k in a:
        assert torch.equal(a[k], b[k]), k
    rows = [line for line in (tmp_path / "b" / "progress.jsonl").read_text().splitlines()]
    assert len(rows) == 4


def test_checkpoint_errors(tmp_path):
    from hiddenkin.learning.checkpoint import load_checkpoint
    from hiddenkin.learning.runner import DaggerRunner

    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00not a checkpoint")
    with pytest.raises(ValueError, match="unreadable"):
        load_checkpoint(bad)
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    with pytest.raises(FileNotFoundError, match="--resume"):
        DaggerRunner(tiny(), tmp_path / "none", resume=True)
    r = DaggerRunner(tiny(), tmp_path / "run")
    r.learn(iterations=1)
    r.close()
    ck = tmp_path / "run" / "checkpoints" / "last.pt"
    ck.write_bytes(ck.read_bytes()[:200])  # a truncated copy
    with pytest.raises(ValueError, match="unreadable"):
        DaggerRunner(tiny(), tmp_path / "run", resume=True)
    with pytest.raises(ValueError, match="already holds a run"):
        DaggerRunner(tiny(), tmp_path / "run")


def test_training_episodes_end_after_the_part_has_stayed_open_for_success_hold_steps():
    long = {**TINY["env"], "episode_length": 120, "num_envs": 1, "max_objects": 1}
    ends = {}
    for term, hold in ((False, 1), (True, 1), (True, 12)):
        cfg = tiny(env={**long, "terminate_on_success": term, "success_hold": hold})
        env = BeliefVecEnv(cfg, seed=0, teacher="scripted")
        td = env.get_observations()
        for _ in range(120):
            td, _, done, extras = env.step(td["teacher"])
            if extras["episodes"]:
                ends[term, hold] = extras["episodes"][0]
                break
        env.close()
    assert ends[False, 1].steps == 120 and ends[False, 1].success  # held open to the end
    first = ends[True, 1]
    assert first.success and first.steps < 120  # ended at the success line
    assert ends[True, 12].success and ends[True, 12].steps == first.steps + 11
    assert bool(np.all(np.asarray(ends[True, 12].q_trace[first.steps - 1 :]) > 0))


def test_configs_written_before_terminate_on_success_keep_their_episodes():
    from hiddenkin.learning.config import config_from_dict, config_to_dict

    d = config_to_dict(tiny(env={**TINY["env"], "success_hold": 7}))
    assert config_from_dict(d, stored=True).env.success_hold == 7
    del d["env"]["terminate_on_success"], d["env"]["success_hold"]
    assert config_from_dict(d).env.success_hold == 30  # an override dict: the defaults
    old = config_from_dict(d, stored=True).env  # a run written before the fields
    assert old.terminate_on_success is True and old.success_hold == 1


def test_belief_teacher_labels_from_the_belief():
    """The ``belief`` teacher's labels differ from the state teacher's only where the
    belief's estimate is not the true joint."""
    from hiddenkin.learning.teachers import belief_joints

    cfg = tiny(teacher="belief", belief={"num_particles": 20, "still_pulls": True})
    env = BeliefVecEnv(cfg, seed=0)
    td = env.get_observations()
    for _ in range(14):
        td, rew, _, _ = env.step(td["teacher"])
        assert torch.isfinite(rew).all() and torch.isfinite(td["teacher"]).all()
    assert len(belief_joints(env.belief.hypotheses)) == env.num_envs


@pytest.mark.parametrize("method", ["ours", "latent"])
def test_minibatches_split_into_passes_on_the_cpu_train_the_same(tmp_path, method, monkeypatch):
    """A minibatch above dagger.CPU_POINTS_PER_PASS goes through the student in passes
    whose weighted gradients sum to the whole minibatch's (equal up to float rounding)."""
    from hiddenkin.learning import dagger
    from hiddenkin.learning.runner import DaggerRunner

    whole = DaggerRunner(tiny(method), tmp_path / "a")
    whole.learn(iterations=2)
    whole.close()
    monkeypatch.setattr(dagger, "CPU_POINTS_PER_PASS", 64 * 5)  # 16 samples: 4 passes
    split = DaggerRunner(tiny(method), tmp_path / "b")
    assert len(split.alg._passes({"points": torch.zeros(16, 64, 9)}, 16)) == 4
    split.learn(iterations=2)
    split.close()
    a, b = _weights(tmp_path / "a" / "policy.pt"), _weights(tmp_path / "b" / "policy.pt")
    for k in a:
        torch.testing.assert_close(a[k], b[k], rtol=1e-4, atol=1e-5, msg=k)
    ra = [json.loads(x) for x in (tmp_path / "a" / "progress.jsonl").read_text().splitlines()]
    rb = [json.loads(x) for x in (tmp_path / "b" / "progress.jsonl").read_text().splitlines()]
    for x, y in zip(ra, rb, strict=True):
        assert math.isclose(x["behavior"], y["behavior"], rel_tol=1e-4)
