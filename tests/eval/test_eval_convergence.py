"""Steps from the onset of motion to a lasting ASR_10 estimate."""

from __future__ import annotations

from hiddenkin.eval.convergence import convergence_table, steps_to_asr


def _rec(axis_err, q, types=None, kind="door", method="ours"):
    t = len(q)
    tp = [[1.0, 0.0, 0.0]] * t if types is None else types
    return {
        "kind": kind,
        "method": method,
        "split": "train",
        "true": {"type": "revolute"},
        "per_step": {"type_probs": tp, "axis_err_deg": axis_err, "pivot_err_cm": [1.0] * t, "q": q},
    }


def test_steps_to_asr():
    q = [0.0, 0.0, 0.01, 0.05, 0.1, 0.2]
    assert steps_to_asr(_rec([90, 90, 40, 5, 3, 1], q)) == 1
    # right, then wrong, then right again: counts from the last recovery
    assert steps_to_asr(_rec([5, 90, 40, 5, 30, 1], q)) == 3
    assert steps_to_asr(_rec([1] * 6, q)) == 0
    assert steps_to_asr(_rec([1, 1, 1, 1, 1, 30], q)) is None  # wrong at the end
    assert steps_to_asr(_rec([1] * 6, [0.0] * 6)) is None  # never moved
    wrong_type = [[0.0, 1.0, 0.0]] * 6
    assert steps_to_asr(_rec([1] * 6, q, types=wrong_type)) is None


def test_convergence_table():
    q = [0.0, 0.01, 0.05]
    md = convergence_table([_rec([90, 5, 1], q), _rec([90, 90, 90], q)])
    assert "| door | ours | train | 2 | 50% | 0 (0-0) |" in md
