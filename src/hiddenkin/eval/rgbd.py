"""The manipulation table's rows on RGB-D in the loop: ``ROW@rgbd``.

A learned row ``ours@rgbd`` runs its student as a robot would: a camera renders the scene
every step (the depth sensor model on), and the student's cloud, the part's tracks and
its belief come from those frames alone, through :class:`hiddenkin.deploy.Deployment`,
the real-robot loop (the part segmented from the handle pixel in the first frame,
farthest-point sampled, registered by ICP; the safety layer on). What ``eval`` may not
import (the camera, the deployment) is handed in by the command as a factory
(:class:`RgbdAgent`); ``flow-following@rgbd`` runs the estimation harness with the same
stream's tracks (a ``TrackSource``).

Every record carries, per step, what each stage cost (``per_step["ms"]``: ``icp``,
``fps``, ``belief``, ``flow``, ``policy``; ``segment`` once, at the first frame; rendering
apart), and :func:`stage_summary` prints their medians per row.
"""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import Any, Protocol

import numpy as np

__all__ = ["RgbdAgent", "run_rgbd", "stage_summary", "STAGES"]

STAGES = ("segment", "icp", "fps", "belief", "flow", "policy", "total")
"""The stages a step's cost is split into (``total``: all but the segmentation)."""


class RgbdAgent(Protocol):
    """A student acting on rendered RGB-D frames (the command's factory makes one per
    checkpoint)."""

    def start(self, env, rng: np.random.Generator, seed: int) -> np.ndarray:
        """The first ``(9,)`` target after the environment's reset (renders frame 0)."""
        ...

    def act(self, env) -> np.ndarray:
        """The ``(9,)`` target after an environment step (renders the frame)."""
        ...

    def readout(self) -> dict[str, Any]:
        """The belief's estimate (a ``JointEstimate``), its entropy and the step's
        per-stage times (``ms``)."""
        ...

    def close(self) -> None: ...


def run_rgbd(
    row: str,
    checkpoint: str | Path,
    split: str,
    kind: str,
    seed: int,
    limit: int | None,
    out: str | Path,
    robot: str,
    steps: int,
    agent_factory,
    objects: list | None = None,
) -> Path:
    """One learned ``ROW@rgbd`` on one (split, kind, seed); resumable like the others.

    ``agent_factory(checkpoint)`` makes the :class:`RgbdAgent`. An episode whose first
    frame cannot be segmented (the clicked pixel sees no handle) is recorded as a failure
    with its ``error``.
    """
    from hiddenkin.articulation.joints import JointType
    from hiddenkin.envs.episode import env_steps, run_episode
    from hiddenkin.eval.harness import (
        HarnessConfig,
        _make_env,
        append_jsonl,
        episode_metrics,
        episode_seed,
        estimate_json,
        jsonl_path,
        read_jsonl,
        repair_jsonl,
        split_objects,
    )

    objs = objects if objects is not None else split_objects(split, kind, limit)
    path = jsonl_path(Path(out) / "episodes" / row, row, split, kind, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    repair_jsonl(path)
    done = {r["object"] for r in read_jsonl(path)}
    todo = [i for i, o in enumerate(objs) if o.name not in done]
    if not todo:
        return path
    env = _make_env(objs, HarnessConfig(steps=steps, robot=robot))
    agent = agent_factory(str(checkpoint))
    try:
        for i in todo:
            t0 = time.perf_counter()
            ep_seed = episode_seed(objs[i].name, seed)
            obs, info = env.reset(seed=ep_seed, options={"object_index": i})
            jw = env.scene.joint_world()
            jt, ja, jp = int(jw.type), np.asarray(jw.axis, float), np.asarray(jw.pivot, float)
            rec: dict[str, Any] = {
                "object": objs[i].name,
                "index": i,
                "seed": int(seed),
                "method": row,
                "split": split,
                "kind": kind,
                "robot": robot,
                "true": {
                    "type": JointType(jt).name.lower(),
                    "axis": ja.tolist(),
                    "pivot": jp.tolist(),
                },
                "checkpoint": str(checkpoint),
                "sensor": "rgbd",
            }
            try:
                first = agent.start(env, np.random.default_rng([ep_seed, 2]), ep_seed)
            except ValueError as e:
                rec.update(
                    estimate=None,
                    success=False,
                    fault=False,
                    opening=float(info["q"]),
                    steps=0,
                    error=str(e),
                    wall_s=round(time.perf_counter() - t0, 3),
                )
                append_jsonl(path, rec)
                continue
            per: dict[str, list] = {"q": [], "entropy": [], "ms": []}

            def log(per=per) -> None:
                ro = agent.readout()
                per["ms"].append(ro["ms"])
                per["entropy"].append(round(float(ro["entropy"]), 4))

            log()
            pending = [first]

            def act(_obs, pending=pending, log=log):
                """The first target, then one loop step on each new frame."""
                if pending:
                    return pending.pop()
                a = agent.act(env)
                log()
                return a

            def observe(_t, s, per=per) -> None:
                per["q"].append(None if s.fault else round(s.q, 5))

            ep = run_episode(env_steps(env), act, steps, obs=obs, observers=(observe,))
            ro = agent.readout()
            est = ro["estimate"]
            m = episode_metrics(est, jt, ja, jp)
            per["ms"] = [{k: round(float(v), 3) for k, v in d.items()} for d in per["ms"]]
            rec.update(
                estimate=estimate_json(est),
                **m,
                opening=None if math.isnan(ep.opening) else ep.opening,
                success=ep.success,
                fault=ep.fault,
                steps=ep.steps,
                wall_s=round(time.perf_counter() - t0, 3),
                stage_ms=_medians(per["ms"]),
                per_step=per,
            )
            append_jsonl(path, rec)
    finally:
        agent.close()
        env.close()
    return path


def _medians(ms: list[dict[str, float]]) -> dict[str, float]:
    """Median per stage over an episode's steps (``segment``: its one value)."""
    out = {}
    for k in STAGES:
        vals = [d[k] for d in ms if k in d]
        if vals:
            out[k] = round(float(np.median(vals)), 3)
    return out


def stage_summary(out: str | Path) -> str | None:
    """Per ``@rgbd`` row, the median cost of each stage per step over its episodes (ms),
    as a Markdown table; ``None`` without such records."""
    from hiddenkin.eval.manipulation_tables import collect_rows

    recs = [r for r in collect_rows(out) if r["row"].endswith("@rgbd")]
    by_row: dict[str, list[dict]] = {}
    for r in recs:
        steps = (r.get("per_step") or {}).get("ms") or []
        by_row.setdefault(r["row"], []).extend(steps)
    by_row = {k: v for k, v in by_row.items() if v}
    if not by_row:
        return None
    lines = [
        "| Row | " + " | ".join(STAGES) + " | steps |",
        "|---" * (len(STAGES) + 2) + "|",
    ]
    for row, steps in sorted(by_row.items()):
        med = _medians(steps)
        cells = [f"{med[k]:.1f}" if k in med else "-" for k in STAGES]
        lines.append(f"| {row} | " + " | ".join(cells) + f" | {len(steps)} |")
    return (
        "RGB-D step cost (ms, median per step; segment: once per episode; rendering apart)\n\n"
        + "\n".join(lines)
        + "\n"
    )
