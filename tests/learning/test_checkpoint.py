"""The checkpoint format (learning/checkpoint.py): round trip, atomic write, clear errors."""

import json
import os

import pytest
import torch

from hiddenkin.envs.layout import ProprioLayout
from hiddenkin.learning.checkpoint import (
    POLICY_FORMAT,
    PPO_RESUME_FORMAT,
    RESUME_FORMAT,
    load_checkpoint,
    obs_shapes,
    policy_checkpoint,
    save_atomic,
    student_cfg,
    student_groups,
)
from hiddenkin.learning.config import config_from_dict, preset


def _policy(cfg, iteration=3):
    example = {
        "points": torch.zeros(2, cfg.env.num_points, 9),
        "proprio": torch.zeros(2, ProprioLayout.for_robot(cfg.env.robot).size + 18),
    }
    state = {"w": torch.arange(6, dtype=torch.float32).reshape(2, 3), "b": torch.ones(3)}
    return policy_checkpoint(cfg, 9, example, iteration, state)


def test_a_policy_checkpoint_round_trips(tmp_path):
    cfg = preset("cpu", env={"robot": "gripper"})
    ck = _policy(cfg)
    path = tmp_path / "run" / "policy.pt"  # the folder is made
    save_atomic(ck, path)
    back = load_checkpoint(path, POLICY_FORMAT)
    assert back["format"] == POLICY_FORMAT and back["iteration"] == 3 and back["channels"] == 9
    assert back["obs_shapes"] == {"points": [cfg.env.num_points, 9], "proprio": [29 + 18]}
    assert config_from_dict(json.loads(back["config"]), stored=True) == cfg
    assert back["student_state_dict"].keys() == ck["student_state_dict"].keys()
    for k, v in ck["student_state_dict"].items():
        assert torch.equal(back["student_state_dict"][k], v)
    assert obs_shapes(back, cfg) == back["obs_shapes"]


def test_a_write_replaces_the_file_whole_or_not_at_all(tmp_path, monkeypatch):
    path = tmp_path / "policy.pt"
    save_atomic({"format": POLICY_FORMAT, "iteration": 1}, path)
    save_atomic({"format": POLICY_FORMAT, "iteration": 2}, path)
    assert load_checkpoint(path)["iteration"] == 2
    assert sorted(os.listdir(tmp_path)) == ["policy.pt"]  # no temporary file is left

    def dies_mid_write(obj, f):
        f.write(b"half a checkpoint")
        raise KeyboardInterrupt

    monkeypatch.setattr(torch, "save", dies_mid_write)
    with pytest.raises(KeyboardInterrupt):
        save_atomic({"format": POLICY_FORMAT, "iteration": 3}, path)
    assert load_checkpoint(path)["iteration"] == 2  # the old file, intact
    assert sorted(os.listdir(tmp_path)) == ["policy.pt"]  # the part written is gone


def test_load_refuses_what_is_not_a_checkpoint_of_the_expected_format(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        load_checkpoint(tmp_path / "missing.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"\x00not a checkpoint")
    with pytest.raises(ValueError, match="unreadable"):
        load_checkpoint(bad)
    plain = tmp_path / "plain.pt"
    torch.save({"weights": torch.ones(2)}, plain)  # a torch file, not ours
    with pytest.raises(ValueError, match="format None"):
        load_checkpoint(plain)
    policy = tmp_path / "policy.pt"
    save_atomic({"format": POLICY_FORMAT}, policy)
    with pytest.raises(ValueError, match=f"format '{POLICY_FORMAT}', expected '{RESUME_FORMAT}'"):
        load_checkpoint(policy, RESUME_FORMAT)
    for fmt in (RESUME_FORMAT, PPO_RESUME_FORMAT):  # a resumable one holds the policy too
        resumable = tmp_path / f"{fmt}.pt"
        save_atomic({"format": fmt}, resumable)
        assert load_checkpoint(resumable, POLICY_FORMAT)["format"] == fmt
    with pytest.raises(ValueError, match="expected 'hiddenkin-ppo-1'"):
        load_checkpoint(tmp_path / f"{RESUME_FORMAT}.pt", PPO_RESUME_FORMAT)


@pytest.mark.parametrize(("robot", "joints"), [("gripper", 8), ("franka", 11)])
def test_shapes_and_network_follow_the_robot(robot, joints):
    cfg = preset("cpu", env={"robot": robot})
    old = {"channels": 6}  # written before obs_shapes were stored: no handle cue then
    assert obs_shapes(old, cfg) == {
        "points": [cfg.env.num_points, 6],
        "proprio": [2 * joints + 13],
    }
    assert student_cfg(cfg)["relative_to"] == 2 * joints + 3  # the ee position
    off = preset("cpu", env={"robot": robot}, network={"hand_relative": False})
    assert student_cfg(off)["relative_to"] is None
    assert student_groups(cfg) == ["points", "proprio"]
    latent = preset("cpu", method="latent", env={"robot": robot})
    assert student_groups(latent) == ["points", "proprio", "joint", "history"]
    assert student_cfg(latent)["class_name"].endswith(":LatentModel")
