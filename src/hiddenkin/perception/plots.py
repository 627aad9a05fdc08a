"""A PNG of a tracking run: the tracks seen from two sides and the per-frame fitness."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["plot_tracking"]


def plot_tracking(result, path: str | Path) -> None:
    """Tracks (every 50th point, two projections) and per-frame fitness / inlier RMSE."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    pts = result.points[:, ::50]
    fig, ax = plt.subplots(1, 3, figsize=(13, 4))
    for a, (i, j, name) in zip(ax[:2], ((0, 1, "x-y"), (0, 2, "x-z")), strict=True):
        for k in range(pts.shape[1]):
            a.plot(pts[:, k, i], pts[:, k, j], lw=0.6)
        a.scatter(pts[0, :, i], pts[0, :, j], s=2, c="k")
        a.set_title(f"tracks ({name}, world)")
        a.axis("equal")
    frames = [r.frame for r in result.reports]
    ax[2].plot(frames, [r.fitness for r in result.reports], label="fitness")
    ax[2].set_ylim(0, 1.02)
    ax[2].set_xlabel("frame")
    a2 = ax[2].twinx()
    a2.plot(
        frames,
        [1000 * r.rmse if np.isfinite(r.rmse) else np.nan for r in result.reports],
        color="C1",
        label="inlier rmse [mm]",
    )
    a2.set_ylabel("inlier rmse [mm]")
    ax[2].legend(loc="lower left")
    fig.tight_layout()
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
