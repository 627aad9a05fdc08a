"""``hiddenkin open OBJECT --joint J``: does a method open *my* object?

The object is a user's MJCF file or URDF folder (:mod:`hiddenkin.assets.user`). Each seed
is one episode of the benchmark's task on it, through the same paths as the manipulation
table: the non-learned rows (``expert``, ``flow-following``, ``wang``, ``hsaur``, ``akm``)
through the estimation harness (:func:`hiddenkin.eval.harness.estimation_episode`), the
learned ``ours`` (the shipped checkpoint unless ``--checkpoint``) through
:func:`hiddenkin.eval.manipulation.run_learned`. Episode ``s`` is seeded by the object's
name and ``s`` (:func:`hiddenkin.eval.harness.episode_seed`).

The report folder (written at the end, into a temporary sibling first, so a failed run
leaves nothing half written):

- ``opening.png`` / ``opening.csv``: the opening ``q(t)`` of every seed with the success
  line;
- ``cloud_s<seed>.png``: the first and the last point clouds (target part in red) with the
  flow on the part (arrows): the method's belief's at the episode's end where it keeps one
  (``flow-following``), else that of its final joint estimate;
- ``summary.json``: the object (joint, handle and how it was found, range, success line,
  placement notes), one record per seed and the estimation summary (type accuracy,
  ASR_10 / ASR_20 as ``hiddenkin eval estimation`` computes them).

``--json`` prints one JSON line per seed (:data:`JSON_KEYS`).
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import sys
import tempfile
import time
from pathlib import Path
from typing import Any, TextIO

import numpy as np

__all__ = ["METHODS", "JSON_KEYS", "register", "run_open"]

METHODS = ("ours", "flow-following", "wang", "hsaur", "akm", "expert")
"""``--method`` choices: the learned student, then the manipulation table's non-learned
rows."""

JSON_KEYS = (
    "object",
    "joint",
    "method",
    "seed",
    "success",
    "opening",
    "opening_range",
    "type",
    "type_probs",
    "axis",
    "pivot",
    "status",
    "steps",
)
"""Fields of a ``--json`` line (``axis`` and ``pivot``: the final estimate, world frame)."""


class _Capture:
    """A method that keeps the first observation's cloud (what its prior saw)."""

    def __init__(self, method):
        self._m = method
        self.first: tuple[np.ndarray, np.ndarray] | None = None

    def reset(self, env, obs, rng):
        self.first = (np.array(obs["pointcloud"]), np.array(obs["pointcloud_mask"]))
        return self._m.reset(env, obs, rng)

    def __getattr__(self, name: str):
        return getattr(self._m, name)


def _scripted_episode(obj, row: str, seed: int, steps: int, robot: str) -> dict:
    """One episode of a non-learned row; its harness record plus the two clouds."""
    from hiddenkin.baselines.registry import make_method
    from hiddenkin.eval.harness import HarnessConfig, _make_env, estimation_episode
    from hiddenkin.eval.rows import harness_method

    env = _make_env([obj], HarnessConfig(steps=steps, robot=robot))
    try:
        method = _Capture(make_method(harness_method(row)))
        rec = estimation_episode(env, method, 0, seed)
        rec["method"] = row
        last = env.render_pointcloud(np.random.default_rng(seed))
        rec["_clouds"] = {0: method.first, int(rec["steps"]): last}
        belief = getattr(method._m, "belief", None)
        if callable(getattr(belief, "flow", None)):  # the method's own belief, at its end
            rec["_flows"] = {
                t: belief.flow(c[0][np.asarray(c[1]).astype(bool), :3][None].astype(np.float64))[
                    0
                ].numpy()
                for t, c in rec["_clouds"].items()
                if c is not None and np.asarray(c[1]).any()
            }
    finally:
        env.close()
    return rec


def _learned_episodes(obj, seeds: int, steps: int, robot: str, checkpoint: str) -> list[dict]:
    """The learned student's episodes (``run_learned``'s records), with the first cloud
    and the part at its final opening (the robot at home: the episode ran elsewhere)."""
    from hiddenkin.eval.harness import read_jsonl
    from hiddenkin.eval.manipulation import run_learned

    with tempfile.TemporaryDirectory(prefix="hiddenkin-open-") as tmp:
        recs = []
        for s in range(seeds):
            path = run_learned(
                "ours", checkpoint, "own", obj.kind, s, None, tmp, robot, steps, objects=[obj]
            )
            recs += [dict(r, status=None) for r in read_jsonl(path)]
    for r in recs:
        r["_clouds"] = _replayed_clouds(obj, r, robot)
    return recs


def _replayed_clouds(obj, rec: dict, robot: str) -> dict:
    """The episode's first cloud and one with the part at the final opening."""
    from hiddenkin.envs.config import OpenPartConfig
    from hiddenkin.envs.task import OpenPartEnv
    from hiddenkin.eval.harness import episode_seed

    env = OpenPartEnv(OpenPartConfig(robot=robot, objects=(obj,), obs_mode="state"))
    try:
        env.reset(seed=episode_seed(obj.name, rec["seed"]), options={"object_index": 0})
        first = env.render_pointcloud(env.np_random)
        q = rec.get("opening")
        if q is not None:
            sc = env.scene
            sc.data.qpos[sc.target_qpos_adr] = float(np.clip(q, obj.joint.lower, obj.joint.upper))
            sc.forward()
        return {0: first, int(rec["steps"]): env.render_pointcloud(env.np_random)}
    finally:
        env.close()


def _flow(points: np.ndarray, est: dict) -> np.ndarray:
    """``(P, 3)`` unit flow of the estimated joint at ``points`` (revolute: tangent about
    the axis through the pivot; prismatic: the axis)."""
    axis = np.asarray(est["axis"], float)
    axis = axis / max(np.linalg.norm(axis), 1e-9)
    if est["type"] == "revolute":
        f = np.cross(axis, points - np.asarray(est["pivot"], float))
    else:
        f = np.broadcast_to(axis, points.shape).copy()
    n = np.linalg.norm(f, axis=1, keepdims=True)
    return f / np.maximum(n, 1e-9)


def _plot_clouds(rec: dict, obj, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    clouds = rec["_clouds"]
    steps = sorted(t for t, c in clouds.items() if c is not None)
    fig = plt.figure(figsize=(5.2 * len(steps), 4.6))
    est = rec["estimate"]
    for i, t in enumerate(steps):
        cloud, mask = clouds[t]
        m = np.asarray(mask).astype(bool)
        ax = fig.add_subplot(1, len(steps), i + 1, projection="3d")
        ax.scatter(*cloud[~m, :3].T, c=np.clip(cloud[~m, 3:], 0, 1), s=1.5, depthshade=False)
        ax.scatter(*cloud[m, :3].T, c="red", s=2.0, depthshade=False, label="target part")
        part = cloud[m, :3]
        if len(part):
            every = max(1, len(part) // 40)
            sel = part[::every]
            if t in rec.get("_flows", {}):  # the belief's flow, scaled to its largest arrow
                f = rec["_flows"][t][::every]
                f = f / max(float(np.linalg.norm(f, axis=1).max()), 1e-9) * 0.08
                what = "belief's flow"
            else:
                f, what = _flow(sel, est) * 0.06, f"flow of the estimate ({est['type']})"
            ax.quiver(*sel.T, *f.T, color="blue", lw=0.8, label=what)
        q = rec["per_step"]["q"]
        qt = 0.0 if t == 0 or not q else (q[min(t, len(q)) - 1] or float("nan"))
        ax.set_title(f"{obj.name} seed {rec['seed']}  t={t}  q={qt:.2f}", fontsize=9)
        ax.set_box_aspect(np.maximum(np.ptp(cloud[:, :3], axis=0), 1e-3))
        ax.view_init(elev=25, azim=200)
        ax.legend(loc="upper left", fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


def _plot_opening(recs: list[dict], obj, path: Path) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rev = obj.kind == "door"
    fig, ax = plt.subplots(figsize=(5.5, 3.6))
    for r in recs:
        q = [np.nan if v is None else v for v in r["per_step"]["q"]]
        ax.plot(np.arange(len(q) + 1), [0.0, *q], lw=1.8, label=f"seed {r['seed']}")
    ax.axhline(obj.params["success_threshold"], ls="--", c="gray", label="success")
    ax.set_xlabel("control step")
    ax.set_ylabel("opening (rad)" if rev else "opening (m)")
    ok = sum(bool(r["success"]) for r in recs)
    ax.set_title(f"{obj.name}: {recs[0]['method']}, {ok}/{len(recs)} opened", fontsize=9)
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _write_csv(recs: list[dict], path: Path) -> Path:
    n = max(len(r["per_step"]["q"]) for r in recs)
    with open(path, "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["step", *[f"seed{r['seed']}" for r in recs]])
        w.writerow([0, *[0.0 for _ in recs]])
        for t in range(n):
            row = []
            for r in recs:
                q = r["per_step"]["q"]
                row.append("" if t >= len(q) or q[t] is None else q[t])
            w.writerow([t + 1, *row])
    return path


def json_line(rec: dict, obj) -> dict:
    """The ``--json`` fields of an episode record."""
    est = rec["estimate"]
    return {
        "object": obj.name,
        "joint": obj.params["joint"],
        "method": rec["method"],
        "seed": int(rec["seed"]),
        "success": bool(rec["success"]),
        "opening": rec["opening"],
        "opening_range": obj.params["opening_range"],
        "type": est["type"],
        "type_probs": est["type_probs"],
        "axis": est["axis"],
        "pivot": est["pivot"],
        "status": rec.get("status"),
        "steps": int(rec["steps"]),
    }


def object_summary(obj) -> dict:
    """What ``summary.json`` says about the object."""
    p = obj.params
    return {
        "name": obj.name,
        "source": p["source"],
        "joint": p["joint"],
        "type": obj.joint.type.name.lower(),
        "handle": p["handle"] or "(edge of the front)",
        "handle_how": p["handle_how"],
        "handle_kind": obj.handle.kind,
        "open_direction": p["open_direction"],
        "opening_range": p["opening_range"],
        "success_threshold": p["success_threshold"],
        "pose": p["pose"],
        "notes": p["notes"],
        "true_axis": [float(v) for v in obj.joint.axis],
        "true_pivot": [float(v) for v in obj.joint.pivot],
    }


def estimation_summary(recs: list[dict]) -> dict:
    """Type accuracy and ASR_10 / ASR_20 of episode records (shares, as the estimation
    table reports them)."""
    n = len(recs)

    def share(k: str) -> float | None:
        vals = [bool(r[k]) for r in recs if r.get(k) is not None]
        return round(sum(vals) / len(vals), 4) if vals else None

    return {
        "episodes": n,
        "success_rate": share("success"),
        "type_accuracy": share("type_correct"),
        "asr10": share("asr10"),
        "asr20": share("asr20"),
    }


def _publish(tmp: Path, out: Path) -> None:
    """Move the finished files of ``tmp`` into ``out`` (created)."""
    out.mkdir(parents=True, exist_ok=True)
    for f in sorted(tmp.iterdir()):
        f.replace(out / f.name)
    tmp.rmdir()


def run_open(
    obj,
    method: str = "ours",
    seeds: int = 1,
    steps: int = 200,
    out: str | Path | None = "runs/open",
    robot: str = "franka",
    checkpoint: str | None = None,
    rerun: str | Path | None = None,
    stream: TextIO | None = None,
) -> dict[str, Any]:
    """Open a user object with one method, ``seeds`` episodes; write the report.

    Args:
        obj: the object (:func:`hiddenkin.assets.user.load_user_object`).
        method: one of :data:`METHODS`.
        seeds: episodes (evaluation seeds ``0 .. seeds - 1``).
        steps: control-step budget per episode.
        out: report folder (``None``: nothing written).
        robot: ``"franka"``, ``"gripper"`` or an arm (:func:`hiddenkin.sim.robots.robot_spec`;
            the shipped student is a Franka one).
        checkpoint: the learned student (``ours``; default the shipped one).
        rerun: also write a Rerun recording (``FILE.rrd``) of each seed's two clouds.
        stream: progress lines (``None``: quiet).

    Returns:
        The summary (what ``summary.json`` holds) with ``records`` (``--json`` lines).
    """
    if method not in METHODS:
        raise ValueError(f"unknown --method {method!r}; choose from {', '.join(METHODS)}")
    if seeds < 1 or steps < 1:
        raise ValueError(f"--seeds and --steps must be >= 1, got {seeds} and {steps}")
    if checkpoint is not None and method != "ours":
        raise ValueError(f"--checkpoint is for --method ours, not {method!r}")
    recording = None
    if rerun is not None:  # first: a missing rerun-sdk fails before any episode
        from hiddenkin.perception.viz import open_recording

        recording = open_recording(rerun, name="hiddenkin open")
    t0 = time.perf_counter()

    def say(msg: str) -> None:
        if stream is not None:
            print(f"[open {time.perf_counter() - t0:5.1f}s] {msg}", file=stream, flush=True)

    p = obj.params
    say(
        f"{obj.name}: {obj.joint.type.name.lower()} joint {p['joint']!r}, handle "
        f"{p['handle_how']}; success at {p['success_threshold']:.3f} "
        f"{'rad' if obj.kind == 'door' else 'm'}"
    )
    for note in p["notes"]:
        say(note)
    if method == "ours":
        if checkpoint is None:
            from hiddenkin.learning.policy import shipped_policy_path

            checkpoint = str(shipped_policy_path())
        recs = _learned_episodes(obj, seeds, steps, robot, checkpoint)
    else:
        recs = [_scripted_episode(obj, method, s, steps, robot) for s in range(seeds)]
    for r in recs:
        say(
            f"seed {r['seed']}: success={r['success']} opening={r['opening']} "
            f"({r['steps']} steps, estimate {r['estimate']['type']})"
        )
    lines = [json_line(r, obj) for r in recs]
    summary: dict[str, Any] = {
        "object": object_summary(obj),
        "method": method,
        "robot": robot,
        "steps": steps,
        "checkpoint": checkpoint,
        "estimation": estimation_summary(recs),
        "records": lines,
        "episode_wall_s": [r.get("wall_s") for r in recs],
        "wall_s": round(time.perf_counter() - t0, 2),
    }
    if out is not None:
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}-", dir=out.parent))
        try:
            files = [_plot_opening(recs, obj, tmp / "opening.png")]
            files.append(_write_csv(recs, tmp / "opening.csv"))
            files += [_plot_clouds(r, obj, tmp / f"cloud_s{r['seed']}.png") for r in recs]
            summary["files"] = [f.name for f in files] + ["summary.json"]
            (tmp / "summary.json").write_text(json.dumps(summary, indent=1))
            _publish(tmp, out)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
        say(f"report: {out} ({', '.join(summary['files'])})")
    if recording is not None:
        for r in recs:
            recording.prefix = f"seed{r['seed']}/"
            for t, c in sorted(r["_clouds"].items()):
                if c is not None:
                    recording.log_env_cloud(t, c[0], c[1])
        recording.close()
        say(f"Rerun recording: {recording.path} (view with `rerun {recording.path}`)")
    return summary


def _open(args: argparse.Namespace) -> int:
    import torch

    from hiddenkin.assets.user import load_user_object, parse_pose
    from hiddenkin.commands.argtypes import robot_from_args

    args.robot = robot_from_args(args)
    torch.set_num_threads(1)  # as eval manipulation: the simulation and torch share cores

    pose = parse_pose(args.pose) if args.pose is not None else None
    obj = load_user_object(
        args.object,
        args.joint,
        args.handle,
        open_direction=args.open_direction,
        pose=pose,
        hold_others=not args.loose_joints,
    )
    summary = run_open(
        obj,
        method=args.method,
        seeds=args.seeds,
        steps=args.steps,
        out=args.out,
        robot=args.robot,
        checkpoint=args.checkpoint,
        rerun=args.rerun,
        stream=sys.stderr if args.json else sys.stdout,
    )
    if args.json:
        for line in summary["records"]:
            print(json.dumps(line))
    else:
        e = summary["estimation"]
        print(
            f"{obj.name}: {args.method} opened {sum(r['success'] for r in summary['records'])}"
            f"/{e['episodes']}; type accuracy {e['type_accuracy']}, ASR_10 {e['asr10']}"
        )
    return 0


def _direction(text: str) -> int:
    if text not in ("+1", "1", "-1"):
        raise argparse.ArgumentTypeError(f"must be +1 or -1, got {text!r}")
    return int(text)


def register(subparsers) -> None:
    """Add ``open`` to the ``hiddenkin`` command line."""
    from hiddenkin.commands.argtypes import add_robot_flags

    p = subparsers.add_parser(
        "open",
        help="open your own object (MJCF file or URDF folder) with a method; write a report",
        description="Load an MJCF file or URDF folder, place it in front of the robot and "
        "open its target joint with a method, one episode per seed; write the opening "
        "curve, point-cloud snapshots with the estimated flow and summary.json.",
    )
    p.add_argument("object", help="an MJCF .xml file, a .urdf file or a URDF folder")
    p.add_argument("--joint", required=True, help="the target joint (a hinge or a slide)")
    p.add_argument(
        "--handle",
        default=None,
        help="a body or geom of the target's subtree to grasp (default: found automatically)",
    )
    p.add_argument("--method", choices=METHODS, default="ours")
    p.add_argument(
        "--checkpoint", default=None, help="the student for --method ours (default: shipped)"
    )
    p.add_argument("--seeds", type=int, default=1, help="episodes (seeds 0..N-1)")
    p.add_argument("--steps", type=int, default=200, help="control steps per episode")
    p.add_argument("--out", default="runs/open", help="report folder (default runs/open)")
    add_robot_flags(p, "franka")
    p.add_argument(
        "--open-direction",
        type=_direction,
        default=None,
        metavar="+1|-1",
        help="which sign of the joint opens (default: the larger side of its range)",
    )
    p.add_argument(
        "--pose",
        default=None,
        metavar="X,Y,Z,YAW",
        help="world pose of the file's frame (m, rad; default: automatic, in front of "
        "the robot with the handle in reach)",
    )
    p.add_argument(
        "--loose-joints",
        action="store_true",
        help="keep the file's other joints movable (default: frozen where the file has them)",
    )
    p.add_argument("--json", action="store_true", help="print one JSON line per seed")
    p.add_argument(
        "--rerun",
        default=None,
        metavar="FILE.rrd",
        help="also write a Rerun recording of the clouds (needs pip install 'hiddenkin[viz]')",
    )
    p.set_defaults(func=_open)
