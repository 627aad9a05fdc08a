import os

import mujoco
import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from hiddenkin.articulation.joints import JointType  # noqa: E402
from hiddenkin.experts.perturb import PERTURBATIONS, perturbed_start  # noqa: E402
from hiddenkin.experts.rollout import rollout, teacher_rollout  # noqa: E402
from hiddenkin.experts.scripted import ScriptedExpert, clip_action, open_goal  # noqa: E402
from hiddenkin.experts.teacher import (  # noqa: E402
    TEACHER_PHASES,
    StateTeacher,
    TeacherLabel,
    TeacherParams,
)
from hiddenkin.sim.demo_objects import simple_cabinet  # noqa: E402
from hiddenkin.sim.robots import FINGER_MAX  # noqa: E402
from hiddenkin.sim.scene import build_scene  # noqa: E402
from hiddenkin.sim.transforms import (  # noqa: E402
    quat_angle,
    quat_conj,
    quat_from_axis_angle,
    quat_mul,
    rotate,
)

_SCENES: dict = {}


def _scene(robot: str, kind: str):
    """One compiled scene per (robot, kind), reset by each user."""
    key = (robot, kind)
    if key not in _SCENES:
        _SCENES[key] = build_scene(simple_cabinet(kind), robot)
    sc = _SCENES[key]
    sc.reset()
    return sc


def _summary(res):
    return {k: v for k, v in res.items() if k != "phases"}


def _assert_opened(sc, res):
    assert res["success"] and not res["fault"], _summary(res)
    assert res["phase"] in ("done", "holding"), _summary(res)
    # pulled by the handle, not pushed: the hand still holds it
    hp, _ = sc.handle_world()
    p, _ = sc.robot.ee_pose(sc.data)
    assert np.linalg.norm(p - hp) < 0.05


# -- (a) the teacher's own rollouts -----------------------------------------------------------
@pytest.mark.parametrize("robot", ["gripper", "franka"])
@pytest.mark.parametrize("kind", ["door", "drawer"])
def test_teacher_opens_clipped(robot, kind):
    sc = _scene(robot, kind)
    res = teacher_rollout(sc, StateTeacher(), max_steps=250)
    _assert_opened(sc, res)
    assert [p for p in dict.fromkeys(res["phases"])][:2] == ["pregrasp", "approach"]
    assert "holding" in res["phases"] and res["phases"][-1] in ("holding", "done")


@pytest.mark.parametrize(
    "robot,entry",
    [
        ("gripper", (0, "door", 0)),
        ("franka", (3, "door", 2)),
        ("franka", (5, "drawer", 55)),
        ("gripper", (7, "drawer", 51)),
    ],
)
def test_teacher_opens_procedural(robot, entry):
    from hiddenkin.assets import generate_object

    sc = build_scene(generate_object(*entry), robot)
    _assert_opened(sc, teacher_rollout(sc, StateTeacher(), max_steps=300))


def test_teacher_opens_riddle_objects():
    """The joint, not the look, decides the motion (an ArticuRiddle object)."""
    from hiddenkin.assets import load_split

    for obj in load_split("riddle", limit=2):
        sc = build_scene(obj, "gripper")
        _assert_opened(sc, teacher_rollout(sc, StateTeacher(), max_steps=300))


def test_teacher_not_slower_than_scripted():
    for robot, kind in (("gripper", "door"), ("franka", "drawer")):
        sc = _scene(robot, kind)
        ref = rollout(sc, ScriptedExpert(sc), 300)
        sc.reset()
        res = teacher_rollout(sc, StateTeacher(), 300)
        assert res["success"] and ref["success"]
        assert res["steps"] <= 1.15 * ref["steps"], (res["steps"], ref["steps"])


@pytest.mark.parametrize("robot,kind", [("gripper", "door"), ("franka", "drawer")])
def test_teacher_drives_the_environment(robot, kind):
    """The label is the environment's action; placements and initial openings vary."""
    from hiddenkin.envs.config import RandomizationConfig
    from hiddenkin.envs.task import OpenPartEnv

    env = OpenPartEnv(
        robot=robot,
        objects=(simple_cabinet(kind),),
        obs_mode="state",
        episode_length=300,
        terminate_on_success=True,
        randomization=RandomizationConfig(initial_q_range=0.3),
    )
    t = StateTeacher()
    for seed in (0, 1):
        env.reset(seed=seed)
        info = {"success": False}
        for _ in range(300):
            sc = env.scene
            p, q = sc.robot.ee_pose(sc.data)
            a = clip_action(t.label(sc).action, p, q).astype(np.float32)
            assert env.action_space.contains(a)
            _, _, term, trunc, info = env.step(a)
            if term or trunc:
                break
        assert info["success"] and not info.get("fault", False), info


# -- (b) perturbed starts -------------------------------------------------------------------
@pytest.mark.parametrize("robot", ["gripper", "franka"])
@pytest.mark.parametrize("kind", ["door", "drawer"])
@pytest.mark.parametrize("perturbation", PERTURBATIONS)
def test_teacher_recovers_from_perturbed_start(robot, kind, perturbation):
    sc = _scene(robot, kind)
    perturbed_start(sc, perturbation, np.random.default_rng(1))
    res = teacher_rollout(sc, StateTeacher(), max_steps=300)
    assert res["success"] and not res["fault"], _summary(res)


def test_perturbations_reach_their_states():
    sc = _scene("gripper", "door")
    t = StateTeacher()
    goal = open_goal(sc, t.config)
    perturbed_start(sc, "half_open", np.random.default_rng(0))
    assert 0.2 * goal < sc.target_q() < goal
    perturbed_start(sc, "grasp_lost", np.random.default_rng(0))
    assert sc.robot.finger_opening(sc.data).max() < 0.002
    assert not any(t.finger_contacts(sc))
    assert t.label(sc).phase == "retreat"
    perturbed_start(sc, "closed_mid_approach", np.random.default_rng(0))
    assert sc.robot.finger_opening(sc.data).max() < 0.005
    assert t.label(sc).phase == "retreat"
    with pytest.raises(ValueError, match="perturbation"):
        perturbed_start(sc, "nope", np.random.default_rng(0))


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["gripper", "franka"])
def test_teacher_recovers_from_many_perturbed_starts(robot):
    from hiddenkin.assets import load_split

    fails = []
    for i, obj in enumerate(load_split("val_door", limit=4) + load_split("val_drawer", limit=4)):
        sc = build_scene(obj, robot)
        for k in PERTURBATIONS:
            perturbed_start(sc, k, np.random.default_rng(i))
            res = teacher_rollout(sc, StateTeacher(), max_steps=300)
            if not res["success"]:
                fails.append((obj.name, k))
    assert len(fails) <= 4, fails


# -- (c) a pure function of the state -------------------------------------------------------
def _advance(sc, teacher, steps):
    for _ in range(steps):
        a = teacher.label(sc).action
        p, q = sc.robot.ee_pose(sc.data)
        a = clip_action(a, p, q)
        sc.apply_action(a[:3], a[3:7], a[7:9])
        sc.step()


def test_label_is_a_function_of_state():
    sa, sb = _scene("gripper", "door"), _scene("franka", "drawer")
    t = StateTeacher()
    for steps in (0, 30, 25):  # pregrasp / approach / around the grasp
        _advance(sa, t, steps)
        _advance(sb, t, steps)
        snap = sa.data.qpos.copy(), sa.data.qvel.copy(), sa.data.ctrl.copy()
        la = t.label(sa)
        assert isinstance(la, TeacherLabel) and la.action.shape == (9,)
        assert la.phase in TEACHER_PHASES
        # reading the state leaves it unchanged
        assert all(
            np.array_equal(x, y)
            for x, y in zip(snap, (sa.data.qpos, sa.data.qvel, sa.data.ctrl), strict=True)
        )
        np.testing.assert_array_equal(t.label(sa).action, la.action)  # asked twice
        np.testing.assert_array_equal(StateTeacher().label(sa).action, la.action)  # fresh
        lb = t.label(sb)  # another scene in between changes nothing
        np.testing.assert_array_equal(t.label(sa).action, la.action)
        np.testing.assert_array_equal(StateTeacher().label(sb).action, lb.action)


def test_label_after_restoring_a_state():
    """The same physical state, reached again, gets the same label (no trajectory memory)."""
    sc = _scene("gripper", "drawer")
    t = StateTeacher()
    _advance(sc, t, 52)  # holding
    state = np.empty(mujoco.mj_stateSize(sc.model, mujoco.mjtState.mjSTATE_INTEGRATION))
    mujoco.mj_getState(sc.model, sc.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    sc.forward()
    ref = t.label(sc)
    _advance(sc, t, 20)
    mujoco.mj_setState(sc.model, sc.data, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    sc.forward()
    lab = StateTeacher().label(sc)
    assert lab.phase == ref.phase
    np.testing.assert_allclose(lab.action, ref.action, atol=1e-12)


def test_front_depth_matches_scripted_and_is_cached():
    for robot, kind in (("gripper", "door"), ("franka", "drawer")):
        sc = _scene(robot, kind)
        t = StateTeacher()
        ex = ScriptedExpert(sc)
        assert t.front_depth(sc) == pytest.approx(ex.front_depth(), abs=1e-9)
        # probed in a scratch copy: the hand in front of the handle does not change it
        _advance(sc, t, 45)
        assert StateTeacher().front_depth(sc) == pytest.approx(t.front_depth(sc), abs=1e-12)


# -- (d) phases of constructed states (floating gripper: poses set exactly) -------------------
def _place(sc, pos, quat, fingers, q_object=0.0):
    sc.reset(q_object=q_object)
    r = sc.robot
    sc.data.qpos[r.qpos_adr[:6]] = r.joint_targets(sc.data, pos, quat)
    sc.data.qpos[r.qpos_adr[6:]] = fingers
    sc.forward()


def test_phase_classification():
    """The phase switches of the reach (``smooth_reach=False``)."""
    sc = _scene("gripper", "door")
    t = StateTeacher(params=TeacherParams(smooth_reach=False))
    c = t.config
    gp, gq = t.grasp_pose(sc)
    a = rotate(gq, np.array([0.0, 0.0, 1.0]))
    n = sc.front_normal_world()
    side = rotate(gq, np.array([0.0, 1.0, 0.0]))

    assert t.label(sc).phase == "pregrasp"  # at home
    _place(sc, gp - a * c.pregrasp_dist, gq, FINGER_MAX)
    assert t.label(sc).phase == "approach"
    _place(sc, gp - a * 0.05, gq, FINGER_MAX)
    lab = t.label(sc)
    assert lab.phase == "approach"
    assert np.all(lab.fingers == FINGER_MAX)
    assert (gp - lab.pos) @ a < 0.05  # slides in
    _place(sc, gp, gq, FINGER_MAX)
    lab = t.label(sc)
    assert lab.phase == "closing" and np.all(lab.fingers == 0)
    np.testing.assert_allclose(lab.pos, gp, atol=1e-9)
    _place(sc, gp, gq, 0.0)  # pads pressed into the bar: closed on the handle
    assert all(t.finger_contacts(sc))
    assert t.label(sc).phase == "holding"
    # closed on nothing in front of the handle, or mid-approach: open and back off
    _place(sc, gp + n * 0.04, gq, 0.0)
    lab = t.label(sc)
    assert lab.phase == "retreat" and np.all(lab.fingers == FINGER_MAX)
    assert (lab.pos - sc.robot.ee_pose(sc.data)[0]) @ n > 0.03
    _place(sc, gp - a * 0.05, gq, 0.0)
    assert t.label(sc).phase == "retreat"
    # misaligned close to the front, beside the handle
    tilted = quat_mul(quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), 0.7), gq)
    _place(sc, gp + n * 0.02 + side * 0.12, tilted, FINGER_MAX)
    assert t.label(sc).phase == "retreat"
    # far out and misaligned: a limited move to the stand-off point
    _place(sc, gp + n * 0.3 + side * 0.1, tilted, FINGER_MAX)
    lab = t.label(sc)
    p, q = sc.robot.ee_pose(sc.data)
    assert lab.phase == "pregrasp"
    assert np.linalg.norm(lab.pos - p) <= c.max_lin_step + 1e-9
    assert quat_angle(lab.quat, q) <= c.max_ang_step + 1e-6
    # open past the goal
    goal = open_goal(sc, c)
    sc.reset(q_object=goal + 0.01)
    lab = t.label(sc)
    assert lab.phase == "done" and np.all(lab.fingers == 0)


def test_smooth_reach_is_one_funnel():
    """The default reach: neighbouring states get neighbouring labels, the stand-off
    shrinks as the hand lines up, a misaligned hand near the front backs out."""
    sc = _scene("gripper", "door")  # placed by the gripper's joint targets
    t = StateTeacher()
    c = t.config
    gp, gq = t.grasp_pose(sc, canonical=True)
    a = rotate(gq, np.array([0.0, 0.0, 1.0]))
    side = rotate(gq, np.array([0.0, 1.0, 0.0]))

    def label_at(pos, quat):
        _place(sc, pos, quat, FINGER_MAX)
        p, _ = sc.robot.ee_pose(sc.data)
        return t.label(sc), p

    # aligned at the stand-off: slides in by the approach step
    lab, p = label_at(gp - a * c.pregrasp_dist, gq)
    assert lab.phase == "approach" and np.all(lab.fingers == FINGER_MAX)
    assert 0.5 * c.approach_step < (lab.pos - p) @ a <= c.approach_step + 2e-3
    # beside the approach line near the front: backs out toward the stand-off
    lab, p = label_at(gp - a * 0.03 + side * 0.05, gq)
    assert lab.phase == "pregrasp" and (lab.pos - p) @ a < -0.01
    # continuity: along a line of states across the funnel's edge the label moves in
    # small steps (the phase machine jumps by the reach speed there)
    prev = None
    for k in np.linspace(0.0, 0.06, 25):
        lab, p = label_at(gp - a * 0.08 + side * k, gq)
        if prev is not None:
            assert np.linalg.norm((lab.pos - p) - prev) < 0.012, k
        prev = lab.pos - p
    # the grasp is one of the two, the same whatever the hand's roll before the grasp
    for roll in (-1.2, 1.2):
        rolled = quat_mul(gq, quat_from_axis_angle(np.array([0.0, 0.0, 1.0]), roll))
        _place(sc, gp - a * 0.2, rolled, FINGER_MAX)
        np.testing.assert_allclose(t.grasp_pose(sc, canonical=True)[1], gq, atol=1e-6)


@pytest.mark.parametrize("kind", ["door", "drawer"])
def test_holding_moves_along_the_true_joint(kind):
    sc = _scene("gripper", kind)
    t = StateTeacher()
    q0 = 0.3 if kind == "door" else 0.1
    sc.reset(q_object=q0)
    gp, gq = t.grasp_pose(sc)
    _place(sc, gp, gq, 0.0, q_object=q0)
    lab = t.label(sc)
    assert lab.phase == "holding" and np.all(lab.fingers == 0)
    j = sc.joint_world()
    p, q = sc.robot.ee_pose(sc.data)
    d = lab.pos - p
    if j.type == JointType.REVOLUTE:
        # on the circle about the true axis, turned the opening way by the lead
        r0, r1 = p - j.pivot, lab.pos - j.pivot
        perp = lambda v: v - j.axis * (v @ j.axis)  # noqa: E731
        assert np.linalg.norm(perp(r1)) == pytest.approx(np.linalg.norm(perp(r0)), abs=1e-9)
        assert np.cross(perp(r0), perp(r1)) @ j.axis > 0
        ang = quat_angle(lab.quat, q)
        assert 0 < ang <= t.params.lead_angle + 1e-9
    else:
        assert np.linalg.norm(np.cross(d, j.axis)) < 1e-9 and d @ j.axis > 0
        assert d @ j.axis <= t.params.lead_dist + 1e-9
        assert quat_angle(lab.quat, q) < 1e-6


@pytest.mark.parametrize("q0", [0.0, 0.05, 0.1, 0.3])
def test_turn_after_ramps_the_turn_lead(q0):
    """``turn_after``: the holding label's turn ahead of the door grows linearly from none
    at the closed door to the full lead at ``turn_after``; the position leads along the
    same arc either way, and 0 is the default teacher's label exactly."""
    sc = _scene("gripper", "door")
    base, ramped = StateTeacher(), StateTeacher(params=TeacherParams(turn_after=0.2))
    sc.reset(q_object=q0)
    gp, gq = base.grasp_pose(sc)
    _place(sc, gp, gq, 0.0, q_object=q0)
    lb, lr = base.label(sc), ramped.label(sc)
    assert lb.phase == lr.phase == "holding"
    np.testing.assert_allclose(lr.pos, lb.pos, atol=1e-12)  # the pull is the same
    _, cur_q = sc.robot.ee_pose(sc.data)
    j = sc.joint_world()
    # the two labels differ by a turn about the true axis: the share of the lead not ramped
    diff = quat_mul(lb.quat, quat_conj(lr.quat))
    share = min(q0 / 0.2, 1.0)
    assert quat_angle(lb.quat, lr.quat) == pytest.approx(
        (1 - share) * base.params.lead_angle, abs=1e-6
    )
    if share < 1:
        assert abs(float(diff[1:] @ j.axis)) / np.linalg.norm(diff[1:]) == pytest.approx(
            1, abs=1e-6
        )
    if q0 == 0.0:  # a door that has not moved: the hand keeps its orientation
        assert quat_angle(lr.quat, cur_q) < quat_angle(lb.quat, cur_q)
    np.testing.assert_array_equal(
        StateTeacher(params=TeacherParams(turn_after=0.0)).label(sc).action, lb.action
    )


def test_turn_after_leaves_drawers_alone():
    sc = _scene("gripper", "drawer")
    sc.reset(q_object=0.0)
    t = StateTeacher()
    gp, gq = t.grasp_pose(sc)
    _place(sc, gp, gq, 0.0)
    np.testing.assert_array_equal(
        StateTeacher(params=TeacherParams(turn_after=0.3)).label(sc).action, t.label(sc).action
    )


def test_clip_action():
    p = np.array([0.1, 0.2, 0.5])
    q = np.array([1.0, 0.0, 0.0, 0.0])
    far = np.concatenate(
        [p + [0.3, 0.0, 0.4], quat_from_axis_angle(np.array([0, 0, 1.0]), 1.0), [0.01, 0.02]]
    )
    out = clip_action(far, p, q)
    assert np.linalg.norm(out[:3] - p) == pytest.approx(0.06)
    np.testing.assert_allclose((out[:3] - p) / 0.06, [0.6, 0.0, 0.8], atol=1e-12)
    assert quat_angle(out[3:7], q) == pytest.approx(0.2)
    np.testing.assert_array_equal(out[7:], [0.01, 0.02])
    near = np.concatenate([p + 0.01, quat_from_axis_angle(np.array([1.0, 0, 0]), 0.1), [0, 0]])
    np.testing.assert_allclose(clip_action(near, p, q), near, atol=1e-12)


def test_teacher_params_validation():
    with pytest.raises(ValueError, match="lead_angle"):
        TeacherParams(lead_angle=0.0)
    with pytest.raises(ValueError, match="open_frac"):
        TeacherParams(open_frac=1.5)
    for bad in (-0.1, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="turn_after"):
            TeacherParams(turn_after=bad)


def test_compare_teacher_cli(tmp_path):
    import json

    from hiddenkin.experts.evaluate import TEACHER_METHODS, main

    out = tmp_path / "t.json"
    assert (
        main(
            [
                "--teacher",
                "--split",
                "train_drawer",
                "--robot",
                "gripper",
                "--limit",
                "1",
                "--starts",
                "own,grasp_lost",
                "--max-steps",
                "200",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    res = json.loads(out.read_text())
    assert set(res["summary"]) == {"own", "grasp_lost"}
    assert set(res["summary"]["own"]) == set(TEACHER_METHODS)
    assert len(res["episodes"]) == 2 * len(TEACHER_METHODS)
    assert res["summary"]["own"]["teacher"]["successes"] == 1
    assert main(["--teacher", "--starts", "nope", "--limit", "1", "--out", str(out)]) == 2


def test_label_along_the_true_joint_is_the_label() -> None:
    """Told the true joint, the teacher labels as it does on its own; told another one,
    only the holding label changes (it opens along the joint it was told)."""
    from dataclasses import replace

    sc = _scene("gripper", "door")
    t = StateTeacher()
    truth = sc.joint_world()
    slide = replace(truth, type=JointType.PRISMATIC, axis=np.asarray(sc.front_normal_world()))
    seen = set()
    for steps in (0, 30, 25, 10, 10):
        _advance(sc, t, steps)
        ref = t.label(sc)
        same = t.label(sc, truth)
        assert same.phase == ref.phase
        np.testing.assert_array_equal(same.action, ref.action)
        other = t.label(sc, slide)
        assert other.phase == ref.phase
        seen.add(ref.phase)
        if ref.phase == "holding":
            move = other.action[:3] - ref.action[:3]
            assert np.linalg.norm(move) > 1e-3  # a pull straight out, not along the arc
        else:
            np.testing.assert_array_equal(other.action, ref.action)
    assert "holding" in seen
