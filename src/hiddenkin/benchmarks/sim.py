"""Speed of the simulation layer, measured side by side in one run.

Usage::

    python -m hiddenkin.benchmarks.sim [--repeats 200] [--json]

For each robot, on a procedural door held by the scripted expert mid-opening (contacts
active), it times (median over repeats, ``time.perf_counter``):

* ``raw_physics_ms``: the physics of one control step alone (``control_substeps`` x
  ``mj_step``), the reference;
* ``state_step_ms``: one state-only control step (action -> IK -> ctrl, physics, fault
  checks), reported with its ratio to the raw physics;
* ``cloud_ms``: one point-cloud observation (3 cameras ray-cast, depth noise, fused,
  downsampled to P = 4000);
* ``tracks_ms``: one tracker observation (M = 256 points, noise, visibility rays);
* ``pc_step_ms``: their sum, a whole point-cloud control step of one environment.
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import mujoco
import numpy as np

__all__ = ["run", "main", "bench_target"]


def _median_ms(fn, repeats: int) -> float:
    ts = np.empty(repeats)
    for i in range(repeats):
        t = time.perf_counter()
        fn()
        ts[i] = time.perf_counter() - t
    return float(np.median(ts) * 1e3)


def run(repeats: int = 200, robots: tuple[str, ...] = ("gripper", "franka")) -> dict:
    """Measure the figures above; returns ``{robot: {name: value}}``."""
    return {robot: _bench_robot(robot, repeats) for robot in robots}


def _bench_robot(robot: str, repeats: int) -> dict:
    from hiddenkin.assets import generate_object
    from hiddenkin.experts.scripted import ScriptedExpert
    from hiddenkin.sim.cameras import CameraNoise, downsample, render_point_cloud
    from hiddenkin.sim.scene import build_scene
    from hiddenkin.sim.tracking import PointTracker, TrackerConfig

    sc = build_scene(generate_object(0, "door", 0), robot)  # type: ignore[arg-type]
    m, d = sc.model, sc.data
    ex = ScriptedExpert(sc)
    for _ in range(400):  # until the hand holds the handle and pulls
        a = ex.act()
        sc.apply_action(*a)
        sc.step()
        if ex.phase == "open" and ex.t_phase > 5:
            break
    size = mujoco.mj_stateSize(m, mujoco.mjtState.mjSTATE_INTEGRATION)
    state = np.empty(size)
    mujoco.mj_getState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)
    action = ex.act()
    n = sc.config.control_substeps

    def restore() -> None:
        mujoco.mj_setState(m, d, state, mujoco.mjtState.mjSTATE_INTEGRATION)

    def raw() -> None:
        restore()
        for _ in range(n):
            mujoco.mj_step(m, d)

    def full() -> None:
        restore()
        sc.apply_action(*action)
        sc.step()

    restore_ms = _median_ms(restore, repeats)
    raw_ms = _median_ms(raw, repeats) - restore_ms
    step_ms = _median_ms(full, repeats) - restore_ms
    restore()
    mujoco.mj_forward(m, d)
    rng = np.random.default_rng(0)
    noise = CameraNoise()

    def cloud() -> None:
        pc = render_point_cloud(m, d, sc.cameras, rng, noise)
        pc.take(downsample(pc.xyz, 4000, rng))

    tr = PointTracker.for_scene(sc, TrackerConfig()).reset(m, d, rng)
    pc = render_point_cloud(m, d, sc.cameras)
    cloud_ms = _median_ms(cloud, max(repeats // 4, 5))
    tracks_ms = _median_ms(lambda: tr.observe(d, rng), max(repeats // 4, 5))
    return dict(
        raw_physics_ms=raw_ms,
        state_step_ms=step_ms,
        state_step_ratio=step_ms / raw_ms,
        cloud_ms=cloud_ms,
        pc_step_ms=step_ms + cloud_ms + tracks_ms,
        cloud_raw_points=len(pc),
        cloud_rays=int(sum(c.width * c.height for c in sc.cameras)),
        tracks_ms=tracks_ms,
        ncon=int(d.ncon),
    )


def bench_target(args) -> dict:
    """Adapter for ``hiddenkin bench`` (``module:function(args) -> dict``)."""
    return run(20 if getattr(args, "quick", False) else 200)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m hiddenkin.benchmarks.sim",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--repeats", type=int, default=200)
    p.add_argument("--json", action="store_true", help="print one JSON line")
    a = p.parse_args(argv)
    if a.repeats < 1:
        print("bench: error: --repeats must be >= 1", file=sys.stderr)
        return 2
    res = run(a.repeats)
    if a.json:
        print(json.dumps(res))
        return 0
    for robot, r in res.items():
        print(
            f"{robot:8s} raw physics {r['raw_physics_ms']:.3f} ms | state step "
            f"{r['state_step_ms']:.3f} ms ({r['state_step_ratio']:.2f}x raw) | cloud "
            f"{r['cloud_ms']:.2f} ms ({r['cloud_rays']} rays, {r['cloud_raw_points']} hits "
            f"-> 4000) | tracks {r['tracks_ms']:.2f} ms | point-cloud env step "
            f"{r['pc_step_ms']:.2f} ms | contacts {r['ncon']}"
        )
    return 0


if __name__ == "__main__":
    sys.exit(main())
