"""The one episode loop: its endings and hooks, and the same episodes as the loops it
replaced (a scene rollout and an environment episode)."""

import math

import numpy as np
import pytest

from hiddenkin.envs.episode import ENDINGS, Episode, Step, env_steps, run_episode, scene_steps


def _scripted(steps: list[dict]):
    """A step function replaying ``steps`` (Step fields), recording the actions."""
    actions = []

    def step(action):
        actions.append(action)
        kw = steps[len(actions) - 1]
        return Step(obs={"t": len(actions)}, reward=1.0, **kw)

    return step, actions


def _ok(q=0.1, success=False, **kw):
    return dict(q=q, success=success, fault=False, **kw)


def test_budget_stop_fault_and_flags_end_the_episode():
    step, _ = _scripted([_ok()] * 5)
    ep = run_episode(step, lambda obs: np.zeros(9), 5)
    assert (ep.steps, ep.ended, ep.success, ep.fault) == (5, "budget", False, False)
    assert ep.q == (0.1,) * 5 and ep.reward == (1.0,) * 5 and ep.obs == {"t": 5}

    step, _ = _scripted([_ok(), _ok(q=0.3, success=True), _ok()])
    ep = run_episode(step, lambda obs: np.zeros(9), 3, stop=lambda s: s.success)
    assert (ep.steps, ep.ended, ep.success, ep.opening) == (2, "stop", True, 0.3)

    seen = []
    fault = dict(q=math.nan, success=False, fault=True, terminated=True)
    step, _ = _scripted([_ok(success=True), fault, _ok()])
    ep = run_episode(
        step,
        lambda obs: np.zeros(9),
        3,
        stop=lambda s: False,
        observers=(lambda t, s: seen.append((t, s.fault)),),
    )
    assert (ep.steps, ep.ended, ep.success, ep.fault) == (2, "fault", False, True)
    assert seen == [(1, False), (2, True)]  # the observers see the faulted step too
    assert math.isnan(ep.opening)

    for flag in ("terminated", "truncated"):
        step, _ = _scripted([_ok(), _ok(**{flag: True}), _ok()])
        ep = run_episode(step, lambda obs: np.zeros(9), 3, stop=lambda s: True)
        assert (ep.steps, ep.ended) == (1, "stop")  # the stop rule after step 1
        step, _ = _scripted([_ok(), _ok(**{flag: True}), _ok()])
        ep = run_episode(step, lambda obs: np.zeros(9), 3)
        assert (ep.steps, ep.ended) == (2, flag)
    assert set(ENDINGS) == {"budget", "fault", "terminated", "truncated", "stop"}


def test_the_policy_sees_each_new_observation():
    step, actions = _scripted([_ok()] * 3)
    seen = []

    def act(obs):
        seen.append(obs)
        return np.full(9, len(seen), float)

    ep = run_episode(step, act, 3, obs={"t": 0})
    assert ep.obs == {"t": 3}
    assert seen == [{"t": 0}, {"t": 1}, {"t": 2}]
    assert [a[0] for a in actions] == [1.0, 2.0, 3.0]
    empty = run_episode(step, act, 0, obs={"t": 0})
    assert empty == Episode(0, False, False, "budget", (), (), {"t": 0})
    with pytest.raises(ValueError, match="max_steps"):
        run_episode(step, act, -1)


def _old_rollout(scene, expert, max_steps):
    """The scripted expert's loop as it was written before the one episode loop."""
    from hiddenkin.experts.scripted import success

    fault, steps = False, max_steps
    for t in range(max_steps):
        pos, quat, fingers = expert.act()
        scene.apply_action(pos, quat, fingers)
        if scene.step():
            fault, steps = True, t + 1
            break
        if success(scene) and expert.phase == "done":
            steps = t + 1
            break
    return dict(success=bool(success(scene)) and not fault, steps=steps, q=scene.target_q())


def test_a_scene_episode_is_the_old_loops_and_stops_on_success():
    from hiddenkin.experts.scripted import ScriptedExpert, success
    from hiddenkin.sim.demo_objects import simple_cabinet
    from hiddenkin.sim.scene import build_scene

    sc = build_scene(simple_cabinet("drawer"), "gripper")
    sc.reset()
    ref = _old_rollout(sc, ScriptedExpert(sc), 300)
    qpos = sc.data.qpos.copy()
    sc.reset()
    ex = ScriptedExpert(sc)
    ep = run_episode(
        scene_steps(sc, success),
        lambda _obs: np.concatenate(ex.act()),
        300,
        stop=lambda s: s.success and ex.phase == "done",
    )
    assert ref["success"] and ref["steps"] < 300  # stopped on success, before the budget
    assert (ep.success, ep.steps, ep.ended) == (True, ref["steps"], "stop")
    assert ep.opening == ref["q"] and np.array_equal(sc.data.qpos, qpos)
    assert len(ep.q) == ep.steps and ep.obs is None


def test_an_environment_episode_is_the_old_loops():
    from hiddenkin.envs.task import OpenPartEnv
    from hiddenkin.experts.scripted import ScriptedExpert
    from hiddenkin.sim.demo_objects import simple_cabinet

    env = OpenPartEnv(
        robot="gripper",
        objects=(simple_cabinet("door"),),
        obs_mode="state",
        episode_length=40,
    )
    env.reset(seed=3)
    ex = ScriptedExpert(env.scene)
    old_q, old_r = [], []
    for _ in range(40):  # the demo's loop before
        obs, r, term, trunc, info = env.step(np.concatenate(ex.act()))
        old_q.append(info["q"])
        old_r.append(r)
        if term or trunc:
            break
    obs0, _ = env.reset(seed=3)
    ex = ScriptedExpert(env.scene)
    ep = run_episode(env_steps(env), lambda _obs: np.concatenate(ex.act()), 40, obs=obs0)
    env.close()
    assert ep.q == tuple(old_q) and ep.reward == tuple(old_r)
    assert ep.steps == len(old_q) and ep.ended in ("truncated", "terminated")
    assert np.array_equal(ep.obs["tracks"], obs["tracks"], equal_nan=True)
