"""The shipped student: small, loads safely, is the cpu-preset Franka ``ours`` policy and
acts on its own wrapper's observation. (The committed checkpoints of ``results/`` are
checked against their recipes in ``test_recipes.py``.)"""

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
