"""The flow-following controller opens a door and a drawer, and its belief gets the type."""

from __future__ import annotations

import numpy as np
import pytest

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets import load_split
from hiddenkin.controllers.flow_following import FlowFollowingConfig, FlowFollowingController
from hiddenkin.controllers.motion import part_motion
from hiddenkin.eval.harness import HarnessConfig, _make_env, estimation_episode


@pytest.mark.parametrize(
    "split,jt", [("train_door", JointType.REVOLUTE), ("train_drawer", JointType.PRISMATIC)]
)
def test_opens_and_gets_the_type(split, jt):
    obj = load_split(split, 1)
    env = _make_env(obj, HarnessConfig(steps=80))
    rec = estimation_episode(
        env, FlowFollowingController(FlowFollowingConfig(num_particles=100)), 0, 0
    )
    env.close()
    assert rec["true"]["type"] == jt.name.lower()
    assert rec["success"], rec["opening"]
    assert rec["type_correct"] and rec["asr10"]
    # the belief starts uncertain and ends sure
    ent = rec["per_step"]["entropy"]
    assert ent is not None and ent[-1] < ent[0]
    assert rec["per_step"]["type_probs"][-1][int(jt)] > 0.9


def test_part_motion_recovers_a_rotation():
    rng = np.random.default_rng(0)
    x = rng.uniform(-0.2, 0.2, (50, 3))
    c, s = np.cos(0.3), np.sin(0.3)
    r = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    y = x @ r.T + np.array([0.1, 0.0, 0.0])
    y[:5] = np.nan
    m = part_motion(x, y)
    assert m.valid and abs(m.angle - 0.3) < 1e-6
    assert np.allclose(m.apply(x[5:]), y[5:], atol=1e-8)
    assert not part_motion(x[:3], y[:3]).valid


def test_config_validation():
    with pytest.raises(ValueError, match="step"):
        FlowFollowingConfig(step=0.0)
    with pytest.raises(ValueError, match="num_particles"):
        FlowFollowingConfig(num_particles=0)
    with pytest.raises(ValueError, match="probe_step"):
        FlowFollowingConfig(probe_step=float("nan"))
    with pytest.raises(ValueError, match="probe_confidence"):
        FlowFollowingConfig(probe_confidence=1.5)


@pytest.mark.parametrize("sigma,expected", [(0.001, "fixed"), (None, "prismatic")])
def test_online_belief_scores_registered_tracks_with_their_shared_error(sigma, expected):
    """Registered tracks of a still part carrying a steady 0.77 mm offset (one transform
    shared by every point): with the registration's error in the observation
    (``obs["registration_sigma"]``, what the harness passes for ICP tracks) the online
    belief keeps the part fixed; scored as independent points it turns prismatic. (The
    tracks alone, ``interaction=False``: with the hand's interaction a part that has not
    moved is no evidence unless a transmitted pull failed to move it, see
    ``test_a_still_part_under_a_hand_that_does_not_hold_it_is_no_evidence``.)"""
    import torch

    from hiddenkin.articulation.belief import ArticulationBelief
    from hiddenkin.articulation.synthetic import random_panel
    from hiddenkin.priors.base import PartObservation
    from hiddenkin.priors.uniform import UniformPrior

    rng = np.random.default_rng(0)
    part, _ = random_panel(rng, 400)
    ctl = FlowFollowingController(FlowFollowingConfig(num_particles=150, interaction=False))
    gen = torch.Generator().manual_seed(0)
    hyp = UniformPrior().sample(PartObservation(torch.as_tensor(part)[None]), 150, gen)
    ctl.belief = ArticulationBelief(hyp.to(dtype=torch.float64), ctl.config.belief, generator=gen)
    ctl._anchored, ctl._anchor_is_first, ctl.phase = False, False, "follow"
    ctl.initial_tracks = part
    off = rng.normal(size=3)
    off *= 0.00077 / np.linalg.norm(off)
    for t in range(12):
        obs = {"tracks": part + (off if t else 0.0)}
        if sigma is not None:
            obs["registration_sigma"] = sigma
        ctl.observe(obs)
    assert ctl.belief.config.shared_sigma == sigma
    assert JointType(int(ctl.estimate().type[0])).name.lower() == expected


class _Hand:
    """What the controller reads of the grasp primitive to build its interaction."""

    def __init__(self, holding: bool, gripping: bool):
        self.pos = np.zeros(3)
        self.holding, self._grip = holding, gripping

    def ee_pose(self):
        return self.pos.copy(), np.array([1.0, 0.0, 0.0, 0.0])

    def gripping(self):
        return self._grip


@pytest.mark.parametrize(
    "holding,gripping,phase,evidence",
    [(True, True, "probe", True), (True, False, "probe", False), (True, True, "grasp", False)],
)
def test_a_still_part_under_a_hand_that_does_not_hold_it_is_no_evidence(
    holding, gripping, phase, evidence
):
    """A still part, the hand commanding pulls along the part's normal and not moving:
    folded in as still pulls when the fingers grip the handle (the type mass moves), left
    out when they do not or the pull was commanded while reaching (the belief stays the
    prior); the tracks alone would have called it fixed."""
    import torch

    from hiddenkin.articulation.belief import ArticulationBelief
    from hiddenkin.articulation.synthetic import random_panel
    from hiddenkin.priors.base import PartObservation
    from hiddenkin.priors.uniform import UniformPrior

    rng = np.random.default_rng(1)
    part, frame = random_panel(rng, 300)
    ctl = FlowFollowingController(FlowFollowingConfig(num_particles=150))
    gen = torch.Generator().manual_seed(0)
    hyp = UniformPrior().sample(PartObservation(torch.as_tensor(part)[None]), 150, gen)
    ctl.belief = ArticulationBelief(hyp.to(dtype=torch.float64), ctl.config.belief, generator=gen)
    ctl._anchored, ctl._anchor_is_first, ctl.phase = False, False, "follow"
    ctl.initial_tracks = part
    ctl.grasp = _Hand(holding, gripping)
    ctl.grasp.pos = part.mean(0)
    prior = ctl.belief.type_probs().clone()
    folded = []
    for t in range(8):
        noisy = part + rng.normal(scale=0.001, size=part.shape) * (t > 0)
        ctl._pending = (ctl.grasp.pos.copy(), 0.02 * frame[:, 2], phase) if t else None
        before = ctl.belief.state.steps.clone()
        ctl.observe({"tracks": noisy})
        folded.append(bool(ctl.belief.state.steps[0] > before[0]))
    probs = ctl.belief.type_probs()
    if evidence:
        assert any(folded) and not torch.allclose(probs, prior)
        assert float(probs[0, JointType.FIXED]) < 0.9  # gently, not outright
    else:
        assert not any(folded[1:]) and torch.equal(probs, prior)


@pytest.mark.parametrize(
    "touch,opening,expected",
    [
        ((True, True), (0.01, 0.01), True),  # the handle between the fingers
        ((True, True), (0.0005, 0.0005), False),  # closed on nothing, pads on a knob
        ((True, False), (0.01, 0.01), True),  # one finger, partly closed
        ((True, False), (0.035, 0.035), False),  # one finger, hand still open
        ((False, False), (0.01, 0.01), False),
    ],
)
def test_a_grip_needs_something_between_the_fingers(touch, opening, expected):
    """``scene_gripping``: fingers closed all the way grip nothing, whatever they touch."""
    from types import SimpleNamespace

    from hiddenkin.controllers.grasp import scene_gripping
    from hiddenkin.experts.teacher import TeacherParams

    robot = SimpleNamespace(dof_adr=np.array([0, 1]), finger_opening=lambda _d: np.array(opening))
    scene = SimpleNamespace(data=SimpleNamespace(qvel=np.zeros(2)), robot=robot)
    teacher = SimpleNamespace(params=TeacherParams(), finger_contacts=lambda _s: touch)
    assert scene_gripping(scene, teacher) is expected
