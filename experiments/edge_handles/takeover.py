"""Diagnostic (not a method): can the teacher open the edge-handle val drawers from the
states the student reaches? The shipped student drives each episode until a switch point,
then the state teacher's label is executed for the rest of the 200 steps. Episodes start
as the harness's (``episode_seed``, evaluation seeds 0-2); the belief and cloud are the
student's. Switch points:

- ``student``: never (the student's own episode);
- ``teacher``: from the first step (the teacher's own trajectory);
- ``step40``: from step 40 (the hand on its way to the handle);
- ``teacher-closes``: from the first step whose teacher label closes the fingers;
- ``student-closes``: from the first step whose student command closes the fingers.

Run from the repository root::

    MUJOCO_GL=egl python -m experiments.edge_handles.takeover [--out FILE]

writes ``--out`` (default ``results/manipulation_cpu/edge_handles/takeover.jsonl``:
object, seed, mode, switch step, success, opening) and prints a count per mode.
"""

from __future__ import annotations

import argparse
import collections
import json
from pathlib import Path

import torch

from experiments.common import RESULTS, SEEDS, checkpoint_path, eval_config, start_episodes
from hiddenkin.assets import load_split
from hiddenkin.learning.policy import StudentPolicy

OUT = RESULTS / "edge_handles" / "takeover.jsonl"
NAMES = ("cab_drawer_f070_s300010", "cab_drawer_f070_s300020")
MODES = ("student", "teacher", "step40", "teacher-closes", "student-closes")


def run(pol: StudentPolicy, objs: list, seed: int, mode: str) -> list[dict]:
    """One episode per object in ``mode``: its switch step, success and opening."""
    n = len(objs)
    cfg = eval_config(pol.config, n)
    env, td = start_episodes(cfg, objs, seed, teacher="state")
    switch = [0 if mode == "teacher" else None] * n
    out: dict[int, dict] = {}
    for t in range(cfg.env.episode_length):
        a = pol.act(td)
        label = td["teacher"]
        for i in range(n):
            if switch[i] is None and (
                (mode == "step40" and t >= 40)
                or (mode == "teacher-closes" and float(label[i, 6]) < 0)
                or (mode == "student-closes" and float(a[i, 6]) < 0)
            ):
                switch[i] = t
        take = torch.tensor([s is not None for s in switch])
        a[take] = label[take]
        td, _, _, extras = env.step(a)
        for r in extras["episodes"]:
            out.setdefault(r.env, {"success": r.success, "opening": round(r.opening, 4)})
    env.close()
    return [
        {"object": o.name, "seed": seed, "mode": mode, "switch": switch[i], **out[i]}
        for i, o in enumerate(objs)
    ]


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.edge_handles.takeover", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--out", type=Path, default=OUT, help="the episodes (JSONL)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    pol = StudentPolicy.load(checkpoint_path("shipped"))
    objs = [o for o in load_split("val_drawer") if o.name in NAMES]
    rows = [r for mode in MODES for seed in SEEDS for r in run(pol, objs, seed, mode)]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text("".join(json.dumps(r) + "\n" for r in rows))
    opened = collections.Counter(r["mode"] for r in rows if r["success"])
    for mode in MODES:
        print(f"{mode:15s} {opened[mode]} of {sum(r['mode'] == mode for r in rows)} opened")


if __name__ == "__main__":
    main()
