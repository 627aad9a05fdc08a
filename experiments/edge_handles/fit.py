"""Diagnostic (not a method): how well a DAgger run's final student fits its own
aggregated labels, per action component, in the states whose label closes the fingers
and in the others. Reads the run's resumable checkpoint (its buffer) and its policy.

Run from the repository root: ``python results/manipulation_cpu/edge_handles/fit.py
RUN`` (a ``hiddenkin train --stage dagger`` folder, e.g. ``runs/repro/ours_s1``); prints,
per subset, the samples, each component's mean squared error, the label's variance and
R^2 (translation x y z, rotation x y z, gripper).
"""

import sys

import torch
from tensordict import TensorDict

from hiddenkin.learning.policy import StudentPolicy


def main() -> None:
    run = sys.argv[1]
    pol = StudentPolicy.load(f"{run}/policy.pt")
    ck = torch.load(f"{run}/checkpoints/last.pt", weights_only=True, map_location="cpu")
    data, size = ck["buffer"]["data"], int(ck["buffer"]["size"])
    labels = data["_labels"][:size].float()
    obs = {k: v[:size].float() for k, v in data.items() if k != "_labels"}
    obs = TensorDict(obs, batch_size=[size])
    out = torch.cat([pol.act(obs[i : i + 1024]) for i in range(0, size, 1024)])
    closed = labels[:, 6] < 0
    for name, m in (("all", torch.ones_like(closed)), ("closing", closed), ("open", ~closed)):
        err = ((out[m] - labels[m]) ** 2).mean(0)
        var = labels[m].var(0)
        r2 = torch.where(var > 0, 1 - err / var.clamp_min(1e-12), torch.nan)
        print(
            f"{name:8s} n={int(m.sum()):6d}  mse {err.numpy().round(4)}  "
            f"label var {var.numpy().round(4)}  R^2 {r2.numpy().round(2)}"
        )


if __name__ == "__main__":
    main()
