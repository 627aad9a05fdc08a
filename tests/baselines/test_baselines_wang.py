"""Wang et al. fit: recovers synthetic revolute and prismatic joints from clean tracks."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.metrics import asr, axis_angle_error
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.baselines.wang import fit_joint, joint_direction


def _truth(j):
    return (torch.tensor([int(j.type)]), torch.tensor(j.axis[None]), torch.tensor(j.pivot[None]))


@pytest.mark.parametrize("seed", range(5))
@pytest.mark.parametrize("jt", [JointType.REVOLUTE, JointType.PRISMATIC])
def test_fit_recovers_joint(seed, jt):
    rng = np.random.default_rng(seed)
    pts, frame = random_panel(rng)
    j = random_joint(rng, pts, frame, jt)
    dq = np.array([0.0, 0.4 if jt == JointType.REVOLUTE else 0.15])
    tr = make_tracks(pts, j, dq, TrackNoise(sigma=0.0), rng)
    est = fit_joint(tr[0], tr[-1])
    assert int(est.type[0]) == int(jt)
    assert bool(asr(est, *_truth(j), 1.0)[0])
    # signed: the estimate's axis opens the part the way it moved
    assert float(est.axis[0].numpy() @ j.axis) > 0.99
    g = pts[0]
    d = joint_direction(est, g)
    moved = make_tracks(pts[:1], j, np.array([1e-3]), TrackNoise(sigma=0.0), rng)[0, 0] - g
    assert float(d @ moved / np.linalg.norm(moved)) > 0.99


def test_fit_noisy_tracks_and_no_motion():
    rng = np.random.default_rng(7)
    pts, frame = random_panel(rng)
    j = random_joint(rng, pts, frame, JointType.REVOLUTE)
    tr = make_tracks(
        pts,
        j,
        np.array([0.0, 0.5]),
        TrackNoise(sigma=0.0015, glitch_prob=0.05, missing_prob=0.2),
        rng,
    )
    est = fit_joint(tr[0], tr[-1])
    assert int(est.type[0]) == int(JointType.REVOLUTE)
    assert float(axis_angle_error(est.axis, torch.tensor(j.axis[None]))[0]) < 5.0
    still = make_tracks(pts, j, np.array([0.0, 0.0]), TrackNoise(sigma=0.0015), rng)
    assert int(fit_joint(still[0], still[1]).type[0]) == int(JointType.FIXED)
    empty = np.full_like(pts, np.nan)
    assert int(fit_joint(empty, empty).type[0]) == int(JointType.FIXED)
