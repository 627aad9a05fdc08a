"""Harness: resuming from a partial JSONL, torn lines, metrics against an oracle."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.assets import load_split
from hiddenkin.eval.harness import episode_metrics, read_jsonl, run_estimation, split_objects


def _est(jt: int, axis, pivot) -> JointEstimate:
    probs = torch.zeros(1, 3, dtype=torch.float64)
    probs[0, jt] = 1.0
    return JointEstimate(
        torch.tensor([jt]),
        probs,
        torch.tensor([axis], dtype=torch.float64),
        torch.tensor([pivot], dtype=torch.float64),
    )


def test_metrics_oracle_and_broken():
    axis, pivot = np.array([0.0, 0.0, 1.0]), np.array([0.3, 0.1, 0.5])
    good = episode_metrics(_est(0, axis.tolist(), pivot.tolist()), 0, axis, pivot)
    assert good["type_correct"] and good["asr10"] and good["asr20"]
    assert good["axis_err_deg"] < 1e-6 and good["pivot_err_cm"] < 1e-6
    # right type, pivot 15 cm off: fails ASR_10, passes ASR_20
    off = episode_metrics(_est(0, axis.tolist(), (pivot + [0.15, 0, 0]).tolist()), 0, axis, pivot)
    assert off["type_correct"] and not off["asr10"] and off["asr20"]
    bad = episode_metrics(_est(1, axis.tolist(), pivot.tolist()), 0, axis, pivot)
    assert not (bad["type_correct"] or bad["asr10"] or bad["asr20"])
    pri = episode_metrics(
        _est(1, [0.0, 0.0, -1.0], [9.0, 9.0, 9.0]), int(JointType.PRISMATIC), axis, pivot
    )
    assert pri["asr10"] and pri["pivot_err_cm"] is None


def test_split_objects_riddle_by_look():
    objs = split_objects("riddle", "drawer", limit=3)
    assert len(objs) == 3 and all(o.kind == "drawer" for o in objs)
    with pytest.raises(ValueError, match="unknown split"):
        split_objects("test", "door")


def test_resume_runs_only_the_missing_episode(tmp_path):
    objs = load_split("train_drawer", 3)
    kw = dict(out_dir=tmp_path, steps=4, objects=None)
    ran: list[str] = []

    def cb(done, total, rec):
        if rec is not None:
            ran.append(rec["object"])

    # "killed" after two episodes: the first two objects are written ...
    path = run_estimation("wang", "train", "drawer", 0, **{**kw, "objects": objs[:2]}, progress=cb)
    assert len(read_jsonl(path)) == 2 and len(ran) == 2
    # ... and a third line was torn mid-write
    with open(path, "a") as f:
        f.write('{"object": "cab_drawer_torn", "ind')
    ran.clear()
    path = run_estimation("wang", "train", "drawer", 0, **{**kw, "objects": objs}, progress=cb)
    assert ran == [objs[2].name]
    recs = read_jsonl(path)
    assert [r["object"] for r in recs] == [o.name for o in objs]
    for line in path.read_text().splitlines():
        json.loads(line)  # every line complete
    r = recs[-1]
    for key in (
        "type_correct",
        "asr10",
        "asr20",
        "axis_err_deg",
        "opening",
        "success",
        "estimate",
        "true",
        "per_step",
        "seed",
        "method",
        "split",
        "kind",
    ):
        assert key in r
    assert len(r["per_step"]["axis_err_deg"]) == r["steps"] <= 4
    ran.clear()
    run_estimation("wang", "train", "drawer", 0, **{**kw, "objects": objs}, progress=cb)
    assert ran == []
