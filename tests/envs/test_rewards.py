"""Task reward terms: bounds, weighting, and the once-only success bonus."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hiddenkin.envs.config import RewardConfig
from hiddenkin.envs.rewards import distance_reward, rotation_reward, task_reward

vec = arrays(np.float64, (5, 3), elements=st.floats(-2, 2))


@settings(max_examples=50, deadline=None)
@given(vec, vec)
def test_rotation_reward_is_cosine_to_inward_normal(a, n):
    ok = (np.linalg.norm(a, axis=1) > 1e-3) & (np.linalg.norm(n, axis=1) > 1e-3)
    a, n = a[ok], n[ok]
    r = rotation_reward(a, n)
    assert np.all(np.abs(r) <= 1 + 1e-9)
    ref = [-(x @ y) / np.linalg.norm(x) / np.linalg.norm(y) for x, y in zip(a, n, strict=True)]
    np.testing.assert_allclose(r, ref, atol=1e-9)


@settings(max_examples=50, deadline=None)
@given(vec, vec)
def test_distance_reward_is_minus_distance(p, h):
    r = distance_reward(p, h)
    assert np.all(r <= 0)
    ref = [-np.sqrt(((x - y) ** 2).sum()) for x, y in zip(p, h, strict=True)]
    np.testing.assert_allclose(r, ref)


@settings(max_examples=30, deadline=None)
@given(arrays(np.float64, (40,), elements=st.floats(0, 1.5)))
def test_bonus_paid_exactly_once_per_episode(qs):
    cfg = RewardConfig()
    paid = np.bool_(False)
    total = 0.0
    for q in qs:
        t = task_reward(
            np.array([1.0, 0, 0]),
            np.array([-1.0, 0, 0]),
            np.zeros(3),
            np.zeros(3),
            np.float64(q),
            np.float64(cfg.bonus_door),
            paid,
            cfg,
        )
        total += float(t.succ)
        paid = t.bonus_paid
        # weights as documented; at the handle, facing the part: rot = 1, dist = 0
        np.testing.assert_allclose(t.reward, cfg.lambda_rot + cfg.lambda_succ * t.succ)
    assert total == float((qs > cfg.bonus_door).any())


def test_reward_weights_are_the_papers():
    cfg = RewardConfig()
    assert (cfg.lambda_rot, cfg.lambda_dist, cfg.lambda_succ) == (0.2, 2.0, 100.0)
    assert cfg.bonus_door == 0.7
    assert abs(cfg.success_door - 0.5236) < 1e-4 and cfg.success_drawer == 0.2
