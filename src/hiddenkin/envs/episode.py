"""One episode loop for every controller: act, step, watch for a fault, stop.

Every runner of an episode (the scripted expert's and the teacher's rollouts, the
estimation harness, the demo) goes through :func:`run_episode`; what differs between them
is passed in:

- ``step``: one control step of the world, returning a :class:`Step`. Two are provided:
  :func:`env_steps` (an :class:`~hiddenkin.envs.task.OpenPartEnv`: observation, reward and
  the task's flags) and :func:`scene_steps` (a bare :class:`~hiddenkin.sim.scene.Scene`:
  no observation, the caller's success rule). A caller may wrap either, e.g. to replace
  the observation's tracks after each step.
- ``act``: the action ``(9,)`` for the current observation.
- ``observers``: called after every step, the step that faulted included, before the
  loop decides whether to stop (per-step records).
- ``stop``: a stop rule checked after every step that did not fault, end or run out of
  time (the expert is done, the method is done).

The loop ends at the first of: a fault, the environment's ``terminated``, its
``truncated``, the stop rule, or the step budget; :attr:`Episode.ended` says which.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

__all__ = ["ENDINGS", "Episode", "Step", "env_steps", "run_episode", "scene_steps"]

Obs = Mapping[str, np.ndarray]

ENDINGS = ("budget", "fault", "terminated", "truncated", "stop")
"""Why an episode ended (:attr:`Episode.ended`), in the order the loop checks them after a
step (the budget last)."""


@dataclass(frozen=True)
class Step:
    """What one control step did.

    Attributes:
        obs: the observation after the step (``None`` for a bare scene; after a fault an
            environment's last observation before it).
        reward: the step's reward (0 for a bare scene and after a fault).
        q: the target joint's opening after the step (rad or m; NaN after a fault).
        success: the success condition after the step (``False`` after a fault).
        fault: a physics fault ended the step.
        terminated, truncated: the environment's flags (a fault terminates).
        info: the environment's ``info`` (empty for a bare scene).
    """

    obs: Obs | None
    reward: float
    q: float
    success: bool
    fault: bool
    terminated: bool = False
    truncated: bool = False
    info: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Episode:
    """The record of one episode.

    Attributes:
        steps: control steps taken.
        success: the success condition after the last step, and no fault (``False`` for
            an episode of no steps).
        fault: a physics fault ended the episode.
        ended: why it ended, one of :data:`ENDINGS`.
        q: ``(T,)`` the opening after every step (NaN after a fault).
        reward: ``(T,)`` the reward of every step.
        obs: the last observation (the initial one for an episode of no steps).
    """

    steps: int
    success: bool
    fault: bool
    ended: str
    q: tuple[float, ...]
    reward: tuple[float, ...]
    obs: Obs | None = field(default=None, repr=False)

    @property
    def opening(self) -> float:
        """The final opening (NaN after a fault or without a step)."""
        return self.q[-1] if self.q else math.nan


def run_episode(
    step: Callable[[np.ndarray], Step],
    act: Callable[[Obs | None], np.ndarray],
    max_steps: int,
    *,
    obs: Obs | None = None,
    stop: Callable[[Step], bool] | None = None,
    observers: Sequence[Callable[[int, Step], None]] = (),
) -> Episode:
    """Run one episode from the current state (the caller has reset the world).

    Args:
        step: one control step of the world (:func:`env_steps`, :func:`scene_steps`).
        act: the action ``(9,)`` (position, quaternion wxyz, two finger openings) for the
            current observation (``None`` for a bare scene).
        max_steps: the step budget (``>= 0``).
        obs: the first observation (after the reset).
        stop: ends the episode after a step where it returns true (not asked after a
            fault, ``terminated`` or ``truncated``).
        observers: ``f(t, step)`` after every step ``t = 1, 2, ...``, in order.

    Returns:
        The :class:`Episode`.
    """
    if max_steps < 0:
        raise ValueError(f"max_steps must be >= 0, got {max_steps}")
    qs: list[float] = []
    rewards: list[float] = []
    ended, t, last = "budget", 0, None
    for t in range(1, max_steps + 1):  # noqa: B007 (t is the step count after the loop)
        last = step(act(obs))
        obs = last.obs
        qs.append(last.q)
        rewards.append(last.reward)
        for observe in observers:
            observe(t, last)
        if last.fault:
            ended = "fault"
        elif last.terminated:
            ended = "terminated"
        elif last.truncated:
            ended = "truncated"
        elif stop is not None and stop(last):
            ended = "stop"
        else:
            continue
        break
    fault = last is not None and last.fault
    return Episode(
        steps=t,
        success=last is not None and last.success and not fault,
        fault=fault,
        ended=ended,
        q=tuple(qs),
        reward=tuple(rewards),
        obs=obs,
    )


def env_steps(env) -> Callable[[np.ndarray], Step]:
    """Steps of an :class:`~hiddenkin.envs.task.OpenPartEnv` (``info``'s ``q``,
    ``success`` and ``fault``)."""

    def step(action: np.ndarray) -> Step:
        obs, reward, terminated, truncated, info = env.step(action)
        return Step(
            obs=obs,
            reward=float(reward),
            q=float(info["q"]),
            success=bool(info["success"]),
            fault=bool(info["fault"]),
            terminated=bool(terminated),
            truncated=bool(truncated),
            info=info,
        )

    return step


def scene_steps(scene, success: Callable[[Any], bool]) -> Callable[[np.ndarray], Step]:
    """Steps of a bare :class:`~hiddenkin.sim.scene.Scene`: apply the action, advance one
    control step; ``success(scene)`` after each step that did not fault."""

    def step(action: np.ndarray) -> Step:
        scene.apply_action(action[:3], action[3:7], action[7:9])
        if scene.step():
            return Step(
                obs=None, reward=0.0, q=math.nan, success=False, fault=True, terminated=True
            )
        return Step(
            obs=None,
            reward=0.0,
            q=float(scene.target_q()),
            success=bool(success(scene)),
            fault=False,
        )

    return step
