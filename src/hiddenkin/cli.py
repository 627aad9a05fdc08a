"""The ``hiddenkin`` command line: one entry point, thin over importable functions.

The command modules live in :mod:`hiddenkin.commands` (the application layer, one module
per library package, and ``train`` for the learned policy); each has a
``register(subparsers)`` function, and sub-commands set ``func`` on their parser. Modules
are imported only when present, so the articulation core works without the simulator.

``COMMANDS`` lists the sub-commands of those modules with their one-line help, so that
``hiddenkin --help`` (and a mistyped command) answers without importing any of them (they
import torch and MuJoCo: seconds), and ``hiddenkin CMD`` imports only the module of CMD.
A module in ``COMMAND_MODULES`` whose commands are not listed is imported on every call
that names no listed command; ``tests/test_bad_input.py`` checks the listing against what
the modules register.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from hiddenkin import log_to_console

COMMAND_MODULES = (
    "hiddenkin.commands.articulation",
    "hiddenkin.commands.assets",
    "hiddenkin.commands.envs",
    "hiddenkin.commands.experts",
    "hiddenkin.commands.priors",
    "hiddenkin.commands.eval",
    "hiddenkin.commands.perception",
    "hiddenkin.commands.train",
    "hiddenkin.commands.own_object",
    "hiddenkin.commands.deploy",
)

COMMANDS = {
    "estimate": (
        "hiddenkin.commands.articulation",
        "estimate the joint of a part from recorded point tracks (TRACKS.npz)",
    ),
    "synth-tracks": ("hiddenkin.commands.articulation", "write synthetic tracks of a moving panel"),
    "assets": ("hiddenkin.commands.assets", "benchmark objects: generate, show, list"),
    "demo": (
        "hiddenkin.commands.envs",
        "open an ArticuRiddle joint-edit pair with the expert; write a report folder",
    ),
    "env": ("hiddenkin.commands.envs", "environment utilities"),
    "open": (
        "hiddenkin.commands.own_object",
        "open your own object (MJCF file or URDF folder) with a method; write a report",
    ),
    "expert-eval": ("hiddenkin.commands.experts", "scripted expert success rate on a split"),
    "prior": ("hiddenkin.commands.priors", "articulation priors: train, evaluate"),
    "eval": ("hiddenkin.commands.eval", "evaluation: the estimation table and its baselines"),
    "train": (
        "hiddenkin.commands.train",
        "train the point-cloud student: a named recipe (hiddenkin recipes), or flags",
    ),
    "recipes": ("hiddenkin.commands.train", "list the training recipes and their checkpoints"),
    "track": (
        "hiddenkin.commands.perception",
        "point tracks of the target part from an RGB-D sequence (folder or ROS bag)",
    ),
    "record": (
        "hiddenkin.commands.perception",
        "record simulated RGB-D sequences (scripted expert)",
    ),
    "replay": (
        "hiddenkin.commands.deploy",
        "rerun a recorded robot run (RUN/) and check its commands bit for bit",
    ),
}

# `hiddenkin bench TARGET` dispatches to `module:function(args) -> dict`.
BENCH_TARGETS = {
    "belief": "hiddenkin.benchmarks.belief:run",
    "accuracy": "hiddenkin.benchmarks.accuracy:run",
    "adequacy": "hiddenkin.benchmarks.adequacy:run",
    "env": "hiddenkin.benchmarks.env:run",
    "sim": "hiddenkin.benchmarks.sim:bench_target",
    "train": "hiddenkin.benchmarks.train:run",
    "perception": "hiddenkin.benchmarks.perception:run",
}


def _bench(args: argparse.Namespace) -> int:
    import json

    mod_name, fn_name = BENCH_TARGETS[args.target].split(":")
    result = getattr(importlib.import_module(mod_name), fn_name)(args)
    if args.json:
        print(json.dumps(result))
    return 0


def _register(sub: argparse._SubParsersAction, name: str) -> None:
    """``name.register(sub)`` if the module exists (optional sub-packages may not)."""
    try:
        mod = importlib.import_module(name)
    except ModuleNotFoundError as e:
        if e.name == name:
            return
        raise
    mod.register(sub)


def _command_in(argv: list[str]) -> str | None:
    """The sub-command ``argv`` names (its first non-option word), if any."""
    return next((a for a in argv if not a.startswith("-")), None)


def build_parser(argv: list[str] | None = None) -> argparse.ArgumentParser:
    """The parser for ``argv``: with a listed command only its module is imported; without
    one, the listed commands are placeholders carrying their help (never run)."""
    parser = argparse.ArgumentParser(
        prog="hiddenkin",
        description="Articulation beliefs, flow-conditioned policies and a MuJoCo benchmark.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    command = _command_in(argv or [])
    if command in COMMANDS:
        _register(sub, COMMANDS[command][0])
    else:
        listed = {mod for mod, _ in COMMANDS.values()}
        for name, (_, text) in COMMANDS.items():
            sub.add_parser(name, help=text)
        for name in COMMAND_MODULES:
            if name not in listed:
                _register(sub, name)
    bench = sub.add_parser("bench", help="speed measurements (ratios measured in one run)")
    bench.add_argument("target", choices=sorted(BENCH_TARGETS))
    bench.add_argument("--json", action="store_true", help="print one JSON line of results")
    bench.add_argument("--quick", action="store_true", help="fewer repetitions (smoke runs)")
    bench.add_argument("--out", default=None, help="folder for JSON and PNG (where supported)")
    bench.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser(argv)
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    log_to_console()  # the library's progress records, as the plain lines they always were
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:
        print(f"hiddenkin {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
