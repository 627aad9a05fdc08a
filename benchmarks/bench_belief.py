"""Speed of the articulation belief (see ``hiddenkin bench belief``).

Run: ``.venv/bin/python benchmarks/bench_belief.py [--json] [--quick]``.
"""

import argparse
import json

from hiddenkin.benchmarks.belief import run

if __name__ == "__main__":
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--json", action="store_true")
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    result = run(args)
    if args.json:
        print(json.dumps(result))
