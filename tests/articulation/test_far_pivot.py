"""The far-pivot prior (``BeliefConfig.pivot_reach``): a slide with a spurious twist is
prismatic, a door hinged at its edge stays revolute."""

import json
import math

import numpy as np
import pytest
import torch

from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.fit import far_pivot_log_prior, motion_stats
from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.articulation.tracks import Tracks
from hiddenkin.estimate import estimate_from_tracks

F64 = torch.float64


def _rot(axis, angle: float) -> np.ndarray:
    u = np.asarray(axis, dtype=float) / np.linalg.norm(axis)
    k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
    return np.eye(3) + math.sin(angle) * k + (1 - math.cos(angle)) * k @ k


def _twisted_slide(seed: int, twist_deg: float = 5.0, m: int = 2000, steps: int = 20):
    """A 50 cm panel sliding 20 cm in its own plane (along x) while its registration turns
    it by up to ``twist_deg`` about its normal: the rigid motion of a hinge ~2.3 m away.
    Every frame carries a shared 0.5 mm offset and 0.5 mm independent noise."""
    rng = np.random.default_rng(seed)
    part = np.column_stack([rng.uniform(-0.25, 0.25, (m, 2)), np.zeros(m)]) + [0, 0, 1.2]
    c = part.mean(0)
    frames = [part + rng.normal(scale=0.0005, size=part.shape)]
    for i in range(1, steps + 1):
        f = i / steps
        p = (part - c) @ _rot((0, 0, 1), math.radians(twist_deg) * f).T + c + [0.2 * f, 0, 0]
        p = p + rng.normal(scale=0.0005, size=3) + rng.normal(scale=0.0005, size=p.shape)
        frames.append(p)
    return np.stack(frames), part


def test_prior_is_flat_within_the_part_and_falls_beyond():
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.3, 0.3, (2000, 2)), np.zeros(2000)])
    st = motion_stats(torch.tensor(pts)[None], torch.tensor(pts)[None])
    cen = pts.mean(0)
    ext = math.sqrt(3 * ((pts - cen) ** 2).sum(-1).mean())
    assert ext == pytest.approx(math.sqrt(0.3**2 + 0.3**2), rel=0.02)  # the half-diagonal
    # lines along z at distance d from the centroid: an edge hinge, inside the extent,
    # 10 cm and 1 m beyond it
    ds = [0.3, 0.9 * ext, ext + 0.1, ext + 1.0]
    pivot = torch.tensor(np.array([[cen + [d, 0.0, 0.0] for d in ds] * 2]), dtype=F64)
    axis = torch.tensor([[[0.0, 0.0, 1.0]] * 8], dtype=F64)
    types = torch.tensor([[0] * 4 + [1] * 4])
    lp = far_pivot_log_prior(st, types, axis, pivot, 0.1)[0].numpy()
    assert lp[0] == 0.0 and lp[1] == 0.0
    assert lp[2] == pytest.approx(-0.5, rel=1e-9)
    assert lp[3] == pytest.approx(-0.5 * 100, rel=1e-9)
    assert (lp[4:] == 0).all()  # prismatic hypotheses carry no pivot


@pytest.mark.parametrize("seed,backend", [(0, "auto"), (1, "auto"), (0, "torch")])
def test_twisted_in_plane_slide_is_prismatic(seed, backend):
    pts, part = _twisted_slide(seed)
    tracks = Tracks(pts, part, registration_sigma=0.001)
    est = estimate_from_tracks(tracks, seed=seed, config=BeliefConfig(backend=backend))
    assert est.type == "prismatic" and est.type_probs["prismatic"] > 0.9
    assert abs(est.axis[0]) > math.cos(math.radians(5))
    # without the prior the likelihood alone reads it as a hinge metres away
    off = estimate_from_tracks(
        tracks, seed=seed, config=BeliefConfig(pivot_reach=None, backend=backend)
    )
    assert off.type == "revolute"
    assert np.linalg.norm(np.array(off.pivot) - part.mean(0)) > 1.5


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_door_hinged_at_its_edge_stays_revolute(seed):
    rng = np.random.default_rng(seed)
    part, frame = random_panel(rng, 1000)
    joint = random_joint(rng, part, frame, JointType.REVOLUTE)
    dq = np.linspace(0.0, 0.15, 11)  # a small opening: 8.6 deg
    pts = make_tracks(part, joint, dq, TrackNoise(sigma=0.001), rng)
    est = estimate_from_tracks(Tracks(pts, part, registration_sigma=0.001), seed=seed)
    assert est.type == "revolute"
    u, p = np.array(est.axis), np.array(est.pivot)
    assert abs(u @ joint.axis) > math.cos(math.radians(3))
    d = joint.pivot - p
    assert np.linalg.norm(d - (d @ joint.axis) * joint.axis) < 0.02


def test_estimate_command_pivot_reach_flag(tmp_path, capsys):
    from hiddenkin.cli import main

    pts, part = _twisted_slide(0)
    f = tmp_path / "slide.npz"
    np.savez(f, points=pts, part_points=part, registration_sigma=0.001)
    assert main(["estimate", str(f)]) == 0
    assert json.loads(capsys.readouterr().out)["type"] == "prismatic"
    assert main(["estimate", str(f), "--pivot-reach", "0"]) == 0
    assert json.loads(capsys.readouterr().out)["type"] == "revolute"
    with pytest.raises(SystemExit):
        main(["estimate", str(f), "--pivot-reach", "-1"])
    assert "--pivot-reach" in capsys.readouterr().err
