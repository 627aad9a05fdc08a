"""The ``hiddenkin`` command line: one entry point, thin over importable functions.

Each sub-package that offers commands has a ``commands`` module with a
``register(subparsers)`` function; sub-commands set ``func`` on their parser. Modules are
imported only when present, so the articulation core works without the simulator.
"""

from __future__ import annotations

import argparse
import importlib
import sys

COMMAND_MODULES = (
    "hiddenkin.articulation.commands",
    "hiddenkin.assets.commands",
    "hiddenkin.envs.commands",
    "hiddenkin.experts.commands",
    "hiddenkin.priors.commands",
    "hiddenkin.eval.commands",
    "hiddenkin.learning.commands",
)

# `hiddenkin bench TARGET` dispatches to `module:function(args) -> dict`.
BENCH_TARGETS = {
    "belief": "hiddenkin.benchmarks.belief:run",
    "accuracy": "hiddenkin.benchmarks.accuracy:run",
    "env": "hiddenkin.benchmarks.env:run",
    "sim": "hiddenkin.sim.bench:bench_target",
    "train": "hiddenkin.benchmarks.train:run",
}


def _bench(args: argparse.Namespace) -> int:
    import json

    mod_name, fn_name = BENCH_TARGETS[args.target].split(":")
    result = getattr(importlib.import_module(mod_name), fn_name)(args)
    if args.json:
        print(json.dumps(result))
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="hiddenkin",
        description="Articulation beliefs, flow-conditioned policies and a MuJoCo benchmark.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:
                continue
            raise
        mod.register(sub)
    bench = sub.add_parser("bench", help="speed measurements (ratios measured in one run)")
    bench.add_argument("target", choices=sorted(BENCH_TARGETS))
    bench.add_argument("--json", action="store_true", help="print one JSON line of results")
    bench.add_argument("--quick", action="store_true", help="fewer repetitions (smoke runs)")
    bench.add_argument("--out", default=None, help="folder for JSON and PNG (where supported)")
    bench.set_defaults(func=_bench)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:
        print(f"hiddenkin {args.command}: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
