"""The belief on a CUDA device gives the CPU's answer (skipped without a GPU)."""

import numpy as np
import pytest
import torch

from hiddenkin.articulation import ArticulationBelief, BeliefConfig, JointType
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.priors import PartObservation, UniformPrior

pytestmark = [
    pytest.mark.gpu,
    pytest.mark.skipif(not torch.cuda.is_available(), reason="no CUDA device"),
]


def test_belief_runs_on_cuda_and_matches_cpu_estimate():
    rng = np.random.default_rng(0)
    pts, frame = random_panel(rng, 500)
    joint = random_joint(rng, pts, frame, JointType.REVOLUTE)
    tracks = make_tracks(pts, joint, np.linspace(0, 0.5, 9), TrackNoise(sigma=0.0015), rng)
    axes = []
    for device in ("cpu", "cuda"):
        obs = PartObservation(torch.tensor(pts[None], dtype=torch.float32, device=device))
        gen = torch.Generator(device=device).manual_seed(0)
        b = ArticulationBelief(UniformPrior().sample(obs, 200, gen), BeliefConfig(), generator=gen)
        for f in tracks:
            b.update(torch.tensor(f[None], dtype=torch.float32, device=device))
        est = b.estimate()
        assert int(est.type[0]) == JointType.REVOLUTE
        assert b.flow(obs.part_points).device.type == device
        axes.append(est.axis[0].cpu().double().numpy())
    assert abs(float(np.dot(axes[0], axes[1]))) > np.cos(np.radians(1.0))


def test_a_still_pull_on_cuda_moves_the_mass_as_on_the_cpu():
    """The interaction path (record, pull update, births) on a CUDA belief: an outward
    pull that moves nothing lowers the outward-moving hypotheses there as on the CPU."""
    rng = np.random.default_rng(3)
    pts, frame = random_panel(rng, 150)
    side = frame[:, 0] / np.linalg.norm(frame[:, 0])
    slider = random_joint(rng, pts, frame, JointType.PRISMATIC)
    slider = type(slider)(JointType.PRISMATIC, side, slider.pivot)
    tracks = make_tracks(pts, slider, np.zeros(8), TrackNoise(sigma=0.0015), rng)
    g = pts.mean(0)[None] + 0.3 * frame[:, 0]
    pull = (g, 0.02 * frame[:, 2][None], np.zeros((1, 3)), np.ones(1, bool))
    probs = []
    for device in ("cpu", "cuda"):
        obs = PartObservation(torch.tensor(pts[None], dtype=torch.float64, device=device))
        gen = torch.Generator(device=device).manual_seed(0)
        h = UniformPrior().sample(obs, 400, gen)
        b = ArticulationBelief(h, BeliefConfig(backend="torch"), generator=gen)
        b.update(torch.tensor(tracks[0][None], device=device))
        for f in tracks[1:]:
            info = b.update(torch.tensor(f[None], device=device), pull)
        assert info.still_pull.device.type == device
        probs.append(b.type_probs()[0].cpu())
    assert float(probs[1][JointType.FIXED]) > 1 / 3
    assert torch.allclose(probs[0], probs[1], atol=0.05)
