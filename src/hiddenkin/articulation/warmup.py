"""Compile the belief's CPU kernels ahead of use: ``python -m hiddenkin.articulation.warmup``.

The kernels of :mod:`hiddenkin.articulation.fused` are compiled by Numba on first use (about
a minute on a laptop core for all of them) and cached on disk next to their source, so only
the first process pays. ``make`` runs this once when it builds the virtualenv, so that
``make demo``, the tests and a user's first ``hiddenkin estimate`` start at full speed.
It runs the public entry points on a tiny synthetic motion in float32 and float64 (with and
without an interaction: :mod:`hiddenkin.articulation.pulls`), which compiles exactly the
signatures those paths use. The particles are spread by
:func:`_spread` (types in thirds, random axes, pivots on the part), so this module needs
nothing above the articulation package (no prior).
"""

from __future__ import annotations

import logging
import time

import numpy as np
import torch

from hiddenkin.articulation.backend import fused_available
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.entropy import belief_entropy
from hiddenkin.articulation.fit import trimmed_stats
from hiddenkin.articulation.flow import belief_flow
from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.articulation.state import init_belief
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.articulation.update import update_belief

__all__ = ["compile_kernels"]

_log = logging.getLogger("hiddenkin.articulation.warmup")  # also as __main__ (python -m)


def _spread(points: torch.Tensor, k: int, gen: torch.Generator) -> Hypotheses:
    """``k`` particles per batch row of ``points`` ``(N, P, 3)``: every type, random axes,
    pivots on the part (the shapes and dtypes a prior gives, not its distribution)."""
    n, dt = points.shape[0], points.dtype
    types = (torch.arange(k) % 3).expand(n, k).clone()
    axis = torch.randn(n, k, 3, generator=gen, dtype=dt)
    pick = torch.randint(points.shape[1], (n, k), generator=gen)
    pivot = torch.gather(points, 1, pick[..., None].expand(n, k, 3))
    return Hypotheses.create(types, axis, pivot, points.mean(1))


def compile_kernels(verbose: bool = True) -> float:
    """Run every fused path once per dtype; returns the seconds it took (0 without Numba)."""
    if not fused_available():
        if verbose:
            _log.info("numba is not installed: the belief runs on its torch path")
        return 0.0
    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    pts, frame = random_panel(rng, 40)
    joint = random_joint(rng, pts, frame, JointType.REVOLUTE)
    tracks = make_tracks(pts, joint, np.linspace(0, 0.3, 4), TrackNoise(sigma=0.002), rng)
    pull = (pts.mean(0)[None], frame[:, 2][None] * 0.02, np.zeros((1, 3)), np.ones(1, bool))
    for dtype in (torch.float32, torch.float64):
        part = torch.tensor(pts[None], dtype=dtype)
        gen = torch.Generator().manual_seed(0)
        state = init_belief(_spread(part, 16, gen))
        for f in tracks:
            state, _ = update_belief(state, torch.tensor(f[None], dtype=dtype), BeliefConfig(), gen)
        # a still pull (its own kernel), then tracks scored with it remembered
        still = init_belief(_spread(part, 16, gen))
        for f in (tracks[0], tracks[0], tracks[0], tracks[-1]):
            f = torch.tensor(f[None], dtype=dtype)
            still, _ = update_belief(still, f, BeliefConfig(), gen, interaction=pull)
        h = state.hypotheses
        belief_entropy(h)
        belief_flow(h, part, None)
        x = torch.tensor(tracks[0][None], dtype=dtype)
        y = torch.tensor(tracks[-1][None], dtype=dtype)
        trimmed_stats(x, y)
        trimmed_stats(x, y, torch.ones(x.shape[:2], dtype=torch.float64))
    # The threaded update (BeliefConfig.threads > 1), float32 as the environments run it.
    part = torch.tensor(np.stack([pts, pts]), dtype=torch.float32)
    gen = torch.Generator().manual_seed(0)
    state = init_belief(_spread(part, 16, gen))
    for f in tracks:
        f2 = torch.tensor(np.stack([f, f]), dtype=torch.float32)
        state, _ = update_belief(state, f2, BeliefConfig(threads=2), gen)
    seconds = time.perf_counter() - t0
    if verbose:
        _log.info(f"belief kernels ready ({seconds:.1f} s)")
    return seconds


if __name__ == "__main__":
    from hiddenkin import log_to_console

    log_to_console()
    compile_kernels()
