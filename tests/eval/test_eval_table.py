"""Table building from synthetic JSONL: numbers, Markdown and LaTeX structure."""

from __future__ import annotations

import json
import math

from hiddenkin.eval.plots import padded, plot_run
from hiddenkin.eval.table import aggregate, collect, to_latex, to_markdown, write_tables


def _rec(method, split, kind, seed, ok, asr10, asr20):
    return {
        "method": method,
        "split": split,
        "kind": kind,
        "seed": seed,
        "object": "o",
        "type_correct": ok,
        "asr10": asr10,
        "asr20": asr20,
        "per_step": {"entropy": [1.0, 0.5], "axis_err_deg": [30.0, 2.0]},
    }


def _write(tmp_path):
    recs = []
    # ours / train / door: seed 0 -> 4/4 correct, seed 1 -> 2/4 correct
    for seed, n_ok in ((0, 4), (1, 2)):
        for i in range(4):
            recs.append(_rec("ours", "train", "door", seed, i < n_ok, i < 1, True))
    for i in range(2):
        recs.append(_rec("wang", "riddle", "drawer", 0, i == 0, False, i == 0))
    p = tmp_path / "mix.jsonl"
    p.write_text("".join(json.dumps(r) + "\n" for r in recs))
    return recs


def test_mean_std_over_seeds(tmp_path):
    _write(tmp_path)
    cells = aggregate(collect(tmp_path))
    c = cells[("door", "ours", "train", "type_correct")]
    assert math.isclose(c.mean, 75.0) and c.seeds == 2 and c.episodes == 8
    assert math.isclose(c.std, math.sqrt(((100 - 75) ** 2 + (50 - 75) ** 2) / 1))
    a10 = cells[("door", "ours", "train", "asr10")]
    assert math.isclose(a10.mean, 25.0) and a10.std == 0.0
    w = cells[("drawer", "wang", "riddle", "asr20")]
    assert math.isclose(w.mean, 50.0) and w.std == 0.0 and w.seeds == 1


def test_markdown_and_latex_well_formed(tmp_path):
    _write(tmp_path)
    cells = aggregate(collect(tmp_path))
    md = to_markdown(cells)
    rows = [ln for ln in md.splitlines() if ln.startswith("|")]
    assert len({ln.count("|") for ln in rows}) == 1  # same column count everywhere
    assert rows[0].count("|") == 12  # Category, Method, 9 numbers
    assert any("**75.0 ± 35.4**" in ln for ln in rows)
    assert any(ln.startswith("| Drawer | Wang et al.") and "50.0 ± 0.0" in ln for ln in rows)
    tex = to_latex(cells)
    assert tex.count(r"\begin{table*}") == tex.count(r"\end{table*}") == 1
    assert tex.count(r"\begin{tabular*}") == tex.count(r"\end{tabular*}") == 1
    body = [ln for ln in tex.splitlines() if r"\pm" in ln]
    assert len(body) == 2 and all(ln.count("&") == 10 for ln in body)
    units = [ln for ln in tex.splitlines() if "ASR$_{10}" in ln]
    assert len(units) == 1 and units[0].count("&") == 10
    assert tex.count("{") == tex.count("}")
    md_path, tex_path = write_tables(tmp_path)
    assert md_path.read_text() == md and tex_path.read_text() == tex


def test_plot_run_and_padding(tmp_path):
    a = padded([[1.0, 2.0], [3.0]])
    assert a.tolist() == [[1.0, 2.0], [3.0, 3.0]]
    recs = _write(tmp_path)
    p = plot_run(recs, tmp_path / "run.png", title="t")
    assert p is not None and p.stat().st_size > 1000
    assert plot_run([], tmp_path / "none.png") is None
