"""``hiddenkin expert-eval``: success rate of the scripted expert on a split.

Registered by ``hiddenkin.cli`` when this module is listed in its ``COMMAND_MODULES``;
``python -m hiddenkin.experts.evaluate`` offers the same without the CLI.
"""

from __future__ import annotations

import argparse


def _run(args: argparse.Namespace) -> int:
    from hiddenkin.experts.evaluate import main

    argv = [
        "--split",
        args.split,
        "--robot",
        args.robot,
        "--limit",
        str(args.limit),
        "--max-steps",
        str(args.max_steps),
    ]
    if args.out:
        argv += ["--out", args.out]
    if args.quiet:
        argv.append("--quiet")
    return main(argv)


def register(subparsers) -> None:
    """Add the ``expert-eval`` sub-command."""
    p = subparsers.add_parser("expert-eval", help="scripted expert success rate on a split")
    p.add_argument("--split", default="train_door")
    p.add_argument("--robot", default="gripper", choices=["gripper", "franka"])
    p.add_argument("--limit", type=int, default=40)
    p.add_argument("--max-steps", type=int, default=300)
    p.add_argument("--out", default=None)
    p.add_argument("--quiet", action="store_true")
    p.set_defaults(func=_run)
