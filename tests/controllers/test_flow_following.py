"""The flow-following controller opens a door and a drawer, and its belief gets the type."""

from __future__ import annotations

import numpy as np
import pytest

from hiddenkin.articulation.joints import JointType
from hiddenkin.assets import load_split
from hiddenkin.controllers.flow_following import FlowFollowingConfig, FlowFollowingController
from hiddenkin.controllers.motion import part_motion
from hiddenkin.eval.harness import HarnessConfig, _make_env, run_episode


@pytest.mark.parametrize(
    "split,jt", [("train_door", JointType.REVOLUTE), ("train_drawer", JointType.PRISMATIC)]
)
def test_opens_and_gets_the_type(split, jt):
    obj = load_split(split, 1)
    env = _make_env(obj, HarnessConfig(steps=80))
    rec = run_episode(env, FlowFollowingController(FlowFollowingConfig(num_particles=100)), 0, 0)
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
