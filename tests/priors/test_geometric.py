"""The geometric prior puts its mass on the panel's plausible joints."""

import math

import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.priors.geometric import GeometricPrior
from hiddenkin.priors.synthetic import synthetic_part


def _line_errors(h, sp):
    ax = h.axis[0].double().numpy()
    pv = h.pivot[0].double().numpy()
    ang = np.degrees(np.arccos(np.clip(np.abs(ax @ sp.axis), 0, 1)))
    d = pv - sp.pivot
    d = d - (d @ sp.axis)[:, None] * sp.axis
    return ang, np.linalg.norm(d, axis=-1)


@pytest.mark.parametrize("hinge", ["left", "right", "bottom", "top"])
@pytest.mark.parametrize("seed", [0, 5])
def test_high_weight_hinge_on_the_true_hinge(hinge, seed):
    sp = synthetic_part("door", hinge, seed=seed)
    h = GeometricPrior().sample(sp.obs, 200, torch.Generator().manual_seed(0))
    ang, dist = _line_errors(h, sp)
    w = h.weights[0].numpy()
    rev = h.types[0].numpy() == JointType.REVOLUTE
    close = rev & (ang < 2.0) & (dist < 0.01)
    # A particle on the true hinge, signed to open the right way, with high weight.
    assert close.any()
    i = np.flatnonzero(close)[np.argmax(w[close])]
    assert float(h.axis[0, i].double().numpy() @ sp.axis) > 0
    # Its weight is the highest of all revolute particles' (within rounding of counts).
    assert w[close].max() >= 0.99 * w[rev].max()
    # And the particles around the true hinge carry most of the revolute mass.
    near = rev & (ang < 6.0) & (dist < 0.03)
    assert w[near].sum() > 0.5 * w[rev].sum()


def test_side_handle_selects_the_opposite_edge():
    sp = synthetic_part("door", "left", seed=2)
    h = GeometricPrior().sample(sp.obs, 200, torch.Generator().manual_seed(0))
    ang, dist = _line_errors(h, sp)
    w = h.weights[0].numpy()
    assert w[(ang < 6.0) & (dist < 0.03)].sum() > 0.8


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_drawer_front_gets_a_prismatic_along_the_normal(seed):
    sp = synthetic_part("drawer", seed=seed)
    h = GeometricPrior().sample(sp.obs, 200, torch.Generator().manual_seed(0))
    tp = h.type_probs()[0]
    assert int(tp.argmax()) == JointType.PRISMATIC
    assert float(tp[JointType.PRISMATIC]) > 0.5
    pri = h.types[0] == JointType.PRISMATIC
    cos = h.axis[0, pri].double().numpy() @ sp.axis
    w = h.weights[0, pri].numpy()
    # Signed: the slide opens outwards; mass-weighted within 6 deg of the truth.
    assert (w * (cos > math.cos(math.radians(6.0)))).sum() / w.sum() > 0.9


def test_every_component_keeps_mass():
    sp = synthetic_part("door", "left", seed=1)
    prior = GeometricPrior()
    h = prior.sample(sp.obs, 200, torch.Generator().manual_seed(0))
    tp = h.type_probs()[0]
    assert float(tp.min()) > 0
    assert abs(float(tp[JointType.FIXED]) - prior.fixed_mass) < 1e-5
    from hiddenkin.priors.panel import fit_panel

    m = prior.component_mass(sp.obs, fit_panel(sp.obs))
    assert float(m.min()) >= prior.floor - 1e-6
    assert abs(float(m.sum()) - (1 - prior.fixed_mass)) < 1e-5


def test_no_handle_spreads_evenly():
    sp = synthetic_part("door", "left", seed=1, with_handle=False)
    h = GeometricPrior().sample(sp.obs, 200, torch.Generator().manual_seed(0))
    tp = h.type_probs()[0]
    # Four hinges against one slide, each moving component the same mass.
    assert abs(float(tp[0]) / float(tp[1]) - 4.0) < 1e-3


def test_unknown_side_hedges_both_sides():
    sp = synthetic_part("drawer", seed=1, with_handle=False, with_object=False)
    h = GeometricPrior().sample(sp.obs, 200, torch.Generator().manual_seed(0))
    pri = h.types[0] == JointType.PRISMATIC
    cos = h.axis[0, pri].double().numpy() @ sp.axis
    w = h.weights[0, pri].numpy()
    assert abs(w[cos > 0.9].sum() - w[cos < -0.9].sum()) < 1e-5


@pytest.mark.parametrize(
    "bad",
    [
        dict(floor=0.0),
        dict(fixed_mass=1.0),
        dict(pivot_jitter=-1),
        dict(axis_jitter_deg=120.0),
        dict(cue_softness=0.0),
    ],
)
def test_config_validation(bad):
    with pytest.raises(ValueError, match="GeometricPrior"):
        GeometricPrior(**bad)
