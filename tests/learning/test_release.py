"""DAgger's released grasps (``DaggerConfig.release_prob``): a hand that holds a part which
has started to move lets go and draws back, only in DAgger's labelled rollout; the teacher
keeps labelling, so it retakes the part; off, or without a teacher, nothing changes."""

import dataclasses
import os

import numpy as np
import pytest

from hiddenkin.envs.layout import PRIVILEGED
from hiddenkin.learning.config import DaggerConfig

pytest.importorskip("rsl_rl")
os.environ.setdefault("MUJOCO_GL", "egl")


def _env(prob, teacher="state", stage="dagger", steps=120):
    from hiddenkin.learning.wrapper import BeliefVecEnv

    from .test_wrapper_runner import one_drawer

    cfg = one_drawer(steps)
    cfg = dataclasses.replace(
        cfg, stage=stage, dagger=dataclasses.replace(cfg.dagger, release_prob=prob)
    )
    return BeliefVecEnv(cfg, seed=0, teacher=teacher, terminate_on_success=False)


def _run(env, steps=120):
    """Step the teacher's labels; per step the executed gripper command, the steps of a
    release left, and the part's opening."""
    td = env.get_observations()
    grip, left, q = [], [], []
    for _ in range(steps):
        td, _, _, _ = env.step(td["teacher"])
        grip.append(float(env.assembler.last_action[0, 6]))
        left.append(int(env._release_left[0]))
        q.append(float(env._raw["privileged"][0, PRIVILEGED.q]))
    env.close()
    return np.array(grip), np.array(left), np.array(q)


def test_a_held_part_is_let_go_and_the_teacher_retakes_it():
    grip, left, q = _run(_env(0.05))
    started = np.flatnonzero((left == 3) & (np.r_[0, left[:-1]] == 0))
    assert len(started) >= 1  # releases happened
    for s in started:
        assert np.all(grip[s : s + 4] == 1.0)  # the fingers open for release_steps steps
        assert abs(q[s - 1]) > 0.02  # only on a part away from closed
    # the teacher took it again: the fingers close after the first release, and the part
    # opens further
    after = started[0] + 4
    assert (grip[after:] < 0).any()
    assert q[after:-1].max() > q[started[0]] + 0.01


def test_off_or_unlabelled_or_not_dagger_the_rollout_is_untouched():
    g0, l0, q0 = _run(_env(0.0))
    assert not l0.any()
    for env in (_env(0.2, stage="ppo"), _env(0.2, teacher=None)):
        assert not env._releases
        env.close()
    # and the rows with a release probability but no release drawn equal the plain run
    g1, _, q1 = _run(_env(1e-12))
    np.testing.assert_array_equal(g0, g1)
    np.testing.assert_array_equal(q0, q1)


def test_release_settings_are_checked():
    with pytest.raises(ValueError, match="release_prob"):
        DaggerConfig(release_prob=1.5)
    with pytest.raises(ValueError, match="release_prob"):
        DaggerConfig(release_prob=float("nan"))
    with pytest.raises(ValueError, match="release_steps"):
        DaggerConfig(release_steps=0)
