"""Diagnostic (not a method): which part of the shipped student's action loses a held
edge handle? The student drives every val drawer with an edge handle; at the steps whose
state teacher's phase is ``holding`` (fingers closed on the handle, pulling) one part of
its action is replaced by the teacher's label of the same state:

- ``none``: nothing (the student's own episodes);
- ``trans``: the translation (how it pulls);
- ``rot``: the rotation (how it turns the hand while it pulls);
- ``both``: translation and rotation (its gripper command is kept).

Episodes start as the harness's (``episode_seed``, evaluation seeds 0-2). Run from the
repository root: ``MUJOCO_GL=egl python results/manipulation_cpu/edge_handles/holdswap.py
[MODES]`` (default ``none,trans,rot,both``); prints, per mode, the episodes opened and the
objects left shut (with how many of their three episodes), and appends the lines to
``holdswap.md`` beside this file.
"""

import sys

import torch
from episodes import edited_episodes, report

from hiddenkin.experts.teacher import StateTeacher

PARTS = {"none": [], "trans": [0, 1, 2], "rot": [3, 4, 5], "both": [0, 1, 2, 3, 4, 5]}


def main() -> None:
    modes = sys.argv[1].split(",") if len(sys.argv) > 1 else list(PARTS)
    phase = StateTeacher()
    for mode in modes:

        def edit(a, td, env, cols=PARTS[mode]):
            hold = torch.tensor([phase.label(e.scene).phase == "holding" for e in env.venv.envs])
            for j in cols:
                a[hold, j] = td["teacher"][hold, j]

        opened, total, shut = edited_episodes("val_drawer", ["edge"], edit)
        line = f"{mode}: {opened} of {total} opened; shut {shut}"
        report(line, "holdswap.md")


if __name__ == "__main__":
    main()
