"""Per-run plots: entropy and axis error against the control step over episodes."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["padded", "plot_run"]


def padded(series: list[list[float | None]]) -> np.ndarray:
    """``(E, T)`` array of per-episode series padded with each one's last value.

    A finished episode holds its estimate, so its last value stands for the later steps.
    ``None`` entries become NaN.
    """
    t = max((len(s) for s in series), default=0)
    out = np.full((len(series), t), np.nan)
    for i, s in enumerate(series):
        v = np.array([np.nan if x is None else float(x) for x in s], float)
        if len(v):
            out[i, : len(v)] = v
            out[i, len(v) :] = v[-1]
    return out


def plot_run(records: list[dict], path: str | Path, title: str = "") -> Path | None:
    """Median and interquartile band over episodes of entropy and axis error per step.

    Args:
        records: the episode records of one run (one JSONL file).
        path: PNG to write.
        title: figure title.

    Returns:
        The path, or ``None`` when there is nothing to plot.
    """
    if not records:
        return None
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    ent = [r["per_step"]["entropy"] for r in records if r["per_step"].get("entropy")]
    ax_err = [r["per_step"]["axis_err_deg"] for r in records]
    fig, axes = plt.subplots(1, 2, figsize=(10, 3.6))
    for ax, series, label in (
        (axes[0], ent, "belief entropy (nats)"),
        (axes[1], ax_err, "axis error (deg)"),
    ):
        if not series:
            ax.text(
                0.5,
                0.5,
                "no belief (single estimate)",
                ha="center",
                va="center",
                transform=ax.transAxes,
            )
            ax.set_ylabel(label)
            continue
        a = padded(series)
        steps = np.arange(1, a.shape[1] + 1)
        with np.errstate(all="ignore"):
            med = np.nanmedian(a, 0)
            lo, hi = np.nanpercentile(a, 25, 0), np.nanpercentile(a, 75, 0)
        ax.plot(steps, med, lw=2, label=f"median over {len(series)} episodes")
        ax.fill_between(steps, lo, hi, alpha=0.3, label="interquartile range")
        ax.set_xlabel("control step")
        ax.set_ylabel(label)
        ax.legend(fontsize=8)
    axes[1].axhline(10.0, ls="--", c="gray", lw=1)
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    p = Path(path)
    fig.savefig(p, dpi=100)
    plt.close(fig)
    return p
