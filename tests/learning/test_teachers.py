"""The belief's state teacher: the joint it is told, from the belief's moving particles."""

import math

import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.learning.teachers import belief_joints, make_teacher, reads_belief, teacher_action

R, P, F = int(JointType.REVOLUTE), int(JointType.PRISMATIC), int(JointType.FIXED)


def _hyp(types, axes, pivots, log_w):
    t = torch.tensor([types])
    ax = torch.tensor([axes], dtype=torch.float64)
    pv = torch.tensor([pivots], dtype=torch.float64)
    return Hypotheses.create(
        t,
        ax,
        pv,
        torch.zeros(1, 3, dtype=torch.float64),
        torch.tensor([log_w], dtype=torch.float64),
    )


def test_belief_joints_skip_fixed_mass() -> None:
    # most mass on fixed, then a revolute about z through (0, 0.3, 0), a light slider
    h = _hyp(
        [F, R, R, P],
        [[0, 0, 1], [0, 0, 1], [0, 0, 1], [1, 0, 0]],
        [[0, 0, 0], [0, 0.3, 0], [0, 0.3, 0], [0, 0, 0]],
        [math.log(0.7), math.log(0.12), math.log(0.12), math.log(0.06)],
    )
    (j,) = belief_joints(h)
    assert j.type == JointType.REVOLUTE
    np.testing.assert_allclose(j.axis, [0, 0, 1], atol=1e-9)
    np.testing.assert_allclose(j.pivot[:2], [0, 0.3], atol=1e-9)


def test_belief_joints_all_fixed_gives_a_slide_and_batches() -> None:
    a = _hyp([F, F], [[1, 0, 0], [1, 0, 0]], [[0, 0, 0]] * 2, [0.0, -1.0])
    b = _hyp([P, R], [[0, 1, 0], [0, 0, 1]], [[0, 0, 0]] * 2, [0.0, -3.0])
    h = Hypotheses.create(
        torch.cat([a.types, b.types]),
        torch.cat([a.axis, b.axis]),
        torch.cat([a.pivot, b.pivot]),
        torch.cat([a.reference, b.reference]),
        torch.cat([a.log_weights, b.log_weights]),
    )
    ja, jb = belief_joints(h)
    assert ja.type == JointType.PRISMATIC and np.allclose(ja.axis, [1, 0, 0])
    assert jb.type == JointType.PRISMATIC and np.allclose(jb.axis, [0, 1, 0])


def test_teacher_kinds() -> None:
    assert reads_belief(make_teacher("belief")) and not reads_belief(make_teacher("state"))
    with pytest.raises(ValueError, match="belief"):
        make_teacher("nope")


def test_belief_teacher_told_the_truth_is_the_state_teacher() -> None:
    from hiddenkin.sim.demo_objects import simple_cabinet
    from hiddenkin.sim.scene import build_scene

    sc = build_scene(simple_cabinet("drawer"), "gripper")
    state, belief = make_teacher("state"), make_teacher("belief")
    for _ in range(70):
        a = teacher_action(state, sc)
        np.testing.assert_array_equal(teacher_action(belief, sc, sc.joint_world()), a)
        sc.apply_action(a[:3], a[3:7], a[7:9])
        sc.step()
    assert sc.target_q() > 0.01  # it reached the holding phase and pulled
