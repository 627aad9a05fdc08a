"""H-SAUR's hypothesis simulation, AKM's affordance map, the method registry."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.baselines.akm import GeometricFeatures, affordance_scores
from hiddenkin.baselines.base import EstimationMethod
from hiddenkin.baselines.hsaur import HSaurConfig, candidate_directions, simulate_pushes
from hiddenkin.baselines.registry import METHODS, make_method


def _panel():
    # a 0.4 x 0.6 door front in the plane x = 0, facing +x, hinge on the line y = -0.2
    yy, zz = np.meshgrid(np.linspace(-0.2, 0.2, 9), np.linspace(0.2, 0.8, 13))
    return np.column_stack([np.zeros(yy.size), yy.ravel(), zz.ravel()])


def test_simulated_pushes_follow_each_hypothesis():
    pts = _panel()
    g = np.array([0.0, 0.15, 0.5])  # handle near the free edge
    types = torch.tensor(
        [[int(JointType.REVOLUTE), int(JointType.PRISMATIC), int(JointType.FIXED)]]
    )
    axis = torch.tensor([[[0.0, 0.0, -1.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]], dtype=torch.float64)
    pivot = torch.tensor([[[0.0, -0.2, 0.5]] * 3], dtype=torch.float64)
    h = Hypotheses.create(types, axis, pivot, torch.tensor([[0.0, 0.0, 0.5]], dtype=torch.float64))
    dirs = candidate_directions(np.array([1.0, 0.0, 0.0]))
    disp = simulate_pushes(h, pts, g, dirs, HSaurConfig())
    assert disp.shape == (len(dirs), 3, 3)
    pull = disp[0]  # along the normal
    assert pull[0, 0] > 0.005 and pull[1, 0] > 0.005  # the hinge and the slide open
    assert np.abs(pull[2]).max() < 1e-9  # fixed does not move
    side = disp[5]  # in-plane: the slide (along +x) and a hinge (tangent +x) do not move
    assert np.linalg.norm(side[1]) < 1e-3 and np.linalg.norm(side[0]) < 0.3 * np.linalg.norm(
        pull[0]
    )
    assert np.abs(disp[:, 1, 1:]).max() < 1e-6  # slide stays on its axis


def test_akm_map_peaks_at_the_handle():
    pts = _panel()
    handle = np.array([0.0, 0.18, 0.5])
    feats = GeometricFeatures()(np.vstack([pts, handle]), handle)
    s = affordance_scores(feats[:-1], feats[-1])
    assert s.shape == (len(pts),) and (0 <= s).all() and (s <= 1).all()
    best = pts[int(s.argmax())]
    assert np.linalg.norm(best - handle) < 0.1


def test_registry():
    for name in METHODS:
        m = make_method(name)
        assert isinstance(m, EstimationMethod) and m.name == name
    with pytest.raises(ValueError, match="unknown method"):
        make_method("nope")
