"""The manipulation table end to end on tiny budgets: scripted rows, a learned row, outputs."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.cli import main  # noqa: E402
from hiddenkin.eval import manipulation as mt  # noqa: E402
from hiddenkin.eval.manipulation_tables import collect_rows  # noqa: E402


def _tiny_cfg(iterations=1):
    from hiddenkin.learning.config import preset

    return preset(
        "cpu",
        teacher="scripted",
        env={
            "robot": "gripper",
            "num_envs": 2,
            "num_points": 64,
            "camera_size": 16,
            "num_tracks": 32,
            "episode_length": 10,
            "max_objects": 2,
        },
        belief={"num_particles": 20},
        network={"point_widths": (16, 32), "proprio_widths": (16,), "head_widths": (32,)},
        dagger={
            "iterations": iterations,
            "num_steps_per_env": 4,
            "buffer_size": 64,
            "batch_size": 8,
            "updates_per_iteration": 1,
            "save_interval": 1,
        },
    )


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    from hiddenkin.learning.runner import DaggerRunner

    out = tmp_path_factory.mktemp("run")
    r = DaggerRunner(_tiny_cfg(), out)
    r.learn()
    r.close()
    return out / "policy.pt"


def test_an_unfinished_runs_policy_is_evaluated_with_a_warning(tmp_path):
    from hiddenkin.learning.runner import DaggerRunner

    r = DaggerRunner(_tiny_cfg(iterations=3), tmp_path / "run")
    r.learn(iterations=1)  # the run goes on: its policy.pt is iteration 1 of 3
    r.close()
    with pytest.warns(UserWarning, match="iteration 1 of a 3-iteration dagger run"):
        mt.run_learned(
            "ours", tmp_path / "run" / "policy.pt", "train", "drawer", 0, 1, tmp_path, "gripper", 4
        )


def test_manipulation_command_writes_the_table(tmp_path, tiny_policy, capsys):
    out = tmp_path / "manip"
    args = [
        "eval",
        "manipulation",
        "--methods",
        "expert,ours",
        "--split",
        "train_drawer",
        "--seeds",
        "1",
        "--limit",
        "1",
        "--robot",
        "gripper",
        "--steps",
        "12",
        "--checkpoint",
        f"ours={tiny_policy}",
        "--out",
        str(out),
    ]
    assert main(args) == 0
    recs = collect_rows(out)
    assert {r["row"] for r in recs} == {"expert", "ours"}
    for r in recs:
        assert {
            "object",
            "method",
            "seed",
            "success",
            "opening",
            "type_correct",
            "asr10",
            "estimate",
        } <= set(r)
    md = (out / "table.md").read_text()
    assert "Privileged expert" in md and "| Ours |" in md
    assert (out / "table.tex").read_text().startswith(r"\begin{table}")
    assert (
        "Ours" in (out / "estimation.md").read_text()
        or "ours" in (out / "estimation.md").read_text()
    )
    assert (out / "opening.png").stat().st_size > 0
    assert "never moved" in (out / "failures.md").read_text()
    assert not (out / "riddle_edits.md").exists()  # no riddle episodes here
    json.loads((out / "summary.json").read_text())
    # a rerun finds everything written and runs nothing again
    n = len(recs)
    assert main(args) == 0
    assert len(collect_rows(out)) == n


def test_learned_rows_check_their_checkpoint(tmp_path, tiny_policy):
    with pytest.raises(ValueError, match="is a 'ours' policy, not 'partmanip'"):
        mt.run_learned("partmanip", tiny_policy, "train", "drawer", 0, 1, tmp_path, "gripper")
    with pytest.raises(ValueError, match="trained on robot gripper, not franka"):
        mt.run_learned("ours", tiny_policy, "train", "drawer", 0, 1, tmp_path, "franka")
    assert (
        main(
            [
                "eval",
                "manipulation",
                "--methods",
                "partmanip",
                "--out",
                str(tmp_path),
                "--limit",
                "1",
                "--robot",
                "gripper",
            ]
        )
        == 2
    )  # no checkpoint given for a learned row, and none committed for the gripper


def test_recipe_rows_take_their_committed_checkpoints():
    """A learned row named by its recipe runs the manifest's checkpoints, one per seed; a
    diagnostic of it the same ones; a row without committed seeds says how to train it."""
    from hiddenkin.eval.manipulation import _committed
    from hiddenkin.eval.rows import base_method, check_row, diagnostic, label, recipe_of
    from hiddenkin.learning.recipes import committed

    have = committed("ours-ppo-dh")
    if not have:
        pytest.skip("not a source checkout (no results/manifest.json)")
    spec = _committed("ours-ppo-dh", {}, 3, "franka")
    assert spec.split(",") == [have[s] for s in range(3)]
    assert _committed("ours-ppo-dh@zero-flow", {}, 3, "franka") == spec
    assert _committed("ours@zero-flow", {"ours": "x.pt"}, 3, "franka") == "x.pt"
    for row in ("ours-ppo-dh", "ours-pull@zero-flow", "ours@true-joint"):
        check_row(row)
        assert base_method(row) == "ours" and recipe_of(row) in ("ours-ppo-dh", "ours-pull", "ours")
    assert diagnostic("ours-pull@zero-flow") == "zero-flow" and diagnostic("ours@ppo-dq") is None
    assert label("ours-ppo-dh") == "Ours [ours-ppo-dh]" and label("ours@ppo-dq") == "Ours [ppo-dq]"
    with pytest.raises(ValueError, match="hiddenkin train --recipe ours-sliders24"):
        _committed("ours-sliders24", {}, 3, "franka")
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        check_row("nope")
    # a recipe on another robot: its checkpoints on that robot, none on the Franka
    arm = committed("ours-ur6")
    if arm:
        assert _committed("ours-ur6", {}, 1, "ur6") == arm[0]
        with pytest.raises(ValueError, match="committed franka checkpoints for seeds none"):
            _committed("ours-ur6", {}, 1, "franka")
        with pytest.raises(ValueError, match="committed ur6 checkpoints for seeds none"):
            _committed("ours-ppo-dh", {}, 1, "ur6")


def test_episode_seed_depends_on_the_object_and_seed_only():
    assert mt.episode_seed("cab_door_f001_s1", 0) == mt.episode_seed("cab_door_f001_s1", 0)
    assert mt.episode_seed("cab_door_f001_s1", 0) != mt.episode_seed("cab_door_f001_s1", 1)
    assert mt.manip_parts("riddle") == [("riddle", "door"), ("riddle", "drawer")]
    with pytest.raises(ValueError, match="unknown split"):
        mt.manip_parts("test_door")


def test_one_checkpoint_per_seed(tmp_path, tiny_policy, capsys):
    out = tmp_path / "manip"
    base = ["eval", "manipulation", "--methods", "ours", "--split", "train_drawer"]
    base += ["--limit", "1", "--robot", "gripper", "--steps", "4", "--out", str(out)]
    # two seeds, two trainings (here the same file twice): seed s runs the s-th
    assert main(base + ["--seeds", "2", "--checkpoint", f"ours={tiny_policy},{tiny_policy}"]) == 0
    recs = collect_rows(out)
    assert sorted({int(r["seed"]) for r in recs}) == [0, 1]
    # three paths for two seeds is a usage error naming the count
    bad = base + ["--seeds", "2", "--checkpoint", f"ours={tiny_policy},{tiny_policy},{tiny_policy}"]
    assert main(bad) == 2
    assert "names 3 checkpoints" in capsys.readouterr().err


def test_a_variant_row_is_another_training_of_a_learned_row(tmp_path, tiny_policy, capsys):
    out = tmp_path / "manip"
    base = ["eval", "manipulation", "--split", "train_drawer", "--seeds", "1", "--limit", "1"]
    base += ["--robot", "gripper", "--steps", "6", "--out", str(out)]
    args = base + ["--methods", "ours,ours@ppo-dq"]
    args += ["--checkpoint", f"ours={tiny_policy}", "--checkpoint", f"ours@ppo-dq={tiny_policy}"]
    assert main(args) == 0
    recs = collect_rows(out)
    assert {r["row"] for r in recs} == {"ours", "ours@ppo-dq"}
    for r in recs:  # each episode's summed signals, the KL included
        assert set(r["returns"]) == {"info_gain", "kl", "dq"}
        assert all(isinstance(v, float) for v in r["returns"].values())
    md = (out / "table.md").read_text()
    assert "| Ours |" in md and "| Ours [ppo-dq] |" in md
    assert md.index("| Ours |") < md.index("| Ours [ppo-dq] |")
    # a variant needs its own checkpoint
    assert main(base + ["--methods", "ours@x"]) == 2
    assert "--checkpoint ours@x=PATH" in capsys.readouterr().err


def test_a_learned_row_can_be_evaluated_with_the_true_joint_as_its_belief(
    tmp_path, tiny_policy, capsys
):
    out = tmp_path / "manip"
    base = ["eval", "manipulation", "--split", "train_drawer", "--seeds", "1", "--limit", "1"]
    base += ["--robot", "gripper", "--steps", "6", "--out", str(out)]
    base += ["--methods", "ours,ours@true-joint", "--checkpoint", f"ours={tiny_policy}"]
    base += ["--checkpoint", f"ours@true-joint={tiny_policy}"]
    assert main(base + ["--prior", "ours@true-joint=oracle"]) == 0
    recs = {r["row"]: r for r in collect_rows(out)}
    assert recs["ours"]["prior"] == "learned" and recs["ours@true-joint"]["prior"] == "oracle"
    t = recs["ours@true-joint"]
    assert t["type_correct"] and t["axis_err_deg"] < 1e-3  # its belief is the true joint
    assert main(base + ["--prior", "wang=oracle"]) == 2
    assert "not a learned row of --methods" in capsys.readouterr().err
    assert main(base + ["--prior", "ours=nap"]) == 2
    assert "choose from uniform, geometric, learned, oracle" in capsys.readouterr().err


def test_the_hold_rows_records_count_the_held_steps(tmp_path, tiny_policy):
    """``ROW@hold``: the same checkpoint under the hold rule; its records count the held
    steps and the overridden ones, the plain row's records have no such field."""
    from hiddenkin.eval.rows import diagnostic

    assert diagnostic("ours@hold") == "hold"
    out = tmp_path / "manip"
    args = ["eval", "manipulation", "--split", "train_drawer", "--seeds", "1", "--limit", "1"]
    args += ["--robot", "gripper", "--steps", "6", "--out", str(out)]
    args += ["--methods", "ours,ours@hold", "--checkpoint", f"ours={tiny_policy}"]
    args += ["--checkpoint", f"ours@hold={tiny_policy}"]
    assert main(args) == 0
    recs = {r["row"]: r for r in collect_rows(out)}
    assert "hold" not in recs["ours"]
    h = recs["ours@hold"]["hold"]
    assert set(h) == {"held", "overridden"} and 0 <= h["overridden"] <= h["held"] <= 6


def test_every_record_names_its_row_and_old_files_read_back(tmp_path):
    """The flow-following row runs the harness's ``ours`` but its records say
    ``flow-following`` (a pooled JSONL no longer mixes it with the student); a file written
    before, with ``"method": "ours"``, is still read, resumed and tabled by its folder."""
    out = tmp_path / "manip"
    args = ["eval", "manipulation", "--methods", "expert,flow-following", "--split"]
    args += ["train_drawer", "--seeds", "1", "--limit", "1", "--robot", "gripper"]
    args += ["--steps", "4", "--out", str(out)]
    assert main(args) == 0
    recs = collect_rows(out)
    assert {(r["row"], r["method"]) for r in recs} == {
        ("expert", "expert"),
        ("flow-following", "flow-following"),
    }
    # the JSONL keeps the harness method's name, so an old output folder resumes
    path = out / "episodes" / "flow-following" / "ours_train_drawer_s0.jsonl"
    old = [{**json.loads(x), "method": "ours"} for x in path.read_text().splitlines()]
    path.write_text("".join(json.dumps(r) + "\n" for r in old))
    table = (out / "table.md").read_text()
    assert main(args) == 0
    assert path.read_text().count("\n") == len(old)  # nothing run again
    assert {r["row"] for r in collect_rows(out)} == {"expert", "flow-following"}
    assert (out / "table.md").read_text() == table
