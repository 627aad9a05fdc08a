"""The paper's part-aware task reward, as pure functions over batched arrays.

``R_task = lambda_r R_rot + lambda_d R_dist + lambda_s R_succ`` (Eq. task_reward):

- ``R_rot`` in ``[-1, 1]``: cosine between the gripper's approach axis and the inward
  normal of the target part's front face (the direction the gripper must face to grasp the
  handle), so 1 means the gripper points straight at the part.
- ``R_dist`` in ``(-inf, 0]``: minus the distance (m) from the gripper's grasp centre to the
  handle centre.
- ``R_succ`` in ``{0, 1}``: 1 on the first step at which the joint exceeds the bonus
  threshold, 0 otherwise (paid once per episode).

All functions take a leading batch shape ``(...)`` (``(N,)`` for ``N`` environments).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiddenkin.envs.config import RewardConfig

__all__ = [
    "RewardTerms",
    "TASK_TERMS",
    "term_weights",
    "weighted_sum",
    "rotation_reward",
    "distance_reward",
    "task_reward",
]

TASK_TERMS = ("rot", "dist", "succ")
"""Names of the task reward's terms, in the order of :class:`RewardTerms`."""


def term_weights(cfg: RewardConfig) -> dict[str, float]:
    """``{term name: weight}`` of the task reward (``lambda_r, lambda_d, lambda_s``)."""
    return {"rot": cfg.lambda_rot, "dist": cfg.lambda_dist, "succ": cfg.lambda_succ}


def weighted_sum(terms: dict[str, np.ndarray], weights: dict[str, float]) -> np.ndarray:
    """``sum_k weights[k] * terms[k]`` over batched named terms (every weighted name must
    be present; a term without a weight is reported but not paid)."""
    missing = sorted(set(weights) - set(terms))
    if missing:
        raise KeyError(f"reward weights name terms that were not computed: {missing}")
    total = None
    for k, w in weights.items():
        v = w * np.asarray(terms[k], dtype=np.float64)
        total = v if total is None else total + v
    return total


@dataclass(frozen=True)
class RewardTerms:
    """The task reward and its terms, each ``(...)``.

    Attributes:
        reward: weighted sum ``lambda_r R_rot + lambda_d R_dist + lambda_s R_succ``.
        rot: ``R_rot``.
        dist: ``R_dist``.
        succ: ``R_succ`` (0 or 1).
        bonus_paid: whether the bonus has been paid by the end of this step.
    """

    reward: np.ndarray
    rot: np.ndarray
    dist: np.ndarray
    succ: np.ndarray
    bonus_paid: np.ndarray

    def named(self) -> dict[str, np.ndarray]:
        """The unweighted terms by name (:data:`TASK_TERMS`)."""
        return {"rot": self.rot, "dist": self.dist, "succ": self.succ}


def rotation_reward(approach: np.ndarray, part_normal: np.ndarray) -> np.ndarray:
    """Alignment of the gripper's approach axis with the part.

    Args:
        approach: ``(..., 3)`` unit approach axis of the gripper (from palm to fingertips).
        part_normal: ``(..., 3)`` unit outward normal of the part's front face.

    Returns:
        ``(...)`` cosine between ``approach`` and ``-part_normal``.
    """
    na = np.sqrt((approach * approach).sum(-1))
    nn = np.sqrt((part_normal * part_normal).sum(-1))
    return -(approach * part_normal).sum(-1) / (np.maximum(na, 1e-12) * np.maximum(nn, 1e-12))


def distance_reward(grasp_pos: np.ndarray, handle_pos: np.ndarray) -> np.ndarray:
    """Minus the gripper-to-handle distance.

    Args:
        grasp_pos: ``(..., 3)`` grasp centre of the gripper (m, world).
        handle_pos: ``(..., 3)`` current handle centre (m, world).

    Returns:
        ``(...)`` ``-|grasp_pos - handle_pos|``.
    """
    d = grasp_pos - handle_pos
    return -np.sqrt((d * d).sum(-1))


def task_reward(
    approach: np.ndarray,
    part_normal: np.ndarray,
    grasp_pos: np.ndarray,
    handle_pos: np.ndarray,
    q: np.ndarray,
    bonus_threshold: np.ndarray,
    bonus_paid: np.ndarray,
    cfg: RewardConfig,
) -> RewardTerms:
    """The task reward of one step.

    Args:
        approach: ``(..., 3)`` gripper approach axis.
        part_normal: ``(..., 3)`` outward normal of the part's front face.
        grasp_pos: ``(..., 3)`` gripper grasp centre.
        handle_pos: ``(..., 3)`` handle centre.
        q: ``(...)`` joint state (rad or m; 0 = closed).
        bonus_threshold: ``(...)`` joint state at which ``R_succ`` is paid.
        bonus_paid: ``(...)`` bool, whether the bonus was already paid this episode.
        cfg: weights.

    Returns:
        The weighted reward and each term.
    """
    rot = rotation_reward(approach, part_normal)
    dist = distance_reward(grasp_pos, handle_pos)
    crossed = np.asarray(q) > np.asarray(bonus_threshold)
    succ = (crossed & ~np.asarray(bonus_paid, dtype=bool)).astype(np.float64)
    reward = weighted_sum({"rot": rot, "dist": dist, "succ": succ}, term_weights(cfg))
    return RewardTerms(
        reward=reward, rot=rot, dist=dist, succ=succ, bonus_paid=np.asarray(bonus_paid) | crossed
    )
