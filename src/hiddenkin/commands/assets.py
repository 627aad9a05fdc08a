"""``hiddenkin assets ...``: write benchmark objects to disk and look at them.

- ``hiddenkin assets generate --split NAME --out DIR [--limit N]`` writes one folder per
  object: ``object.xml`` (MJCF), ``urdf/`` (``mobility.urdf`` + ``meta.json``) and
  ``meta.json``; plus ``DIR/index.json`` listing the objects (and, with ``--preview N``,
  ``DIR/overview.png`` showing the first N objects closed and opened).
- ``hiddenkin assets show --split NAME --index I --out PNG [--open F]`` writes a picture
  of one object, closed and opened (for ArticuRiddle also the object it derives from).
- ``hiddenkin assets list --split NAME`` prints the ``(seed, kind, family)`` entries.
- ``hiddenkin assets stats --split NAME --out DIR`` writes ``stats.json`` and ``stats.png``
  (counts and distributions of the target parts).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

__all__ = ["register", "generate", "show", "list_split", "stats"]


def _progress(i: int, n: int, t0: float, label: str) -> None:
    el = time.monotonic() - t0
    eta = el / max(i, 1) * (n - i)
    width = 30
    filled = int(width * i / max(n, 1))
    sys.stderr.write(
        f"\r[{'#' * filled}{'.' * (width - filled)}] {i}/{n} "
        f"{el:5.1f}s eta {eta:5.1f}s {label[:40]:<40}"
    )
    if i == n:
        sys.stderr.write("\n")
    sys.stderr.flush()


def generate(args: argparse.Namespace) -> int:
    """Write every object of a split as MJCF, URDF folder and metadata."""
    from hiddenkin.assets.io import object_meta, to_mjcf, to_urdf
    from hiddenkin.assets.splits import load_split

    out = Path(args.out)
    objs = load_split(args.split, args.limit)
    out.mkdir(parents=True, exist_ok=True)
    index = []
    t0 = time.monotonic()
    for i, obj in enumerate(objs):
        folder = out / obj.name
        to_mjcf(obj, folder / "object.xml")
        to_urdf(obj, folder / "urdf")
        meta = object_meta(obj)
        (folder / "meta.json").write_text(json.dumps(meta, indent=1))
        index.append(
            {
                "name": obj.name,
                "kind": obj.kind,
                "family": obj.family,
                "joint": meta["joint"]["type"],
                "edit": (obj.params.get("edit") or {}).get("kind"),
            }
        )
        if not args.quiet:
            _progress(i + 1, len(objs), t0, obj.name)
    (out / "index.json").write_text(json.dumps({"split": args.split, "objects": index}, indent=1))
    print(f"wrote {len(objs)} objects of {args.split} to {out}")
    if args.preview and objs:
        from hiddenkin.assets.render import contact_sheet

        try:
            sheet = contact_sheet(objs[: args.preview], out / "overview.png")
        except Exception as e:  # no OpenGL context: the files are written all the same
            print(f"no overview picture ({type(e).__name__}: {e})", file=sys.stderr)
        else:
            print(f"wrote {sheet}")
    return 0


def show(args: argparse.Namespace) -> int:
    """Write a PNG of one object of a split."""
    import numpy as np

    from hiddenkin.assets.render import plot_object, render_object
    from hiddenkin.assets.splits import SPLIT_SIZES, load_split

    n = SPLIT_SIZES[args.split] if args.split in SPLIT_SIZES else 0
    if not 0 <= args.index < max(n, 1) or n == 0:
        raise ValueError(f"--index must be in 0..{n - 1} for split {args.split!r}")
    if not 0.0 <= args.open <= 1.0:
        raise ValueError("--open must be a fraction of the joint range in [0, 1]")
    if args.split == "riddle":
        from hiddenkin.assets.riddle import riddle_pairs

        original, obj = riddle_pairs(args.index + 1)[args.index]
        objs = [obj, original]
    else:
        objs = [load_split(args.split, args.index + 1)[args.index]]
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    if args.backend != "matplotlib":
        try:
            rows = [
                np.concatenate(
                    [render_object(o, 0.0, 480, 400), render_object(o, args.open, 480, 400)], 1
                )
                for o in objs
            ]
        except Exception as e:  # no OpenGL context
            if args.backend == "mujoco":
                raise
            print(
                f"offscreen rendering unavailable ({type(e).__name__}); using matplotlib",
                file=sys.stderr,
            )
        else:
            import matplotlib.image

            matplotlib.image.imsave(out, np.concatenate(rows, 0))
            print(f"wrote {out} ({objs[0].name}{', with its original' if len(objs) > 1 else ''})")
            return 0
    plot_object(objs[0], out, args.open)
    print(f"wrote {out} ({objs[0].name}, matplotlib)")
    return 0


def list_split(args: argparse.Namespace) -> int:
    """Print the entries of a split, one JSON line each."""
    from hiddenkin.assets.splits import split_entries

    for seed, kind, family in split_entries(args.split):
        print(json.dumps({"seed": seed, "kind": kind, "family": family}))
    return 0


def stats(args: argparse.Namespace) -> int:
    """Write a split's statistics as JSON and PNG."""
    from hiddenkin.assets.splits import load_split
    from hiddenkin.assets.stats import plot_stats, split_stats

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    st = split_stats(load_split(args.split, args.limit))
    (out / "stats.json").write_text(json.dumps(st, indent=1))
    plot_stats(st, out / "stats.png", args.split)
    print(
        json.dumps(
            {
                k: st[k]
                for k in ("objects", "families", "looks", "joint_types", "handle_kinds", "edits")
            }
        )
    )
    print(f"wrote {out / 'stats.json'} and {out / 'stats.png'}")
    return 0


def robot(args: argparse.Namespace) -> int:
    """Write a builtin arm's MJCF (``--name ur6 --out DIR``), or check an arm's file
    (``--check PATH.xml``): print the robot string and what was read off it, with the
    ``ee`` site's ready pose in the arm's frame (the Franka's: about ``(0.75, 0, 0.7)``
    from the base, approach ``+x``, closing ``-y``)."""
    from hiddenkin.commands.argtypes import robot_from_args
    from hiddenkin.sim.arm import arm_plan
    from hiddenkin.sim.ur6 import write_ur6

    if args.check is None:
        if args.out is None:
            raise ValueError("assets robot: give --out DIR (to write ur6.xml) or --check PATH.xml")
        path = write_ur6(args.out)
        print(
            f"wrote {path}; use it as --robot {path} --ee-site ee --gripper-actuators "
            "finger0,finger1 (the same robot as --robot ur6)"
        )
        return 0
    import mujoco
    import numpy as np

    args.robot = args.check
    spec = robot_from_args(args)
    plan = arm_plan(spec)
    # the ready pose in the arm's own frame: z must be the approach, y the closing axis
    m = plan.source.load().compile()
    d = mujoco.MjData(m)
    for j, q in zip(plan.arm_joints, plan.home, strict=True):
        d.qpos[m.jnt_qposadr[mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_JOINT, j)]] = q
    mujoco.mj_kinematics(m, d)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, plan.source.ee_site)
    rot = d.site_xmat[sid].reshape(3, 3)
    print(
        json.dumps(
            {
                "robot": spec,
                "ee_site": plan.source.ee_site,
                "arm_joints": list(plan.arm_joints),
                "servos_added": [
                    j for j, a in zip(plan.arm_joints, plan.arm_actuators, strict=True) if a is None
                ],
                "gripper_actuators": list(plan.gripper),
                "finger_joints": list(plan.finger_joints),
                "ready_q": [round(float(q), 5) for q in plan.home],
                "mount_height": plan.mount_height,
                "ready_ee_pos": np.round(d.site_xpos[sid], 4).tolist(),
                "ready_approach": np.round(rot[:, 2], 3).tolist(),
                "ready_closing": np.round(rot[:, 1], 3).tolist(),
            },
            indent=1,
        )
    )
    return 0


def register(subparsers) -> None:
    """Add the ``assets`` command group."""
    from hiddenkin.assets.splits import split_names

    p = subparsers.add_parser("assets", help="benchmark objects: generate, show, list")
    sub = p.add_subparsers(dest="assets_command", metavar="ACTION")
    g = sub.add_parser("generate", help="write a split's objects (MJCF, URDF, meta.json)")
    g.add_argument("--split", required=True, choices=split_names())
    g.add_argument("--out", required=True, help="output folder")
    g.add_argument("--limit", type=int, default=None, help="only the first N objects")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument(
        "--preview",
        type=int,
        default=0,
        metavar="N",
        help="also render the first N objects into DIR/overview.png",
    )
    g.set_defaults(func=generate)
    s = sub.add_parser("show", help="picture of one object (PNG)")
    s.add_argument("--split", required=True, choices=split_names())
    s.add_argument("--index", type=int, required=True)
    s.add_argument("--out", required=True, help="output PNG")
    s.add_argument(
        "--open",
        type=float,
        default=0.6,
        help="opening of the second view, fraction of the joint range",
    )
    s.add_argument("--backend", choices=["auto", "mujoco", "matplotlib"], default="auto")
    s.set_defaults(func=show)
    ls = sub.add_parser("list", help="print a split's (seed, kind, family) entries")
    ls.add_argument("--split", required=True, choices=split_names())
    ls.set_defaults(func=list_split)
    t = sub.add_parser("stats", help="counts and distributions of a split (JSON + PNG)")
    t.add_argument("--split", required=True, choices=split_names())
    t.add_argument("--out", required=True, help="output folder")
    t.add_argument("--limit", type=int, default=None, help="only the first N objects")
    t.set_defaults(func=stats)
    r = sub.add_parser(
        "robot", help="write the ur6 arm's MJCF, or check an arm's file (docs/robots.md)"
    )
    r.add_argument("--name", choices=["ur6"], default="ur6", help="the builtin arm to write")
    r.add_argument("--out", default=None, help="folder to write ur6.xml into")
    r.add_argument("--check", default=None, metavar="PATH.xml", help="an arm's file to check")
    r.add_argument("--ee-site", default=None, metavar="SITE", help="with --check: its ee site")
    r.add_argument(
        "--gripper-actuators", default=None, metavar="A[,B]", help="with --check: its gripper"
    )
    r.set_defaults(func=robot)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
