"""The IK's accuracy and cost on an arm, beside the Franka's.

For each robot, poses of random reachable configurations (arm joints within
``--spread`` rad of the ready posture, the base within 0.3 m of home) are targets of the
per-step IK (:meth:`hiddenkin.sim.arm.Arm.ik`, :meth:`hiddenkin.sim.robots.Franka.ik`:
``dls_ik`` on the chain to the ``ee`` site), iterated kinematically from the ready
posture for ``--steps`` control steps. Reported: the share reached (under 1 mm and 0.1
deg), the median steps to get there, the final position and rotation errors, and one IK
call's wall time (mean of 5000).

Usage: ``python benchmarks/bench_arm_ik.py [--json] [--poses N] [--robots ur6,franka]``
"""

from __future__ import annotations

import argparse
import json
import time

import mujoco
import numpy as np

from hiddenkin.assets import load_split
from hiddenkin.sim.kinematics import chain_site_pose
from hiddenkin.sim.scene import build_scene
from hiddenkin.sim.transforms import quat_angle


def measure(robot: str, poses: int = 200, steps: int = 150, spread: float = 0.6) -> dict:
    """The figures of one robot (see the module docstring)."""
    sc = build_scene(load_split("val_door", limit=1)[0], robot)
    r, m = sc.robot, sc.model
    d = mujoco.MjData(m)
    rng = np.random.default_rng(1)
    pos_err, ang_err, reached = [], [], []
    for _ in range(poses):
        q = r.rest + rng.uniform(-spread, spread, r.rest.shape)
        q[:2] = r.rest[:2] + rng.uniform(-0.3, 0.3, 2)
        d.qpos[:] = m.qpos0
        d.qpos[r.ik_qpos] = np.clip(q, r.lo, r.hi)
        tp, tq = chain_site_pose(r.chain, d.qpos)
        d.qpos[r.ik_qpos] = r.rest
        first = None
        for k in range(steps):
            d.qpos[r.ik_qpos] = r.ik(d, tp, tq)
            p, qq = chain_site_pose(r.chain, d.qpos)
            ok = np.linalg.norm(p - tp) < 1e-3 and quat_angle(qq, tq) < np.radians(0.1)
            if first is None and ok:
                first = k + 1
        pos_err.append(float(np.linalg.norm(p - tp)))
        ang_err.append(float(np.degrees(quat_angle(qq, tq))))
        reached.append(first)
    d.qpos[r.ik_qpos] = r.rest
    p0, q0 = chain_site_pose(r.chain, d.qpos)
    t = time.perf_counter()
    for _ in range(5000):
        r.ik(d, p0 + 0.01, q0)
    call_us = (time.perf_counter() - t) / 5000 * 1e6
    got = [k for k in reached if k is not None]
    return {
        "robot": robot,
        "poses": poses,
        "reached_pct": 100.0 * len(got) / poses,
        "median_steps": float(np.median(got)) if got else None,
        "pos_err_mm_median": 1e3 * float(np.median(pos_err)),
        "pos_err_mm_max": 1e3 * max(pos_err),
        "rot_err_deg_max": max(ang_err),
        "ik_call_us": call_us,
    }


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--robots", default="ur6,franka")
    p.add_argument("--poses", type=int, default=200)
    p.add_argument("--steps", type=int, default=150)
    p.add_argument("--json", action="store_true")
    a = p.parse_args()
    rows = [measure(r, a.poses, a.steps) for r in a.robots.split(",")]
    if a.json:
        print(json.dumps(rows, indent=1))
        return
    for x in rows:
        print(
            f"{x['robot']}: reached {x['reached_pct']:.1f}% in {x['median_steps']} steps "
            f"(median); position error median {x['pos_err_mm_median']:.3f} mm, max "
            f"{x['pos_err_mm_max']:.3f} mm; rotation max {x['rot_err_deg_max']:.4f} deg; "
            f"one IK call {x['ik_call_us']:.1f} us"
        )


if __name__ == "__main__":
    main()
