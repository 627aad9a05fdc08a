"""The manipulation table: every method opening every object, success rate per split.

Rows (paper Table "Manipulation success rate", plus an upper bound) are named in
:mod:`hiddenkin.eval.rows`: the privileged ``expert``, the ``flow-following`` controller,
the baselines ``wang``, ``hsaur``, ``akm``, the learned students ``partmanip``,
``nap-wo-post``, ``obs-flow``, ``latent``, ``ours`` and their other trainings
``METHOD@NAME`` (``ours@ppo-dq``; the reward ablation is a table of such rows).

Every row runs on the same objects, robot and step budget. The non-learned rows go
through the estimation harness (:func:`hiddenkin.eval.harness.run_estimation`), the
learned ones through :func:`run_learned` (``N`` environments of the learned policy's own
wrapper at a time); both write the harness's episode records, one JSONL per (row, split,
kind, seed) under ``OUT/episodes/ROW/``, flushed per episode and resumed when rerun. Every
record names its row in ``method`` (``flow-following``, ``ours@ppo-dq``). Each episode is
seeded by its object's name and the evaluation seed alone.

:func:`run_manipulation` runs the grid (its jobs in worker processes,
:func:`hiddenkin.eval.workers.run_jobs`; learned rows without a checkpoint trained first
with ``train_dir``, :func:`hiddenkin.eval.students.train_students`), then writes the tables
and plots of :mod:`hiddenkin.eval.manipulation_tables`.
"""

from __future__ import annotations

import math
import time
import warnings
from pathlib import Path
from typing import Any, TextIO

import numpy as np

from hiddenkin.eval.rows import (
    base_method,
    check_row,
    diagnostic,
    harness_method,
    is_learned,
    recipe_of,
    sensor,
)
from hiddenkin.eval.workers import Progress, run_jobs

__all__ = [
    "MANIP_SPLITS",
    "OWN_SPLIT",
    "own_objects",
    "own_table",
    "episode_seed",
    "manip_parts",
    "run_learned",
    "run_manipulation",
    "run_scripted",
    "RgbdSources",
]

MANIP_SPLITS = ("train_door", "val_door", "train_drawer", "val_drawer", "riddle")


def episode_seed(name: str, seed: int) -> int:
    """The seed of an object's episode: its name and the evaluation seed alone (the
    estimation harness's, so every row of the table sees the same randomisation)."""
    from hiddenkin.eval.harness import episode_seed as harness_seed

    return harness_seed(name, seed)


def manip_parts(split: str) -> list[tuple[str, str]]:
    """The estimation harness's ``(split, kind)`` pairs of a manipulation split."""
    if split not in MANIP_SPLITS:
        raise ValueError(f"unknown split {split!r}; choose from {', '.join(MANIP_SPLITS)}")
    if split == "riddle":
        return [("riddle", "door"), ("riddle", "drawer")]
    s, k = split.split("_")
    return [(s, k)]


def run_scripted(
    row: str,
    split: str,
    kind: str,
    seed: int,
    limit: int | None,
    out: str | Path,
    robot: str,
    steps: int,
) -> Path:
    """One non-learned row on one (split, kind, seed) through the estimation harness; its
    records carry the row's name as ``method``."""
    from hiddenkin.eval.harness import run_estimation

    return run_estimation(
        harness_method(row),
        split,
        kind,
        seed,
        limit=limit,
        out_dir=Path(out) / "episodes" / row,
        robot=robot,
        steps=steps,
        row=row,
    )


def run_learned(
    row: str,
    checkpoint: str | Path,
    split: str,
    kind: str,
    seed: int,
    limit: int | None,
    out: str | Path,
    robot: str,
    steps: int | None = None,
    objects: list | None = None,
    prior: str | None = None,
    zero_flow: bool = False,
    still_pulls: bool = False,
    hold_grip: bool = False,
) -> Path:
    """One learned row on one (split, kind, seed): ``N`` episodes at a time.

    The waves of ``N`` environments run in the student's own vector env (which checks the
    faults and the success and hands over each environment's first episode record); the
    policy acts deterministically (its Gaussian's mean); its own wrapper carries the
    belief, so the estimation fields are the belief's final estimate. ``prior`` replaces
    the checkpoint's ``BeliefSettings.prior`` (``"oracle"``: the true-joint diagnostic);
    the records keep the one used. ``zero_flow``: the zero-flow diagnostic
    (``BeliefSettings.zero_flow``: the policy's belief inputs read zero); ``still_pulls``:
    the belief also reads the hand's failed pulls (``BeliefSettings.still_pulls``);
    ``hold_grip``: the hold rule (``DeltaActionConfig.hold_grip``: the fingers kept closed
    while they hold the handle; the records count the steps it closed).
    """
    import dataclasses

    from hiddenkin.eval.harness import (
        append_jsonl,
        jsonl_path,
        read_jsonl,
        repair_jsonl,
        split_objects,
    )
    from hiddenkin.learning.policy import StudentPolicy
    from hiddenkin.learning.wrapper import BeliefVecEnv

    policy = StudentPolicy.load(checkpoint)
    cfg = policy.config
    if policy.iteration < cfg.iterations:  # a run's policy.pt follows its checkpoints
        warnings.warn(
            f"{checkpoint} is iteration {policy.iteration} of a {cfg.iterations}-iteration "
            f"{cfg.stage} run: the run has not finished (the records keep the iteration)",
            stacklevel=2,
        )
    if cfg.method != base_method(row):
        raise ValueError(
            f"checkpoint {checkpoint} is a {cfg.method!r} policy, not {base_method(row)!r}"
        )
    if cfg.env.robot != robot:
        raise ValueError(
            f"checkpoint {checkpoint} was trained on robot {cfg.env.robot}, not {robot}: a "
            "student acts only on its own robot (its proprioception and its hand's reach); "
            f"evaluate it with --robot {cfg.env.robot} or train one for {robot}"
        )
    objs = objects if objects is not None else split_objects(split, kind, limit)
    path = jsonl_path(Path(out) / "episodes" / row, row, split, kind, seed)
    path.parent.mkdir(parents=True, exist_ok=True)
    repair_jsonl(path)
    done = {r["object"] for r in read_jsonl(path)}
    todo = [i for i, o in enumerate(objs) if o.name not in done]
    if not todo:
        return path
    n = min(cfg.env.num_envs, len(todo))
    env_cfg = dataclasses.replace(
        cfg.env, num_envs=n, episode_length=steps or cfg.env.episode_length
    )
    # the KL between consecutive beliefs too: each episode's summed signals are recorded
    belief = dataclasses.replace(
        cfg.belief.evaluated(),
        report_kl=True,
        prior=prior or cfg.belief.prior,
        zero_flow=bool(zero_flow or cfg.belief.zero_flow),
        still_pulls=bool(still_pulls or cfg.belief.still_pulls),
    )
    actions = cfg.actions
    if hold_grip:
        actions = dataclasses.replace(actions, hold_grip=True)
    cfg = dataclasses.replace(cfg, env=env_cfg, belief=belief, actions=actions, device="cpu")
    env = BeliefVecEnv(cfg, seed=seed, objects=objs, terminate_on_success=False, teacher=None)
    try:
        for start in range(0, len(todo), n):
            wave = todo[start : start + n]
            rows = wave + [wave[0]] * (n - len(wave))  # pad the last wave
            t0 = time.perf_counter()
            seeds = [episode_seed(objs[i].name, seed) for i in rows]
            recs = env.first_episodes(policy.act, rows, seeds)
            wall = (time.perf_counter() - t0) / n
            for j, i in enumerate(wave):
                r = recs[j]
                append_jsonl(
                    path,
                    {
                        **_learned_record(r, objs[i].name, i, seed, row, split, kind, robot),
                        "checkpoint": str(checkpoint),
                        "iteration": policy.iteration,
                        "prior": belief.prior,
                        "wall_s": round(wall, 3),
                        "returns": r.returns,
                        **({"hold": r.hold} if r.hold is not None else {}),
                        "per_step": {"q": r.q_trace},
                    },
                )
    finally:
        env.close()
    return path


def _learned_record(
    r, name: str, index: int, seed: int, row: str, split: str, kind: str, robot: str
) -> dict:
    """The harness's fields of a learned episode's record (``r``: the wrapper's
    ``EpisodeRecord``)."""
    from hiddenkin.articulation.joints import JointType
    from hiddenkin.eval.harness import episode_metrics, estimate_json

    m = episode_metrics(r.estimate, r.joint_type, np.array(r.true_axis), np.array(r.true_pivot))
    return {
        "object": name,
        "index": index,
        "seed": int(seed),
        "method": row,
        "split": split,
        "kind": kind,
        "robot": robot,
        "true": {
            "type": JointType(r.joint_type).name.lower(),
            "axis": r.true_axis,
            "pivot": r.true_pivot,
        },
        "estimate": estimate_json(r.estimate),
        **m,
        "opening": None if math.isnan(r.opening) else r.opening,
        "success": r.success,
        "fault": r.fault,
        "steps": r.steps,
    }


def _manip_job(job: tuple) -> str:
    """One (row, split, kind, seed) of the grid (a worker process's job)."""
    row, split, kind, seed, limit, out, robot, steps, ckpt, prior, *rest = job
    own = rest[0] if rest else None
    rgbd = rest[1] if len(rest) > 1 else None
    objects = own_objects(own, kind) if own else None
    if sensor(row) == "rgbd":
        return str(_rgbd_job(row, split, kind, seed, limit, out, robot, steps, ckpt, objects, rgbd))
    if not is_learned(row):
        if objects is not None:
            from hiddenkin.eval.harness import run_estimation

            return str(
                run_estimation(
                    harness_method(row),
                    split,
                    kind,
                    seed,
                    out_dir=Path(out) / "episodes" / row,
                    robot=robot,
                    steps=steps,
                    objects=objects,
                    row=row,
                )
            )
        return str(run_scripted(row, split, kind, seed, limit, out, robot, steps))
    diag = diagnostic(row)
    return str(
        run_learned(
            row,
            ckpt,
            split,
            kind,
            seed,
            limit,
            out,
            robot,
            steps,
            prior=prior,
            zero_flow=diag == "zero-flow",
            still_pulls=diag == "still-pulls",
            hold_grip=diag == "hold",
            objects=objects,
        )
    )


def _rgbd_job(row, split, kind, seed, limit, out, robot, steps, ckpt, objects, rgbd) -> Path:
    """A ``ROW@rgbd`` run: a learned row through :func:`hiddenkin.eval.rgbd.run_rgbd`,
    ``flow-following@rgbd`` through the estimation harness with the RGB-D stream's tracks
    (``rgbd``: the command's :class:`RgbdSources`)."""
    if rgbd is None:
        raise ValueError(f"{row}: the RGB-D rows need the camera (hiddenkin eval manipulation)")
    if is_learned(row):
        from hiddenkin.eval.rgbd import run_rgbd

        return run_rgbd(
            row, ckpt, split, kind, seed, limit, out, robot, steps, rgbd.agent, objects=objects
        )
    from hiddenkin.eval.harness import run_estimation, split_objects

    return run_estimation(
        harness_method(row),
        split,
        kind,
        seed,
        out_dir=Path(out) / "episodes" / row,
        robot=robot,
        steps=steps,
        objects=objects if objects is not None else split_objects(split, kind, limit),
        tracker="icp",
        track_source=rgbd.tracks,
        row=row,
    )


class RgbdSources:
    """What the ``@rgbd`` rows need from above ``eval`` (picklable factories, made by the
    command): ``agent(checkpoint)``, an :class:`hiddenkin.eval.rgbd.RgbdAgent`;
    ``tracks()``, a ``TrackSource`` of the same stream for ``flow-following@rgbd``."""

    def __init__(self, agent, tracks) -> None:
        self.agent, self.tracks = agent, tracks


OWN_SPLIT = "own"
"""The split of the objects of ``--objects-file`` (its own rows in ``own_objects.md``)."""


def own_objects(objects_file: str | Path, kind: str | None = None) -> list:
    """The objects of an objects file (:func:`hiddenkin.assets.user.load_objects_file`),
    only those of ``kind`` (``"door"``: hinges, ``"drawer"``: slides) when given."""
    from hiddenkin.assets.user import load_objects_file

    objs = load_objects_file(objects_file)
    return [o for o in objs if kind is None or o.kind == kind]


def own_table(out: str | Path) -> str | None:
    """``own_objects.md``: success, joint type accuracy and ASR_10 / ASR_20 (%, mean over
    seeds) of every row on the ``own`` split, and the success per object; ``None`` when
    no record is of that split."""
    from hiddenkin.eval.manipulation_tables import collect_rows

    recs = [r for r in collect_rows(out) if r.get("split") == OWN_SPLIT]
    if not recs:
        return None

    def pct(rs: list[dict], key: str) -> str:
        by_seed: dict[int, list[float]] = {}
        for r in rs:
            if r.get(key) is not None:
                by_seed.setdefault(int(r["seed"]), []).append(float(bool(r[key])))
        if not by_seed:
            return "-"
        return f"{100 * np.mean([np.mean(v) for v in by_seed.values()]):.1f}"

    rows = sorted({r["row"] for r in recs})
    lines = [
        "| Method | success | type accuracy | ASR_10 | ASR_20 | episodes |",
        "|---|---|---|---|---|---|",
    ]
    for row in rows:
        rs = [r for r in recs if r["row"] == row]
        cells = [pct(rs, k) for k in ("success", "type_correct", "asr10", "asr20")]
        lines.append(f"| {row} | " + " | ".join(cells) + f" | {len(rs)} |")
    names = sorted({r["object"] for r in recs})
    lines += ["", "| Object | " + " | ".join(rows) + " |", "|---" * (len(rows) + 1) + "|"]
    for n in names:
        cells = []
        for row in rows:
            rs = [r for r in recs if r["row"] == row and r["object"] == n]
            ok = sum(bool(r["success"]) for r in rs)
            cells.append(f"{ok}/{len(rs)}" if rs else "-")
        lines.append(f"| {n} | " + " | ".join(cells) + " |")
    text = (
        "Own objects (--objects-file): %, mean over seeds (success: the object's own line, "
        "min(30 deg, 70% of the range) or min(0.2 m, 70% of the range)).\n\n"
        + "\n".join(lines)
        + "\n"
    )
    (Path(out) / "own_objects.md").write_text(text)
    return text


def _manip_files(job: tuple) -> list[str]:
    """The JSONL of a job relative to its output folder (what a Ray task resumes from)."""
    from hiddenkin.eval.harness import jsonl_path

    row, split, kind, seed = job[:4]
    name = row if is_learned(row) else harness_method(row)
    tracker = "icp" if sensor(row) and not is_learned(row) else "sim"
    return [jsonl_path(Path("episodes") / row, name, split, kind, seed, tracker).as_posix()]


def _distilled(row: str) -> bool:
    """Whether a row's recipe is a DAgger one (``--train`` trains those; a PPO recipe's
    row takes its committed checkpoints or ``--checkpoint``)."""
    from hiddenkin.learning.recipes import get_recipe

    r = recipe_of(row)
    return r is not None and get_recipe(r).stage == "dagger"


def _committed(row: str, given: dict[str, str], seeds: int, robot: str) -> str:
    """The checkpoints of a learned row that ``--checkpoint`` does not name: a diagnostic's
    those of its base row, else its recipe's committed ones (one per seed, from the
    results manifest; each recipe's on its own robot, the Franka unless the recipe names
    another), else, for ``ours``, the shipped one."""
    from hiddenkin.learning.recipes import committed, get_recipe

    base = row.partition("@")[0]
    if (diagnostic(row) or sensor(row)) and base in given:
        return given[base]
    recipe = recipe_of(row)
    own = recipe and get_recipe(recipe).config.get("env", {}).get("robot", "franka")
    have = committed(recipe) if recipe and own == robot else {}
    if all(s in have for s in range(seeds)):
        return ",".join(have[s] for s in range(seeds))
    if base == "ours":
        return "shipped"
    if recipe is None:
        raise ValueError(f"--checkpoint {row}=PATH is needed for the learned row {row!r}")
    got = ", ".join(map(str, sorted(have))) or "none"
    raise ValueError(
        f"{row!r}: recipe {recipe} has committed {robot} checkpoints for seeds {got}, not for "
        f"all of 0..{seeds - 1}; train them (hiddenkin train --recipe {recipe} --seed N --out "
        f"DIR) and pass --checkpoint {row}=PATH[,PATH...]"
        + ("" if sensor(row) else ", or use --train DIR")
    )


def _check_priors(rows: list[str], priors: dict[str, str]) -> None:
    from hiddenkin.learning.config import prior_names

    for r, name in priors.items():
        if r not in rows or not is_learned(r):
            raise ValueError(f"--prior {r}=...: {r!r} is not a learned row of --methods")
        if name not in prior_names():
            raise ValueError(f"--prior {r}={name}: choose from {', '.join(prior_names())}")


def _per_seed(checkpoints: dict[str, str], seeds: int) -> dict[str, list[str]]:
    """Each learned row's checkpoint per evaluation seed: one path for every seed, or one
    per seed (comma-separated; seed ``s`` runs the ``s``-th, so that "3 seeds" are 3
    trainings); ``shipped`` names the package's policy."""
    out: dict[str, list[str]] = {}
    for r, spec in checkpoints.items():
        paths = [p.strip() for p in str(spec).split(",") if p.strip()]
        if "shipped" in paths:
            from hiddenkin.learning.policy import shipped_policy_path

            paths = [str(shipped_policy_path()) if p == "shipped" else p for p in paths]
        if len(paths) not in (1, seeds):
            raise ValueError(
                f"--checkpoint {r}= names {len(paths)} checkpoints; give one, or one per "
                f"seed (--seeds {seeds})"
            )
        out[r] = paths if len(paths) == seeds else paths * seeds
    return out


def run_manipulation(
    rows: list[str],
    splits: list[str],
    seeds: int,
    limit: int | None,
    out: str,
    robot: str = "franka",
    steps: int = 200,
    checkpoints: dict[str, str] | None = None,
    workers: int = 1,
    stream: TextIO | None = None,
    train_dir: str | None = None,
    train_preset: str = "cpu",
    train_overrides: dict | None = None,
    train_workers: int = 1,
    priors: dict[str, str] | None = None,
    objects_file: str | None = None,
    backend: Any = None,
    rgbd: RgbdSources | None = None,
) -> dict:
    """Run the manipulation grid (resumable), then write its tables and plot.

    ``priors`` maps a learned row to the belief prior it is evaluated with instead of its
    checkpoint's (``"oracle"``: every particle the true joint, a diagnostic).

    With ``train_dir``, every learned row without a checkpoint is first trained, one run
    per evaluation seed (:func:`hiddenkin.eval.students.train_students`), so that the
    whole table, trainings included, is one call; evaluation seed ``s`` runs training
    seed ``s``.

    ``objects_file`` (:func:`hiddenkin.assets.user.load_objects_file`) adds the split
    ``own`` (name it in ``splits``, alone or beside the benchmark's): its doors and drawers
    run like any split's and get their own table, ``own_objects.md``.

    ``backend`` (a :class:`hiddenkin.eval.ray_backend.RayBackend`) runs the evaluation's
    runs as Ray tasks, ``workers`` at a time (the trainings stay local); the records are
    the same.

    ``rgbd`` (:class:`RgbdSources`) runs the ``ROW@rgbd`` rows (:mod:`hiddenkin.eval.rgbd`);
    their step costs per stage are printed after the table (``rgbd_stages.md``).
    """
    from hiddenkin.eval.manipulation_tables import write_outputs

    checkpoints = dict(checkpoints or {})
    for r in rows:
        check_row(r)
        named = (diagnostic(r) or sensor(r)) and recipe_of(r)
        if "@" in r and is_learned(r) and r not in checkpoints and not named:
            raise ValueError(f"--checkpoint {r}=PATH is needed for the variant row {r!r}")
        if sensor(r) == "rgbd" and rgbd is None:
            raise ValueError(f"{r}: the RGB-D rows need the camera (hiddenkin eval manipulation)")
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    priors = dict(priors or {})
    for r in rows:
        if diagnostic(r) == "true-joint":
            priors.setdefault(r, "oracle")
    _check_priors(rows, priors)
    t_train = 0.0
    if train_dir is not None:
        from hiddenkin.eval.students import train_students

        todo = [
            (r, s)
            for r in rows
            if is_learned(r) and "@" not in r and r not in checkpoints and _distilled(r)
            for s in range(seeds)
        ]
        t0 = time.perf_counter()
        trained = train_students(
            todo, train_dir, robot, train_preset, train_overrides, train_workers, stream
        )
        t_train = time.perf_counter() - t0
        for r in {m for m, _ in todo}:
            checkpoints[r] = ",".join(trained[(r, s)] for s in range(seeds))
    for r in rows:
        if is_learned(r) and r not in checkpoints:
            checkpoints[r] = _committed(r, checkpoints, seeds, robot)
    per_seed = _per_seed(checkpoints, seeds)
    if OWN_SPLIT in splits and objects_file is None:
        raise ValueError(f"the split {OWN_SPLIT!r} is the objects of --objects-file")
    parts = [p for s in splits if s != OWN_SPLIT for p in manip_parts(s)]
    if objects_file is not None:
        kinds = sorted({o.kind for o in own_objects(objects_file)})  # loads: fails early
        if OWN_SPLIT not in splits:
            splits = [*splits, OWN_SPLIT]
        parts += [(OWN_SPLIT, k) for k in kinds]

    def job(r: str, s: str, k: str, seed: int) -> tuple:
        ckpt = per_seed[r][seed] if r in per_seed else None
        own = str(objects_file) if s == OWN_SPLIT else None
        return (r, s, k, seed, limit, out, robot, steps, ckpt, priors.get(r), own, rgbd)

    jobs = [job(r, s, k, seed) for seed in range(seeds) for s, k in parts for r in rows]
    progress = Progress("manip", len(jobs), stream)
    progress.say(
        f"{len(jobs)} runs ({len(rows)} methods x {len(parts)} split parts x {seeds} seeds) "
        + (
            f"as Ray tasks, {workers} at a time"
            if backend is not None
            else f"on {workers} worker(s)"
        )
    )

    def note(i: int, job: tuple, _path: str) -> None:
        progress(i, f"done: {job[0]} {job[1]} {job[2]} seed {job[3]}")

    run_jobs(_manip_job, jobs, workers, note, backend=backend, out_index=5, files=_manip_files)
    files = write_outputs(out)
    own = own_table(out)
    if own is not None:
        files["own_objects_md"] = str(Path(out) / "own_objects.md")
    from hiddenkin.eval.rgbd import stage_summary

    stages = stage_summary(out)
    if stages is not None:
        (Path(out) / "rgbd_stages.md").write_text(stages)
        files["rgbd_stages_md"] = str(Path(out) / "rgbd_stages.md")
    wall = progress.elapsed
    print(Path(files["table_md"]).read_text(), file=progress.stream)
    if own is not None:
        print(own, file=progress.stream)
    if stages is not None:
        print(stages, file=progress.stream)
    progress.say(f"{', '.join(files.values())}; wall {wall:.1f} s")
    if train_dir is not None:
        progress.say(
            f"trainings {t_train:.1f} s + evaluation {wall:.1f} s = {t_train + wall:.1f} s"
        )
    return {**files, "wall_s": wall, "train_s": t_train}
