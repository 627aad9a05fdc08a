"""The reward a run pays: the task terms and the interaction term, and the running scale
that standardises an information term (the paper standardises both information rewards).

:class:`hiddenkin.learning.wrapper.BeliefVecEnv` weighs each step's terms with
:func:`reward_weights`.
"""

from __future__ import annotations

import math

import numpy as np

from hiddenkin.envs.rewards import term_weights
from hiddenkin.learning.config import TrainConfig

__all__ = ["RunningScale", "reward_weights"]


class RunningScale:
    """Running standard deviation of a stream of values, with a floor."""

    def __init__(self, floor: float = 1e-3) -> None:
        self.floor = float(floor)
        self.count, self.mean, self.m2 = 0, 0.0, 0.0

    def update(self, values: np.ndarray) -> None:
        """Fold a batch in (the finite values; Chan et al.'s merge of two moments)."""
        v = np.asarray(values, np.float64).ravel()
        v = v[np.isfinite(v)]
        if not len(v):
            return
        n, m = len(v), float(v.mean())
        total = self.count + n
        d = m - self.mean
        self.m2 += float(((v - m) ** 2).sum()) + d * d * self.count * n / total
        self.mean += d * n / total
        self.count = total

    @property
    def std(self) -> float:
        var = self.m2 / (self.count - 1) if self.count > 1 else 1.0
        return max(math.sqrt(max(var, 0.0)), self.floor)

    def state_dict(self) -> dict:
        return {"count": int(self.count), "mean": float(self.mean), "m2": float(self.m2)}

    def load_state_dict(self, state: dict) -> None:
        self.count = int(state["count"])
        self.mean, self.m2 = float(state["mean"]), float(state["m2"])


def reward_weights(
    config: TrainConfig, task_reward
) -> tuple[dict[str, float], RunningScale | None]:
    """The reward a run pays: the task terms (``lambda_r, lambda_d, lambda_s``) and, for
    the ``ppo`` stage, its interaction term weighted by ``lambda_i`` (with the running
    scale that standardises an information term; ``None`` when it is paid as it is). A
    ``dagger`` run pays (and logs) ``R_task + 0.1 Delta H``, which it does not optimise.
    ``task_reward`` is the environment's ``RewardConfig``."""
    task = term_weights(task_reward)
    if config.stage != "ppo":
        return {**task, "info_gain": config.ppo.info_weight}, None
    p = config.ppo
    if p.info_signal == "none" or p.info_weight == 0:
        return task, None
    scale = RunningScale() if p.standardize_info and p.info_signal != "dq" else None
    return {**task, p.info_signal: p.info_weight}, scale
