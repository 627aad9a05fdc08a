"""Success rate of the scripted expert on a benchmark split.

Usage::

    python -m hiddenkin.experts.evaluate --split train_door --robot gripper --limit 40

Prints one line per object (progress) and the success rate; writes a JSON with the
per-object results and a PNG of the final openings next to it.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

from hiddenkin.articulation.joints import JointType

__all__ = ["evaluate", "main"]


def evaluate(
    split: str, robot: str, limit: int | None = 40, max_steps: int = 300, verbose: bool = True
) -> dict:
    """Run the expert once per object of ``split`` (the first ``limit`` objects).

    Returns:
        ``dict(split, robot, n, successes, success_rate, mean_steps, seconds, objects)``
        where ``objects`` lists ``name, kind, handle, success, steps, q, fault, phase``.
    """
    from hiddenkin.assets import load_split
    from hiddenkin.experts.scripted import ScriptedExpert, rollout
    from hiddenkin.sim.scene import build_scene

    if limit is not None and limit < 1:
        raise ValueError(f"--limit must be >= 1, got {limit}")
    objs = load_split(split, limit=limit)
    rows = []
    t0 = time.perf_counter()
    for i, obj in enumerate(objs):
        scene = build_scene(obj, robot)  # type: ignore[arg-type]
        res = rollout(scene, ScriptedExpert(scene), max_steps)
        res.update(name=obj.name, kind=obj.kind, handle=obj.handle.kind,
                   revolute=bool(obj.joint.type == JointType.REVOLUTE))
        rows.append(res)
        if verbose:
            ok = sum(r["success"] for r in rows)
            print(
                f"[{i + 1}/{len(objs)}] {obj.name:28s} {obj.handle.kind:5s} "
                f"{'ok  ' if res['success'] else 'FAIL'} q={res['q']:.3f} "
                f"steps={res['steps']:3d} | {ok}/{i + 1} | {time.perf_counter() - t0:.0f}s",
                flush=True,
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
    p = argparse.ArgumentParser(prog="python -m hiddenkin.experts.evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--split", default="train_door")
    p.add_argument("--robot", default="gripper", choices=["gripper", "franka"])
    p.add_argument("--limit", type=int, default=40, help="objects from the split's start")
    p.add_argument("--max-steps", type=int, default=300, help="control steps per episode")
    p.add_argument("--out", default=None, help="JSON path (default runs/expert/<split>_<robot>)")
    p.add_argument("--quiet", action="store_true")
    a = p.parse_args(argv)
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


if __name__ == "__main__":
    sys.exit(main())
