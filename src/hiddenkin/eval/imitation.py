"""How closely a distilled student copies its teacher, phase by phase
(``hiddenkin eval imitation``).

A student that opens the training objects but not ArticuRiddle's can fail in two ways: on
the states its teacher visits it already acts unlike the teacher (it has not learnt the
teacher's behaviour for those objects: a fitting or generalisation gap), or it acts like
the teacher there and drifts only on the states its own actions lead to (a distribution
shift that DAgger's aggregation should close). This module measures both. Every step of an
episode the teacher's label (the action DAgger regresses on) and the student's mean action
are compared on the same observation; the executed action is either the teacher's
(``executor="teacher"``: the teacher's own states) or the student's (``"student"``: the
states the student reaches, as in DAgger's on-policy rollouts).

The steps are split into phases by the teacher's gripper command: ``reach`` (the teacher
has not yet closed the fingers this episode), ``held`` (it commands them closed) and
``retake`` (open again after a close). Per phase: the squared error (DAgger's loss, the
mean over the action's components; also over the translation's and the rotation's
alone), the agreement (every component within 0.1, the training log's
``teacher_agreement``), the gripper command's agreement, and the cosine of the
translations where the label moves the hand by at least 0.1 of its box.
"""

from __future__ import annotations

import dataclasses
import math
import time
from pathlib import Path

import numpy as np

__all__ = [
    "PHASES",
    "imitation_run",
    "imitation_table",
    "phase_of",
    "run_imitation",
    "summarise",
]

PHASES = ("reach", "held", "retake")
_GRIP = 6  # the gripper command's component (closed below 0)


def phase_of(label_grip: float, closed_before: bool) -> str:
    """The phase of a step from the teacher's gripper command and whether it had closed
    the fingers earlier in the episode."""
    if label_grip < 0:
        return "held"
    return "retake" if closed_before else "reach"


def _empty() -> dict:
    keys = ("steps", "sq", "sq_t", "sq_r", "agree", "grip", "cos", "moves")
    return {k: 0.0 if k in ("sq", "sq_t", "sq_r", "cos") else 0 for k in keys}


def _accumulate(acc: dict, label: np.ndarray, act: np.ndarray) -> None:
    err = act - label
    acc["steps"] += 1
    acc["sq"] += float(np.mean(err**2))
    acc["sq_t"] += float(np.mean(err[:3] ** 2))
    acc["sq_r"] += float(np.mean(err[3:6] ** 2))
    acc["agree"] += int(np.all(np.abs(err) <= 0.1))
    acc["grip"] += int((act[_GRIP] > 0) == (label[_GRIP] > 0))
    lt, at = label[:3], act[:3]
    if np.linalg.norm(lt) >= 0.1:
        acc["moves"] += 1
        acc["cos"] += float(lt @ at / (np.linalg.norm(lt) * max(np.linalg.norm(at), 1e-9)))


def imitation_run(
    checkpoint: str | Path,
    split: str,
    kind: str,
    seed: int,
    limit: int | None,
    executor: str = "teacher",
    steps: int | None = None,
    objects: list | None = None,
    diagnostic: str | None = None,
    teacher: str | None = None,
) -> list[dict]:
    """One record per episode of a student beside its teacher (module docstring).

    Args:
        checkpoint: a distilled student's policy checkpoint (its configuration names the
            teacher it was trained on).
        split, kind, limit: the objects (:func:`hiddenkin.eval.harness.split_objects`).
        seed: the evaluation seed (episodes seeded as the manipulation grid's).
        executor: ``"teacher"`` or ``"student"``: whose action is executed.
        steps: the episode length (default: the checkpoint's).
        objects: explicit objects instead of a split.
        diagnostic: a row's evaluation diagnostic (``hiddenkin.eval.rows``):
            ``"true-joint"`` (every particle the true joint from the first frame),
            ``"zero-flow"`` (the policy's belief inputs read zero), ``"still-pulls"`` or
            ``"hold"`` (the executed hand's fingers kept closed while they hold the
            handle, ``DeltaActionConfig.hold_grip``).
        teacher: the labelling (and, for ``executor="teacher"``, executing) teacher in
            place of the checkpoint's (``"state"``, ``"belief"``; default the
            checkpoint's). With ``"state"`` the episodes a teacher executes do not depend
            on the belief, so a diagnostic changes the student's inputs alone.

    Returns:
        Per episode: ``object``, ``edit`` (ArticuRiddle's edit kind or ``None``),
        ``success`` (of the executed policy) and per phase the sums of :data:`PHASES`.
    """

    from hiddenkin.eval.harness import split_objects
    from hiddenkin.eval.manipulation import episode_seed
    from hiddenkin.learning.policy import StudentPolicy
    from hiddenkin.learning.wrapper import BeliefVecEnv

    if executor not in ("teacher", "student"):
        raise ValueError(f"executor must be 'teacher' or 'student', got {executor!r}")
    if diagnostic not in (None, "true-joint", "zero-flow", "still-pulls", "hold"):
        raise ValueError(f"no imitation diagnostic {diagnostic!r}")
    if teacher not in (None, "state", "belief"):
        raise ValueError(f"teacher must be 'state' or 'belief', got {teacher!r}")
    policy = StudentPolicy.load(checkpoint)
    cfg = policy.config
    objs = objects if objects is not None else split_objects(split, kind, limit)
    if not objs:
        return []
    n = min(cfg.env.num_envs, len(objs))
    env_cfg = dataclasses.replace(
        cfg.env, num_envs=n, episode_length=steps or cfg.env.episode_length
    )
    belief = dataclasses.replace(
        cfg.belief.evaluated(),
        prior="oracle" if diagnostic == "true-joint" else cfg.belief.prior,
        zero_flow=cfg.belief.zero_flow or diagnostic == "zero-flow",
        still_pulls=cfg.belief.still_pulls or diagnostic == "still-pulls",
    )
    # no released grasps: the teacher's own behaviour, as an evaluation sees the objects
    dagger = dataclasses.replace(cfg.dagger, release_prob=0.0)
    actions = cfg.actions
    if diagnostic == "hold":
        actions = dataclasses.replace(actions, hold_grip=True)
    cfg = dataclasses.replace(
        cfg,
        env=env_cfg,
        belief=belief,
        actions=actions,
        dagger=dagger,
        device="cpu",
        teacher=teacher or cfg.teacher,
    )
    env = BeliefVecEnv(cfg, seed=seed, objects=objs, terminate_on_success=False)
    out: list[dict] = []
    try:
        for start in range(0, len(objs), n):
            wave = list(range(start, min(start + n, len(objs))))
            rows = wave + [wave[0]] * (n - len(wave))
            t0 = time.perf_counter()
            td = env.reset_to(rows, [episode_seed(objs[i].name, seed) for i in rows])
            acc = [{p: _empty() for p in PHASES} for _ in rows]
            closed = np.zeros(n, bool)
            ended: dict = {}
            for _ in range(env.max_episode_length):
                label = td["teacher"].clamp(-1.0, 1.0)
                act = policy.act(td)
                lab_np, act_np = label.numpy().astype(np.float64), act.numpy().astype(np.float64)
                for j in range(n):
                    if j in ended:
                        continue
                    ph = phase_of(float(lab_np[j, _GRIP]), bool(closed[j]))
                    _accumulate(acc[j][ph], lab_np[j], act_np[j])
                    closed[j] |= lab_np[j, _GRIP] < 0
                td, _, _, extras = env.step(label if executor == "teacher" else act)
                for r in extras["episodes"]:
                    ended.setdefault(r.env, r)
                if len(ended) == n:
                    break
            wall = (time.perf_counter() - t0) / n
            for j, i in enumerate(wave):
                edit = (objs[i].params.get("edit") or {}) if objs[i].params else {}
                r = ended.get(j)
                out.append(
                    {
                        "object": objs[i].name,
                        "split": split,
                        "kind": kind,
                        "seed": int(seed),
                        "executor": executor,
                        "teacher": cfg.teacher,
                        "edit": edit.get("kind"),
                        "group": edit.get("group"),
                        "success": bool(r.success) if r is not None else False,
                        "opening": None if r is None or math.isnan(r.opening) else r.opening,
                        "phases": acc[j],
                        "wall_s": round(wall, 3),
                    }
                )
    finally:
        env.close()
    return out


def summarise(records: list[dict]) -> dict[str, dict[str, float]]:
    """Per phase over ``records``: ``steps``, ``mse``, ``agree`` %, ``grip`` %, ``cos``
    (NaN where a phase has no step), and ``success`` % of the episodes under ``"all"``."""
    out: dict[str, dict[str, float]] = {}
    for p in PHASES:
        tot = _empty()
        for r in records:
            for k, v in r["phases"][p].items():
                tot[k] += v
        s = tot["steps"]
        out[p] = {
            "steps": float(s),
            "mse": tot["sq"] / s if s else math.nan,
            "mse_t": tot["sq_t"] / s if s else math.nan,
            "mse_r": tot["sq_r"] / s if s else math.nan,
            "agree": 100.0 * tot["agree"] / s if s else math.nan,
            "grip": 100.0 * tot["grip"] / s if s else math.nan,
            "cos": tot["cos"] / tot["moves"] if tot["moves"] else math.nan,
        }
    succ = [r["success"] for r in records]
    out["all"] = {"episodes": float(len(succ)), "success": 100.0 * float(np.mean(succ))}
    return out


def _groups(records: list[dict]) -> dict[str, list[dict]]:
    """The records by split and kind, ArticuRiddle's also by edit (joint edits apart)."""
    by: dict[str, list[dict]] = {}
    for r in records:
        by.setdefault(f"{r['split']} {r['kind']}s", []).append(r)
        if r.get("edit"):
            by.setdefault(f"{r['split']}: {r['edit']}", []).append(r)
    return by


def imitation_table(records: list[dict]) -> str:
    """A markdown table: one line per (row, executor, group of objects), the phases'
    agreement / mse / translation cosine and the executed policy's success."""
    head = (
        "| row | executed | objects | episodes | success % | "
        + " | ".join(f"{p}: steps, agree %, mse (trans, rot), grip %, cos" for p in PHASES)
        + " |"
    )
    lines = [head, "|" + "---|" * (5 + len(PHASES))]
    keyed: dict[tuple[str, str], list[dict]] = {}
    for r in records:
        keyed.setdefault((r["row"], r["executor"]), []).append(r)
    for (row, ex), recs in sorted(keyed.items()):
        for name, group in sorted(_groups(recs).items()):
            s = summarise(group)
            cells = []
            for p in PHASES:
                q = s[p]
                if not q["steps"]:
                    cells.append("-")
                    continue
                cells.append(
                    f"{int(q['steps'])}, {q['agree']:.1f}, {q['mse']:.3f} "
                    f"({q['mse_t']:.3f}, {q['mse_r']:.3f}), {q['grip']:.0f}, "
                    + ("-" if math.isnan(q["cos"]) else f"{q['cos']:.2f}")
                )
            lines.append(
                f"| {row} | {ex} | {name} | {int(s['all']['episodes'])} | "
                f"{s['all']['success']:.1f} | " + " | ".join(cells) + " |"
            )
    return "\n".join(lines) + "\n"


def _imitation_job(job: tuple, report=None) -> str:
    """One (row, split, kind, seed, executor) JSONL, resumed by object."""
    from hiddenkin.eval.harness import append_jsonl, read_jsonl, repair_jsonl, split_objects
    from hiddenkin.eval.rows import diagnostic

    row, ckpt, split, kind, seed, limit, executor, steps, out, teacher = job
    path = Path(out) / "episodes" / f"{row}_{executor}_{split}_{kind}_s{seed}.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    repair_jsonl(path)
    done = {r["object"] for r in read_jsonl(path)}
    objs = [o for o in split_objects(split, kind, limit) if o.name not in done]
    # waves of the student's environments, so that a killed run loses at most one wave
    n = 8
    for start in range(0, len(objs), n):
        wave = objs[start : start + n]
        recs = imitation_run(
            ckpt,
            split,
            kind,
            seed,
            None,
            executor,
            steps,
            wave,
            diagnostic=diagnostic(row),
            teacher=teacher,
        )
        for r in recs:
            append_jsonl(path, {**r, "row": row, "checkpoint": str(ckpt)})
            if report is not None:
                report(r)
    return str(path)


def run_imitation(
    rows: list[str],
    splits: list[str],
    seeds: int,
    limit: int | None,
    out: str | Path,
    executors: list[str],
    checkpoints: dict[str, str] | None = None,
    steps: int = 200,
    workers: int = 1,
    stream=None,
    teacher: str | None = None,
) -> Path:
    """The imitation grid: every (row, split, kind, seed, executor) as one job; each
    row's checkpoints as the manipulation grid resolves them (one training per seed).
    Writes ``episodes/*.jsonl``, ``table.md`` and ``imitation.png``; returns the table.
    ``teacher``: every row's teacher replaced (:func:`imitation_run`); give such a run an
    output folder of its own."""
    from hiddenkin.eval.harness import read_jsonl, split_objects
    from hiddenkin.eval.manipulation import _committed, _per_seed, manip_parts
    from hiddenkin.eval.workers import Progress, run_jobs

    for ex in executors:
        if ex not in ("teacher", "student"):
            raise ValueError(f"--executor: choose teacher or student, not {ex!r}")
    given = dict(checkpoints or {})
    ck = {r: given.get(r) or _committed(r, given, seeds, "franka") for r in rows}
    per_seed = _per_seed(ck, seeds)
    outp = Path(out)
    jobs = [
        (r, per_seed[r][s], sp, kind, s, limit, ex, steps, str(outp), teacher)
        for r in rows
        for split in splits
        for sp, kind in manip_parts(split)
        for s in range(seeds)
        for ex in executors
    ]
    total = sum(len(split_objects(j[2], j[3], limit)) for j in jobs)
    prog = Progress("imitation", total, stream)
    count = [0]

    def progress(job, r) -> None:
        count[0] += 1
        ph = r["phases"]["held"]
        agree = 100.0 * ph["agree"] / ph["steps"] if ph["steps"] else float("nan")
        prog(
            count[0],
            f"episodes; {job[0]} ({job[6]}) {r['object']}: success={int(r['success'])}, "
            f"held agreement {agree:.0f}%",
        )

    run_jobs(_imitation_job, jobs, workers, lambda i, j, res: None, progress)
    records = []
    for f in sorted((outp / "episodes").glob("*.jsonl")):
        records += read_jsonl(f)
    table = outp / "table.md"
    table.write_text(
        "# The student beside its teacher (hiddenkin eval imitation)\n\n"
        "Per phase: steps, agreement (every component within 0.1), mean squared error "
        "(translation's, rotation's), gripper agreement, translation cosine.\n\n"
        + imitation_table(records)
    )
    plot_imitation(records, outp / "imitation.png")
    prog.say(f"table: {table}")
    return table


def plot_imitation(records: list[dict], path: str | Path) -> None:
    """Bars: the held phase's agreement and translation cosine per group of objects and
    executor, one panel per row."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = sorted({r["row"] for r in records})
    fig, axes = plt.subplots(len(rows), 1, figsize=(11, 3.2 * len(rows)), squeeze=False)
    for ax, row in zip(axes[:, 0], rows, strict=True):
        names, vals = [], []
        for ex in ("teacher", "student"):
            recs = [r for r in records if r["row"] == row and r["executor"] == ex]
            for name, group in sorted(_groups(recs).items()):
                s = summarise(group)
                names.append(f"{name} ({ex[0]})")
                vals.append((s["held"]["cos"], s["all"]["success"] / 100))
        if not names:
            continue
        x = np.arange(len(names))
        v = np.array(vals, dtype=float)
        ax.bar(x - 0.2, v[:, 0], 0.4, label="held: translation cosine")
        ax.bar(x + 0.2, v[:, 1], 0.4, label="success")
        ax.set_xticks(x, names, rotation=40, ha="right", fontsize=7)
        ax.set_ylim(-0.2, 1.05)
        ax.set_title(f"{row}: the student beside its teacher (t: teacher executed, s: student)")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
