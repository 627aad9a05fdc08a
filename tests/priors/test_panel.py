"""Panel fitting: plane, edges, outward side."""

import math

import pytest
import torch

from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.panel import fit_panel
from hiddenkin.priors.synthetic import synthetic_part


@pytest.mark.parametrize("seed", [0, 1, 2])
@pytest.mark.parametrize("cues", ["object", "handle"])
def test_normal_points_out_of_the_object(seed, cues):
    sp = synthetic_part("door", "left", seed=seed, with_object=cues == "object")
    obs = (
        sp.obs
        if cues == "object"
        else PartObservation(sp.obs.part_points, None, sp.obs.handle_pos, sp.obs.handle_dir)
    )
    p = fit_panel(obs)
    want = torch.as_tensor(sp.normal, dtype=torch.float32)
    assert bool(p.outward_known[0])
    assert float((p.normal[0] * want).sum()) > math.cos(math.radians(1.0))
    # Right-handed (horizontal, vertical, normal) with vertical up.
    assert torch.allclose(torch.linalg.cross(p.horizontal, p.vertical), p.normal, atol=1e-5)
    assert float(p.vertical[0, 2]) > 0.999


def test_extents_match_the_panel():
    sp = synthetic_part("door", "right", seed=4, noise=0.0)
    p = fit_panel(sp.obs)
    loc = p.to_local(torch.as_tensor(sp.pivot, dtype=torch.float32)[None])
    # The hinge lies on the right edge of the front face, at mid height.
    assert abs(float(loc[0, 0]) - float(p.half_extent[0, 0])) < 2e-3
    assert abs(float(loc[0, 2])) < 2e-3


def test_no_cue_leaves_the_side_unknown():
    sp = synthetic_part("door", seed=0, with_object=False, with_handle=False)
    assert not bool(fit_panel(sp.obs).outward_known[0])


def test_identical_points_raise():
    pts = torch.zeros(1, 10, 3)
    with pytest.raises(ValueError, match="identical"):
        fit_panel(PartObservation(pts))


def test_local_world_round_trip():
    sp = synthetic_part("drawer", seed=3)
    p = fit_panel(sp.obs)
    x = torch.randn(1, 5, 3)
    assert torch.allclose(p.to_world(p.to_local(x)), x, atol=1e-5)
    assert torch.allclose(p.to_world(p.to_local(x, True), True), x, atol=1e-5)


def test_stray_points_do_not_move_the_edges():
    sp = synthetic_part("door", "left", seed=6, num_points=800, noise=0.0)
    clean = fit_panel(sp.obs)
    pp = sp.obs.part_points.clone()
    pp[0, :2] = pp[0, :2] + torch.tensor([0.0, 0.0, 0.5])  # two points leak 50 cm up
    leaky = fit_panel(
        PartObservation(pp, sp.obs.object_points, sp.obs.handle_pos, sp.obs.handle_dir)
    )
    assert torch.allclose(leaky.half_extent, clean.half_extent, atol=5e-3)
