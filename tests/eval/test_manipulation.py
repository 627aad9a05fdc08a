"""The manipulation table end to end on tiny budgets: scripted rows, a learned row, outputs."""

import json
import os

import pytest

os.environ.setdefault("MUJOCO_GL", "egl")
pytest.importorskip("rsl_rl")

from hiddenkin.cli import main  # noqa: E402
from hiddenkin.eval import manipulation as mt  # noqa: E402


@pytest.fixture(scope="module")
def tiny_policy(tmp_path_factory):
    from hiddenkin.learning.config import preset
    from hiddenkin.learning.runner import DaggerRunner

    cfg = preset(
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
            "iterations": 1,
            "num_steps_per_env": 4,
            "buffer_size": 64,
            "batch_size": 8,
            "updates_per_iteration": 1,
            "save_interval": 1,
        },
    )
    out = tmp_path_factory.mktemp("run")
    r = DaggerRunner(cfg, out)
    r.learn()
    r.close()
    return out / "policy.pt"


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
    recs = mt.collect_rows(out)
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
    json.loads((out / "summary.json").read_text())
    # a rerun finds everything written and runs nothing again
    n = len(recs)
    assert main(args) == 0
    assert len(mt.collect_rows(out)) == n


def test_learned_rows_check_their_checkpoint(tmp_path, tiny_policy):
    with pytest.raises(ValueError, match="is a 'ours' policy, not 'partmanip'"):
        mt.run_learned("partmanip", tiny_policy, "train", "drawer", 0, 1, tmp_path, "gripper")
    with pytest.raises(ValueError, match="trained with the gripper"):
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
            ]
        )
        == 2
    )  # no checkpoint given for a learned row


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
    recs = mt.collect_rows(out)
    assert sorted({int(r["seed"]) for r in recs}) == [0, 1]
    # three paths for two seeds is a usage error naming the count
    bad = base + ["--seeds", "2", "--checkpoint", f"ours={tiny_policy},{tiny_policy},{tiny_policy}"]
    assert main(bad) == 2
    assert "names 3 checkpoints" in capsys.readouterr().err
