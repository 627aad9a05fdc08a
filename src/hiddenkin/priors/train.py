"""Training the learned prior on the procedural training split (CPU, minutes).

Read top to bottom: observe objects (``hiddenkin.priors.data``), turn observations into
features and panel-frame targets once, then fit the mixture density network by Adam on the
negative log-likelihood, tracking the validation NLL, and save the checkpoint with a
training-curve PNG beside it.

Cue dropout: shares of the training views are repeated without the rest-of-object points,
without the handle direction, without any handle cue, and without either, so the prior
degrades gracefully when a cue is missing. (With neither cue the panel's outward side is a
guess; the targets follow that guess, and sampling hedges over both sides.)
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from hiddenkin.priors.base import PartObservation
from hiddenkin.priors.data import ViewConfig, load_objects, observe_objects
from hiddenkin.priors.learned import (
    LearnedPrior,
    LearnedPriorConfig,
    joint_targets,
    mixture_nll,
    part_features,
)
from hiddenkin.priors.panel import fit_panel

__all__ = ["TrainConfig", "TrainResult", "train_learned_prior", "featurise", "plot_history"]

_log = logging.getLogger(__name__)


@dataclass(frozen=True)
class TrainConfig:
    """Settings of one training run.

    Attributes:
        epochs: passes over the training views.
        batch_size: views per Adam step.
        lr: Adam learning rate (cosine-decayed to 5% of it).
        weight_decay: AdamW weight decay.
        views: views (viewpoints and placements) per training object.
        seed: seed of views, initialisation and batching.
        train_splits: splits trained on.
        val_splits: splits whose NLL is tracked (one view per object).
        limit: at most this many objects per split (None: all).
        drop_object: share of views repeated without rest-of-object points.
        drop_handle_dir: share of views repeated without the handle direction.
        drop_handle: share of views repeated without any handle cue.
        drop_all: share of views repeated with neither handle cue nor object points.
        model: network and sampling settings.
        view: how objects are looked at.
    """

    epochs: int = 200
    batch_size: int = 256
    lr: float = 3e-3
    weight_decay: float = 1e-4
    views: int = 8
    seed: int = 0
    train_splits: tuple[str, ...] = ("train_door", "train_drawer")
    val_splits: tuple[str, ...] = ("val_door", "val_drawer")
    limit: int | None = None
    drop_object: float = 0.25
    drop_handle_dir: float = 0.25
    drop_handle: float = 0.1
    drop_all: float = 0.05
    model: LearnedPriorConfig = field(default_factory=LearnedPriorConfig)
    view: ViewConfig = field(default_factory=ViewConfig)

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.batch_size < 1 or self.views < 1:
            raise ValueError("TrainConfig: epochs, batch_size and views must be >= 1")
        if not self.lr > 0 or self.weight_decay < 0:
            raise ValueError("TrainConfig: lr must be > 0 and weight_decay >= 0")
        if not all(
            0 <= x <= 1
            for x in (self.drop_object, self.drop_handle_dir, self.drop_handle, self.drop_all)
        ):
            raise ValueError("TrainConfig: drop shares must lie in [0, 1]")
        if not self.train_splits:
            raise ValueError("TrainConfig.train_splits must not be empty")
        if self.limit is not None and self.limit < 1:
            raise ValueError(f"TrainConfig.limit must be >= 1, got {self.limit}")


@dataclass(frozen=True)
class TrainResult:
    """A trained prior and its history.

    Attributes:
        prior: the trained prior.
        history: per epoch ``epoch``, ``train_nll``, ``val_nll`` (NaN without validation),
            ``seconds``.
        num_train: training rows (views after cue dropout).
        num_val: validation rows.
    """

    prior: LearnedPrior
    history: list[dict]
    num_train: int
    num_val: int


def featurise(
    obs: PartObservation, types: torch.Tensor, axis: torch.Tensor, pivot: torch.Tensor
) -> dict[str, torch.Tensor]:
    """Features and panel-frame targets of a batch.

    Returns:
        ``features (B, F)``, ``types (B,)``, ``rev (B, 6)``, ``pri (B, 3)``.
    """
    panel = fit_panel(obs)
    feats = part_features(obs, panel)
    a_loc, p_loc = joint_targets(panel, axis.to(feats.dtype), pivot.to(feats.dtype))
    return {
        "features": feats.float(),
        "types": types,
        "rev": torch.cat([a_loc, p_loc], -1).float(),
        "pri": a_loc.float(),
    }


def _dropped(obs: PartObservation, idx: torch.Tensor, what: str) -> PartObservation:
    """The views ``idx`` without one cue (``object``, ``handle_dir``, ``handle``, ``all``)."""
    sub = lambda t: None if t is None else t[idx]  # noqa: E731
    no_obj = what in ("object", "all")
    no_handle = what in ("handle", "all")
    return PartObservation(
        obs.part_points[idx],
        None if no_obj else sub(obs.object_points),
        None if no_handle else sub(obs.handle_pos),
        None if (no_handle or what == "handle_dir") else sub(obs.handle_dir),
    )


def _rows(
    split_names: Sequence[str],
    cfg: TrainConfig,
    views: int,
    seed: int,
    progress: bool,
    dropout: bool,
) -> dict[str, torch.Tensor] | None:
    objs = [o for s in split_names for o in load_objects(s, cfg.limit)]
    if not objs:
        return None
    if progress:
        _log.info(f"observing {len(objs)} objects x {views} views ({', '.join(split_names)})")
    batch = observe_objects(objs, views=views, seed=seed, config=cfg.view, progress=progress)
    parts = [featurise(batch.obs, batch.types, batch.axis, batch.pivot)]
    if dropout:
        g = torch.Generator().manual_seed(seed + 1)
        b = batch.types.shape[0]
        for what, share in (
            ("object", cfg.drop_object),
            ("handle_dir", cfg.drop_handle_dir),
            ("handle", cfg.drop_handle),
            ("all", cfg.drop_all),
        ):
            m = int(round(share * b))
            if m:
                idx = torch.randperm(b, generator=g)[:m]
                parts.append(
                    featurise(
                        _dropped(batch.obs, idx, what),
                        batch.types[idx],
                        batch.axis[idx],
                        batch.pivot[idx],
                    )
                )
    return {k: torch.cat([p[k] for p in parts]) for k in parts[0]}


def train_learned_prior(cfg: TrainConfig, progress: bool = True) -> TrainResult:
    """Observe the training split, fit the network, and return the trained prior.

    Args:
        cfg: the run's settings.
        progress: log progress lines (INFO, ``hiddenkin.priors.train``).

    Returns:
        The trained prior and its history.
    """
    t0 = time.perf_counter()
    torch.manual_seed(cfg.seed)
    train = _rows(cfg.train_splits, cfg, cfg.views, cfg.seed, progress, dropout=True)
    assert train is not None
    val = (
        _rows(cfg.val_splits, cfg, 1, cfg.seed + 7919, progress, dropout=False)
        if (cfg.val_splits)
        else None
    )
    prior = LearnedPrior.untrained(cfg.model, seed=cfg.seed)
    model = prior.model
    f = train["features"]
    model.feature_mean.copy_(f.mean(0))
    model.feature_std.copy_(f.std(0).clamp_min(1e-3))
    opt = torch.optim.AdamW(model.parameters(), lr=cfg.lr, weight_decay=cfg.weight_decay)
    b = f.shape[0]
    steps = cfg.epochs * max(1, -(-b // cfg.batch_size))
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps, eta_min=0.05 * cfg.lr)
    g = torch.Generator().manual_seed(cfg.seed)
    history: list[dict] = []
    every = max(1, cfg.epochs // 20)
    for epoch in range(1, cfg.epochs + 1):
        model.train()
        perm = torch.randperm(b, generator=g)
        total = 0.0
        for s in range(0, b, cfg.batch_size):
            i = perm[s : s + cfg.batch_size]
            loss = mixture_nll(
                model(f[i]), train["types"][i], train["rev"][i], train["pri"][i]
            ).mean()
            if not bool(torch.isfinite(loss)):
                raise FloatingPointError(f"training loss became {loss.item()} at epoch {epoch}")
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10.0)
            opt.step()
            sched.step()
            total += loss.item() * len(i)
        model.eval()
        val_nll = float("nan")
        if val is not None:
            with torch.no_grad():
                val_nll = (
                    mixture_nll(model(val["features"]), val["types"], val["rev"], val["pri"])
                    .mean()
                    .item()
                )
        history.append(
            {
                "epoch": epoch,
                "train_nll": total / b,
                "val_nll": val_nll,
                "seconds": time.perf_counter() - t0,
            }
        )
        if progress and (epoch % every == 0 or epoch == cfg.epochs):
            _log.info(
                f"epoch {epoch:4d}/{cfg.epochs}  train nll {total / b:8.3f}  "
                f"val nll {val_nll:8.3f}  ({time.perf_counter() - t0:5.1f} s)"
            )
    meta = {
        "train": {k: v for k, v in asdict(cfg).items() if k not in ("model", "view")},
        "view": asdict(cfg.view),
        "num_train": int(b),
        "num_val": 0 if val is None else int(val["types"].shape[0]),
        "final_train_nll": history[-1]["train_nll"],
        "final_val_nll": history[-1]["val_nll"],
        "seconds": history[-1]["seconds"],
    }
    prior = replace(prior, meta=meta)
    return TrainResult(prior, history, int(b), meta["num_val"])


def plot_history(history: list[dict], path: str | Path, title: str = "learned prior") -> Path:
    """Training and validation NLL per epoch, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    path = Path(path)
    ep = np.array([h["epoch"] for h in history])
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.plot(ep, [h["train_nll"] for h in history], label="train NLL")
    val = np.array([h["val_nll"] for h in history], dtype=float)
    if np.isfinite(val).any():
        ax.plot(ep, val, label="val NLL")
    ax.set_xlabel("epoch")
    ax.set_ylabel("negative log-likelihood (nats)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
