"""A grasp whose fingers closed on nothing is taken again (``empty_regrasps``).

On this validation flap at this seed the Franka's reach times out 4 cm short of the bar
while its base still slides, and the fingers close on air. The loop without the setting
then probes with an empty hand, the flap never moves and the belief keeps its prior; with
it, the hand opens, reaches again from where it now is, and the flap opens."""

import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")


def _episode(**kw):
    from hiddenkin.baselines.registry import make_method
    from hiddenkin.envs.episode import env_steps
    from hiddenkin.eval.harness import (
        HarnessConfig,
        _first_cloud,
        _make_env,
        episode_seed,
        split_objects,
    )

    objs = split_objects("val", "door", 16)
    idx = [o.name for o in objs].index("cab_door_f048_s100008")
    env = _make_env(objs[idx : idx + 1], HarnessConfig(steps=120, robot="franka"))
    m = make_method("ours", **kw)
    s = episode_seed(objs[idx].name, 2)
    obs, _ = env.reset(seed=s, options={"object_index": 0})
    obs = _first_cloud(env, obs)
    m.reset(env, obs, np.random.default_rng([s, 1]))
    step = env_steps(env)
    qmax = 0.0
    for _ in range(120):
        st = step(m.act(obs))
        obs, qmax = st.obs, max(qmax, st.q)
        if m.done:
            break
    env.close()
    return m, qmax


@pytest.mark.parametrize("regrasps", [0, 2])
def test_fingers_closed_on_nothing_take_the_handle_again(regrasps):
    m, qmax = _episode(empty_regrasps=regrasps)
    if regrasps == 0:
        assert m.empty_regrasps == 0 and qmax < 0.01  # an empty hand moved nothing
    else:
        assert 1 <= m.empty_regrasps <= 2 and qmax > 0.03


def test_empty_regrasps_is_checked():
    from hiddenkin.controllers.flow_following import FlowFollowingConfig

    with pytest.raises(ValueError, match="empty_regrasps"):
        FlowFollowingConfig(empty_regrasps=-1)
