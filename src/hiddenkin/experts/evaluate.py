"""Success rate of the scripted expert on a benchmark split.

Usage::

    python -m hiddenkin.experts.evaluate --split train_door --robot gripper --limit 40

Prints one line per object (progress) and the success rate; writes a JSON with the
per-object results and a PNG of the final openings next to it.

With ``--teacher`` it compares the state teacher (actions clipped to bounded deltas, and
unclipped) with the scripted expert, from the episode's own start and from perturbed
starts (``hiddenkin.experts.perturb``), and writes the JSON only::

    python -m hiddenkin.experts.evaluate --teacher --split val_door --robot franka --limit 20
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
import time
from pathlib import Path

import numpy as np

from hiddenkin import log_to_console
from hiddenkin.articulation.joints import JointType

__all__ = ["evaluate", "compare_teacher", "main"]

_log = logging.getLogger("hiddenkin.experts.evaluate")  # also as __main__ (python -m)


def evaluate(
    split: str, robot: str, limit: int | None = 40, max_steps: int = 300, verbose: bool = True
) -> dict:
    """Run the expert once per object of ``split`` (the first ``limit`` objects).

    Returns:
        ``dict(split, robot, n, successes, success_rate, mean_steps, seconds, objects)``
        where ``objects`` lists ``name, kind, handle, success, steps, q, fault, phase``.
    """
    from hiddenkin.assets import load_split
    from hiddenkin.experts.rollout import rollout
    from hiddenkin.experts.scripted import ScriptedExpert
    from hiddenkin.sim.scene import build_scene

    if limit is not None and limit < 1:
        raise ValueError(f"--limit must be >= 1, got {limit}")
    objs = load_split(split, limit=limit)
    rows = []
    t0 = time.perf_counter()
    for i, obj in enumerate(objs):
        scene = build_scene(obj, robot)  # type: ignore[arg-type]
        res = rollout(scene, ScriptedExpert(scene), max_steps)
        res.update(
            name=obj.name,
            kind=obj.kind,
            handle=obj.handle.kind,
            revolute=bool(obj.joint.type == JointType.REVOLUTE),
        )
        rows.append(res)
        if verbose:
            ok = sum(r["success"] for r in rows)
            _log.info(
                f"[{i + 1}/{len(objs)}] {obj.name:28s} {obj.handle.kind:5s} "
                f"{'ok  ' if res['success'] else 'FAIL'} q={res['q']:.3f} "
                f"steps={res['steps']:3d} | {ok}/{i + 1} | {time.perf_counter() - t0:.0f}s"
            )
    n = len(rows)
    succ = sum(r["success"] for r in rows)
    return dict(
        split=split,
        robot=robot,
        n=n,
        successes=succ,
        success_rate=succ / max(n, 1),
        mean_steps=float(np.mean([r["steps"] for r in rows])) if rows else 0.0,
        max_steps=max_steps,
        seconds=time.perf_counter() - t0,
        objects=rows,
    )


TEACHER_METHODS = ("scripted", "scripted_clipped", "teacher", "teacher_unclipped")
"""Methods compared by :func:`compare_teacher`: the scripted expert (its own absolute
targets, and clipped to bounded deltas of the hand pose: the student's action space), the
state teacher clipped the same way, and the state teacher unclipped."""


def compare_teacher(
    split: str,
    robot: str = "franka",
    limit: int | None = 20,
    starts: tuple[str, ...] | None = None,
    max_steps: int = 300,
    seed: int = 0,
    verbose: bool = True,
) -> dict:
    """State teacher vs scripted expert on the first ``limit`` objects of ``split``.

    Every method starts from the same state: the episode's own start (``"own"``) or a
    perturbed start drawn with the same seed (``hiddenkin.experts.perturb``).

    Args:
        split: split name.
        robot: ``"franka"`` or ``"gripper"``.
        limit: objects from the split's start.
        starts: ``"own"`` and/or perturbation names (default: all of them).
        max_steps: control steps per episode.
        seed: base seed of the perturbations.
        verbose: log one line per object and start (INFO, ``hiddenkin.experts.evaluate``).

    Returns:
        ``dict(split, robot, n, max_steps, seconds, summary, episodes)``: ``summary[start]
        [method]`` holds ``n, successes, success_rate, mean_steps`` (over that method's
        successes) and ``mean_steps_common`` (over the episodes every method solved);
        ``episodes`` lists ``name, start, method, success, steps, q, fault``.
    """
    from hiddenkin.assets import load_split
    from hiddenkin.experts.perturb import PERTURBATIONS, perturbed_start
    from hiddenkin.experts.rollout import rollout, teacher_rollout
    from hiddenkin.experts.scripted import ScriptedExpert
    from hiddenkin.experts.teacher import StateTeacher
    from hiddenkin.sim.scene import build_scene

    if limit is not None and limit < 1:
        raise ValueError(f"--limit must be >= 1, got {limit}")
    starts = tuple(starts) if starts else ("own", *PERTURBATIONS)
    bad = [k for k in starts if k != "own" and k not in PERTURBATIONS]
    if bad:
        raise ValueError(f"unknown start(s) {bad}; choose from {('own', *PERTURBATIONS)}")
    objs = load_split(split, limit=limit)
    episodes = []
    t0 = time.perf_counter()
    for i, obj in enumerate(objs):
        scene = build_scene(obj, robot)  # type: ignore[arg-type]
        for si, start in enumerate(starts):
            line = []
            for method in TEACHER_METHODS:
                if start == "own":
                    scene.reset()
                else:
                    rng = np.random.default_rng([seed, i, si])
                    perturbed_start(scene, start, rng)
                if method.startswith("scripted"):
                    clip = method == "scripted_clipped"
                    res = rollout(scene, ScriptedExpert(scene), max_steps, clip=clip)
                else:
                    res = teacher_rollout(
                        scene, StateTeacher(), max_steps, clip=method == "teacher"
                    )
                    res.pop("phases")
                res.update(name=obj.name, start=start, method=method)
                episodes.append(res)
                line.append(f"{'ok  ' if res['success'] else 'FAIL'} {res['steps']:3d}")
            if verbose:
                _log.info(
                    f"[{i + 1}/{len(objs)}] {obj.name:28s} {obj.handle.kind:5s} {start:19s} "
                    + " | ".join(line)
                    + f" | {time.perf_counter() - t0:.0f}s"
                )
    summary: dict = {}
    for start in starts:
        eps = [e for e in episodes if e["start"] == start]
        solved_by_all = {
            e["name"] for e in eps if all(x["success"] for x in eps if x["name"] == e["name"])
        }
        summary[start] = {}
        for method in TEACHER_METHODS:
            rows = [e for e in eps if e["method"] == method]
            ok = [e["steps"] for e in rows if e["success"]]
            common = [e["steps"] for e in rows if e["name"] in solved_by_all]
            summary[start][method] = dict(
                n=len(rows),
                successes=len(ok),
                success_rate=len(ok) / max(len(rows), 1),
                mean_steps=float(np.mean(ok)) if ok else float("nan"),
                mean_steps_common=float(np.mean(common)) if common else float("nan"),
            )
    return dict(
        split=split,
        robot=robot,
        n=len(objs),
        max_steps=max_steps,
        seconds=time.perf_counter() - t0,
        summary=summary,
        episodes=episodes,
    )


def format_comparison(result: dict) -> str:
    """A text table of :func:`compare_teacher`'s summary (one row per start)."""
    head = f"{result['split']} / {result['robot']} (n={result['n']}): success, mean steps"
    rows = [head, f"{'start':20s} " + " ".join(f"{m:>22s}" for m in TEACHER_METHODS)]
    for start, per in result["summary"].items():
        cells = [
            f"{s['successes']:3d}/{s['n']:<3d} {s['mean_steps']:5.1f} "
            f"({s['mean_steps_common']:5.1f})"
            for s in (per[m] for m in TEACHER_METHODS)
        ]
        rows.append(f"{start:20s} " + " ".join(f"{c:>22s}" for c in cells))
    return "\n".join(rows)


def _plot(result: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = result["objects"]
    q = np.array([r["q"] for r in rows])
    rev = np.array([r["revolute"] for r in rows])
    val = np.where(rev, np.degrees(q), q * 100)
    thr = np.where(rev, 30.0, 20.0)
    fig, ax = plt.subplots(figsize=(max(4, 0.18 * len(rows)), 3))
    ax.bar(np.arange(len(rows)), val, color=np.where(val > thr, "tab:green", "tab:red"))
    ax.step(np.arange(len(rows) + 1) - 0.5, np.append(thr, thr[-1:]), "k--", where="post")
    ax.set_xlabel("object")
    ax.set_ylabel("final opening (deg door / cm drawer)")
    ax.set_title(
        f"expert {result['robot']} on {result['split']}: "
        f"{result['successes']}/{result['n']} succeed"
    )
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m hiddenkin.experts.evaluate",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--split", default="train_door")
    p.add_argument("--robot", default="gripper", choices=["gripper", "franka"])
    p.add_argument("--limit", type=int, default=40, help="objects from the split's start")
    p.add_argument("--max-steps", type=int, default=300, help="control steps per episode")
    p.add_argument("--out", default=None, help="JSON path (default runs/expert/<split>_<robot>)")
    p.add_argument("--quiet", action="store_true")
    p.add_argument(
        "--teacher",
        action="store_true",
        help="compare the state teacher with the scripted expert (own and perturbed starts)",
    )
    p.add_argument(
        "--starts",
        default=None,
        help="with --teacher: comma-separated 'own' and perturbation names",
    )
    p.add_argument("--seed", type=int, default=0, help="with --teacher: perturbation seed")
    a = p.parse_args(argv)
    log_to_console()
    if a.teacher:
        return _main_teacher(a)
    try:
        res = evaluate(a.split, a.robot, a.limit, a.max_steps, verbose=not a.quiet)
    except ValueError as e:
        print(f"evaluate: error: {e}", file=sys.stderr)
        return 2
    out = Path(a.out or f"runs/expert/{a.split}_{a.robot}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    _plot(res, out.with_suffix(".png"))
    print(
        f"success rate {res['success_rate']:.3f} ({res['successes']}/{res['n']}) on "
        f"{a.split} with the {a.robot}; mean steps {res['mean_steps']:.0f}; wrote {out}"
    )
    return 0


def _main_teacher(a: argparse.Namespace) -> int:
    starts = tuple(a.starts.split(",")) if a.starts else None
    try:
        res = compare_teacher(
            a.split, a.robot, a.limit, starts, a.max_steps, a.seed, verbose=not a.quiet
        )
    except ValueError as e:
        print(f"evaluate: error: {e}", file=sys.stderr)
        return 2
    out = Path(a.out or f"runs/expert/teacher_{a.split}_{a.robot}.json")
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(json.dumps(res, indent=1))
    print(format_comparison(res))
    print(f"wrote {out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
