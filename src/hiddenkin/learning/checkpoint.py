"""The checkpoint format: what a ``policy.pt`` or a resumable checkpoint holds, written
atomically and read safely.

A checkpoint is a ``dict`` saved by ``torch.save`` and loaded with ``weights_only=True``
(tensors, numbers, strings, lists and dicts only: no pickled code runs on load). Every
checkpoint holds:

- ``"format"``: :data:`POLICY_FORMAT` for the student alone, :data:`RESUME_FORMAT` (DAgger)
  or :data:`PPO_RESUME_FORMAT` (PPO) for a run's resumable ``checkpoints/last.pt``, which
  also holds the optimizer, the algorithm's and the runner's state and the RNG;
- ``"config"``: the run's resolved :class:`~hiddenkin.learning.config.TrainConfig` as JSON;
- ``"channels"``: the width ``C`` of the ``points`` group (6, or 9 with flow channels);
- ``"obs_shapes"``: the per-sample shape of every group the student reads (checkpoints
  written before it existed: :func:`obs_shapes` rebuilds the shapes from the config);
- ``"iteration"``: training iterations behind the weights;
- ``"student_state_dict"``: the student network's weights (the network is rebuilt from the
  stored config by :func:`student_cfg`: :class:`hiddenkin.learning.policy.StudentPolicy`).
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import torch

from hiddenkin.learning.config import TrainConfig, config_to_dict

__all__ = [
    "POLICY_FORMAT",
    "RESUME_FORMAT",
    "PPO_RESUME_FORMAT",
    "save_atomic",
    "load_checkpoint",
    "policy_checkpoint",
    "obs_shapes",
    "student_groups",
    "student_cfg",
]

POLICY_FORMAT = "hiddenkin-policy-1"
"""The student alone: weights, config, observation shapes (``RUN/policy.pt``)."""

RESUME_FORMAT = "hiddenkin-dagger-1"
"""A DAgger run's resumable checkpoint (``RUN/checkpoints/last.pt``)."""

PPO_RESUME_FORMAT = "hiddenkin-ppo-1"
"""A PPO run's resumable checkpoint (``RUN/checkpoints/last.pt``)."""


def save_atomic(obj: dict, path: str | Path) -> None:
    """``torch.save`` to a temporary file beside ``path``, fsync, then rename over it: a
    reader (or a run killed mid-write) sees the old file or the new one, never a part. A
    write that fails removes its temporary file (one killed outright leaves it, hidden:
    ``.NAME.tmpPID``)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            torch.save(obj, f)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def load_checkpoint(path: str | Path, expect: str | None = None) -> dict:
    """Load a checkpoint safely (``weights_only=True``); a clear error when it is not one.

    Args:
        path: the file.
        expect: the ``format`` it must have (``POLICY_FORMAT`` / ``RESUME_FORMAT`` /
            ``PPO_RESUME_FORMAT``); a resumable checkpoint is also accepted where a policy
            is expected (it holds the student too). ``None``: any hiddenkin checkpoint.

    Raises:
        FileNotFoundError: no such file.
        ValueError: unreadable (truncated, corrupt, not a torch file) or of another format.
    """
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        ck = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - every failure of a bad file means the same
        raise ValueError(
            f"checkpoint {path} is unreadable (truncated, corrupt or not a hiddenkin "
            f"checkpoint): {type(e).__name__}: {str(e).splitlines()[0] if str(e) else ''}"
        ) from None
    fmt = ck.get("format") if isinstance(ck, dict) else None
    ok = {POLICY_FORMAT, RESUME_FORMAT, PPO_RESUME_FORMAT} if expect == POLICY_FORMAT else {expect}
    if fmt is None or (expect is not None and fmt not in ok):
        raise ValueError(f"checkpoint {path} has format {fmt!r}, expected {expect!r}")
    return ck


def policy_checkpoint(
    config: TrainConfig,
    channels: int,
    example: Mapping[str, torch.Tensor],
    iteration: int,
    student_state: dict[str, torch.Tensor],
) -> dict[str, Any]:
    """The :data:`POLICY_FORMAT` checkpoint of a student (module docstring).

    Args:
        config: the run's configuration.
        channels: the ``points`` group's width ``C``.
        example: one batch ``(N, ...)`` of each group the student reads
            (:func:`student_groups`); its shapes are stored without the batch axis.
        iteration: training iterations behind the weights.
        student_state: the student network's ``state_dict()``.
    """
    return {
        "format": POLICY_FORMAT,
        "config": json.dumps(config_to_dict(config)),
        "channels": channels,
        "obs_shapes": {k: list(v.shape[1:]) for k, v in example.items()},
        "iteration": iteration,
        "student_state_dict": student_state,
    }


def obs_shapes(ck: Mapping[str, Any], config: TrainConfig) -> dict[str, list[int]]:
    """The per-sample shapes of the groups a checkpoint's student reads.

    The stored ``obs_shapes``; for a checkpoint written before they were stored, the
    ``points`` group ``(P, C)`` and the ``proprio`` group of that time, the task's
    ``2 J + 13`` entries without the handle cue (``J`` from the robot's name).
    """
    stored = ck.get("obs_shapes")
    if stored:
        return {k: list(v) for k, v in stored.items()}
    from hiddenkin.envs.layout import ProprioLayout

    return {
        "points": [config.env.num_points, int(ck["channels"])],
        "proprio": [ProprioLayout.for_robot(config.env.robot).size],
    }


def student_groups(cfg: TrainConfig) -> list[str]:
    """The observation groups the student reads (the ``latent`` variant: also the joint
    group its privileged encoder reads while training and the history its adaptation
    module reads)."""
    if cfg.method == "latent":
        return ["points", "proprio", "joint", "history"]
    return ["points", "proprio"]


def student_cfg(cfg: TrainConfig) -> dict[str, Any]:
    """The student network's ``rsl_rl`` model configuration (what rebuilds the network of
    a checkpoint from its stored config)."""
    from hiddenkin.envs.layout import ProprioLayout

    n = cfg.network
    # each point also sees itself relative to the hand: the ee position in the flat groups
    # (the proprio group comes first)
    rel = ProprioLayout.for_robot(cfg.env.robot).ee_pos.start if n.hand_relative else None
    out: dict[str, Any] = {
        "class_name": "hiddenkin.learning.networks:PointNetModel",
        "hidden_dims": list(n.head_widths),
        "point_widths": list(n.point_widths),
        "proprio_widths": list(n.proprio_widths),
        "relative_to": rel,
        "distribution_cfg": {"class_name": "GaussianDistribution", "init_std": n.init_std},
    }
    if cfg.method == "latent":
        lat = cfg.latent
        out.update(
            class_name="hiddenkin.learning.networks:LatentModel",
            latent_dim=lat.dim,
            encoder_widths=list(lat.encoder_widths),
            adapter_channels=list(lat.adapter_channels),
            kernel=lat.kernel,
            latent_weight=lat.weight,
        )
    return out
