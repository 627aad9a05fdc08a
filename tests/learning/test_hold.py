"""The hold rule (``DeltaActionConfig.hold_grip``): while the fingers hold the handle, the
gripper command is closed whatever the policy's; before the grasp, or once the handle is
gone, the policy's gripper acts; off, the rollout is untouched."""

import dataclasses
import os

import numpy as np
import pytest

from hiddenkin.envs.layout import PRIVILEGED

pytest.importorskip("rsl_rl")
os.environ.setdefault("MUJOCO_GL", "egl")


def _env(hold: bool, steps=160):
    from hiddenkin.learning.wrapper import BeliefVecEnv

    from .test_wrapper_runner import one_drawer

    cfg = one_drawer(steps)
    cfg = dataclasses.replace(cfg, actions=dataclasses.replace(cfg.actions, hold_grip=hold))
    return BeliefVecEnv(cfg, seed=0, teacher="state", terminate_on_success=False)


def _run(env, open_from: int, steps=140):
    """The teacher's labels, with the gripper commanded open from step ``open_from`` on;
    per step the executed gripper command and the part's opening."""
    td = env.get_observations()
    grip, q = [], []
    for t in range(steps):
        a = td["teacher"].clone()
        if t >= open_from:
            a[:, 6] = 1.0
        td, _, _, extras = env.step(a)
        grip.append(float(env.assembler.last_action[0, 6]))
        q.append(float(env._raw["privileged"][0, PRIVILEGED.q]))
    return np.array(grip), np.array(q), env


def _first_held_step(steps=140) -> int:
    """The first step whose fingers hold the handle under the teacher alone."""
    from hiddenkin.controllers.grasp import scene_gripping

    env = _env(False)
    td = env.get_observations()
    try:
        for t in range(steps):
            if scene_gripping(env.venv.envs[0].scene, env._contact_test()):
                return t
            td, _, _, _ = env.step(td["teacher"])
    finally:
        env.close()
    raise AssertionError("the teacher never held the handle")


def test_a_held_handle_stays_in_the_hand_when_the_policy_would_let_go():
    t_hold = _first_held_step()
    t_open = t_hold + 10  # the policy commands the hand open ten steps into the hold
    g_free, q_free, env = _run(_env(False), t_open)
    env.close()
    g_hold, q_hold, env = _run(_env(True), t_open)
    # without the rule the hand opens at once; with it the command stays closed
    assert g_free[t_open] == 1.0
    assert np.all(g_hold[t_open : t_open + 20] == -1.0)
    # before the policy's open command the two rollouts are the same step for step
    np.testing.assert_array_equal(q_free[:t_open], q_hold[:t_open])
    # held, the teacher's pull keeps opening the part; let go, it does not
    assert q_hold[-1] > q_free[-1] + 0.02
    assert env._overridden[0] >= 20 and env._held_steps[0] >= env._overridden[0]
    env.close()


def test_off_the_gripper_is_the_policys_and_no_counts_are_kept():
    env = _env(False)
    td = env.get_observations()
    for _ in range(5):
        td, _, _, _ = env.step(td["teacher"])
    assert not env._held_steps.any() and not env._overridden.any()
    env.close()
