"""How fast each method's estimate becomes right: steps from the onset of motion.

When every method ends an episode with a right estimate (long interactions, a clean
tracker), the estimation table saturates; the per-step records still tell the methods
apart by how much motion they need. For one episode, ``steps_to_asr`` counts the control
steps from the first step at which the part has moved (``q > onset``) to the first step
from which the estimate is ``ASR_x``-right until the end (``None``: never, or no motion).
"""

from __future__ import annotations

import math
from collections import defaultdict
from pathlib import Path

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.eval.harness import row_name

__all__ = ["step_correct", "steps_to_asr", "convergence_table", "write_convergence"]

_TYPES = {t.name.lower(): int(t) for t in JointType}


def step_correct(rec: dict, x: float = 10.0) -> np.ndarray:
    """``(T,)`` bool: the estimate of each step is ``ASR_x``-right."""
    ps = rec["per_step"]
    jt = _TYPES[rec["true"]["type"]]
    types = np.argmax(np.asarray(ps["type_probs"], float), axis=1)
    ok = (types == jt) & (np.asarray(ps["axis_err_deg"], float) < x)
    if jt == int(JointType.REVOLUTE) and ps.get("pivot_err_cm") is not None:
        piv = np.array([math.inf if v is None else v for v in ps["pivot_err_cm"]], float)
        ok &= piv < x
    return ok


def steps_to_asr(rec: dict, x: float = 10.0, onset: float = 0.005) -> int | None:
    """Steps from the onset of motion to a lasting ``ASR_x``-right estimate, or ``None``."""
    q = np.array([np.nan if v is None else v for v in rec["per_step"]["q"]], float)
    moving = np.flatnonzero(q > onset)
    ok = step_correct(rec, x)
    if not len(moving) or not len(ok) or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    first_lasting = int(bad[-1]) + 1 if len(bad) else 0
    return max(first_lasting - int(moving[0]), 0)


def convergence_table(records: list[dict], x: float = 10.0) -> str:
    """Markdown: per kind, method and split, median (IQR) steps to ASR_x and its rate."""
    cells: dict[tuple[str, str, str], list[int | None]] = defaultdict(list)
    for r in records:
        cells[(r["kind"], row_name(r), r["split"])].append(steps_to_asr(r, x))
    lines = [
        f"| Category | Method | Split | episodes | reached ASR_{x:g} | median steps "
        f"(IQR) from motion onset |",
        "|---|---|---|---|---|---|",
    ]
    for (kind, method, split), v in sorted(cells.items()):
        got = np.array([s for s in v if s is not None], float)
        med = (
            (f"{np.median(got):.0f} ({np.percentile(got, 25):.0f}-{np.percentile(got, 75):.0f})")
            if len(got)
            else "-"
        )
        lines.append(
            f"| {kind} | {method} | {split} | {len(v)} | {100 * len(got) / len(v):.0f}% | {med} |"
        )
    return "\n".join(lines) + "\n"


def write_convergence(out_dir: str | Path, x: float = 10.0) -> Path:
    """``convergence.md`` in ``out_dir`` from its JSONL files."""
    from hiddenkin.eval.table import collect

    p = Path(out_dir) / "convergence.md"
    p.write_text(convergence_table(collect(out_dir), x))
    return p
