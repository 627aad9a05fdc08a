"""``hiddenkin replay``: rerun a recorded run folder and check its commands bit for bit.

:func:`hiddenkin.deploy.record.replay` runs the recorded frames and proprioception through
a fresh :class:`hiddenkin.deploy.Deployment` with the recorded settings and checkpoint;
the command exits 0 when every step's command is identical, 1 naming the first step that
differs (docs/deploy.md).
"""

from __future__ import annotations

import argparse
import sys

__all__ = ["register"]


def _replay(args: argparse.Namespace) -> int:
    from hiddenkin.deploy.record import replay

    res = replay(args.run, checkpoint=args.checkpoint)
    if res.identical:
        print(f"{args.run}: {res.line()}")
        return 0
    print(f"hiddenkin replay: {args.run}: {res.line()}", file=sys.stderr)
    return 1


def register(subparsers) -> None:
    """Add the ``replay`` command."""
    p = subparsers.add_parser(
        "replay", help="rerun a recorded robot run (RUN/) and check its commands bit for bit"
    )
    p.add_argument("run", metavar="RUN", help="the run folder a RunRecorder wrote")
    p.add_argument(
        "--checkpoint",
        default=None,
        metavar="PATH",
        help="the policy to replay with (default: the recorded path; its SHA-256 must match)",
    )
    p.set_defaults(func=_replay)
