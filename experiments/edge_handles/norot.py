"""Diagnostic (not a method): ours' three students on the val drawers with edge (or bar)
handles, each at its own evaluation seed, with the rotation part of their action zeroed
while the gripper command is closed (a drawer's hold needs none). The episodes are the
harness's (``run_learned``, the same seeds as ``runs/val_full``, the README's val_full
command), only the policy's action is changed. Run from the repository root:
``MUJOCO_GL=egl python results/manipulation_cpu/edge_handles/norot.py edge [OUT]``
(episodes go to OUT, default ``runs/edge_norot``); writes ``norot_edge.jsonl`` (object,
seed, success, opening) beside this file."""

import json
import sys
from pathlib import Path

from hiddenkin.assets import load_split
from hiddenkin.eval.harness import read_jsonl
from hiddenkin.eval.manipulation import run_learned
from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path

HERE = Path(__file__).parent
R = HERE.parent
_act = StudentPolicy.act


def _act_without_twist(self, obs):
    a = _act(self, obs).clone()
    a[a[:, 6] < 0, 3:6] = 0.0
    return a


def main() -> None:
    kind = sys.argv[1]  # edge | bar
    out = Path(sys.argv[2] if len(sys.argv) > 2 else "runs/edge_norot")
    objs = [
        o
        for o in load_split("val_drawer")
        if o.params["parts"][o.params["target"]]["handle"]["kind"] == kind
    ]
    StudentPolicy.act = _act_without_twist
    lines = []
    for seed, ck in enumerate([shipped_policy_path(), R / "ours_s1.pt", R / "ours_s2.pt"]):
        p = run_learned(
            f"ours@norot-{kind}", ck, "val", "drawer", seed, None, out, "franka", objects=objs
        )
        for r in read_jsonl(p):
            keep = ("object", "seed", "success", "opening")
            lines.append(json.dumps({k: r[k] for k in keep}))
    (HERE / f"norot_{kind}.jsonl").write_text("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
