"""Diagnostic: the state teacher's phase (``StateTeacher.label(scene).phase``) at every
step of a student's own episodes on chosen objects, printed per object as counts, the step
each phase first appears and the sequence of phases (its first 30).

Run from the repository root, e.g.::

    MUJOCO_GL=egl python -m experiments.edge_handles.phases shipped val_drawer \\
        cab_drawer_f070_s300010,cab_drawer_f070_s300020 0

(a checkpoint, run folder, ``shipped`` or a recipe name, whose committed checkpoint of the
evaluation seed's training is taken; split; objects; evaluation seed, default 0;
``--steps N``: shorter episodes)."""

from __future__ import annotations

import argparse
import collections
import itertools

from experiments.common import Row, checkpoint_path, eval_config, row_checkpoints, start_episodes
from hiddenkin.assets import load_split
from hiddenkin.experts.teacher import StateTeacher
from hiddenkin.learning.policy import StudentPolicy
from hiddenkin.learning.recipes import recipe_names


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m experiments.edge_handles.phases", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("checkpoint", help="policy.pt, run folder, 'shipped' or a recipe name")
    p.add_argument("split", help="e.g. val_drawer")
    p.add_argument("objects", help="object names, comma-separated")
    p.add_argument("seed", nargs="?", type=int, default=0, help="evaluation seed (default 0)")
    p.add_argument("--steps", type=int, help="steps per episode (default: the student's)")
    return p


def main(argv: list[str] | None = None) -> None:
    args = parser().parse_args(argv)
    if args.checkpoint in recipe_names():
        seed = args.seed
        ck = row_checkpoints([Row(args.checkpoint)], seeds=[seed])[args.checkpoint][0]
    else:
        ck = checkpoint_path(args.checkpoint)
    pol = StudentPolicy.load(ck)
    names = args.objects.split(",")
    objs = [o for o in load_split(args.split) if o.name in names]
    if not objs:
        raise SystemExit(f"none of {names} is in {args.split}")
    cfg = eval_config(pol.config, len(objs), args.steps)
    env, td = start_episodes(cfg, objs, args.seed)
    teacher = StateTeacher()
    trace = [[] for _ in objs]
    for _ in range(cfg.env.episode_length):
        for i, e in enumerate(env.venv.envs):
            trace[i].append(teacher.label(e.scene).phase)
        td, _, _, _ = env.step(pol.act(td))
    env.close()
    for i, o in enumerate(objs):
        counts = collections.Counter(trace[i])
        first = {ph: trace[i].index(ph) for ph in counts}
        seq = [ph for ph, _ in itertools.groupby(trace[i])]
        print(o.name, o.handle.kind, dict(counts), "first", first, "seq", ">".join(seq[:30]))


if __name__ == "__main__":
    main()
