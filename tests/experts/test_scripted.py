import os

import numpy as np
import pytest

os.environ.setdefault("MUJOCO_GL", "egl")

from hiddenkin.experts.rollout import rollout  # noqa: E402
from hiddenkin.experts.scripted import ExpertConfig, ScriptedExpert, success  # noqa: E402
from hiddenkin.sim.demo_objects import simple_cabinet  # noqa: E402
from hiddenkin.sim.scene import build_scene  # noqa: E402


@pytest.mark.parametrize("robot", ["gripper", "franka"])
@pytest.mark.parametrize("kind", ["door", "drawer"])
def test_expert_grasps_and_opens(robot, kind):
    sc = build_scene(simple_cabinet(kind), robot)
    ex = ScriptedExpert(sc)
    res = rollout(sc, ex, max_steps=300)
    assert res["success"], res
    assert not res["fault"]
    # the hand still holds the handle at the end (the part was pulled, not pushed)
    hp, _ = sc.handle_world()
    p, _ = sc.robot.ee_pose(sc.data)
    assert np.linalg.norm(p - hp) < 0.05
    assert ex.phase == "done"


def test_expert_opens_a_procedural_object():
    from hiddenkin.assets import generate_object

    sc = build_scene(generate_object(0, "door", 0), "gripper")
    res = rollout(sc, ScriptedExpert(sc), max_steps=300)
    assert res["success"], res


def test_success_thresholds():
    sc = build_scene(simple_cabinet("door"), "gripper")
    sc.reset(q_object=np.deg2rad(29.0))
    assert not success(sc)
    sc.reset(q_object=np.deg2rad(31.0))
    assert success(sc)
    sd = build_scene(simple_cabinet("drawer"), "gripper")
    sd.reset(q_object=0.19)
    assert not success(sd)
    sd.reset(q_object=0.21)
    assert success(sd)


def test_expert_config_validation():
    with pytest.raises(ValueError, match="dtheta"):
        ExpertConfig(dtheta=0.0)
    with pytest.raises(ValueError, match="tilt"):
        ExpertConfig(tilt_full_below=0.7, tilt_none_above=0.6)


def test_grasp_orientation_follows_handle():
    """Closing axis across the bar, approach into the front."""
    from hiddenkin.sim.transforms import quat_to_mat, rotate

    for kind in ("door", "drawer"):
        sc = build_scene(simple_cabinet(kind), "gripper")
        ex = ScriptedExpert(sc)
        _, q = ex.grasp_pose()
        r = quat_to_mat(q)
        _, hq = sc.handle_world()
        bar = rotate(hq, np.array([0.0, 0.0, 1.0]))
        assert abs(r[:, 1] @ bar) < 1e-6  # closing axis across the bar
        assert r[:, 2] @ sc.front_normal_world() < -0.999  # approach into the front


def test_cli_smoke(tmp_path):
    from hiddenkin.experts.evaluate import main

    out = tmp_path / "r.json"
    assert (
        main(
            [
                "--split",
                "train_drawer",
                "--robot",
                "gripper",
                "--limit",
                "1",
                "--max-steps",
                "200",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    import json

    res = json.loads(out.read_text())
    assert res["n"] == 1 and 0.0 <= res["success_rate"] <= 1.0
    assert out.with_suffix(".png").exists()
    assert main(["--limit", "0", "--out", str(out)]) == 2


@pytest.mark.slow
@pytest.mark.parametrize("robot", ["gripper", "franka"])
@pytest.mark.parametrize(
    "split,threshold",
    [("train_door", 0.95), ("train_drawer", 0.95), ("val_door", 0.9), ("val_drawer", 0.9)],
)
def test_expert_success_rate(robot, split, threshold):
    from hiddenkin.experts.evaluate import evaluate

    res = evaluate(split, robot, limit=40, max_steps=300, verbose=False)
    assert res["success_rate"] >= threshold, (res["successes"], res["n"])


def test_cli_command_registration(tmp_path):
    import argparse

    from hiddenkin.commands import experts as commands

    parser = argparse.ArgumentParser()
    commands.register(parser.add_subparsers(dest="command"))
    out = tmp_path / "c.json"
    args = parser.parse_args(
        [
            "expert-eval",
            "--split",
            "train_door",
            "--limit",
            "1",
            "--max-steps",
            "150",
            "--out",
            str(out),
            "--quiet",
        ]
    )
    assert args.func(args) == 0 and out.exists()
