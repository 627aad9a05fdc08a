"""RL fine-tuning of a distilled student (tiny budgets): the reward it pays, the critic
warm-up, the teacher regulariser, exact resumption and the checks on ``--init``."""

import dataclasses
import math
import os

import numpy as np
import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.learning.config import PPOConfig, preset  # noqa: E402
from hiddenkin.learning.wrapper import RunningScale, reward_weights  # noqa: E402

from .test_wrapper_runner import TINY, tiny  # noqa: E402

TINY_PPO = {
    "iterations": 4,
    "num_steps_per_env": 6,
    "num_learning_epochs": 2,
    "num_mini_batches": 2,
    "save_interval": 2,
    "critic_warmup": 1,
    "da_updates": 2,
}


@pytest.fixture(scope="module")
def student(tmp_path_factory):
    """A distilled tiny ``ours`` student (2 DAgger iterations)."""
    from hiddenkin.learning.runner import DaggerRunner

    out = tmp_path_factory.mktemp("dagger")
    r = DaggerRunner(tiny(dagger={**TINY["dagger"], "iterations": 2}), out)
    r.learn()
    r.close()
    return out / "policy.pt"


def ppo_cfg(init, method="ours", **ppo):
    return tiny(method=method, stage="ppo", ppo={**TINY_PPO, "init": str(init), **ppo})


def _state(path, key):
    from hiddenkin.learning.checkpoint import load_checkpoint

    return load_checkpoint(path)[key]


def test_reward_pays_the_configured_interaction_term():
    from hiddenkin.envs.config import RewardConfig

    task = RewardConfig()
    w, scale = reward_weights(preset("cpu"), task)
    assert w["info_gain"] == 0.1 and scale is None  # dagger: logged, not optimised
    for signal, standardised in (("info_gain", True), ("kl", True), ("dq", False)):
        cfg = preset("cpu", stage="ppo", ppo={"info_signal": signal, "info_weight": 0.2})
        w, scale = reward_weights(cfg, task)
        assert w[signal] == 0.2 and (scale is not None) == standardised
        assert {"rot", "dist", "succ"} <= set(w)
    w, scale = reward_weights(preset("cpu", stage="ppo", ppo={"info_signal": "none"}), task)
    assert set(w) == {"rot", "dist", "succ"} and scale is None


def test_running_scale_is_the_sample_standard_deviation():
    rng = np.random.default_rng(0)
    x = rng.normal(2.0, 3.0, 500)
    s = RunningScale()
    for chunk in np.array_split(x, 7):
        s.update(np.append(chunk, np.nan))  # non-finite values are skipped
    assert math.isclose(s.std, float(np.std(x, ddof=1)), rel_tol=1e-9)
    t = RunningScale()
    t.load_state_dict(s.state_dict())
    assert t.std == s.std
    assert RunningScale().std == 1.0  # nothing seen yet: paid as it is


def test_ppo_config_is_checked():
    with pytest.raises(ValueError, match="info_signal"):
        PPOConfig(info_signal="surprise")
    with pytest.raises(ValueError, match="info_weight"):
        PPOConfig(info_weight=float("nan"))
    with pytest.raises(ValueError, match="stage"):
        preset("cpu", stage="rl")


def test_warm_up_trains_the_critic_only_then_the_actor_moves(student, tmp_path):
    from hiddenkin.learning.runner import PPORunner

    r = PPORunner(ppo_cfg(student, iterations=2, save_interval=1), tmp_path / "run")
    params = dict(r.alg.get_policy().named_parameters())
    init = {k: v.detach().clone() for k, v in params.items()}
    loaded = _state(student, "student_state_dict")
    assert all(torch.equal(loaded[k], v) for k, v in init.items())  # the actor is the student
    r.learn(iterations=1)
    for k, v in init.items():  # warm-up: its weights stay (its input statistics run on)
        assert torch.equal(params[k].detach(), v), k
    critic0 = {k: v.clone() for k, v in r.alg._raw_critic.state_dict().items()}
    r.learn(iterations=1)
    assert any(not torch.equal(params[k].detach(), v) for k, v in init.items())
    assert any(not torch.equal(v, r.alg._raw_critic.state_dict()[k]) for k, v in critic0.items())
    r.close()


def test_ppo_resume_after_a_kill_continues_exactly(student, tmp_path):
    """4 iterations straight == 2, the process gone, then resumed to 4 (actor, critic)."""
    from hiddenkin.learning.runner import PPORunner

    straight = PPORunner(ppo_cfg(student), tmp_path / "a")
    straight.learn()
    straight.close()
    first = PPORunner(ppo_cfg(student), tmp_path / "b")
    first.learn(iterations=2)
    first.close()
    del first
    resumed = PPORunner(ppo_cfg(student), tmp_path / "b", resume=True)
    assert resumed.iteration == 2
    resumed.learn()
    resumed.close()
    for key in ("actor_state_dict", "critic_state_dict"):
        a = _state(tmp_path / "a" / "checkpoints" / "last.pt", key)
        b = _state(tmp_path / "b" / "checkpoints" / "last.pt", key)
        for k in a:
            assert torch.equal(a[k], b[k]), (key, k)
    rows = (tmp_path / "b" / "progress.jsonl").read_text().splitlines()
    assert len(rows) == 4
    import json

    last = json.loads(rows[-1])
    assert math.isfinite(last["reward"]) and math.isfinite(last["teacher_regression"])
    assert "Reward/info_gain" in last


def test_the_fine_tuned_policy_loads_as_a_student(student, tmp_path):
    from hiddenkin.learning.policy import StudentPolicy
    from hiddenkin.learning.runner import PPORunner

    r = PPORunner(ppo_cfg(student, iterations=1), tmp_path / "run")
    r.learn()
    r.close()
    pol = StudentPolicy.load(tmp_path / "run" / "policy.pt")
    assert pol.config.stage == "ppo" and pol.iteration == 1


def test_init_must_be_a_student_of_this_run(student, tmp_path):
    from hiddenkin.learning.runner import PPORunner

    with pytest.raises(ValueError, match="method='ours', this run 'partmanip'"):
        PPORunner(ppo_cfg(student, method="partmanip"), tmp_path / "a")
    memory = ppo_cfg(student)
    memory = dataclasses.replace(memory, env=dataclasses.replace(memory.env, stall_memory=4))
    with pytest.raises(ValueError, match="stall_memory=0, this run 4"):
        PPORunner(memory, tmp_path / "d")
    with pytest.raises(FileNotFoundError):
        PPORunner(ppo_cfg(tmp_path / "missing.pt"), tmp_path / "b")
    with pytest.raises(ValueError, match="trains stage 'ppo'"):
        PPORunner(tiny(), tmp_path / "c")


def test_a_run_that_pays_the_kl_computes_it():
    """``--info-signal kl`` pays the KL between consecutive beliefs even though the
    belief settings leave its (costly) report off; a run that does not pay it skips it."""
    from hiddenkin.learning.wrapper import BeliefVecEnv

    long = {"env": {**TINY["env"], "episode_length": 120}}  # the hand reaches the part
    kl_cfg = tiny(stage="ppo", ppo={**TINY_PPO, "info_signal": "kl"}, **long)
    assert not kl_cfg.belief.report_kl
    env = BeliefVecEnv(kl_cfg, seed=1, teacher="scripted")
    plain = BeliefVecEnv(tiny(stage="ppo", ppo=TINY_PPO), seed=1)
    assert plain._wants_kl is False
    plain.close()
    td, paid = env.get_observations(), 0.0
    for _ in range(120):
        td, rew, _, extras = env.step(td["teacher"])
        kl = np.asarray(extras["terms"]["kl"])
        assert np.all(np.isfinite(kl)) and torch.isfinite(rew).all()
        paid += float(np.abs(kl).sum())
    assert paid > 0
    env.close()


def test_reward_scale_scales_what_ppo_learns_from(student, tmp_path, monkeypatch):
    """``reward_scale`` multiplies the rewards the library stores (the critic's targets);
    the environment's reward, which the logs report, is unchanged."""
    from rsl_rl.algorithms import PPO

    from hiddenkin.learning.runner import PPORunner

    stored, raw = [], []
    orig = PPO.process_env_step

    def spy(self, obs, rewards, dones, extras):
        stored.append(rewards.clone())
        return orig(self, obs, rewards, dones, extras)

    monkeypatch.setattr(PPO, "process_env_step", spy)
    r = PPORunner(ppo_cfg(student, iterations=1, reward_scale=0.25), tmp_path / "run")
    assert r.alg.reward_scale == 0.25
    step = r.env.step

    def env_step(actions):
        out = step(actions)
        raw.append(out[1].clone())
        return out

    r.env.step = env_step
    r.learn(iterations=1)
    r.close()
    assert len(stored) == len(raw) == TINY_PPO["num_steps_per_env"]
    for s, w in zip(stored, raw, strict=True):
        assert torch.allclose(s, 0.25 * w)
    assert any(float(w.abs().max()) > 0 for w in raw)
    with pytest.raises(ValueError, match="reward_scale"):
        PPOConfig(reward_scale=0.0)


def test_da_weight_decays_per_update_after_the_warm_up(student, tmp_path):
    """``da_decay``: lambda_DA is da_weight * da_decay ** k after k updates past the
    warm-up, logged each iteration; 1 keeps it constant (the paper's objective)."""
    import json

    from hiddenkin.learning.runner import PPORunner

    r = PPORunner(ppo_cfg(student, da_weight=2.0, da_decay=0.5), tmp_path / "d")
    r.learn()
    r.close()
    rows = [json.loads(x) for x in (tmp_path / "d" / "progress.jsonl").read_text().splitlines()]
    # update 1 is the warm-up (no regression); updates 2..4 use 2 * 0.5 ** (update - 2)
    assert [row["Loss/da_weight"] for row in rows] == [2.0, 2.0, 1.0, 0.5]
    with pytest.raises(ValueError, match="da_decay"):
        PPOConfig(da_decay=1.5)


def test_da_weight_stops_at_its_floor(student, tmp_path):
    """``da_floor``: the decay stops at the floor, and a resumed schedule is the same."""
    import json

    from hiddenkin.learning.runner import PPORunner

    r = PPORunner(ppo_cfg(student, da_weight=2.0, da_decay=0.5, da_floor=0.75), tmp_path / "d")
    r.learn()
    r.close()
    rows = [json.loads(x) for x in (tmp_path / "d" / "progress.jsonl").read_text().splitlines()]
    assert [row["Loss/da_weight"] for row in rows] == [2.0, 2.0, 1.0, 0.75]
    with pytest.raises(ValueError, match="da_floor"):
        PPOConfig(da_floor=float("nan"))


def test_evaluation_time_success_is_logged_and_changes_nothing(student, tmp_path):
    """``eval_interval``: the mean actions' success on fixed objects is logged every so
    many iterations, and the trained weights are those of a run without it."""
    import dataclasses
    import json

    from hiddenkin.learning.runner import PPORunner

    plain = PPORunner(ppo_cfg(student), tmp_path / "a")
    plain.learn()
    plain.close()
    cfg = dataclasses.replace(ppo_cfg(student), eval_interval=2, eval_objects=3)
    r = PPORunner(cfg, tmp_path / "b")
    r.learn()
    r.close()
    rows = [json.loads(x) for x in (tmp_path / "b" / "progress.jsonl").read_text().splitlines()]
    evals = [row.get("Eval/success") for row in rows]
    assert evals[0] is None and evals[2] is None
    assert all(0.0 <= evals[i] <= 1.0 for i in (1, 3))
    a = _state(tmp_path / "a" / "checkpoints" / "last.pt", "actor_state_dict")
    b = _state(tmp_path / "b" / "checkpoints" / "last.pt", "actor_state_dict")
    assert all(torch.equal(a[k], b[k]) for k in a)
