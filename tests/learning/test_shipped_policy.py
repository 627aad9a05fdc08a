"""The shipped student: small, loads safely, is the cpu-preset Franka ``ours`` policy and
acts on its own wrapper's observation."""

import dataclasses
import os

import pytest
import torch

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.learning.observation import CUE_DIM  # noqa: E402
from hiddenkin.learning.policy import SHIPPED_POLICY, StudentPolicy  # noqa: E402
from hiddenkin.learning.wrapper import BeliefVecEnv  # noqa: E402


def test_shipped_policy_loads_and_acts():
    assert SHIPPED_POLICY.is_file() and SHIPPED_POLICY.stat().st_size < 1_000_000
    pol = StudentPolicy.load(SHIPPED_POLICY)
    cfg = pol.config
    assert (cfg.method, cfg.preset, cfg.env.robot) == ("ours", "cpu", "franka")
    assert cfg.env.handle_cue and cfg.actions.binary_gripper and pol.iteration >= 100
    # trained on episodes that run past the success line (the current recipe)
    assert cfg.env.terminate_on_success and cfg.env.success_hold == 30
    small = dataclasses.replace(
        cfg,
        env=dataclasses.replace(cfg.env, num_envs=1, max_objects=1, episode_length=4),
        belief=dataclasses.replace(cfg.belief, num_particles=20),
    )
    env = BeliefVecEnv(small, seed=0, teacher=None)
    td = env.get_observations()
    assert td["proprio"].shape[1] == 2 * 11 + 13 + CUE_DIM
    for _ in range(3):
        a = pol.act(td)
        assert a.shape == (1, 7) and bool(torch.isfinite(a).all()) and float(a.abs().max()) <= 1
        td, *_ = env.step(a)
    env.close()


RESULTS = SHIPPED_POLICY.parents[4] / "results" / "manipulation_cpu"


@pytest.mark.parametrize(
    "name",
    [
        "ours_s1",
        "ours_s2",
        "partmanip_s0",
        "partmanip_s1",
        "partmanip_s2",
        "nap-wo-post_s0",
        "nap-wo-post_s1",
        "nap-wo-post_s2",
        "obs-flow_s0",
        "obs-flow_s1",
        "obs-flow_s2",
        "latent_s0",
        "latent_s1",
        "latent_s2",
    ],
)
def test_the_tables_checkpoints_are_the_runs_they_are_named_after(name):
    """``results/manipulation_cpu/METHOD_sSEED.pt``: the cpu-preset Franka student of that
    method and seed, fully trained, with the recipe of the shipped one."""
    path = RESULTS / f"{name}.pt"
    if not path.parent.is_dir():
        pytest.skip("not a source checkout")
    pol = StudentPolicy.load(path)
    method, seed = name.rsplit("_s", 1)
    cfg = pol.config
    assert (cfg.method, cfg.seed, cfg.preset, cfg.env.robot) == (method, int(seed), "cpu", "franka")
    assert pol.iteration == cfg.dagger.iterations == 600
    assert cfg.env.success_hold == 30


def _results_checkpoint(rel: str, stage: str, seed: int) -> StudentPolicy:
    """The checkpoint ``RESULTS/rel``, checked to be a cpu-preset Franka ``ours`` run of
    that stage and seed (skips outside a source checkout)."""
    path = RESULTS / rel
    if not RESULTS.is_dir():
        pytest.skip("not a source checkout")
    pol = StudentPolicy.load(path)
    cfg = pol.config
    assert (cfg.method, cfg.stage, cfg.seed, cfg.preset, cfg.env.robot) == (
        "ours",
        stage,
        seed,
        "cpu",
        "franka",
    )
    return pol


def _assert_fine_tuned_on_delta_h(cfg, init: str) -> None:
    """A PPO run from the checkpoint ``init`` (a path suffix), on ``Delta H`` at 0.1."""
    assert cfg.ppo.init.endswith(init)
    assert (cfg.ppo.info_signal, cfg.ppo.info_weight) == ("info_gain", 0.1)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(
    "name, signal, weight, scale",
    [
        ("ours-ppo", "info_gain", 0.1, 1.0),
        ("ours-ppo-kl", "kl", 0.1, 1.0),
        ("ours-ppo-dq", "dq", 2.0, 1.0),
        ("ours-ppo-rs", "info_gain", 0.1, 0.01),
        ("ours-ppo-l0.05", "info_gain", 0.05, 1.0),
        ("ours-ppo-kl-l0.05", "kl", 0.05, 1.0),
    ],
)
def test_the_fine_tuned_checkpoints_are_the_ppo_runs_they_are_named_after(
    name, signal, weight, scale, seed
):
    """``results/manipulation_cpu/NAME_sSEED.pt``: 200 PPO iterations on the reward with
    that interaction term (the reward ablation) from ours' student of the same seed
    (seed 0: the shipped one)."""
    pol = _results_checkpoint(f"{name}_s{seed}.pt", "ppo", seed)
    cfg = pol.config
    assert pol.iteration == cfg.ppo.iterations == 200
    assert (cfg.ppo.info_signal, cfg.ppo.info_weight) == (signal, weight)
    assert cfg.ppo.reward_scale == scale
    init = "shipped" if seed == 0 else f"ours_s{seed}/policy.pt"
    assert cfg.ppo.init.endswith(init)


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize(
    "name, source, stage, iterations, turn_after",
    [
        ("ours-stall8-ppo600", "hand", "ppo", 600, 0.0),
        ("ours-stallpart-ppo600", "part", "ppo", 600, 0.0),
        ("ours-stallpart-turn", "part", "dagger", 600, 0.2),
        ("ours-stallpart-turn-ppo", "part", "ppo", 200, 0.2),
    ],
)
def test_the_stall_memory_checkpoints_are_the_runs_they_are_named_after(
    name, source, stage, iterations, turn_after, seed
):
    """``results/manipulation_cpu/stall/NAME_sSEED.pt``: the 24%-slider pool, an 8-step
    memory of that source, the stage's iterations and the teacher's ``turn_after``."""
    pol = _results_checkpoint(f"stall/{name}_s{seed}.pt", stage, seed)
    cfg = pol.config
    assert cfg.env.splits == ("train_door", "train_drawer") + ("train_slider",) * 3
    assert (cfg.env.stall_memory, cfg.env.stall_source) == (8, source)
    assert pol.iteration == getattr(cfg, stage).iterations == iterations
    assert cfg.teacher_turn_after == turn_after
    if name == "ours-stallpart-turn-ppo":
        # fine-tuned from the distilled student of the same seed, on the information reward
        _assert_fine_tuned_on_delta_h(cfg, f"ours-stallpart-turn_s{seed}.pt")


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("stage, iterations", [("dagger", 600), ("ppo", 200)])
def test_the_turn_after_checkpoints_are_the_runs_they_are_named_after(stage, iterations, seed):
    """``results/manipulation_cpu/turn/ours-turn[-ppo]_sSEED.pt``: the paper's pool and
    proprioception (no slider split, no memory), the teacher's ``turn_after`` 0.2; the
    PPO one fine-tuned from the distilled one of the same seed with ``Delta H``."""
    name = "ours-turn" if stage == "dagger" else "ours-turn-ppo"
    pol = _results_checkpoint(f"turn/{name}_s{seed}.pt", stage, seed)
    cfg = pol.config
    assert cfg.env.splits == ("train_door", "train_drawer")
    assert cfg.env.stall_memory == 0
    assert pol.iteration == getattr(cfg, stage).iterations == iterations
    assert cfg.teacher_turn_after == 0.2
    if stage == "ppo":
        _assert_fine_tuned_on_delta_h(cfg, f"ours-turn_s{seed}.pt")
