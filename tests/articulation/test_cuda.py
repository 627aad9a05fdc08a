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
