"""The manipulation table's outputs, from the episode records under ``OUT/episodes/ROW/``.

Columns: door train / val, drawer train / val, ArticuRiddle (its doors and drawers
together); success is the paper's (door > 30 deg, drawer > 0.2 m) at the end of the
episode. A record's row is the folder it was read from (:func:`collect_rows`), so files
written before the records named their row (the flow-following row's ``"method": "ours"``)
read back the same.

:func:`write_outputs` writes, in ``OUT``: ``table.md`` / ``table.tex`` (success, mean +- std
over seeds), ``estimation.md`` (the belief's final estimate on the same episodes: type
accuracy, ASR_10, ASR_20), ``failures.md`` (why episodes failed: fault, never moved, moved
but short), ``riddle_edits.md`` (ArticuRiddle success and type accuracy per edit, where
riddle episodes exist), ``opening.png`` (median opening against the step over the objects,
bootstrap 95% bands), ``summary.json`` and, where the ``ours`` rows' episodes recorded
their summed interaction signals, ``alignment.md`` / ``alignment.png``
(:func:`reward_alignment`).
"""

from __future__ import annotations

import json
import math
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from hiddenkin.eval.rows import ROWS, base_method, is_learned, label

__all__ = [
    "COLUMNS",
    "collect_rows",
    "success_cells",
    "to_markdown",
    "to_latex",
    "plot_opening",
    "reward_alignment",
    "alignment_markdown",
    "plot_alignment",
    "failure_breakdown",
    "riddle_edit_breakdown",
    "write_outputs",
]

COLUMNS = (
    ("door", "train"),
    ("door", "val"),
    ("drawer", "train"),
    ("drawer", "val"),
    ("riddle", "riddle"),
)
COLUMN_LABELS = ("Door train", "Door val", "Drawer train", "Drawer val", "ArticuRiddle")


def collect_rows(out: str | Path) -> list[dict]:
    """Every episode record under ``OUT/episodes/ROW/``, with ``row`` set."""
    from hiddenkin.eval.harness import read_jsonl

    recs = []
    for folder in sorted((Path(out) / "episodes").glob("*")):
        for p in sorted(folder.glob("*.jsonl")):
            for r in read_jsonl(p):
                recs.append({**r, "row": folder.name})
    return recs


def _column(r: dict) -> tuple[str, str]:
    return ("riddle", "riddle") if r["split"] == "riddle" else (r["kind"], r["split"])


def success_cells(recs: list[dict]) -> dict[tuple[str, tuple[str, str]], tuple]:
    """``{(row, column): (mean %, std %, seeds, episodes)}`` of the success rate."""
    from hiddenkin.eval.table import seed_cells

    per: dict = defaultdict(lambda: defaultdict(list))
    for r in recs:
        per[(r["row"], _column(r))][int(r["seed"])].append(100.0 * float(bool(r["success"])))
    return {k: (c.mean, c.std, c.seeds, c.episodes) for k, c in seed_cells(per).items()}


def _rows(cells: dict) -> list[str]:
    present = {k[0] for k in cells}
    order = {r: i for i, r in enumerate(ROWS)}
    return sorted(present, key=lambda r: (order.get(base_method(r), len(order)), r))


def to_markdown(cells: dict) -> str:
    """The success table (best learned or baseline mean per column in bold)."""
    rows = _rows(cells)
    lines = ["| Method | " + " | ".join(COLUMN_LABELS) + " |", "|---" * 6 + "|"]
    best = {
        c: max((cells[(r, c)][0] for r in rows if (r, c) in cells and r != "expert"), default=None)
        for c in COLUMNS
    }
    for r in rows:
        vals = []
        for c in COLUMNS:
            cell = cells.get((r, c))
            if cell is None:
                vals.append("-")
                continue
            # one seed has no spread to show
            txt = f"{cell[0]:.1f}" if cell[2] == 1 else f"{cell[0]:.1f} ± {cell[1]:.1f}"
            vals.append(f"**{txt}**" if r != "expert" and cell[0] == best[c] else txt)
        lines.append(f"| {label(r)} | " + " | ".join(vals) + " |")
    eps = sorted({c[3] for c in cells.values()})
    per_row = []
    for r in rows:
        n = sorted({cells[(r, c)][2] for c in COLUMNS if (r, c) in cells})
        per_row.append(f"{label(r)} {'/'.join(map(str, n))}")
    lines += [
        "",
        f"Success rate (%, door > 30 deg, drawer > 0.2 m at the end of the episode), "
        f"mean ± std over seeds (seeds: {', '.join(per_row)}; episodes per cell: {eps}). "
        "The expert reads the true joint.",
        "",
    ]
    return "\n".join(lines) + "\n"


def to_latex(cells: dict) -> str:
    """The success table in the paper's layout."""
    rows = _rows(cells)
    out = [
        r"\begin{table}[!t]",
        r"\centering",
        r"\caption{\textbf{Manipulation success rate.}}",
        r"\label{tab:manipulation_success}",
        r"\scriptsize",
        r"\begin{tabular*}{\columnwidth}{@{\extracolsep{\fill}}lccccc@{}}",
        r"\toprule",
        r"\multirow{2}{*}{\textbf{Method}} & \multicolumn{2}{c}{\textbf{Door}} & "
        r"\multicolumn{2}{c}{\textbf{Drawer}} & \multirow{2}{*}{\textbf{ArticuRiddle}} \\",
        r"\cmidrule(lr){2-3}\cmidrule(lr){4-5}",
        r"& Train & Val & Train & Val & \\",
        r"\midrule",
    ]
    for r in rows:
        if r == "partmanip":
            out.append(r"\midrule")
        vals = []
        for c in COLUMNS:
            cell = cells.get((r, c))
            vals.append("--" if cell is None else rf"{cell[0]:.1f}$\pm${cell[1]:.1f}")
        out.append(label(r).replace("*", r"$^*$") + " & " + " & ".join(vals) + r" \\")
    out += [r"\bottomrule", r"\end{tabular*}", r"\end{table}"]
    return "\n".join(out) + "\n"


def _bootstrap_median(x: np.ndarray, rng: np.random.Generator, n: int = 500):
    """Median over rows of ``x`` ``(A, T)`` and its bootstrap 95% band (over rows)."""
    med = np.nanmedian(x, 0)
    idx = rng.integers(0, len(x), (n, len(x)))
    boots = np.nanmedian(x[idx], 1)
    return med, np.nanpercentile(boots, 2.5, 0), np.nanpercentile(boots, 97.5, 0)


def plot_opening(recs: list[dict], path: str | Path) -> Path | None:
    """Median opening against the step per row, doors (deg) and drawers (m), with
    bootstrap 95% bands over the objects (paper Fig. "Reward alignment", bottom)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rng = np.random.default_rng(0)
    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    drew = False
    for ax, jtype, scale, thr, unit in (
        (axes[0], "revolute", 180 / math.pi, 30.0, "deg"),
        (axes[1], "prismatic", 1.0, 0.2, "m"),
    ):
        panel = [r for r in recs if r["true"]["type"] == jtype and r.get("per_step", {}).get("q")]
        if not panel:
            continue
        # every episode padded to the longest budget: one that stopped early holds its q
        t = max(len(r["per_step"]["q"]) for r in panel)
        for row in _rows({(r["row"], None): 0 for r in recs}):
            traces = [r["per_step"]["q"] for r in panel if r["row"] == row]
            if not traces:
                continue
            x = np.full((len(traces), t), np.nan)
            for i, q in enumerate(traces):
                q = [np.nan if v is None else v for v in q]
                x[i, : len(q)] = q
                x[i, len(q) :] = q[-1] if q else np.nan  # an episode that stopped holds
            med, lo, hi = _bootstrap_median(x * scale, rng)
            steps = np.arange(1, t + 1)
            ax.plot(steps, med, label=label(row))
            ax.fill_between(steps, lo, hi, alpha=0.2)
            drew = True
        ax.axhline(thr, ls="--", c="k", lw=1)
        ax.set_xlabel("step")
        ax.set_ylabel(f"median opening ({unit})")
        ax.set_title(
            "doors (true joint revolute)"
            if jtype == "revolute"
            else "drawers (true joint prismatic)"
        )
    if not drew:
        plt.close(fig)
        return None
    for ax in axes:
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


ALIGNMENT_SIGNALS = {"info_gain": "sum Delta H", "kl": "sum KL", "dq": "sum delta q"}
"""The summed signals the reward-alignment check ranks episodes by, with their names."""


def reward_alignment(
    recs: list[dict], kind: str = "door", threshold_deg: float = 10.0, n_boot: int = 1000
) -> dict[str, dict[str, Any]]:
    """How well each interaction signal's episode return predicts the final estimate
    (paper Fig. "Reward alignment", top): the episodes of ``kind`` parts (``"door"``:
    what looks like a door, ArticuRiddle's sliding doors included) that carry
    summed signals (``returns``) and a final estimate are ranked by each signal's
    return, and the fraction whose final axis error exceeds ``threshold_deg`` is taken
    in the lowest- and in the highest-scoring quarter, with bootstrap 95% intervals
    over the episodes. None of the signals reads the axis error, so a signal whose
    high-return quarter holds fewer bad estimates rewards what the belief is for.

    Returns:
        ``{signal: {"episodes", "low", "low_ci", "high", "high_ci"}}`` (fractions in
        [0, 1]); a signal with fewer than 8 episodes, or never nonzero, is left out.
    """
    eps = [
        r
        for r in recs
        if r.get("kind") == kind and r.get("returns") and r.get("estimate") is not None
    ]
    out: dict[str, dict[str, Any]] = {}
    rng = np.random.default_rng(0)
    for sig in ALIGNMENT_SIGNALS:
        score = np.array([float(r["returns"].get(sig, np.nan)) for r in eps])
        err = np.array(
            [np.nan if r.get("axis_err_deg") is None else float(r["axis_err_deg"]) for r in eps]
        )
        ok = np.isfinite(score)
        score, bad = score[ok], ~(err[ok] <= threshold_deg)  # no estimate counts as bad
        if len(score) < 8 or not np.any(score != 0):
            continue
        order = np.argsort(score, kind="stable")
        q = len(order) // 4
        res: dict[str, Any] = {"episodes": int(len(score))}
        for name, idx in (("low", order[:q]), ("high", order[-q:])):
            b = bad[idx].astype(float)
            boots = b[rng.integers(0, len(b), (n_boot, len(b)))].mean(1)
            res[name] = float(b.mean())
            res[f"{name}_ci"] = (
                float(np.percentile(boots, 2.5)),
                float(np.percentile(boots, 97.5)),
            )
        out[sig] = res
    return out


def alignment_markdown(al: dict[str, dict[str, Any]], threshold_deg: float = 10.0) -> str:
    """The reward-alignment figures as a table."""
    lines = [
        f"Fraction of door episodes whose final axis error exceeds {threshold_deg:g} deg, in "
        "the quarter of episodes each signal's return ranks lowest and highest (bootstrap "
        "95% intervals over episodes).",
        "",
        "| Signal | episodes | lowest quarter | highest quarter |",
        "|---|---|---|---|",
    ]
    for sig, r in al.items():
        lo, hi = r["low_ci"], r["high_ci"]
        lines.append(
            f"| {ALIGNMENT_SIGNALS[sig]} | {r['episodes']} | {r['low']:.2f} [{lo[0]:.2f}, "
            f"{lo[1]:.2f}] | {r['high']:.2f} [{hi[0]:.2f}, {hi[1]:.2f}] |"
        )
    return "\n".join(lines) + "\n"


def plot_alignment(al: dict[str, dict[str, Any]], path: str | Path, threshold_deg: float = 10.0):
    """Bars of :func:`reward_alignment`: lowest quarter hatched, highest solid."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not al:
        return None
    fig, ax = plt.subplots(figsize=(5, 3.5))
    x = np.arange(len(al))
    for dx, part, kw in ((-0.2, "low", {"hatch": "//", "fill": False}), (0.2, "high", {})):
        vals = np.array([al[s][part] for s in al])
        ci = np.array([al[s][f"{part}_ci"] for s in al]).T
        ax.bar(
            x + dx,
            vals,
            0.4,
            yerr=[vals - ci[0], ci[1] - vals],
            capsize=3,
            label=f"{'lowest' if part == 'low' else 'highest'}-scoring quarter",
            edgecolor="C0",
            color="C0",
            **kw,
        )
    ax.set_xticks(x, [ALIGNMENT_SIGNALS[s] for s in al])
    ax.set_ylim(0, 1)
    ax.set_ylabel(f"fraction with axis error > {threshold_deg:g} deg")
    ax.set_title("doors: episode return against the final estimate")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return Path(path)


def failure_breakdown(recs: list[dict]) -> str:
    """Why episodes failed, per row (Markdown): a physics fault; the part never moved
    (> 1 deg / 5 mm: the reach or the grasp failed, or the pull did not start it); it moved
    but stopped short of the success line (a stall or a slip); the percentages are of the
    row's episodes."""
    from hiddenkin.eval.harness import part_moved

    lines = [
        "| Method | episodes | success | fault | never moved | moved, short |",
        "|---|---|---|---|---|---|",
    ]
    for row in _rows({(r["row"], None): 0 for r in recs}):
        rs = [r for r in recs if r["row"] == row]
        n = len(rs)
        fault = sum(bool(r.get("fault")) for r in rs)
        ok = sum(bool(r["success"]) for r in rs)
        jt = {"revolute": 0, "prismatic": 1, "fixed": 2}
        never = sum(
            1
            for r in rs
            if not r["success"]
            and not r.get("fault")
            and not part_moved(jt[r["true"]["type"]], (r.get("per_step") or {}).get("q") or [])
        )
        short = n - ok - fault - never
        cells = " | ".join(f"{100.0 * k / max(n, 1):.0f}%" for k in (ok, fault, never, short))
        lines.append(f"| {label(row)} | {n} | {cells} |")
    return "\n".join(lines) + "\n"


def riddle_edit_breakdown(recs: list[dict]) -> str | None:
    """ArticuRiddle per edit (Markdown): for each row, the percentage of the edit's
    episodes that succeeded and whose final estimate has the right joint type (``None``
    without riddle episodes). Edits are in ``riddle_entries`` order (handle edits, then
    joint edits); ``n`` counts objects, the percentages are over objects and seeds."""
    from hiddenkin.assets.riddle import riddle_entries

    edit = {e.name: (e.group, e.edit) for e in riddle_entries()}
    rr = [r for r in recs if r["split"] == "riddle" and r["object"] in edit]
    if not rr:
        return None
    rows = _rows({(r["row"], None): 0 for r in rr})
    order = list(dict.fromkeys(edit.values()))
    lines = [
        "| Edit | n | " + " | ".join(label(r) for r in rows) + " |",
        "|---|---|" + "---|" * len(rows),
    ]
    for group, name in order:
        cell = [r for r in rr if edit[r["object"]] == (group, name)]
        if not cell:
            continue
        n = len({r["object"] for r in cell})
        vals = []
        for row in rows:
            rs = [r for r in cell if r["row"] == row]
            if not rs:
                vals.append("-")
                continue
            ok = 100.0 * sum(bool(r["success"]) for r in rs) / len(rs)
            typed = 100.0 * sum(bool(r["type_correct"]) for r in rs) / len(rs)
            vals.append(f"{ok:.0f} / {typed:.0f}")
        lines.append(f"| {name} ({group}) | {n} | " + " | ".join(vals) + " |")
    return "\n".join(lines) + "\n"


def write_outputs(out: str | Path) -> dict[str, str]:
    """``table.md``, ``table.tex``, ``estimation.md`` and ``opening.png`` from the records."""
    from hiddenkin.eval import table as est_table

    out = Path(out)
    recs = collect_rows(out)
    cells = success_cells(recs)
    (out / "table.md").write_text(to_markdown(cells))
    (out / "table.tex").write_text(to_latex(cells))
    # rows by their table label: the harness's own name "ours" is the flow-following
    # controller, here "ours" is the student
    est = [
        {
            **r,
            "method": label(r["row"]) + (" (student)" if is_learned(r["row"]) else ""),
        }
        for r in recs
        if r["row"] != "expert"
    ]
    (out / "estimation.md").write_text(
        "Belief's final estimate on the manipulation episodes.\n\n"
        + est_table.to_markdown(est_table.aggregate(est))
    )
    png = plot_opening(recs, out / "opening.png")
    (out / "failures.md").write_text("Why episodes failed.\n\n" + failure_breakdown(recs))
    edits = riddle_edit_breakdown(recs)
    if edits is not None:
        (out / "riddle_edits.md").write_text(
            "ArticuRiddle per edit: success / joint type right, % of the edit's episodes.\n\n"
            + edits
        )
    # the reward-alignment check on the learned ``ours`` rows' episodes (those that
    # recorded their summed signals)
    al = reward_alignment([r for r in recs if base_method(r["row"]) == "ours"])
    if al:
        (out / "alignment.md").write_text(alignment_markdown(al))
        plot_alignment(al, out / "alignment.png")
    files = {
        "table_md": str(out / "table.md"),
        "table_tex": str(out / "table.tex"),
        "estimation_md": str(out / "estimation.md"),
        "failures_md": str(out / "failures.md"),
    }
    if edits is not None:
        files["riddle_edits_md"] = str(out / "riddle_edits.md")
    if png is not None:
        files["opening_png"] = str(png)
    if al:
        files["alignment_md"] = str(out / "alignment.md")
        files["alignment_png"] = str(out / "alignment.png")
    (out / "summary.json").write_text(
        json.dumps({f"{r}|{c[0]}_{c[1]}": v for (r, c), v in cells.items()}, indent=1)
    )
    return files
