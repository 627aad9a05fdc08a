"""The manipulation table's outputs from episode records (no episodes run here)."""

from hiddenkin.eval import manipulation_tables as tables


def _door(score: dict, err: float) -> dict:
    return {"kind": "door", "returns": score, "estimate": {}, "axis_err_deg": err}


def test_reward_alignment_ranks_episodes_by_each_signal():
    """40 door episodes: a high summed entropy drop goes with a good axis, the KL the
    other way round, the opening not at all (it is constant)."""
    recs = []
    for i in range(40):
        good = i >= 20
        score = {"info_gain": float(i), "kl": float(-i), "dq": 0.0}
        recs.append(_door(score, 2.0 if good else 40.0))
    recs.append({**_door({"info_gain": 99.0}, 1.0), "kind": "drawer"})  # not a door
    al = tables.reward_alignment(recs)
    assert set(al) == {"info_gain", "kl"}  # a signal that is never nonzero says nothing
    assert al["info_gain"]["episodes"] == 40
    assert al["info_gain"]["low"] == 1.0 and al["info_gain"]["high"] == 0.0
    assert al["kl"]["low"] == 0.0 and al["kl"]["high"] == 1.0
    lo, hi = al["info_gain"]["low_ci"]
    assert lo <= 1.0 <= hi
    # a missing estimate (NaN axis error) counts as a bad one
    recs = [_door({"info_gain": float(i)}, float("nan") if i > 30 else 1.0) for i in range(40)]
    assert tables.reward_alignment(recs)["info_gain"]["high"] > 0.8
    assert tables.reward_alignment(recs[:7]) == {}  # too few episodes
    md = tables.alignment_markdown(tables.reward_alignment(recs))
    assert "sum Delta H" in md and "| 40 |" in md


def test_riddle_edit_breakdown_counts_per_edit():
    from hiddenkin.assets.riddle import riddle_entries

    es = riddle_entries()
    slide = [e for e in es if e.edit == "door_slides"][:2]
    hinge = next(e for e in es if e.edit == "drawer_hinges")

    def rec(row, e, seed, ok, typed):
        return {
            "row": row,
            "split": "riddle",
            "object": e.name,
            "seed": seed,
            "success": ok,
            "type_correct": typed,
        }

    recs = [
        rec("ours", slide[0], 0, True, True),
        rec("ours", slide[1], 0, False, True),
        rec("ours", slide[0], 1, False, False),
        rec("ours", slide[1], 1, False, False),
        rec("ours", hinge, 0, True, True),
        rec("partmanip", hinge, 0, False, True),
        {"row": "ours", "split": "train", "object": "x", "seed": 0, "success": False},
    ]
    md = tables.riddle_edit_breakdown(recs)
    lines = {ln.split(" |")[0].lstrip("| "): ln for ln in md.splitlines()}
    # columns in table order (PartManip, then ours); door_slides: two objects, four
    # episodes, one succeeded, two typed right, no PartManip episode
    assert lines["door_slides (joint)"].endswith("| 2 | - | 25 / 50 |")
    assert lines["drawer_hinges (joint)"].endswith("| 1 | 0 / 100 | 100 / 100 |")
    assert "handle" not in md.split("\n", 2)[2]  # edits without episodes are left out
    assert tables.riddle_edit_breakdown([r for r in recs if r["split"] == "train"]) is None
