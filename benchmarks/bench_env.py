"""Environment speed benchmark (thin wrapper of ``hiddenkin bench env``).

Usage: ``python benchmarks/bench_env.py [--json] [--quick]``
"""

import argparse
import json

from hiddenkin.benchmarks.env import run

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true", help="print one JSON line of results")
    parser.add_argument("--quick", action="store_true", help="fewer repetitions (smoke runs)")
    args = parser.parse_args()
    result = run(args)
    if args.json:
        print(json.dumps(result))
