"""The evaluation grid on the local backend beside the same grid on a local Ray.

Runs ``hiddenkin eval estimation`` with ``--backend local`` and ``--backend ray`` in
alternation (local, ray, ray, local, ... so that a drift in the machine's load falls on
both), each into a clean folder, and reports per run the wall time of the whole command
and of its body (the first episode's report to the last: what is left once Ray's fixed
start-up, about 5 s, is taken out), then checks that every pair wrote the same records
(``wall_s`` aside) and the same table.

    python benchmarks/bench_backends.py --limit 100 --pairs 2 --out runs/bench_backends

Prints a markdown table and writes it to ``OUT/backends.md``.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

GRID = [
    "eval", "estimation", "--split", "train", "--objects", "both", "--seeds", "1",
    "--methods", "ours,prior-only,wang,hsaur,akm", "--workers", "2",
]  # fmt: skip


def _records(folder: Path) -> dict[str, list[dict]]:
    out = {}
    for f in sorted(folder.rglob("*.jsonl")):
        recs = []
        for line in f.read_text().splitlines():
            if line.strip():
                r = json.loads(line)
                r.pop("wall_s", None)
                recs.append(r)
        out[str(f.relative_to(folder))] = sorted(recs, key=lambda r: json.dumps(r, sort_keys=True))
    return out


def _run(backend: str, limit: int, out: Path) -> tuple[float, float]:
    """One grid; returns (wall time, body time) in seconds."""
    if out.exists():
        shutil.rmtree(out)
    cmd = [sys.executable, "-m", "hiddenkin.cli", *GRID, "--limit", str(limit)]
    cmd += ["--backend", backend, "--out", str(out)]
    t0 = time.perf_counter()
    first = last = None
    with subprocess.Popen(
        cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=os.environ.copy()
    ) as p:
        assert p.stdout is not None
        for line in p.stdout:
            if " episodes" in line:
                now = time.perf_counter()
                first = now if first is None else first
                last = now
        rc = p.wait()
    wall = time.perf_counter() - t0
    if rc != 0:
        raise SystemExit(f"{backend} grid failed with exit status {rc}: {' '.join(cmd)}")
    body = (last - first) if first is not None and last is not None else float("nan")
    return wall, body


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--limit", type=int, default=40, help="objects per cell (default 40)")
    ap.add_argument("--pairs", type=int, default=2, help="runs of each backend (default 2)")
    ap.add_argument("--out", default="runs/bench_backends", help="output folder")
    a = ap.parse_args(argv)
    out = Path(a.out)
    out.mkdir(parents=True, exist_ok=True)
    order = []
    for i in range(a.pairs):
        order += ["local", "ray"] if i % 2 == 0 else ["ray", "local"]
    rows, recs = [], {}
    for i, backend in enumerate(order):
        folder = out / f"{i}_{backend}"
        wall, body = _run(backend, a.limit, folder)
        load = os.getloadavg()[0]
        rows.append((i, backend, wall, body, load))
        recs.setdefault(backend, []).append(_records(folder))
        print(f"run {i} {backend}: {wall:.1f} s (body {body:.1f} s), load {load:.1f}", flush=True)
    same = all(r == recs["local"][0] for rs in recs.values() for r in rs)
    mean = {
        b: (
            sum(r[2] for r in rows if r[1] == b) / a.pairs,
            sum(r[3] for r in rows if r[1] == b) / a.pairs,
        )
        for b in ("local", "ray")
    }
    lines = [
        f"grid: hiddenkin {' '.join(GRID)} --limit {a.limit}",
        "",
        "| run | backend | wall s | body s (first to last episode) | load (1 min) |",
        "|---|---|---|---|---|",
        *[f"| {i} | {b} | {w:.1f} | {bd:.1f} | {ld:.1f} |" for i, b, w, bd, ld in rows],
        "",
        f"mean wall: local {mean['local'][0]:.1f} s, ray {mean['ray'][0]:.1f} s, "
        f"ray / local {mean['ray'][0] / mean['local'][0]:.2f}",
        f"mean body: local {mean['local'][1]:.1f} s, ray {mean['ray'][1]:.1f} s, "
        f"ray / local {mean['ray'][1] / mean['local'][1]:.2f}",
        f"records identical (wall_s aside) in every run: {same}",
    ]
    text = "\n".join(lines) + "\n"
    (out / "backends.md").write_text(text)
    print(text)
    return 0 if same else 1


if __name__ == "__main__":
    raise SystemExit(main())
