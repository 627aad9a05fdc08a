"""The articulation-estimation table (paper layout) from whatever JSONL exists.

Rows: Door / Drawer x methods; columns: Train / Val / ArticuRiddle x Acc., ASR_10,
ASR_20, in percent, mean +- std over seeds (the sample standard deviation; 0 with one
seed). Each seed's number is the rate over that seed's episodes of the cell.

Beside the table, a footnote gives per cell how often the part moved at all (the record's
``moved``; derived from its per-step joint coordinate for records written without it): an
episode where the part never moved is scored on what the prior alone said.
"""

from __future__ import annotations

import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path

from hiddenkin.eval.harness import KINDS, SPLITS, part_moved, read_jsonl, row_name

__all__ = [
    "Cell",
    "collect",
    "seed_cells",
    "aggregate",
    "moved_rates",
    "to_markdown",
    "to_latex",
    "write_tables",
    "METHOD_LABELS",
    "FOOTNOTE",
]

METRICS = (("type_correct", "Acc."), ("asr10", "ASR_10"), ("asr20", "ASR_20"))
SPLIT_LABELS = {"train": "Train", "val": "Val", "riddle": "ArticuRiddle"}
METHOD_LABELS = {
    "akm": "AKM*",
    "hsaur": "H-SAUR",
    "wang": "Wang et al.",
    "prior-only": "NAP w/o post.",
    "ours": "Ours",
}
METHOD_ORDER = ("akm", "hsaur", "wang", "prior-only", "ours")
FOOTNOTE = (
    "*AKM: DIFT features and RAM retrieval cannot be installed here; hand-crafted geometric "
    "contact features (distance to the part's edges, handle proximity, facing the front) "
    "stand in for DIFT, and a prior over handle-relative contact points replaces retrieval."
)


@dataclass(frozen=True)
class Cell:
    """One table cell: mean and std over seeds (percent), seeds and episodes counted."""

    mean: float
    std: float
    seeds: int
    episodes: int


def collect(out_dir: str | Path) -> list[dict]:
    """Every episode record of every ``*.jsonl`` under ``out_dir``."""
    recs = []
    for p in sorted(Path(out_dir).glob("*.jsonl")):
        recs.extend(read_jsonl(p))
    return recs


def seed_cells(per_seed: dict) -> dict:
    """``{key: Cell}`` from ``{key: {seed: [per-episode percent]}}``: each seed's rate, then
    their mean and sample standard deviation (0 with one seed)."""
    out = {}
    for k, seeds in per_seed.items():
        rates = [sum(v) / len(v) for v in seeds.values()]
        mean = sum(rates) / len(rates)
        std = (
            math.sqrt(sum((x - mean) ** 2 for x in rates) / (len(rates) - 1))
            if len(rates) > 1
            else 0.0
        )
        out[k] = Cell(mean, std, len(rates), sum(len(v) for v in seeds.values()))
    return out


def aggregate(records: list[dict]) -> dict[tuple[str, str, str, str], Cell]:
    """``{(kind, method, split, metric): Cell}`` from episode records."""
    per_seed: dict[tuple, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        for key, _ in METRICS:
            per_seed[(r["kind"], row_name(r), r["split"], key)][int(r["seed"])].append(
                100.0 * float(bool(r[key]))
            )
    return seed_cells(per_seed)


def _moved(record: dict) -> bool | None:
    """Whether the part of an episode moved; None where the record cannot tell."""
    if "moved" in record:
        return bool(record["moved"])
    q = (record.get("per_step") or {}).get("q")
    true = (record.get("true") or {}).get("type")
    if not q or true not in ("revolute", "prismatic"):
        return None
    return part_moved(0 if true == "revolute" else 1, q)


def moved_rates(records: list[dict]) -> dict[tuple[str, str, str], Cell]:
    """``{(kind, method, split): Cell}``: percent of episodes whose part moved at all."""
    per_seed: dict[tuple, dict[int, list[float]]] = defaultdict(lambda: defaultdict(list))
    for r in records:
        m = _moved(r)
        if m is not None:
            per_seed[(r["kind"], row_name(r), r["split"])][int(r["seed"])].append(100.0 * m)
    return seed_cells(per_seed)


def _moved_lines(moved: dict, cells: dict) -> list[str]:
    """One footnote line per (kind, method) row: the moved rate per split."""
    lines = []
    for kind in KINDS:
        for m in _methods(cells):
            parts = [
                f"{SPLIT_LABELS[s]} {moved[(kind, m, s)].mean:.1f}"
                for s in SPLITS
                if (kind, m, s) in moved
            ]
            if parts:
                lines.append(f"{kind.capitalize()}, {_label(m)}: " + ", ".join(parts))
    return lines


MOVED_NOTE = (
    "Part moved at all (percent of the cell's episodes, mean over seeds; where it "
    "did not, a frozen belief keeps the prior's type, and an updated one has seen only "
    "a part standing still):"
)


def _label(row: str) -> str:
    """A row's label: the method's, with a tracker's note kept (``Ours (icp tracks)``)."""
    method, sep, rest = row.partition(" (")
    return METHOD_LABELS.get(method, method) + sep + rest


def _methods(cells: dict) -> list[str]:
    """The rows present: the methods in table order, each followed by its runs on other
    trackers, then any other row."""
    present = {k[1] for k in cells}
    order = []
    for m in METHOD_ORDER:
        order += sorted(r for r in present if r == m or r.startswith(f"{m} ("))
    return order + sorted(present - set(order))


def _best(cells: dict, kind: str, split: str, metric: str, methods: list[str]) -> float | None:
    vals = [
        cells[(kind, m, split, metric)].mean for m in methods if (kind, m, split, metric) in cells
    ]
    return max(vals) if vals else None


def to_markdown(cells: dict, moved: dict | None = None) -> str:
    """The table as GitHub Markdown (best mean per column in bold); ``moved``
    (:func:`moved_rates`) adds the moved footnote."""
    methods = _methods(cells)
    head = ["Category", "Method"] + [
        f"{SPLIT_LABELS[s]} {lab}" for s in SPLITS for _, lab in METRICS
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for kind in KINDS:
        for m in methods:
            if not any(k[0] == kind and k[1] == m for k in cells):
                continue
            row = [kind.capitalize(), _label(m)]
            for s in SPLITS:
                for key, _ in METRICS:
                    c = cells.get((kind, m, s, key))
                    if c is None:
                        row.append("-")
                        continue
                    txt = f"{c.mean:.1f} ± {c.std:.1f}"
                    if c.mean == _best(cells, kind, s, key, methods):
                        txt = f"**{txt}**"
                    row.append(txt)
            lines.append("| " + " | ".join(row) + " |")
    eps = sorted({c.episodes for c in cells.values()})
    seeds = sorted({c.seeds for c in cells.values()})
    lines += [
        "",
        f"Percent, mean ± std over seeds (seeds per cell: {seeds}; episodes per cell: {eps}).",
        "",
        FOOTNOTE,
    ]
    notes = _moved_lines(moved or {}, cells)
    if notes:
        lines += ["", MOVED_NOTE, ""] + [f"- {ln}" for ln in notes]
    return "\n".join(lines) + "\n"


def to_latex(cells: dict, moved: dict | None = None) -> str:
    """The table in the paper's LaTeX layout (booktabs, multirow; best in bold); ``moved``
    adds the moved rates to the footnote."""
    methods = _methods(cells)
    cols = "llccccccccc"
    out = [
        r"\begin{table*}[t]",
        r"\centering",
        r"\caption{\textbf{Articulation estimation} on the procedural splits and ArticuRiddle.}",
        r"\label{tab:articulation_estimation}",
        r"\footnotesize",
        r"\begin{tabular*}{\textwidth}{@{\extracolsep{\fill}}" + cols + "@{}}",
        r"\toprule",
        r"\multirow{2}{*}{\textbf{Category}} & \multirow{2}{*}{\textbf{Method}}"
        + "".join(rf" & \multicolumn{{3}}{{c}}{{\textbf{{{SPLIT_LABELS[s]}}}}}" for s in SPLITS)
        + r" \\",
        r"\cmidrule(lr){3-5} \cmidrule(lr){6-8} \cmidrule(lr){9-11}",
        "& & "
        + " & ".join([r"Acc.$\uparrow$", r"ASR$_{10}\uparrow$", r"ASR$_{20}\uparrow$"] * 3)
        + r" \\",
    ]
    for kind in KINDS:
        rows = [m for m in methods if any(k[0] == kind and k[1] == m for k in cells)]
        if not rows:
            continue
        out.append(r"\midrule")
        for j, m in enumerate(rows):
            first = rf"\multirow{{{len(rows)}}}{{*}}{{{kind.capitalize()}}}" if j == 0 else ""
            label = _label(m).replace("*", r"$^*$")
            vals = []
            for s in SPLITS:
                for key, _ in METRICS:
                    c = cells.get((kind, m, s, key))
                    if c is None:
                        vals.append("--")
                        continue
                    if c.mean == _best(cells, kind, s, key, methods):
                        vals.append(
                            rf"\textbf{{{c.mean:.1f}}}$\boldsymbol{{\pm}}$"
                            rf"\textbf{{{c.std:.1f}}}"
                        )
                    else:
                        vals.append(rf"{c.mean:.1f}$\pm${c.std:.1f}")
            out.append(f"{first} & {label} & " + " & ".join(vals) + r" \\")
    notes = _moved_lines(moved or {}, cells)
    note = ""
    if notes:
        note = " " + MOVED_NOTE.replace("%", r"\%") + " " + "; ".join(notes) + "."
    out += [
        r"\bottomrule",
        r"\end{tabular*}",
        r"\par\smallskip{\footnotesize " + FOOTNOTE.replace("*AKM", r"$^*$AKM") + note + "}",
        r"\end{table*}",
    ]
    return "\n".join(out) + "\n"


def write_tables(out_dir: str | Path) -> tuple[Path, Path]:
    """Build ``table.md`` and ``table.tex`` in ``out_dir`` from its JSONL files."""
    out = Path(out_dir)
    records = collect(out)
    cells, moved = aggregate(records), moved_rates(records)
    md, tex = out / "table.md", out / "table.tex"
    md.write_text(to_markdown(cells, moved))
    tex.write_text(to_latex(cells, moved))
    return md, tex
