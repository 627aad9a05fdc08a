"""What the depth sensor model costs per step, on the ``cpu`` training preset's clouds.

The environment of the ``cpu`` preset (Franka, three cameras of 32 x 32 rays,
``P = 4 x 256`` cast points) is stepped along a trajectory of the hand circling 2 cm
around its start, once with the sensor off and once with each preset on, the same seed and
actions. Reported per configuration: the whole step (ms), the point-cloud observation
alone (``_pointcloud_into``: casting, the sensor model, downsampling) and the cast hits
kept. ``sensor_apply_ms`` times :meth:`DepthSensorModel.apply` on one 32 x 32 grid.
Times are process CPU time, best of five chunks.

Usage: ``python benchmarks/bench_sensor.py [--json] [--steps N] [--camera-size S]``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np

from hiddenkin.envs.config import RandomizationConfig
from hiddenkin.envs.layout import ProprioLayout
from hiddenkin.envs.task import OpenPartEnv
from hiddenkin.learning.config import preset
from hiddenkin.sim.cameras import render_point_cloud
from hiddenkin.sim.depth_sensor import DepthSensorModel

_REPEATS = 5


def _best_ms(fn, calls: int) -> float:
    best = float("inf")
    for _ in range(_REPEATS):
        t = time.process_time()
        for _ in range(calls):
            fn()
        best = min(best, (time.process_time() - t) / calls)
    return best * 1e3


def _env(sensor: DepthSensorModel | None, camera_size: int) -> OpenPartEnv:
    e = preset("cpu").env
    return OpenPartEnv(
        robot=e.robot,
        splits=("train_door",),
        max_objects=1,
        num_points=e.num_points * e.oversample,
        camera_size=camera_size,
        randomization=RandomizationConfig(sensor=sensor),
    )


def measure(steps: int = 20, camera_size: int | None = None) -> dict[str, float]:
    """``{key: value}`` of the figures described in the module docstring."""
    size = camera_size or preset("cpu").env.camera_size
    out: dict[str, float] = {"camera_size": size, "cast_points": 4 * 256}
    for name, sensor in (("off", None), ("d455", DepthSensorModel.d455())):
        env = _env(sensor, size)
        obs, _ = env.reset(seed=0)
        ee = obs["proprio"][ProprioLayout.for_robot(env.config.robot).ee_pose]
        act = np.concatenate([ee, [0.04, 0.04]]).astype(np.float32)
        k = [0]

        def step(env=env, act=act, k=k):  # the hand circles 2 cm around its start
            a = act.copy()
            a[0] += 0.02 * np.cos(0.3 * k[0])
            a[1] += 0.02 * np.sin(0.3 * k[0])
            env.step(a)
            k[0] += 1

        cloud = np.empty((env.config.num_points, 6), np.float32)
        mask = np.empty(env.config.num_points, np.int8)
        out[f"{name}_step_ms"] = _best_ms(step, steps)
        out[f"{name}_pointcloud_ms"] = _best_ms(
            lambda env=env, c=cloud, m=mask: env._pointcloud_into(c, m, env.np_random), steps
        )
        s = env.scene
        rng = np.random.default_rng(0)
        out[f"{name}_hits"] = float(
            len(render_point_cloud(s.model, s.data, env.cameras, rng, sensor=sensor))
        )
        env.close()
    grid = np.random.default_rng(0).uniform(0.8, 2.0, (size, size)).astype(np.float32)
    rays = np.ones((size, size, 3), np.float32)
    d455, rng = DepthSensorModel.d455(), np.random.default_rng(0)
    out["sensor_apply_ms"] = _best_ms(lambda: d455.apply(grid, rng, rays), 200)
    out["d455_extra_step_ms"] = out["d455_step_ms"] - out["off_step_ms"]
    out["d455_extra_pointcloud_ms"] = out["d455_pointcloud_ms"] - out["off_pointcloud_ms"]
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON line of results")
    parser.add_argument("--steps", type=int, default=20, help="steps per timed chunk")
    parser.add_argument("--camera-size", type=int, default=None, help="rays per side")
    args = parser.parse_args()
    result = measure(args.steps, args.camera_size)
    if args.json:
        print(json.dumps(result))
    else:
        for k, v in result.items():
            print(f"{k:28s} {v:10.3f}")
