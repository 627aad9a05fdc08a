"""Prior-only scoring."""

import torch

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.priors.evaluate import format_table, mode_estimate


def test_mode_estimate_picks_the_dominant_hinge():
    # Two hinge clusters: 60% of the mass at +z through x=1, 40% at -z through x=-1.
    k = 100
    types = torch.zeros(1, k, dtype=torch.int64)
    axis = torch.zeros(1, k, 3)
    axis[0, :60, 2] = 1.0
    axis[0, 60:, 2] = -1.0
    pivot = torch.zeros(1, k, 3)
    pivot[0, :60, 0] = 1.0
    pivot[0, 60:, 0] = -1.0
    h = Hypotheses.create(types, axis, pivot, torch.zeros(1, 3))
    est = mode_estimate(h)
    assert int(est.type[0]) == JointType.REVOLUTE
    assert torch.allclose(est.axis[0], torch.tensor([0.0, 0.0, 1.0]))
    assert torch.allclose(est.pivot[0], torch.tensor([1.0, 0.0, 0.0]))


def test_format_table_handles_missing_values():
    row = {
        "n": 2,
        "type_acc": 0.5,
        "asr10": 0.5,
        "asr20": 0.5,
        "mean_confidence": 0.9,
        "mean_true_type_mass": 0.5,
        "median_axis_err_deg": None,
        "median_pivot_err_cm": None,
    }
    assert "-" in format_table({"x": row}).splitlines()[-1]
