"""Compile the simulation's CPU kernels ahead of use: ``python -m hiddenkin.sim.warmup``.

The Franka's IK, the gripper's closed-form targets, the tracker's visibility kernels and
the cameras' moved-geom test (:mod:`hiddenkin.sim.kinematics`, :mod:`hiddenkin.sim.tracking`,
:mod:`hiddenkin.sim.cameras`) are compiled by Numba on first use (about 15 s on a laptop
core) and cached on disk next to their source. ``make``
runs this once when it builds the virtualenv, beside ``hiddenkin.articulation.warmup``.
It steps both robots in a small scene with a moving hand and an opening part, which
compiles exactly the signatures the environments use.
"""

from __future__ import annotations

import logging
import time

import mujoco
import numpy as np

__all__ = ["compile_kernels"]

_log = logging.getLogger("hiddenkin.sim.warmup")  # also as __main__ (python -m)


def compile_kernels(verbose: bool = True) -> float:
    """Step each robot's scene a few times with the tracker on; returns the seconds taken."""
    from hiddenkin.assets.splits import load_split
    from hiddenkin.sim.cameras import IncrementalCaster
    from hiddenkin.sim.demo_objects import simple_cabinet
    from hiddenkin.sim.scene import build_scene
    from hiddenkin.sim.tracking import PointTracker, TrackerConfig

    t0 = time.perf_counter()
    rng = np.random.default_rng(0)
    # a generated object (the compiled ray kernel's path) and the demo cabinet (mj_multiRay)
    for obj, robot in (
        (load_split("train_door", 1)[0], "gripper"),
        (load_split("train_door", 1)[0], "franka"),
        (simple_cabinet("door"), "gripper"),
    ):
        sc = build_scene(obj, robot)
        sc.reset()
        tracker = PointTracker.for_scene(sc, TrackerConfig(num_points=16)).reset(
            sc.model, sc.data, rng
        )
        caster = IncrementalCaster(sc.cameras)
        pos, quat = sc.robot.ee_pose(sc.data)
        for t in range(3):
            sc.robot.set_targets(sc.data, pos + 0.01 * t, quat, np.full(2, 0.04))
            sc.step()
            sc.data.qpos[sc.target_qpos_adr] = 0.05 * t  # the part moves: rays are cast
            mujoco.mj_forward(sc.model, sc.data)
            tracker.observe(sc.data, rng)
            caster.cast(sc.model, sc.data)
    seconds = time.perf_counter() - t0
    if verbose:
        _log.info(f"simulation kernels ready ({seconds:.1f} s)")
    return seconds


if __name__ == "__main__":
    from hiddenkin import log_to_console

    log_to_console()
    compile_kernels()
