"""Diagnostic (not a method): does the shipped student open edge handles if it closes its
fingers earlier? Its gripper command is a regression of the teacher's +1 / -1 label and
is executed as a decision at 0; here the decision is moved to ``tau`` (close when
``a[6] < tau``), so a command that hovers at +0.1..+0.6 where the teacher's label has
turned to closing closes the fingers at ``tau = 0.6``. Episodes start as the harness's
(``episode_seed``, evaluation seeds 0-2).

Run from the repository root: ``MUJOCO_GL=egl python
results/manipulation_cpu/edge_handles/threshold.py SPLIT KINDS TAUS``, e.g. ``val_drawer
edge 0,0.3,0.6`` or ``val_door edge,knob 0,0.3,0.6``; prints, per ``tau``, the episodes
opened and the objects left shut (with how many of their three episodes), and appends the
lines to ``threshold.md`` beside this file.
"""

import sys

from episodes import edited_episodes, report


def main() -> None:
    split, kinds = sys.argv[1], sys.argv[2].split(",")
    for tau in [float(x) for x in sys.argv[3].split(",")]:

        def edit(a, td, env, tau=tau):
            a[:, 6] = a[:, 6] - tau

        opened, total, shut = edited_episodes(split, kinds, edit)
        line = f"{split} {kinds} tau={tau}: {opened} of {total}; shut {shut}"
        report(line, "threshold.md")


if __name__ == "__main__":
    main()
