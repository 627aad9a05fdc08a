"""``hiddenkin bench belief``: speed of the articulation belief, as ratios in one run.

Measured on a synthetic hinged panel with tracker-like tracks (noise 1.5 mm, 10% glitches,
20% missing points), K = 200 particles, M = 4000 tracked points, one environment unless
noted:

* ``update_ms``: the median cost of one full update as ``hiddenkin estimate`` runs it by
  default (trimming, re-weighting, resampling when the ESS is low, Metropolis-Hastings
  moves, adaptive tempering when needed) over a 200-step episode of small motions;
* ``update_violent_ms``: one update on a jump of three frames' motion (tempering levels,
  resampling and rejuvenation sweeps every time);
* ``naive_ms``: that violent update with the reference likelihood (a loop over particles,
  explicit per-point residuals, golden-section search of the displacement), and
  ``speedup`` = naive / ours on the same update (with ``--quick`` the reference runs on
  20 particles and is scaled to K, its cost being linear in K);
* ``entropy_ms`` (K = 200), ``flow_ms`` (P = 4000);
* ``batched_per_env_ms``: one update of N = 256 environments, divided by N (M = 4000;
  ``batched_per_env_ms_m256`` with the environments' default of M = 256 tracked points);
* ``step_ratio``: time of updates around step 200 over updates around step 1 (the cost
  per step must not grow with the history).

* ``batched_wall_per_env_ms`` and ``batched_threads_per_env_ms``: the M = 4000 batched
  update in wall-clock time, on the calling thread and with ``BeliefConfig(threads=T)``,
  ``T`` = the CPU count (``batched_threads``), and their ratio ``threads_speedup``.

Everything above runs on the default backend: on the CPU, the compiled kernels of
:mod:`hiddenkin.articulation.fused`. The same measurements on the batched torch path
(``backend="torch"``, what CUDA runs) are reported as ``update_torch_ms``,
``entropy_torch_ms``, ``flow_torch_ms`` and ``batched_torch_per_env_ms``, with the ratios
``fused_over_torch_*`` (torch time / fused time).

Times are medians of repeated calls, in CPU time of this process (``time.process_time``)
so that other load on the machine does not inflate them, single-threaded torch.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from hiddenkin.articulation.backend import use_fused
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.entropy import belief_entropy
from hiddenkin.articulation.flow import belief_flow
from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.reference import ReferenceScorer
from hiddenkin.articulation.state import BeliefState, init_belief
from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
from hiddenkin.articulation.update import update_belief
from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.uniform import UniformPrior

__all__ = ["run", "measure"]


def _median_ms(fn, repeats: int, clock=time.process_time) -> float:
    times = []
    for _ in range(repeats):
        t0 = clock()
        fn()
        times.append(clock() - t0)
    return 1000.0 * float(np.median(times))


def _scene(n_env: int, m: int, k: int, steps: int, seed: int = 0):
    rng = np.random.default_rng(seed)
    frames, parts = [], []
    for _ in range(n_env):
        pts, frame = random_panel(rng, m)
        joint = random_joint(rng, pts, frame, JointType.REVOLUTE)
        noise = TrackNoise(sigma=0.0015, glitch_prob=0.1, missing_prob=0.2)
        frames.append(make_tracks(pts, joint, np.linspace(0, 0.6, steps + 1), noise, rng))
        parts.append(pts)
    tracks = torch.tensor(np.stack(frames, 1), dtype=torch.float32)  # (T+1, N, M, 3)
    obs = PartObservation(torch.tensor(np.stack(parts), dtype=torch.float32))
    gen = torch.Generator().manual_seed(seed)
    state = init_belief(UniformPrior().sample(obs, k, gen))
    return tracks, state, gen


def _advance(state: BeliefState, frames, cfg, gen) -> BeliefState:
    for f in frames:
        state, _ = update_belief(state, f, cfg, gen)
    return state


def _subset(state: BeliefState, k: int) -> BeliefState:
    """The first ``k`` particles of a belief (weights renormalised)."""
    h = state.hypotheses
    sub = type(h).create(
        h.types[:, :k], h.axis[:, :k], h.pivot[:, :k], h.reference, h.log_weights[:, :k]
    )
    return BeliefState(
        sub, state.loglik[:, :k], state.anchor, state.previous, state.steps, peak=state.peak
    )


def measure(quick: bool = False, k: int = 200, m: int = 4000) -> dict:
    """Run every measurement; returns the result dict (keys as in the module docstring)."""
    torch.set_num_threads(1)
    reps = 5 if quick else 30
    cfg = BeliefConfig()
    torch_cfg = BeliefConfig(backend="torch")
    tracks, state, gen = _scene(1, m, k, 12)
    state = _advance(state, tracks[:6], cfg, gen)
    frame = tracks[8]
    update_belief(state, frame, cfg, gen)  # warm-up
    # A violent update (a jump of three frames' motion): tempering levels and rejuvenation.
    violent_ms = _median_ms(lambda: update_belief(state, frame, cfg, gen), reps)
    if quick:
        # The reference loops over particles, so its cost is linear in K: time it on a
        # 20-particle belief and scale.
        small = _subset(state, 20)
        naive_ms = _median_ms(
            lambda: update_belief(small, frame, cfg, gen, scorer=ReferenceScorer), 1
        ) * (k / 20)
    else:
        naive_ms = _median_ms(
            lambda: update_belief(state, frame, cfg, gen, scorer=ReferenceScorer), 2
        )
    h = state.hypotheses
    entropy_ms = _median_ms(lambda: belief_entropy(h), reps)
    entropy_torch_ms = _median_ms(lambda: belief_entropy(h, backend="torch"), reps)
    points = tracks[8].nan_to_num(0.0)
    mask = torch.ones(points.shape[:2], dtype=torch.bool)
    flow_ms = _median_ms(lambda: belief_flow(h, points, mask), reps)
    flow_torch_ms = _median_ms(lambda: belief_flow(h, points, mask, backend="torch"), reps)

    n_env = 16 if quick else 256
    batched = {}
    for m_b, c in ((m, cfg), (256, cfg), ("torch", torch_cfg)):
        tr_b, st_b, gen_b = _scene(n_env, m if m_b == "torch" else m_b, k, 6, seed=1)
        st_b = _advance(st_b, tr_b[:4], c, gen_b)
        batched[m_b] = (
            _median_ms(
                lambda st_b=st_b, tr_b=tr_b, gen_b=gen_b, c=c: update_belief(
                    st_b, tr_b[5], c, gen_b
                ),
                2 if quick else 5,
            )
            / n_env
        )

    # Environments spread over threads: wall-clock time (CPU time would sum the threads).
    n_threads = max(1, os.cpu_count() or 1)
    tr_b, st_b, gen_b = _scene(n_env, m, k, 6, seed=1)
    st_b = _advance(st_b, tr_b[:4], cfg, gen_b)
    wall = {}
    for t in (1, n_threads):
        c = BeliefConfig(threads=t)
        update_belief(st_b, tr_b[5], c, gen_b)  # warm-up (and compile)
        wall[t] = (
            _median_ms(
                lambda c=c: update_belief(st_b, tr_b[5], c, gen_b),
                2 if quick else 5,
                time.perf_counter,
            )
            / n_env
        )

    # Per-step cost over a long episode: small motions each step, 200 steps.
    n_steps = 40 if quick else 200
    per_step = {}
    for name, c in (("fused", cfg), ("torch", torch_cfg)):
        tr_l, st_l, gen_l = _scene(1, m, k, n_steps, seed=2)
        times = []
        for f in tr_l:
            t0 = time.process_time()
            st_l, _ = update_belief(st_l, f, c, gen_l)
            times.append(time.process_time() - t0)
        per_step[name] = np.array(times[1:])  # the first call only records the anchor
    w = max(3, n_steps // 20)
    steps_f = per_step["fused"]
    step_ratio = float(np.median(steps_f[-w:]) / np.median(steps_f[:w]))
    update_ms = 1000.0 * float(np.median(steps_f))
    update_torch_ms = 1000.0 * float(np.median(per_step["torch"]))
    return {
        "update_ms": update_ms,
        "update_violent_ms": violent_ms,
        "naive_ms": naive_ms,
        "speedup": naive_ms / violent_ms,
        "entropy_ms": entropy_ms,
        "flow_ms": flow_ms,
        "batched_per_env_ms": batched[m],
        "batched_per_env_ms_m256": batched[256],
        "batched_envs": n_env,
        "batched_wall_per_env_ms": wall[1],
        "batched_threads_per_env_ms": wall[n_threads],
        "batched_threads": n_threads,
        "threads_speedup": wall[1] / wall[n_threads],
        "step_ratio": step_ratio,
        "update_torch_ms": update_torch_ms,
        "entropy_torch_ms": entropy_torch_ms,
        "flow_torch_ms": flow_torch_ms,
        "batched_torch_per_env_ms": batched["torch"],
        "fused_over_torch_update": update_torch_ms / update_ms,
        "fused_over_torch_entropy": entropy_torch_ms / entropy_ms,
        "fused_over_torch_flow": flow_torch_ms / flow_ms,
        "fused_over_torch_batched": batched["torch"] / batched[m],
        "backend": "fused" if use_fused("auto", tracks) else "torch",
        "particles": k,
        "points": m,
        "steps": n_steps,
    }


GOALS = {
    "update_ms": ("<=", 1.0),
    "speedup": (">=", 100.0),
    "entropy_ms": ("<=", 1.0),
    "flow_ms": ("<=", 1.0),
    "batched_per_env_ms": ("<=", 0.1),
    "step_ratio": ("<=", 1.2),
}


def run(args: argparse.Namespace) -> dict:
    result = measure(quick=getattr(args, "quick", False))
    if not getattr(args, "json", False):
        print(f"belief benchmark (K={result['particles']}, M={result['points']}, 1 thread)")
        for key, (op, goal) in GOALS.items():
            val = result[key]
            ok = val <= goal if op == "<=" else val >= goal
            print(f"  {key:<20} {val:10.3f}   goal {op} {goal:<6} {'ok' if ok else 'MISSED'}")
        print(f"  {'naive_ms':<20} {result['naive_ms']:10.1f}")
        print(f"  {'update_violent_ms':<20} {result['update_violent_ms']:10.3f}")
        print(f"  {'batched_per_env_ms_m256':<20} {result['batched_per_env_ms_m256']:10.3f}")
        print(
            f"  backend {result['backend']}; the batched torch path (what CUDA runs), "
            "ms and torch / fused:"
        )
        for key in ("update", "entropy", "flow"):
            t, r = result[f"{key}_torch_ms"], result[f"fused_over_torch_{key}"]
            print(f"  {key + '_torch_ms':<20} {t:10.3f}   {r:5.1f}x")
        t, r = result["batched_torch_per_env_ms"], result["fused_over_torch_batched"]
        print(f"  {'batched_torch_per_env_ms':<24} {t:6.3f}   {r:5.1f}x")
        print(
            f"  batched, wall clock: {result['batched_wall_per_env_ms']:.3f} ms per env on one "
            f"thread, {result['batched_threads_per_env_ms']:.3f} on "
            f"{result['batched_threads']} ({result['threads_speedup']:.2f}x)"
        )
    return result
