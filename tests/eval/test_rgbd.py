"""``eval manipulation --sensor rgbd``: the rows on RGB-D in the loop, end to end."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.cli import main  # noqa: E402
from hiddenkin.eval.manipulation_tables import collect_rows  # noqa: E402
from hiddenkin.eval.rows import check_row, harness_method, is_learned, sensor  # noqa: E402


def test_rgbd_rows():
    for row in ("ours@rgbd", "flow-following@rgbd", "ours-sim2real@rgbd"):
        check_row(row)
        assert sensor(row) == "rgbd"
    assert harness_method("flow-following@rgbd") == "ours"
    assert is_learned("ours@rgbd") and not is_learned("flow-following@rgbd")
    with pytest.raises(ValueError, match="expert has no @rgbd row"):
        check_row("expert@rgbd")


def test_a_recipe_without_checkpoints_says_how_to_train_it(tmp_path, capsys):
    """A recipe row on RGB-D whose checkpoints are not committed (a study's) stops before
    any episode with the train command and the ``--checkpoint`` to pass."""
    argv = ["eval", "manipulation", "--sensor", "rgbd", "--methods", "ours-rotw4"]
    assert main([*argv, "--limit", "1", "--seeds", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "ours-rotw4@rgbd" in err and "hiddenkin train --recipe ours-rotw4" in err
    assert "--checkpoint ours-rotw4@rgbd=PATH" in err


def test_rgbd_smoke_run(tmp_path, capsys):
    out = tmp_path / "manip"
    rc = main(
        [
            "eval",
            "manipulation",
            "--sensor",
            "rgbd",
            "--methods",
            "ours,flow-following",
            "--checkpoint",
            "ours=shipped",
            "--split",
            "val_door",
            "--limit",
            "1",
            "--seeds",
            "1",
            "--steps",
            "4",
            "--out",
            str(out),
        ]
    )
    assert rc == 0
    text = capsys.readouterr().out
    assert "RGB-D step cost" in text and "ours@rgbd" in text
    recs = {r["row"]: r for r in collect_rows(out)}
    assert set(recs) == {"ours@rgbd", "flow-following@rgbd"}
    ours = recs["ours@rgbd"]
    assert ours["steps"] == 4 and ours["sensor"] == "rgbd" and ours["estimate"] is not None
    ms = ours["per_step"]["ms"]
    assert len(ms) == 4 and "segment" in ms[0]
    assert all({"icp", "fps", "belief", "flow", "policy", "total"} <= set(m) for m in ms[1:])
    ff = recs["flow-following@rgbd"]
    assert ff["tracker"] == "icp" and "icp" in ff["per_step"]["ms"][1]
    stages = (out / "rgbd_stages.md").read_text()
    assert "| ours@rgbd |" in stages and "| flow-following@rgbd |" in stages
    json.dumps(ours)


def test_the_rgbd_rows_start_from_the_mask_by_default():
    """``--segment`` picks how the part is found (the mask by default; the handle-pixel
    region grew onto the fronts beside the part); the rows' stream drops the floor and
    takes the part as the cameras see it."""
    import argparse

    from hiddenkin.commands import eval as ev

    p = argparse.ArgumentParser()
    ev.register(p.add_subparsers())
    args = p.parse_args(["eval", "manipulation", "--sensor", "rgbd"])
    assert args.segment == "mask"
    args = p.parse_args(["eval", "manipulation", "--sensor", "rgbd", "--segment", "handle-pixel"])
    assert args.segment == "handle-pixel"
    with pytest.raises(SystemExit):
        p.parse_args(["eval", "manipulation", "--segment", "sam"])
    cfg = ev.rgbd_stream(123)
    assert cfg.track.points == 123 and cfg.min_height == ev.FLOOR_CLEARANCE
    assert cfg.observed_part and cfg.upright
    with pytest.raises(ValueError, match="segment must be one of mask, handle-pixel"):
        ev.rgbd_tracks(segment="sam")
