"""Diagnostic (not a method): how well a DAgger run's final student fits its own
aggregated labels, per action component, in the states whose label closes the fingers
and in the others. Reads the run's resumable checkpoint (its buffer) and its policy.

Run from the repository root::

    python -m experiments.edge_handles.fit RUN

(a ``hiddenkin train --stage dagger`` folder, e.g. ``runs/ours_s1``); prints, per subset,
the samples, each component's mean squared error, the label's variance and R^2
(translation x y z, rotation x y z, gripper).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import torch
from tensordict import TensorDict

from hiddenkin.learning.policy import StudentPolicy


def fit(run: str | Path) -> list[str]:
    """The report's lines for the run folder ``run``."""
    run = Path(run)
    last = run / "checkpoints" / "last.pt"
    if not (run / "policy.pt").is_file() or not last.is_file():
        raise SystemExit(f"{run} is no DAgger run folder (policy.pt, checkpoints/last.pt)")
    pol = StudentPolicy.load(run / "policy.pt")
    ck = torch.load(last, weights_only=True, map_location="cpu")
    if "buffer" not in ck:
        raise SystemExit(f"{last} holds no aggregated buffer (a PPO run?)")
    data, size = ck["buffer"]["data"], int(ck["buffer"]["size"])
    labels = data["_labels"][:size].float()
    obs = {k: v[:size].float() for k, v in data.items() if k != "_labels"}
    obs = TensorDict(obs, batch_size=[size])
    out = torch.cat([pol.act(obs[i : i + 1024]) for i in range(0, size, 1024)])
    closed = labels[:, 6] < 0
    lines = []
    for name, m in (("all", torch.ones_like(closed)), ("closing", closed), ("open", ~closed)):
        k, nan = int(m.sum()), torch.full((labels.shape[1],), torch.nan)
        err = ((out[m] - labels[m]) ** 2).mean(0) if k else nan
        var = labels[m].var(0) if k > 1 else nan  # an empty subset: nan, not a warning
        r2 = torch.where(var > 0, 1 - err / var.clamp_min(1e-12), torch.nan)
        lines.append(
            f"{name:8s} n={k:6d}  mse {err.numpy().round(4)}  "
            f"label var {var.numpy().round(4)}  R^2 {r2.numpy().round(2)}"
        )
    return lines


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(
        prog="python -m experiments.edge_handles.fit", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("run", type=Path, help="a hiddenkin train --stage dagger run folder")
    for line in fit(p.parse_args(argv).run):
        print(line)


if __name__ == "__main__":
    main()
