"""``hiddenkin prior ...``: train the learned prior, score priors before any interaction."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from hiddenkin.commands.argtypes import add_config_flags, config_from_flags
from hiddenkin.priors.train import TrainConfig

__all__ = ["register"]

_TRAIN_FLAGS = {
    "epochs": {},
    "seed": {},
    "views": {"help": "views per training object"},
    "limit": {"help": "objects per split (smoke runs)"},
}
"""The ``prior train`` flags: fields of :class:`TrainConfig`, whose defaults they take."""


def _train(args: argparse.Namespace) -> int:
    import torch

    from hiddenkin.priors.learned import default_checkpoint
    from hiddenkin.priors.train import plot_history, train_learned_prior

    torch.set_num_threads(max(1, args.threads))
    cfg = config_from_flags(TrainConfig, args, _TRAIN_FLAGS)
    result = train_learned_prior(cfg, progress=True)
    out = Path(args.out) if args.out else default_checkpoint()
    path = result.prior.save(out)
    png = plot_history(result.history, path.with_suffix(".png"))
    hist = path.with_name(path.stem + "_history.json")
    hist.write_text(json.dumps(result.history) + "\n")
    print(
        f"wrote {path} ({path.stat().st_size / 1024:.0f} KiB), {path.with_suffix('.json')}, "
        f"{png}, {hist}"
    )
    return 0


def _eval(args: argparse.Namespace) -> int:
    import torch

    from hiddenkin.priors import get_prior
    from hiddenkin.priors.data import SPLITS, load_objects, observe_objects
    from hiddenkin.priors.evaluate import format_table, score_prior

    torch.set_num_threads(max(1, args.threads))
    splits = list(SPLITS) if args.split == "all" else args.split.split(",")
    for s in splits:
        if s not in SPLITS:
            raise ValueError(f"unknown split {s!r}; choose from {', '.join(SPLITS)} or all")
    kw = {"path": args.checkpoint} if (args.prior == "learned" and args.checkpoint) else {}
    prior = get_prior(args.prior, **kw)
    rows: dict[str, dict] = {}
    for s in splits:
        batch = observe_objects(load_objects(s, args.limit), views=1, seed=args.seed)
        scores = score_prior(prior, batch, args.particles, seed=args.seed, estimate=args.estimate)
        rows[s] = scores.summary()
        labels = batch.edits if args.by_edit else batch.groups
        for g in sorted(set(labels) - {""}):
            mask = torch.tensor([x == g for x in labels])
            rows[f"{s}/{g}"] = scores.subset(mask).summary()
    print(f"prior {args.prior}, {args.estimate} estimate, K={args.particles}")
    print(format_table(rows, width=max(22, 2 + max(len(r) for r in rows))))
    doc = {
        "prior": args.prior,
        "estimate": args.estimate,
        "particles": args.particles,
        "seed": args.seed,
        "limit": args.limit,
        "splits": rows,
    }
    print(json.dumps(doc))
    if args.out:
        out = Path(args.out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(doc, indent=2) + "\n")
        png = _plot_rows(rows, out.with_suffix(".png"), f"prior-only accuracy: {args.prior}")
        print(f"wrote {out} and {png}")
    return 0


def _plot_rows(rows: dict[str, dict], path: Path, title: str) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = list(rows)
    keys = [
        ("type_acc", "type acc"),
        ("asr10", "ASR10"),
        ("asr20", "ASR20"),
        ("mean_confidence", "MAP-type mass"),
    ]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(max(6, 1.3 * len(names)), 4))
    for i, (k, label) in enumerate(keys):
        vals = [rows[n][k] if rows[n][k] is not None else 0.0 for n in names]
        ax.bar(x + (i - 1.5) * 0.2, vals, 0.2, label=label)
    ax.set_xticks(x, names, rotation=20, ha="right")
    ax.set_ylim(0, 1.05)
    ax.set_title(title)
    ax.legend(fontsize=8)
    ax.grid(axis="y", alpha=0.3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def register(subparsers) -> None:
    """Add ``prior train`` and ``prior eval``."""
    p = subparsers.add_parser("prior", help="articulation priors: train, evaluate")
    sub = p.add_subparsers(dest="prior_command", metavar="ACTION")
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])

    t = sub.add_parser("train", help="train the learned prior on train_door + train_drawer")
    t.add_argument(
        "--out", default=None, help="checkpoint .npz (default: the package's shipped checkpoint)"
    )
    add_config_flags(t, TrainConfig, _TRAIN_FLAGS)
    t.add_argument(
        "--threads", type=int, default=1, help="torch CPU threads (1 is fastest for this small net)"
    )
    t.set_defaults(func=_train)

    e = sub.add_parser("eval", help="prior-only type accuracy and ASR_10/20 per split")
    e.add_argument(
        "--split",
        required=True,
        help="train_door, val_door, train_drawer, val_drawer, riddle, a comma list, or all",
    )
    e.add_argument("--prior", default="learned", choices=["uniform", "geometric", "learned"])
    e.add_argument("--checkpoint", default=None, help="learned prior checkpoint .npz")
    e.add_argument("--limit", type=int, default=None, help="objects per split")
    e.add_argument("--particles", type=int, default=200, help="K")
    e.add_argument(
        "--estimate",
        default="mean",
        choices=["mean", "mode"],
        help="point estimate: project weighted mean, or weighted-KDE mode",
    )
    e.add_argument("--seed", type=int, default=0)
    e.add_argument(
        "--by-edit", action="store_true", help="riddle rows per edit kind instead of per edit group"
    )
    e.add_argument(
        "--threads", type=int, default=1, help="torch CPU threads (1 is fastest for this small net)"
    )
    e.add_argument("--out", default=None, help="write the JSON here and a PNG beside it")
    e.set_defaults(func=_eval)
