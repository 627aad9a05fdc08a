"""Environment speed: env steps per second next to the raw physics they run, in one run.

For each robot (``gripper``, ``franka``) and ``N`` in ``(1, 16)`` (``(1, 2)`` with
``--quick``) it times ``HiddenkinVecEnv.step`` with state-only observations and with
point-cloud observations (3 ray-cast depth cameras, ``P = 4000``), per environment, along
a trajectory of the hand circling 2 cm around its start. The raw physics of each figure
(``<robot>_n<N>_<mode>_raw_physics_ms``) is the very ``mj_step(nstep=control_substeps)``
calls those steps ran, replayed from the same states with the controls the environments
sent; ``<robot>_raw_repeated_ms`` is the older figure, one state stepped over and over
(a little cheaper: the arm settles). Times are process CPU time, best of ten chunks of
env steps (each replayed right after it) and of five chunks elsewhere (see ``_best_ms``).

``<robot>_n1_state_expert_step_ms`` (and its ``_raw_physics_ms``) is a state-only episode
of the scripted expert that grasps the handle and opens a door: while the part moves every
tracked point's visibility ray is cast again, the costliest case for the tracker.

A breakdown of one environment's step at rest (IK / actuator targets, physics with fault
checks, the tracker with cached visibility and with every ray cast, point-cloud ray
casting, downsampling) shows where the time goes; ``franka_ik_reference_ms`` is the IK on
MuJoCo's kinematics in NumPy, beside the compiled one (``franka_ik_ms``).

The point-cloud step uses ``IncrementalCaster`` (rays re-cast only where moving geoms
can have changed the hit); ``<robot>_n1_pointcloud_full_cast_step_ms`` is the same step
casting every ray (the reference path), and ``<robot>_render_incremental_ms`` /
``<robot>_render_full_ms`` time both casts at the same states along a trajectory of the
circling hand.

``<robot>_env_overhead_ms`` is the state step minus IK, physics and tracker at rest: what
the environment itself adds (observation assembly, reward, the vector env's tensors).

Headline keys are those of the Franka (the paper's robot) at ``N = 1``:
``pointcloud_step_ms``, ``state_step_ms``, ``raw_physics_ms``, ``state_over_physics``;
``<robot>_n16_state_over_physics`` is the same ratio at ``N = 16``.
Goals on a 2-core CPU: ``pointcloud_step_ms <= 5``; ``state_over_physics <= 3``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import mujoco
import numpy as np
import torch

from hiddenkin.sim.reference import FrankaReferenceIK
from hiddenkin.sim.robots import Franka
from hiddenkin.sim.tracking import TrackerConfig

__all__ = ["run", "measure"]

ROBOTS = ("gripper", "franka")
_REPEATS = 5
_CHUNKS = 10  # env-step chunks, each followed at once by its raw replay (see _time_env)


def _best_ms(fn, calls: int) -> float:
    """Milliseconds per call: the best of ``_REPEATS`` chunks of ``calls`` calls.

    CPU time of this process (``time.process_time``), and the best chunk, so that other
    jobs on a shared machine inflate the figures as little as possible.
    """
    best = float("inf")
    for _ in range(_REPEATS):
        t0 = time.process_time()
        for _ in range(calls):
            fn()
        best = min(best, (time.process_time() - t0) / calls * 1e3)
    return best


def _circle_actions(obs: dict[str, torch.Tensor], robot: str, steps: int) -> list:
    """Targets circling 2 cm around the initial ee pose, fingers open (keeps IK busy).

    Computed before timing, so the timed loop is the environment's step alone.
    """
    from hiddenkin.envs.layout import ProprioLayout

    p = obs["proprio"]
    ee_pose = p[:, ProprioLayout.for_robot(robot).ee_pose]
    a0 = torch.cat([ee_pose, torch.full((p.shape[0], 2), 0.04)], 1)
    out = []
    for t in range(steps):
        a = a0.clone()
        a[:, 0] += 0.02 * np.cos(0.3 * t)
        a[:, 1] += 0.02 * np.sin(0.3 * t)
        out.append(a)
    return out


_STATE = mujoco.mjtState.mjSTATE_INTEGRATION


def _snapshot(scenes) -> list[np.ndarray]:
    """Each scene's integration state (what ``mj_step`` starts from)."""
    out = []
    for sc in scenes:
        st = np.empty(mujoco.mj_stateSize(sc.model, _STATE))
        mujoco.mj_getState(sc.model, sc.data, st, _STATE)
        out.append(st)
    return out


def _replay_seconds(scenes, states, ctrls, nstep: int) -> float:
    """CPU seconds of the raw physics of recorded steps: from ``states``, for each row of
    ``ctrls`` (one control vector per scene), ``mj_step(nstep=nstep)`` on scratch data."""
    scratch = []
    for sc, st in zip(scenes, states, strict=True):
        d = mujoco.MjData(sc.model)
        mujoco.mj_setState(sc.model, d, st, _STATE)
        scratch.append(d)
    t0 = time.process_time()
    for row in ctrls:
        for sc, d, c in zip(scenes, scratch, row, strict=True):
            d.ctrl[:] = c
            mujoco.mj_step(sc.model, d, nstep=nstep)
    return time.process_time() - t0


def _time_env(
    robot: str, n: int, obs_mode: str, steps: int, warmup: int, **overrides: Any
) -> tuple[float, float, Any]:
    """Per-environment milliseconds of ``HiddenkinVecEnv.step`` and of the raw physics
    those very steps ran.

    Each chunk of ``steps`` env steps records every environment's ``ctrl`` after each
    step (the targets its physics ran with) and the states before the chunk; the same
    ``mj_step(nstep=control_substeps)`` calls are then replayed from those states with
    those controls and timed, right after the chunk (so a slow spell of a shared machine
    tends to hit both). Best of ``_CHUNKS`` chunks of each (CPU time, as ``_best_ms``)."""
    from hiddenkin.envs.vector import HiddenkinVecEnv

    venv = HiddenkinVecEnv(
        n,
        robot=robot,
        obs_mode=obs_mode,
        splits=("train_door",),
        max_objects=4,
        episode_length=10_000,
        seed=0,
        **overrides,
    )
    obs, _ = venv.reset()
    actions = _circle_actions(obs, robot, warmup + steps * _CHUNKS)
    for t in range(warmup):
        venv.step(actions[t])
    scenes = [e.scene for e in venv.envs]
    best_env = best_raw = float("inf")
    it = iter(actions[warmup:])
    for _ in range(_CHUNKS):
        states, ctrls = _snapshot(scenes), []
        t0 = time.process_time()
        for _ in range(steps):
            venv.step(next(it))
            ctrls.append([sc.data.ctrl.copy() for sc in scenes])
        best_env = min(best_env, (time.process_time() - t0) / steps)
        raw = _replay_seconds(scenes, states, ctrls, venv.config.control_substeps)
        best_raw = min(best_raw, raw / steps)
    return best_env / n * 1e3, best_raw / n * 1e3, venv


def _time_expert(robot: str, steps: int) -> tuple[float, float, float]:
    """A state-only episode of the scripted expert (approach, grasp, opening: the part
    moves, so every tracked point's ray is cast again): per-step milliseconds of
    ``HiddenkinVecEnv.step`` (each call timed on its own, the expert's thinking left out)
    and of the raw physics replayed with the same controls, best of two runs of the same
    episode, and the final opening."""
    from hiddenkin.envs.vector import HiddenkinVecEnv
    from hiddenkin.experts.scripted import ScriptedExpert

    best_env = best_raw = float("inf")
    q = 0.0
    for _ in range(2):
        venv = HiddenkinVecEnv(
            1,
            robot=robot,
            obs_mode="state",
            splits=("train_door",),
            max_objects=1,
            episode_length=10_000,
            seed=0,
            terminate_on_success=False,
        )
        venv.reset()
        sc = venv.envs[0].scene
        expert = ScriptedExpert(sc)
        states = _snapshot([sc])
        t_env, ctrls = 0.0, []
        for _ in range(steps):
            a = torch.as_tensor(np.concatenate(expert.act()), dtype=torch.float32)[None]
            t0 = time.process_time()
            venv.step(a)
            t_env += time.process_time() - t0
            ctrls.append([sc.data.ctrl.copy()])
        q = sc.target_q()
        raw = _replay_seconds([sc], states, ctrls, venv.config.control_substeps)
        best_raw = min(best_raw, raw / steps)
        best_env = min(best_env, t_env / steps)
        venv.close()
    return best_env * 1e3, best_raw * 1e3, q


def _time_raw_repeated(scene, substeps: int, steps: int) -> float:
    m, d = scene.model, scene.data
    mujoco.mj_step(m, d, nstep=substeps)
    return _best_ms(lambda: mujoco.mj_step(m, d, nstep=substeps), steps)


def _breakdown(env, steps: int) -> dict[str, float]:
    """Milliseconds per control step of the pieces of one environment's step."""
    from hiddenkin.sim.cameras import downsample, render_point_cloud

    s, rng = env.scene, np.random.default_rng(0)
    pos, quat = s.robot.ee_pose(s.data)
    fingers = np.full(2, 0.04)
    parts = {
        "ik_ms": lambda: s.robot.apply_action(s.data, pos, quat, fingers),
        "physics_ms": lambda: s.step(env.config.control_substeps),
        "render_ms": lambda: render_point_cloud(
            s.model, s.data, env.cameras, rng, env.camera_noise
        ),
        "tracker_ms": lambda: env.tracker.observe(s.data, rng, s.model),
        # the reference path: every visibility ray cast (what a moving part costs)
        "tracker_full_cast_ms": lambda: env.tracker.visible(
            s.model, s.data, env.tracker.true_positions(s.data)
        ),
        "proprio_privileged_reward_ms": lambda: (
            env.proprioception(),
            env.privileged_state(),
            env.compute_dense_reward(),
        ),
    }
    if isinstance(s.robot, Franka):  # the MuJoCo / NumPy IK beside the compiled one
        reference_ik = FrankaReferenceIK(s.robot)
        parts["ik_reference_ms"] = lambda: reference_ik(s.data, pos, quat)
    out = {}
    for k, fn in parts.items():
        fn()
        out[k] = _best_ms(fn, steps)
    pc = render_point_cloud(s.model, s.data, env.cameras, rng, env.camera_noise)
    out["downsample_ms"] = _best_ms(lambda: downsample(pc.xyz, env.config.num_points, rng), steps)
    out["cloud_hits"] = float(len(pc))
    return out


def _render_along(venv, steps: int) -> tuple[float, float, float]:
    """Cloud rendering along a trajectory of the circling hand: ms per frame of the
    incremental caster and of the full cast at the same states, and the rays the
    incremental caster cast per frame (CPU time, both timed at every state)."""
    from hiddenkin.sim.cameras import IncrementalCaster, render_point_cloud

    env = venv.envs[0]
    s, rng = env.scene, np.random.default_rng(0)
    pos, quat = s.robot.ee_pose(s.data)
    caster = IncrementalCaster(env.cameras)
    caster.render(s.model, s.data, rng, env.camera_noise)  # the episode's first frame
    t_inc = t_full = 0.0
    rays = 0
    for t in range(steps):
        target = pos + 0.02 * np.array([np.cos(0.3 * t), np.sin(0.3 * t), 0.0])
        s.robot.apply_action(s.data, target, quat, np.full(2, 0.04))
        s.step(env.config.control_substeps)
        t0 = time.process_time()
        caster.render(s.model, s.data, rng, env.camera_noise)
        t1 = time.process_time()
        render_point_cloud(s.model, s.data, env.cameras, rng, env.camera_noise)
        t2 = time.process_time()
        t_inc, t_full, rays = t_inc + t1 - t0, t_full + t2 - t1, rays + caster.last_recast
    return t_inc / steps * 1e3, t_full / steps * 1e3, rays / steps


def measure(quick: bool = False, progress: bool = True) -> dict[str, Any]:
    """Run the measurements.

    Args:
        quick: fewer steps and ``N`` in ``(1, 2)`` (smoke runs).
        progress: print one line per measurement.

    Returns:
        Flat dict of results (see module docstring); per-robot keys are
        ``<robot>_n<N>_<mode>_step_ms``, ``<robot>_raw_physics_ms``,
        ``<robot>_state_over_physics`` and ``<robot>_<part>_ms``.
    """
    ns = (1, 2) if quick else (1, 16)
    steps = {1: 4 if quick else 20, ns[1]: 2 if quick else 4}
    warmup = 1 if quick else 3
    res: dict[str, Any] = {"num_envs": list(ns), "num_points": 4000, "cameras": 3, "quick": quick}
    for robot in ROBOTS:
        raw = None
        for n in ns:
            for mode in ("state", "pointcloud"):
                ms, raw_ms, venv = _time_env(robot, n, mode, steps[n], warmup)
                res[f"{robot}_n{n}_{mode}_step_ms"] = ms
                res[f"{robot}_n{n}_{mode}_raw_physics_ms"] = raw_ms
                if n == 1 and mode == "state":
                    env0 = venv.envs[0]
                    raw = raw_ms
                    res[f"{robot}_raw_physics_ms"] = raw
                    res[f"{robot}_raw_repeated_ms"] = _time_raw_repeated(
                        env0.scene, env0.config.control_substeps, 20 if quick else 300
                    )
                    res[f"{robot}_substeps"] = env0.config.control_substeps
                    for k, v in _breakdown(env0, 3 if quick else 30).items():
                        res[f"{robot}_{k}"] = v
                if n == 1 and mode == "pointcloud":
                    inc, full, rays = _render_along(venv, 4 if quick else 40)
                    res[f"{robot}_render_incremental_ms"] = inc
                    res[f"{robot}_render_full_ms"] = full
                    res[f"{robot}_render_speedup"] = full / inc
                    res[f"{robot}_recast_rays_per_step"] = rays
                if progress:
                    print(f"  {robot:7s} N={n:<3d} {mode:10s} {ms:8.2f} ms/env-step", flush=True)
                venv.close()
        # the reference path: the point-cloud step casting every ray every step
        ms, _, venv = _time_env(robot, 1, "pointcloud", steps[1], warmup, incremental_cast=False)
        venv.close()
        res[f"{robot}_n1_pointcloud_full_cast_step_ms"] = ms
        if progress:
            print(f"  {robot:7s} N=1   pointcloud, full cast {ms:8.2f} ms/env-step", flush=True)
        # the same state step with an exact tracker (no per-point visibility rays)
        ms, _, venv = _time_env(
            robot, 1, "state", steps[1], warmup, tracker=TrackerConfig.exact(256)
        )
        venv.close()
        res[f"{robot}_n1_state_exact_tracks_step_ms"] = ms
        res[f"{robot}_state_over_physics"] = res[f"{robot}_n1_state_step_ms"] / raw
        ms, raw_ms, q = _time_expert(robot, 30 if quick else 150)
        res[f"{robot}_n1_state_expert_step_ms"] = ms
        res[f"{robot}_n1_state_expert_raw_physics_ms"] = raw_ms
        res[f"{robot}_expert_state_over_physics"] = ms / raw_ms
        res[f"{robot}_expert_final_q"] = q
        big = ns[1]
        res[f"{robot}_n{big}_state_over_physics"] = (
            res[f"{robot}_n{big}_state_step_ms"] / res[f"{robot}_n{big}_state_raw_physics_ms"]
        )
        parts = sum(res[f"{robot}_{k}"] for k in ("ik_ms", "physics_ms", "tracker_ms"))
        res[f"{robot}_env_overhead_ms"] = res[f"{robot}_n1_state_step_ms"] - parts
    res["pointcloud_step_ms"] = res["franka_n1_pointcloud_step_ms"]
    res["state_step_ms"] = res["franka_n1_state_step_ms"]
    res["raw_physics_ms"] = res["franka_raw_physics_ms"]
    res["state_over_physics"] = res["franka_state_over_physics"]
    return res


def format_table(res: dict[str, Any]) -> str:
    """A human-readable table of :func:`measure`'s result."""
    ns = res["num_envs"]
    lines = [
        f"env step, ms per environment (P = {res['num_points']}, {res['cameras']} cameras); "
        "raw: the same steps' mj_step calls replayed",
        f"{'robot':8s} {'mode':11s} "
        + " ".join(f"{'N=' + str(n):>8s} {'raw':>6s} {'ratio':>6s}" for n in ns),
    ]
    for robot in ROBOTS:
        for mode in ("state", "pointcloud"):
            cells = []
            for n in ns:
                key = f"{robot}_n{n}_{mode}"
                ms, raw = res[f"{key}_step_ms"], res[f"{key}_raw_physics_ms"]
                cells.append(f"{ms:8.3f} {raw:6.3f} {ms / raw:5.1f}x")
            lines.append(f"{robot:8s} {mode:11s} " + " ".join(cells))
        raw = res[f"{robot}_raw_physics_ms"]
        ex = res[f"{robot}_n1_state_exact_tracks_step_ms"]
        lines.append(
            f"{robot:8s} {'state, exact tracks':20s} {ex:8.3f} (vs {raw:.3f}: {ex / raw:.1f}x)"
        )
        key = f"{robot}_n1_state_expert"
        ms, raw = res[f"{key}_step_ms"], res[f"{key}_raw_physics_ms"]
        q = res[f"{robot}_expert_final_q"]
        lines.append(
            f"{robot:8s} {'state, expert opening':20s} {ms:8.3f} {raw:6.3f} "
            f"{ms / raw:5.1f}x   (door opened to q = {q:.2f})"
        )
    for robot in ROBOTS:
        full_step = res[f"{robot}_n1_pointcloud_full_cast_step_ms"]
        lines.append(
            f"{robot:8s} pointcloud, full cast {full_step:6.2f}"
            f"   cloud rendering along a trajectory: incremental "
            f"{res[f'{robot}_render_incremental_ms']:.2f} ms, full cast "
            f"{res[f'{robot}_render_full_ms']:.2f} ms "
            f"({res[f'{robot}_render_speedup']:.1f}x; "
            f"{res[f'{robot}_recast_rays_per_step']:.0f} rays re-cast per step)"
        )
    lines.append(
        "breakdown of one step at N=1, at rest (ms; render: the full cast; tracker: "
        "cached visibility, full: every ray cast):"
    )
    parts = (
        "ik_ms",
        "physics_ms",
        "tracker_ms",
        "tracker_full_cast_ms",
        "proprio_privileged_reward_ms",
        "env_overhead_ms",
        "render_ms",
        "downsample_ms",
    )
    lines.append(
        f"{'robot':8s} " + " ".join(f"{p[:-3][:12]:>12s}" for p in parts) + f" {'cloud hits':>11s}"
    )
    for robot in ROBOTS:
        lines.append(
            f"{robot:8s} "
            + " ".join(f"{res[f'{robot}_{p}']:12.3f}" for p in parts)
            + f" {res[f'{robot}_cloud_hits']:11.0f}"
        )
    if "franka_ik_reference_ms" in res:
        lines.append(
            f"franka IK: compiled {res['franka_ik_ms']:.3f} ms (with the action check), "
            f"MuJoCo/NumPy reference {res['franka_ik_reference_ms']:.3f} ms"
        )
    big = ns[1]
    lines.append(
        f"goals: point-cloud step <= 5 ms (franka: {res['pointcloud_step_ms']:.1f} ms); "
        f"state step <= 3x raw physics (franka: {res['state_over_physics']:.1f}x at N=1, "
        f"{res[f'franka_n{big}_state_over_physics']:.1f}x at N={big}; gripper: "
        f"{res['gripper_state_over_physics']:.1f}x, "
        f"{res[f'gripper_n{big}_state_over_physics']:.1f}x)"
    )
    return "\n".join(lines)


def run(args: argparse.Namespace) -> dict[str, Any]:
    """Entry point of ``hiddenkin bench env [--json] [--quick]``."""
    quick = bool(getattr(args, "quick", False))
    as_json = bool(getattr(args, "json", False))
    res = measure(quick=quick, progress=not as_json)
    if not as_json:
        print(format_table(res))
    return res
