"""What one control step on RGB-D costs the real-robot loop, rendering excluded.

The shipped student opens a validation door and a validation drawer on the Franka
through :class:`hiddenkin.deploy.Deployment`, fed a simulated RealSense-like camera
(:data:`hiddenkin.perception.live.RGBD_CAMERA`: 320 x 240, the D455's depth errors; the
tracking camera and the environment's three configured ones for the cloud); the frames and
the proprioception of every step are kept in memory. They are then run through
a fresh deployment with the same seed (the commands are the same: the loop is
deterministic), and each step is timed there, so that no rendering or physics is in the
figures. Reported per object and over both: the segmentation (once, at the first frame)
and, per later step, the median and 90th percentile of each stage (``icp``, ``fps``,
``belief``, ``flow``, ``policy``) and of the whole step (``act``: wall time of
:meth:`Deployment.act`, frame checks included), and the step's process CPU time. The
goal is a step of at most 60 ms on this CPU.

Usage: ``python benchmarks/bench_rgbd_step.py [--json] [--steps N]``
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from hiddenkin.deploy import DeployConfig, Deployment
from hiddenkin.eval.harness import HarnessConfig, _make_env, episode_seed, split_objects
from hiddenkin.perception.live import SimulatedCamera

STAGES = ("icp", "fps", "belief", "flow", "policy")
GOAL_MS = 60.0


def _proprio(env) -> np.ndarray:
    p = env.proprioception()
    return p[: len(p) - 3]


def record_frames(kind: str, steps: int) -> tuple[dict, list, int]:
    """The first frame and ``steps`` later frames of the student opening the first
    validation object of ``kind``; and the number of steps it took."""
    objs = split_objects("val", kind, 1)
    env = _make_env(objs, HarnessConfig(robot="franka", steps=steps))
    seed = episode_seed(objs[0].name, 0)
    env.reset(seed=seed, options={"object_index": 0})
    cam = SimulatedCamera()
    rgb, raw, pixel, intr, pose, views = cam.start(env, np.random.default_rng([seed, 2]))
    first = {"rgb": rgb, "depth": raw, "target": pixel, "intr": intr, "pose": pose}
    first["views"] = views
    first["proprio"] = _proprio(env)
    dep = Deployment(config=DeployConfig(seed=0))
    cmd = dep.reset(rgb, raw, pixel, intr, pose, first["proprio"], views=views)
    frames, q = [], 0.0
    for _ in range(steps):
        _, _, _, _, info = env.step(cmd.target())
        if info["fault"]:
            break
        q = float(info["q"])
        rgb, raw, vf = cam.frame(env)
        frame = (rgb, raw, _proprio(env), vf)
        frames.append(frame)
        cmd = dep.act(*frame)
    cam.close()
    env.close()
    return first, frames, q


def time_steps(first: dict, frames: list) -> dict:
    """Per-stage times of the frames run through a fresh deployment."""
    dep = Deployment(config=DeployConfig(seed=0))
    f = first
    t0 = time.perf_counter()
    dep.reset(
        f["rgb"], f["depth"], f["target"], f["intr"], f["pose"], f["proprio"], views=f["views"]
    )
    reset_ms = 1000 * (time.perf_counter() - t0)
    segment_ms = dep.state.ms["segment"]
    rows: list[dict] = []
    for rgb, depth, prop, views in frames:
        t, c = time.perf_counter(), time.process_time()
        dep.act(rgb, depth, prop, views)
        ms = dict(dep.state.ms)
        ms["act"] = 1000 * (time.perf_counter() - t)
        ms["cpu"] = 1000 * (time.process_time() - c)
        rows.append(ms)
    return {"reset_ms": reset_ms, "segment_ms": segment_ms, "steps": rows}


def _stats(rows: list[dict]) -> dict[str, float]:
    out = {}
    for k in (*STAGES, "act", "cpu"):
        v = np.array([r[k] for r in rows])
        out[f"{k}_median_ms"] = float(np.median(v))
        out[f"{k}_p90_ms"] = float(np.percentile(v, 90))
    return out


def measure(steps: int = 200) -> dict:
    """``{key: value}`` of the figures described in the module docstring."""
    torch.set_num_threads(1)
    out: dict = {"goal_ms": GOAL_MS, "image": "320x240"}
    every = []
    for kind in ("door", "drawer"):
        first, frames, q = record_frames(kind, steps)
        res = time_steps(first, frames)
        every += res["steps"]
        out[kind] = {
            "steps": len(frames),
            "final_q": q,
            "reset_ms": res["reset_ms"],
            "segment_ms": res["segment_ms"],
            **_stats(res["steps"]),
        }
    out["all"] = _stats(every)
    out["goal_met"] = bool(out["all"]["act_median_ms"] <= GOAL_MS)
    return out


if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON line of results")
    parser.add_argument("--steps", type=int, default=200, help="control steps per object")
    args = parser.parse_args()
    result = measure(args.steps)
    if args.json:
        print(json.dumps(result))
    else:
        for name in ("door", "drawer", "all"):
            print(name)
            for k, v in result[name].items():
                print(f"  {k:20s} {v:10.2f}")
        print(f"goal <= {GOAL_MS:.0f} ms per step met: {result['goal_met']}")
