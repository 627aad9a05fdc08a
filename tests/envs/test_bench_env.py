"""Smoke run of `hiddenkin bench env --quick --json`: every documented key is there."""

import json

import pytest

from hiddenkin.cli import main


def test_bench_env_quick_json(capsys):
    assert main(["bench", "env", "--quick", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for k in ("pointcloud_step_ms", "state_step_ms", "raw_physics_ms", "state_over_physics"):
        assert res[k] > 0, k
    for robot in ("gripper", "franka"):
        for n in res["num_envs"]:
            for mode in ("state", "pointcloud"):
                assert res[f"{robot}_n{n}_{mode}_step_ms"] > 0
        assert res[f"{robot}_raw_physics_ms"] > 0 and res[f"{robot}_render_ms"] > 0
        assert res[f"{robot}_n1_pointcloud_full_cast_step_ms"] > 0
        assert res[f"{robot}_render_incremental_ms"] > 0 and res[f"{robot}_render_full_ms"] > 0
        assert res[f"{robot}_recast_rays_per_step"] >= 0
        # the raw physics is the replay of the very steps timed, beside each env figure
        for n in res["num_envs"]:
            assert res[f"{robot}_n{n}_state_raw_physics_ms"] > 0
        expert = f"{robot}_n1_state_expert"
        assert res[f"{expert}_step_ms"] > 0 and res[f"{expert}_raw_physics_ms"] > 0
        assert res[f"{robot}_tracker_full_cast_ms"] > 0
    assert res["franka_ik_reference_ms"] > 0
    assert abs(res["state_over_physics"] - res["state_step_ms"] / res["raw_physics_ms"]) < 1e-9


@pytest.mark.bench
def test_bench_env_expert_step_costs_more_than_its_physics(capsys):
    assert main(["bench", "env", "--quick", "--json"]) == 0
    res = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    for robot in ("gripper", "franka"):
        expert = f"{robot}_n1_state_expert"
        assert res[f"{expert}_step_ms"] > res[f"{expert}_raw_physics_ms"] > 0


def test_bench_env_table(capsys):
    from hiddenkin.benchmarks.env import format_table

    fake = {"num_envs": [1, 16], "num_points": 4000, "cameras": 3}
    for robot in ("gripper", "franka"):
        fake[f"{robot}_raw_physics_ms"] = 0.5
        fake[f"{robot}_n1_state_exact_tracks_step_ms"] = 1.0
        fake[f"{robot}_cloud_hits"] = 3000
        fake[f"{robot}_state_over_physics"] = 4.0
        fake[f"{robot}_n1_pointcloud_full_cast_step_ms"] = 6.0
        fake.update(
            {
                f"{robot}_render_incremental_ms": 1.0,
                f"{robot}_render_full_ms": 4.0,
                f"{robot}_render_speedup": 4.0,
                f"{robot}_recast_rays_per_step": 60.0,
            }
        )
        for n in (1, 16):
            for mode in ("state", "pointcloud"):
                fake[f"{robot}_n{n}_{mode}_step_ms"] = 2.0
                fake[f"{robot}_n{n}_{mode}_raw_physics_ms"] = 0.5
        fake[f"{robot}_n16_state_over_physics"] = 4.0
        fake[f"{robot}_n1_state_expert_step_ms"] = 1.5
        fake[f"{robot}_n1_state_expert_raw_physics_ms"] = 0.5
        fake[f"{robot}_expert_final_q"] = 0.6
        for p in (
            "ik_ms",
            "physics_ms",
            "tracker_ms",
            "tracker_full_cast_ms",
            "proprio_privileged_reward_ms",
            "env_overhead_ms",
            "render_ms",
            "downsample_ms",
        ):
            fake[f"{robot}_{p}"] = 0.1
    fake.update(pointcloud_step_ms=2.0, state_over_physics=4.0, franka_ik_reference_ms=0.2)
    table = format_table(fake)
    assert "N=16" in table and "franka" in table and "4.0x" in table
    assert "full cast   6.00" in table and "60 rays re-cast" in table
    assert "expert opening" in table and "3.0x" in table
