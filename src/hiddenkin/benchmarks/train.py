"""Rollout speed of the learned policy's environment, with and without the belief.

Times ``BeliefVecEnv.step`` of the ``cpu`` preset (Franka, point clouds, ``N`` = the
preset's environments) along the same actions in two wrappers that differ only in the
belief: ``ours`` (a prior sample at every reset, a batched update of every environment's
belief each step, the flow rendered at the cloud's points) and the same wrapper with no
belief (``belief=False``: no prior, update or flow). Neither computes teacher labels (a
DAgger rollout adds them to both alike). The actions are the state teacher's along one
episode, recorded once and replayed in both: the hands reach, grasp and pull, so the belief
is updated in the steps where a robot touches its part, as in training. The episodes are
not ended at success, so that each of the ``steps`` is one episode's (and the update count
is that episode's).

Times are wall clock per environment step, the best of several chunks (a shared machine
inflates every chunk; the best one is the least disturbed). Headline keys:
``belief_step_ms``, ``no_belief_step_ms``, ``belief_overhead`` (their ratio minus one;
goal <= 0.25) and ``belief_steps_per_s`` / ``no_belief_steps_per_s``.

With ``HIDDENKIN_BENCH_ROLLOUT_WORKERS=1,2`` (and Ray installed) it also times the training's
wrapper (teacher labels included) stepping the same actions in this process and split over
that many rollout workers (:mod:`hiddenkin.learning.rollout`, a local Ray):
``rollout_inprocess_steps_per_s`` and ``rollout_w<W>_steps_per_s``, environment steps per
second of wall clock.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import torch

__all__ = ["run", "measure", "measure_workers"]


def _teacher_actions(cfg, steps: int, seed: int) -> list[torch.Tensor]:
    """The state teacher's labels along ``steps`` steps of every environment."""
    from hiddenkin.learning.wrapper import BeliefVecEnv

    env = BeliefVecEnv(cfg, seed=seed, teacher="state", belief=False, terminate_on_success=False)
    td = env.reset(seed=seed)
    out = []
    for _ in range(steps):
        a = td["teacher"].clone()
        out.append(a)
        td, *_ = env.step(a)
    env.close()
    return out


def measure(
    num_envs: int | None = None, steps: int = 160, chunks: int = 3, seed: int = 0
) -> dict[str, Any]:
    """Both wrappers' step time (module docstring)."""
    from hiddenkin.learning.config import preset
    from hiddenkin.learning.wrapper import BeliefVecEnv

    over = {"env": {"max_objects": 10}}
    if num_envs is not None:
        over["env"]["num_envs"] = num_envs
    cfg = preset("cpu", **over)
    n = cfg.env.num_envs
    acts = _teacher_actions(cfg, steps, seed)
    out: dict[str, Any] = {
        "num_envs": n,
        "num_points": cfg.env.num_points,
        "num_particles": cfg.belief.num_particles,
    }
    envs = {
        name: BeliefVecEnv(cfg, seed=seed, teacher=None, belief=b, terminate_on_success=False)
        for name, b in (("belief", True), ("no_belief", False))
    }
    best = {name: np.inf for name in envs}
    updates = 0
    for _ in range(chunks):  # the two wrappers alternate, so that load drift hits both
        for name, env in envs.items():
            env.reset(seed=seed)
            t0 = time.perf_counter()
            for a in acts:
                env.step(a)
            best[name] = min(best[name], (time.perf_counter() - t0) / (steps * n))
            if env.use_belief:
                updates = int(env.belief.state.steps.sum())
    for name, env in envs.items():
        env.close()
        out[f"{name}_step_ms"] = round(best[name] * 1e3, 3)
        out[f"{name}_steps_per_s"] = round(1.0 / best[name], 1)
    out["belief_updates_per_env_step"] = round(updates / (steps * n), 3)
    out["belief_overhead"] = round(out["belief_step_ms"] / out["no_belief_step_ms"] - 1.0, 3)
    return out


def measure_workers(
    workers: tuple[int, ...] = (1, 2), steps: int = 64, seed: int = 0
) -> dict[str, Any]:
    """Environment steps per second of the training wrapper in this process and over
    ``W`` rollout workers, along the same replayed actions (module docstring)."""
    import os

    import ray

    from hiddenkin.learning.config import preset
    from hiddenkin.learning.rollout import RolloutSpec, RolloutWorkers
    from hiddenkin.learning.wrapper import BeliefVecEnv

    cfg = preset("cpu", env={"max_objects": 10})
    n = cfg.env.num_envs
    acts = _teacher_actions(cfg, steps, seed)
    out: dict[str, Any] = {"rollout_num_envs": n}

    def timed(env) -> float:
        env.reset(seed=seed)
        t0 = time.perf_counter()
        for a in acts:
            env.step(a)
        return steps * n / (time.perf_counter() - t0)

    env = BeliefVecEnv(cfg, seed=seed)
    out["rollout_inprocess_steps_per_s"] = round(timed(env), 1)
    env.close()
    ray.init(
        num_cpus=max(max(workers), os.cpu_count() or 1),
        include_dashboard=False,
        _system_config={"worker_niceness": 0},
    )
    try:
        for w in workers:
            env = RolloutWorkers(cfg, seed=seed, spec=RolloutSpec(workers=w))
            timed(env)  # the actors' first steps import and compile: not timed
            out[f"rollout_w{w}_steps_per_s"] = round(timed(env), 1)
            env.close()
    finally:
        ray.shutdown()
    return out


def run(args: argparse.Namespace) -> dict[str, Any]:
    """``hiddenkin bench train``: print the figures (``--quick``: fewer steps)."""
    torch.set_num_threads(1)
    quick = bool(getattr(args, "quick", False))
    r = measure(steps=20 if quick else 160, chunks=1 if quick else 3)
    print(
        f"rollout step of the cpu preset (N = {r['num_envs']}, P = {r['num_points']}, "
        f"K = {r['num_particles']}), per environment step:"
    )
    print(
        f"  with the belief    {r['belief_step_ms']:.2f} ms  ({r['belief_steps_per_s']:.0f}"
        f" steps/s; {r['belief_updates_per_env_step']:.2f} updates per step)"
    )
    print(
        f"  without the belief {r['no_belief_step_ms']:.2f} ms  "
        f"({r['no_belief_steps_per_s']:.0f} steps/s)"
    )
    print(f"  the belief adds {100 * r['belief_overhead']:.1f}% (goal <= 25%)")
    import os

    spec = os.environ.get("HIDDENKIN_BENCH_ROLLOUT_WORKERS", "")
    if spec:
        ws = tuple(int(w) for w in spec.split(","))
        rw = measure_workers(ws, steps=16 if quick else 64)
        r.update(rw)
        print(f"training wrapper, N = {rw['rollout_num_envs']}, environment steps/s:")
        print(f"  in this process    {rw['rollout_inprocess_steps_per_s']:.0f}")
        for w in ws:
            print(f"  {w} rollout worker(s) {rw[f'rollout_w{w}_steps_per_s']:.0f}")
    return r
