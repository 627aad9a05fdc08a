"""Rollout workers: a training's environments split over Ray actors
(``hiddenkin train --rollout-workers N --backend ray``).

:class:`RolloutWorkers` has the interface of :class:`hiddenkin.learning.wrapper.BeliefVecEnv`
that the runners use (``get_observations``, ``step``, ``reset``, ``channels``, ...). Its
``N`` environments are split into ``W`` contiguous slices, and each slice is one Ray actor
owning a ``BeliefVecEnv`` of its own (its environments, their beliefs and the teacher, on
the CPU). Each step, the driver's policy acts on the gathered observations, the actions go
back to the actors, and they step their slices at the same time. The policy and the
learner stay in the driver (CUDA when the configuration says so), so no weights move: the
actors never act.

**Results.** Environment ``i``'s episodes are seeded as in one process (the actor of rows
``lo..hi`` is seeded ``seed + lo``, so its row ``j`` gets ``seed + lo + j``). With one
worker the run is the in-process run, bit for bit. With several, each actor's belief
generator and observation assembler is seeded by its own first row, not by the run's seed
for all rows at once, so the prior samples and the cloud subsampling differ from one
process's: a run with ``W`` workers is reproducible for that ``W``, but not equal to one
with another ``W`` (``tests/learning/test_rollout.py``).

**A dead actor** (its process killed, its node lost) is restarted by Ray
(``max_restarts``). Its slice then starts new episodes (``reset`` with its seed plus the
restart count), and the step that found it dead reports those rows as ended by time-out
with zero reward (their unfinished episodes are not recorded). The run goes on. A run
stopped instead resumes exactly from its checkpoint, as any run does.

Ray is an optional dependency (``pip install 'hiddenkin[dist]'``), imported only here.
"""

from __future__ import annotations

import dataclasses
import os
from typing import Any

import numpy as np
import torch

from hiddenkin.learning.config import TrainConfig

__all__ = ["RolloutWorkers", "RolloutSpec", "require_ray", "split_rows"]

INSTALL_HINT = "--backend ray needs Ray: pip install 'hiddenkin[dist]'"


@dataclasses.dataclass(frozen=True)
class RolloutSpec:
    """Where a run's rollouts go: ``workers`` Ray actors, on the cluster at ``address``
    (``None``: a local Ray, or the one this process already started)."""

    workers: int
    address: str | None = None
    max_restarts: int = 3


def split_rows(n: int, workers: int) -> list[tuple[int, int]]:
    """``workers`` contiguous ``(lo, hi)`` slices of ``n`` rows, as even as can be."""
    if not 1 <= workers <= n:
        raise ValueError(f"--rollout-workers must be between 1 and num_envs ({n}), got {workers}")
    cuts = [round(k * n / workers) for k in range(workers + 1)]
    return list(zip(cuts[:-1], cuts[1:], strict=True))


class _EnvActor:
    """One slice of the environments (the body of a Ray actor).

    Every call takes the driver's torch RNG state and hands back the state after it:
    building the wrapper and starting episodes draw from torch's global generator, and a
    run in one process draws those numbers from the driver's (the student's initial
    weights and the beta-mixing come after them)."""

    def __init__(self, config: TrainConfig, seed: int) -> None:
        self.config, self.seed = config, seed
        self.env = None

    def _with(self, rng: torch.Tensor, fn):
        torch.set_rng_state(rng)
        if self.env is None:  # built on first use (a restarted actor builds again)
            from hiddenkin.learning.wrapper import BeliefVecEnv

            torch.set_num_threads(1)
            self.env = BeliefVecEnv(self.config, seed=self.seed)
        out = fn(self.env)
        return out, torch.get_rng_state()

    def pid(self) -> int:
        return os.getpid()

    def info(self, rng: torch.Tensor):
        return self._with(rng, lambda e: {"channels": e.channels, "cfg": e.cfg})

    def get_observations(self, rng: torch.Tensor):
        return self._with(rng, lambda e: e.get_observations())

    def reset(self, seed: int, rng: torch.Tensor):
        return self._with(rng, lambda e: e.reset(seed=seed))

    def step(self, actions: torch.Tensor, rng: torch.Tensor):
        return self._with(rng, lambda e: e.step(actions))


def require_ray():
    try:
        import ray
    except ImportError:
        raise ValueError(INSTALL_HINT) from None
    return ray


class RolloutWorkers:
    """The environments of ``config`` over ``spec.workers`` Ray actors (module docstring).

    Args:
        config: the run's configuration.
        seed: environment ``i``'s first episode is seeded with ``seed + i``.
        spec: the workers.
    """

    def __init__(self, config: TrainConfig, *, seed: int, spec: RolloutSpec) -> None:
        ray = require_ray()
        self._ray = ray
        self.config = config
        self.num_envs = config.env.num_envs
        self.num_actions = config.actions.dim
        self.max_episode_length = config.env.episode_length
        self.device = torch.device(config.device)
        self.slices = split_rows(self.num_envs, spec.workers)
        self.restarts = 0
        self._started = False
        if not ray.is_initialized():
            kw: dict[str, Any] = {"include_dashboard": False}
            if spec.address is None:
                kw["num_cpus"] = spec.workers
                kw["_system_config"] = {"worker_niceness": 0}  # Ray's default is 15
            else:
                kw["address"] = spec.address
            ray.init(**kw)
            self._started = True
        actor = ray.remote(num_cpus=1, max_restarts=spec.max_restarts)(_EnvActor)
        self._seed = int(seed)
        self.actors = [
            actor.remote(self._slice_config(lo, hi), self._seed + lo) for lo, hi in self.slices
        ]
        info = self._gather([a.info.remote(torch.get_rng_state()) for a in self.actors])[0]
        self.channels = info["channels"]
        self.cfg = info["cfg"]
        self._last_seed = self._seed

    def _slice_config(self, lo: int, hi: int) -> TrainConfig:
        c = self.config
        return dataclasses.replace(
            c, env=dataclasses.replace(c.env, num_envs=hi - lo), device="cpu"
        )

    # -- calls on every actor, a dead one replaced ------------------------------------------
    def _gather(self, calls: list) -> list:
        """``ray.get`` of one call per actor; ``None`` where the actor died (it is reset
        once Ray has restarted it, and counted in :attr:`restarts`). This process's torch
        RNG continues from the first actor's (with one worker: as in one process)."""
        ray = self._ray
        out, state = [], None
        for k, ref in enumerate(calls):
            try:
                res, rng = ray.get(ref)
                out.append(res)
                state = rng if state is None else state
            except ray.exceptions.RayActorError:
                self.restarts += 1
                out.append(None)
                self._revive(k)
        if state is not None:
            torch.set_rng_state(state)
        return out

    def _revive(self, k: int) -> None:
        """Wait for actor ``k``'s restart and start its slice over (a seed of its own)."""
        ray = self._ray
        lo, _ = self.slices[k]
        seed = self._last_seed + lo + 1_000_003 * self.restarts
        for _ in range(600):  # the restart takes a fresh process: seconds
            try:
                self._revived[k], _ = ray.get(
                    self.actors[k].reset.remote(seed, torch.get_rng_state())
                )
                return
            except ray.exceptions.RayActorError:
                import time

                time.sleep(0.5)
        raise RuntimeError(f"rollout worker {k} did not come back after its restart")

    def _cat(self, parts: list) -> Any:
        return torch.cat(parts, dim=0).to(self.device)

    # -- the BeliefVecEnv interface -----------------------------------------------------------
    def get_observations(self) -> Any:
        self._revived: dict[int, Any] = {}
        rng = torch.get_rng_state()
        res = self._gather([a.get_observations.remote(rng) for a in self.actors])
        return self._cat([r if r is not None else self._revived[k] for k, r in enumerate(res)])

    def reset(self, seed: int | None = None) -> Any:
        self._revived = {}
        base = self._seed if seed is None else int(seed)
        self._last_seed = base
        rng = torch.get_rng_state()
        res = self._gather(
            [
                a.reset.remote(base + lo, rng)
                for a, (lo, _) in zip(self.actors, self.slices, strict=True)
            ]
        )
        return self._cat([r if r is not None else self._revived[k] for k, r in enumerate(res)])

    def step(self, actions: torch.Tensor) -> tuple[Any, torch.Tensor, torch.Tensor, dict]:
        a = actions.detach().to("cpu")
        if a.shape != (self.num_envs, self.num_actions):
            raise ValueError(
                f"actions must be (N, {self.num_actions}) = ({self.num_envs}, "
                f"{self.num_actions}), got {tuple(a.shape)}"
            )
        self._revived = {}
        rng = torch.get_rng_state()
        res = self._gather(
            [
                act.step.remote(a[lo:hi], rng)
                for act, (lo, hi) in zip(self.actors, self.slices, strict=True)
            ]
        )
        for k, r in enumerate(res):
            if r is None:  # the slice started over: its rows end here, by time-out
                lo, hi = self.slices[k]
                n = hi - lo
                ones = torch.ones(n, dtype=torch.long)
                res[k] = (
                    self._revived[k],
                    torch.zeros(n),
                    ones,
                    {"time_outs": ones, "log": {}, "terms": None, "episodes": []},
                )
        obs = self._cat([r[0] for r in res])
        rew = torch.cat([r[1].to("cpu") for r in res]).to(self.device)
        done = torch.cat([r[2].to("cpu") for r in res]).to(self.device)
        extras = [r[3] for r in res]
        sizes = [hi - lo for lo, hi in self.slices]
        out: dict[str, Any] = {
            "time_outs": torch.cat([e["time_outs"].to("cpu") for e in extras]).to(self.device),
            "episodes": [
                dataclasses.replace(ep, env=ep.env + lo)
                for e, (lo, _) in zip(extras, self.slices, strict=True)
                for ep in e["episodes"]
            ],
        }
        keys = set().union(*(e["log"] for e in extras))
        out["log"] = {
            k: float(
                np.average(
                    [e["log"][k] for e in extras if k in e["log"]],
                    weights=[s for e, s in zip(extras, sizes, strict=True) if k in e["log"]],
                )
            )
            for k in sorted(keys)
        }
        names = next((e["terms"].keys() for e in extras if e["terms"] is not None), [])
        out["terms"] = {
            k: np.concatenate(
                [
                    e["terms"][k] if e["terms"] is not None else np.zeros(s)
                    for e, s in zip(extras, sizes, strict=True)
                ]
            )
            for k in names
        }
        if any("final_obs" in e for e in extras):
            out["final_obs"] = self._cat(
                [e.get("final_obs", r[0]) for e, r in zip(extras, res, strict=True)]
            )
        return obs, rew, done, out

    def worker_pids(self) -> list[int]:
        """The actors' process ids."""
        return self._ray.get([a.pid.remote() for a in self.actors])

    def close(self) -> None:
        for a in self.actors:
            self._ray.kill(a)
        self.actors = []
        if self._started:
            self._ray.shutdown()
            self._started = False
