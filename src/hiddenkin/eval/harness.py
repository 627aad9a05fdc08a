"""Estimation harness: method x split x kind x seed -> one JSONL line per episode.

Every method (``hiddenkin.baselines.registry.METHODS``) runs through the same loop: the same
objects, robot, target-part masks, tracker, step budget and metrics. Each episode writes
one JSON line (flushed and fsynced), and a rerun skips the episodes already written, so an
interrupted run loses at most the episode in progress.

Splits: ``"train"`` and ``"val"`` are the procedural splits of the kind (``train_door``,
``val_drawer``, ...); ``"riddle"`` is ArticuRiddle, whose objects are sorted by what they
look like (``obj.kind``), whatever their joint does.

Observation: the environment runs in ``obs_mode="state"`` (proprio, privileged, tracks)
and the target-part cloud of the *first* observation is rendered once per episode (what
every method's prior / contact map sees); the methods never read ``privileged``.

Tracks (``HarnessConfig.tracker``): ``"sim"``, the environment's simulated point tracker;
``"icp"``, a :class:`TrackSource` replaces ``obs["tracks"]`` after the reset and after
every step (``hiddenkin eval estimation --tracker icp`` gives the RGB-D path of
:mod:`hiddenkin.perception.live`: rendered depth, registration to the first frame). Such
runs go to their own JSONL (``..._icp.jsonl``), their records carry ``tracker`` and the
table shows them as their own rows (:func:`row_name`). A source with a ``cloud()``
(:class:`hiddenkin.perception.live.StreamTracks`) also gives the first cloud, and one
with ``ms`` (its per-frame stage times) has them recorded as ``per_step["ms"]``.

Episode record (JSON keys): ``object``, ``index``, ``split``, ``kind``, ``seed``,
``method``, ``true`` (``type`` name, ``axis``, ``pivot``), ``estimate`` (``type``,
``type_probs``, ``axis``, ``pivot``), ``type_correct``, ``asr10``, ``asr20``,
``axis_err_deg``, ``pivot_err_cm`` (revolute truths; else ``null``), ``opening`` (final
joint coordinate), ``moved`` (the part moved at all: :func:`part_moved`), ``status`` (the
evidence status of a method's articulation belief, ``null`` for methods without one),
``success``
(paper: > 30 deg or > 0.2 m), ``fault``, ``phase``,
``steps``, ``wall_s``, ``tracker`` and per-step arrays ``per_step`` = ``{"type_probs" (T, 3),
"entropy" (T,) or null, "axis_err_deg" (T,), "pivot_err_cm" (T,) or null, "q" (T,)}``.

Seeding: an episode's randomisation and its method's randomness come from the object's
name and the evaluation seed alone (:func:`episode_seed`), so an object's result is the
same whichever subset, order or machine it runs in.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np
import torch

from hiddenkin.articulation.joints import JointType
from hiddenkin.articulation.metrics import (
    JointEstimate,
    asr,
    axis_angle_error,
    pivot_line_distance,
)

__all__ = [
    "SPLITS",
    "KINDS",
    "HarnessConfig",
    "split_objects",
    "jsonl_path",
    "read_jsonl",
    "repair_jsonl",
    "append_jsonl",
    "episode_metrics",
    "estimation_episode",
    "estimate_json",
    "episode_seed",
    "part_moved",
    "row_name",
    "TRACKERS",
    "TrackSource",
    "run_estimation",
]

SPLITS = ("train", "val", "riddle")
KINDS = ("door", "drawer")
TRACKERS = ("sim", "icp")
"""Where an episode's tracks come from: the simulated point tracker, or the RGB-D path."""


class TrackSource(Protocol):
    """Tracks of the target part that replace the simulated tracker's (``(M, 3)`` world
    points, NaN where not vouched for, the same ``M`` every frame of an episode)."""

    def start(self, env, rng: np.random.Generator) -> np.ndarray:
        """The first frame's tracks, right after the environment's reset."""
        ...

    def step(self, env) -> np.ndarray:
        """The tracks after an environment step."""
        ...

    def close(self) -> None:
        """Free what the source holds (a renderer)."""
        ...

    @property
    def registration_sigma(self) -> float:
        """The size (m) of the error every point of a frame shares (a registration's
        inlier RMSE so far); 0 for tracks whose errors are independent per point."""
        ...


@dataclass(frozen=True)
class HarnessConfig:
    """The budget and sensors every method gets."""

    steps: int = 80
    """Control steps per episode (the episode also ends when the method is done)."""
    robot: str = "gripper"
    """``"gripper"``, ``"franka"`` or an arm (:func:`hiddenkin.sim.robots.robot_spec`)."""
    num_tracks: int = 128
    """``M``, tracked target-part points."""
    num_points: int = 1024
    """``P``, points of the first cloud."""
    visibility_tol: float = 0.06
    """Tracker visibility tolerance (m). The tracker's 0.01 m default rejects most points
    on several objects (their visibility rays stop 1-6 cm before the tracked surface
    point), so episodes would see 5-10 of 128 tracks; 0.06 m keeps occlusion by other
    bodies and leaves the tracker's noise, glitches and misses as they are."""
    tracker: str = "sim"
    """:data:`TRACKERS`: ``"sim"`` or ``"icp"`` (a :class:`TrackSource` gives the tracks)."""

    def __post_init__(self) -> None:
        if self.steps < 1 or self.num_tracks < 3 or self.num_points < 3:
            raise ValueError("HarnessConfig: steps >= 1, num_tracks >= 3, num_points >= 3")
        from hiddenkin.sim.robots import check_robot

        check_robot(self.robot)
        if not self.visibility_tol > 0:
            raise ValueError("visibility_tol must be > 0")
        if self.tracker not in TRACKERS:
            raise ValueError(
                f"--tracker must be one of {', '.join(TRACKERS)}, got {self.tracker!r}"
            )


def split_objects(split: str, kind: str, limit: int | None = None) -> list:
    """The objects of a table column.

    Args:
        split: ``"train"``, ``"val"`` or ``"riddle"``.
        kind: ``"door"`` or ``"drawer"`` (for ArticuRiddle: what the part looks like).
        limit: ``limit`` objects only: the first ones of a procedural split (its shape
            families cycle), evenly spaced ones of ArticuRiddle (its entries are grouped
            by edit, so the first ones would all be handle edits).

    Returns:
        ``ArticulatedObject`` list in split order.
    """
    from hiddenkin.assets import load_split

    if split not in SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(SPLITS)}")
    if kind not in KINDS:
        raise ValueError(f"unknown kind {kind!r}; choose from {', '.join(KINDS)}")
    if limit is not None and limit < 1:
        raise ValueError(f"limit must be >= 1, got {limit}")
    if split != "riddle":
        return load_split(f"{split}_{kind}", limit)
    objs = [o for o in _riddle() if o.kind == kind]
    if limit is None or limit >= len(objs):
        return objs
    idx = np.unique(np.linspace(0, len(objs) - 1, limit).round().astype(int))
    return [objs[i] for i in idx]


_RIDDLE: list = []


def _riddle() -> list:
    """ArticuRiddle, built once per process (~7 s)."""
    from hiddenkin.assets import load_split

    if not _RIDDLE:
        _RIDDLE.extend(load_split("riddle"))
    return _RIDDLE


def jsonl_path(
    out_dir: str | Path, method: str, split: str, kind: str, seed: int, tracker: str = "sim"
) -> Path:
    """Where the episodes of one run go (``..._<tracker>.jsonl`` for a tracker but the
    simulated one)."""
    tail = "" if tracker == "sim" else f"_{tracker}"
    return Path(out_dir) / f"{method}_{split}_{kind}_s{seed}{tail}.jsonl"


def row_name(record: dict) -> str:
    """The table row of an episode record: its method, and its tracker where that is not
    the simulated one (``"ours (icp tracks)"``)."""
    tracker = record.get("tracker", "sim")
    return record["method"] if tracker == "sim" else f"{record['method']} ({tracker} tracks)"


def read_jsonl(path: str | Path) -> list[dict]:
    """The complete records of a JSONL file (a torn last line is ignored)."""
    p = Path(path)
    if not p.exists():
        return []
    out = []
    for line in p.read_text().splitlines():
        if not line.strip():
            continue
        try:
            out.append(json.loads(line))
        except json.JSONDecodeError:
            continue
    return out


def repair_jsonl(path: Path) -> None:
    """Drop a torn last line (a write interrupted mid-line) before appending."""
    if not path.exists():
        return
    data = path.read_bytes()
    if data and not data.endswith(b"\n"):
        cut = data.rfind(b"\n")
        with open(path, "r+b") as f:
            f.truncate(cut + 1 if cut >= 0 else 0)


def append_jsonl(path: Path, record: dict) -> None:
    """Append one record as a JSON line, flushed and fsynced."""
    with open(path, "a") as f:
        f.write(json.dumps(record) + "\n")
        f.flush()
        os.fsync(f.fileno())


def episode_metrics(est: JointEstimate, jtype: int, axis: np.ndarray, pivot: np.ndarray) -> dict:
    """Type correctness, ASR_10/20, axis (deg) and pivot (cm, revolute) errors."""
    dt = est.axis.dtype
    tt = torch.tensor([int(jtype)])
    ta = torch.as_tensor(np.asarray(axis, float)[None], dtype=dt)
    tp = torch.as_tensor(np.asarray(pivot, float)[None], dtype=dt)
    ae, pe = _step_errors(est, ta, tp)
    return {
        "type_correct": bool(int(est.type[0]) == int(jtype)),
        "asr10": bool(asr(est, tt, ta, tp, 10.0)[0]),
        "asr20": bool(asr(est, tt, ta, tp, 20.0)[0]),
        "axis_err_deg": ae,
        "pivot_err_cm": pe if int(jtype) == int(JointType.REVOLUTE) else None,
    }


def _step_errors(est: JointEstimate, ta: torch.Tensor, tp: torch.Tensor) -> tuple[float, float]:
    """Axis line error (deg) and pivot line distance (cm) of the estimate: the per-step
    trace (``ta``, ``tp``: ``(1, 3)`` truth in the estimate's dtype)."""
    ae = float(axis_angle_error(est.axis, ta)[0])
    return ae, float(pivot_line_distance(est.axis, est.pivot, ta, tp)[0]) * 100.0


def estimate_json(est: JointEstimate) -> dict:
    """The record's ``estimate``: type name, type probabilities, axis and pivot."""
    return {
        "type": JointType(int(est.type[0])).name.lower(),
        "type_probs": [float(v) for v in est.type_probs[0]],
        "axis": [float(v) for v in est.axis[0]],
        "pivot": [float(v) for v in est.pivot[0]],
    }


def _make_env(objs: list, cfg: HarnessConfig):
    from hiddenkin.envs.config import OpenPartConfig
    from hiddenkin.envs.task import OpenPartEnv
    from hiddenkin.sim.tracking import TrackerConfig

    return OpenPartEnv(
        OpenPartConfig(
            robot=cfg.robot,
            objects=tuple(objs),
            obs_mode="state",
            num_points=cfg.num_points,
            num_tracks=cfg.num_tracks,
            tracker=TrackerConfig(num_points=cfg.num_tracks, visibility_tol=cfg.visibility_tol),
            episode_length=cfg.steps,
            terminate_on_success=False,
        )
    )


def _first_cloud(env, obs: dict) -> dict:
    """Add the first observation's cloud and target mask (rendered once per episode)."""
    cloud, mask = env.render_pointcloud(env.np_random)
    return {**obs, "pointcloud": cloud, "pointcloud_mask": mask}


def episode_seed(object_name: str, seed: int) -> int:
    """The seed of an episode on ``object_name`` under evaluation seed ``seed``: a hash of
    the two alone (not of the object's position in the run), in ``[0, 2**63)``."""
    digest = hashlib.blake2b(f"{object_name}\0{int(seed)}".encode(), digest_size=8).digest()
    return int.from_bytes(digest, "little") >> 1


MOVED_THRESHOLD = {int(JointType.REVOLUTE): math.radians(1.0), int(JointType.PRISMATIC): 0.005}
"""Joint displacement (rad, m) beyond which the part counts as having moved."""


def part_moved(joint_type: int, q: list) -> bool:
    """Whether the joint coordinate ever left its first value by more than
    :data:`MOVED_THRESHOLD` (``q``: per-step values, ``None`` after a fault)."""
    vals = [v for v in q if v is not None]
    thr = MOVED_THRESHOLD.get(int(joint_type))
    if thr is None or len(vals) < 1:
        return False
    return max(abs(v - vals[0]) for v in vals) > thr


def _status(method) -> str | None:
    """The evidence status of a method that keeps an articulation belief (else None)."""
    evidence = getattr(getattr(method, "belief", None), "evidence", None)
    return evidence()[0].status if callable(evidence) else None


def _with_tracks(obs: dict, source: TrackSource, tracks: np.ndarray) -> dict:
    """``obs`` with a track source's tracks and, where its errors are shared by every point
    of a frame, their size (``obs["registration_sigma"]``, read by the belief methods as
    ``BeliefConfig.shared_sigma``)."""
    out = {**obs, "tracks": tracks}
    sigma = float(getattr(source, "registration_sigma", 0.0) or 0.0)
    if sigma > 0:
        out["registration_sigma"] = sigma
    return out


def estimation_episode(
    env, method, index: int, seed: int, tracks: TrackSource | None = None, tracker: str = "sim"
) -> dict:
    """One episode of ``method`` on pool object ``index``; returns its record (no I/O).

    The episode runs through :func:`hiddenkin.envs.episode.run_episode` and ends at a fault,
    the step budget, or when the method is done. ``tracks`` replaces the simulated
    tracker's ``obs["tracks"]`` after the reset and after every step that did not fault
    (``tracker`` names it in the record)."""
    from hiddenkin.envs.episode import env_steps, run_episode

    t0 = time.perf_counter()
    ep_seed = episode_seed(env.pool[index].name, seed)
    obs, info = env.reset(seed=ep_seed, options={"object_index": index})
    obs = _first_cloud(env, obs)
    if tracks is not None:
        obs = _with_tracks(obs, tracks, tracks.start(env, np.random.default_rng([ep_seed, 2])))
        cloud = tracks.cloud() if callable(getattr(tracks, "cloud", None)) else None
        if cloud is not None:  # a source that sees the scene: its cloud, not the ray casts
            obs = {**obs, "pointcloud": cloud[0], "pointcloud_mask": cloud[1]}
    info_q = float(info["q"])
    jw = env.scene.joint_world()
    jt, ja, jp = int(jw.type), np.asarray(jw.axis, float), np.asarray(jw.pivot, float)
    revolute = jt == int(JointType.REVOLUTE)  # a pivot error means something only then
    # The method's stream is derived from the episode seed but differs from the env's.
    method.reset(env, obs, np.random.default_rng([ep_seed, 1]))
    per = {"type_probs": [], "entropy": [], "axis_err_deg": [], "pivot_err_cm": [], "q": []}
    truth: dict[str, torch.Tensor] = {}  # the true axis and pivot (1, 3), estimate's dtype
    env_step = env_steps(env)

    def step(action):
        s = env_step(action)
        if tracks is None or s.fault:
            return s
        return dataclasses.replace(s, obs=_with_tracks(s.obs, tracks, tracks.step(env)))

    def record(_t: int, s) -> None:
        est = method.estimate()
        if not truth:
            truth["axis"] = torch.as_tensor(ja[None], dtype=est.axis.dtype)
            truth["pivot"] = torch.as_tensor(jp[None], dtype=est.axis.dtype)
        ae, pe = _step_errors(est, truth["axis"], truth["pivot"])
        ro = method.readout()
        per["type_probs"].append([round(float(v), 4) for v in est.type_probs[0].tolist()])
        per["entropy"].append(None if ro.get("entropy") is None else round(ro["entropy"], 4))
        per["axis_err_deg"].append(round(ae, 3))
        per["pivot_err_cm"].append(round(pe, 3) if revolute else None)
        per["q"].append(None if s.fault else round(s.q, 5))

    ep = run_episode(
        step,
        method.act,
        env.config.episode_length,
        obs=obs,
        stop=lambda _s: method.done,
        observers=(record,),
    )
    if not ep.fault and hasattr(method, "observe"):
        method.observe(ep.obs)  # the last frame
    est = method.estimate()
    m = episode_metrics(est, jt, ja, jp)
    if all(v is None for v in per["entropy"]):
        per["entropy"] = None
    if jt != int(JointType.REVOLUTE):
        per["pivot_err_cm"] = None
    stage_ms = getattr(tracks, "ms", None)  # a stream's per-frame stage times
    if stage_ms:
        per["ms"] = [{k: round(float(v), 3) for k, v in d.items()} for d in stage_ms]
    return {
        "object": env.scene.obj.name,
        "index": index,
        "seed": int(seed),
        "method": method.name,
        "true": {"type": JointType(jt).name.lower(), "axis": ja.tolist(), "pivot": jp.tolist()},
        "estimate": estimate_json(est),
        **m,
        "opening": None if math.isnan(ep.opening) else ep.opening,
        "moved": part_moved(jt, [info_q, *per["q"]]),
        "status": _status(method),
        "success": ep.success,
        "fault": ep.fault,
        "phase": method.readout().get("phase", ""),
        "retries": int(getattr(method, "retries", 0)),
        "steps": ep.steps,
        "wall_s": round(time.perf_counter() - t0, 3),
        "tracker": tracker,
        "per_step": per,
    }


def run_estimation(
    method_name: str,
    split: str,
    kind: str,
    seed: int,
    limit: int | None = None,
    out_dir: str | Path = "runs/estimation",
    robot: str = "gripper",
    steps: int = 80,
    method_kw: dict[str, Any] | None = None,
    progress: Callable[[int, int, dict | None], None] | None = None,
    objects: list | None = None,
    tracker: str = "sim",
    track_source: Callable[[], TrackSource] | None = None,
    row: str | None = None,
) -> Path:
    """Run every object of a split through the env with one method; resume if possible.

    Args:
        method_name: one of ``hiddenkin.baselines.registry.METHODS``.
        split: ``"train"``, ``"val"`` or ``"riddle"``.
        kind: ``"door"`` or ``"drawer"``.
        seed: evaluation seed (episode randomisation and the method's randomness).
        limit: first ``limit`` objects of the split only.
        out_dir: folder of the JSONL files (created).
        robot: ``"gripper"`` or ``"franka"``.
        steps: control-step budget per episode.
        method_kw: config fields of the method.
        progress: called after each episode with ``(done, total, record or None)``
            (``None`` for the episodes found already written).
        objects: explicit objects instead of the split's (tests).
        tracker: :data:`TRACKERS`; ``"sim"`` keeps the simulated point tracker.
        track_source: makes the :class:`TrackSource` of a tracker but ``"sim"`` (one per
            run, reused across its episodes).
        row: the name the records carry as ``method`` (default ``method_name``; the
            manipulation table's row, e.g. ``flow-following`` for the method ``ours``). The
            JSONL file stays named by ``method_name``.

    Returns:
        The JSONL path (``<method>_<split>_<kind>_s<seed>.jsonl``, ``..._icp.jsonl``).

    Raises:
        ValueError: an unknown ``tracker``, or one but ``"sim"`` without ``track_source``.
    """
    from hiddenkin.baselines.registry import make_method

    cfg = HarnessConfig(steps=steps, robot=robot, tracker=tracker)
    if tracker != "sim" and track_source is None:
        raise ValueError(
            f"--tracker {tracker} needs a track source (run_estimation(track_source=...))"
        )
    method = make_method(method_name, **(method_kw or {}))
    objs = objects if objects is not None else split_objects(split, kind, limit)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    path = jsonl_path(out, method_name, split, kind, seed, tracker)
    repair_jsonl(path)
    done = {r["object"] for r in read_jsonl(path)}
    todo = [i for i, o in enumerate(objs) if o.name not in done]
    total = len(objs)
    finished = total - len(todo)
    if progress is not None and finished:
        progress(finished, total, None)
    if not todo:
        return path
    env = _make_env(objs, cfg)
    source = track_source() if tracker != "sim" else None
    try:
        for i in todo:
            rec = estimation_episode(env, method, i, seed, source, tracker)
            rec.update(split=split, kind=kind, method=row or method_name, robot=robot)
            append_jsonl(path, rec)
            finished += 1
            if progress is not None:
                progress(finished, total, rec)
    finally:
        if source is not None:
            source.close()
        env.close()
    return path
