"""A trained student as a controller: load a checkpoint, act on O'_t deterministically.

Checkpoints load with ``weights_only=True`` (:func:`hiddenkin.learning.checkpoint.
load_checkpoint`); the network is rebuilt from the configuration stored in the checkpoint.
The shipped ``cpu``-preset ``ours`` policy is :data:`SHIPPED_POLICY`.
"""

from __future__ import annotations

import json
from pathlib import Path

import torch

from hiddenkin.learning.checkpoint import (
    POLICY_FORMAT,
    load_checkpoint,
    obs_shapes,
    student_cfg,
    student_groups,
)
from hiddenkin.learning.config import TrainConfig, config_from_dict

__all__ = ["StudentPolicy", "SHIPPED_POLICY", "shipped_policy_path"]

SHIPPED_POLICY = Path(__file__).resolve().parent / "checkpoints" / "ours_cpu.pt"
"""The trained ``cpu``-preset ``ours`` student that ships with the package."""


def shipped_policy_path() -> Path:
    """The shipped policy (a clear error if the package was installed without it)."""
    if not SHIPPED_POLICY.is_file():
        raise FileNotFoundError(f"the shipped policy is missing: {SHIPPED_POLICY}")
    return SHIPPED_POLICY


class StudentPolicy:
    """The student network of a checkpoint.

    Args:
        model: the ``PointNetModel`` actor.
        config: the run's configuration.
        iteration: training iterations behind the weights.
    """

    def __init__(self, model: torch.nn.Module, config: TrainConfig, iteration: int) -> None:
        self.model = model.eval()
        self.config = config
        self.iteration = iteration

    @classmethod
    def load(cls, path: str | Path, device: str = "cpu") -> StudentPolicy:
        """Rebuild the student of a policy (or resumable) checkpoint."""
        from rsl_rl.utils import resolve_class
        from tensordict import TensorDict

        ck = load_checkpoint(path, POLICY_FORMAT)
        cfg = config_from_dict(json.loads(ck["config"]), stored=True)
        shapes = obs_shapes(ck, cfg)
        obs = TensorDict({k: torch.zeros(1, *v) for k, v in shapes.items()}, batch_size=[1])
        model_class, st = resolve_class(student_cfg(cfg))
        model = model_class(obs, {"student": student_groups(cfg)}, "student", cfg.actions.dim, **st)
        try:
            model.load_state_dict(ck["student_state_dict"])
        except RuntimeError as e:
            raise ValueError(f"checkpoint {path} does not match its configuration: {e}") from None
        if hasattr(model, "use_true_latent"):
            model.use_true_latent = False  # evaluation: the latent the history predicts
        return cls(model.to(device), cfg, int(ck.get("iteration", 0)))

    @torch.no_grad()
    def act(self, obs) -> torch.Tensor:
        """``(N, A)`` deterministic actions (the Gaussian's mean) for observation groups
        (``A = config.actions.dim``: 7, or 8 with the pull along the belief)."""
        return self.model(obs).clamp(-1.0, 1.0)
