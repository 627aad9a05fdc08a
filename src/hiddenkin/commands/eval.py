"""``hiddenkin eval estimation``: the articulation-estimation table with its baselines.

Runs every requested method on every requested split, kind and seed (one JSONL per run,
resumed when rerun), then writes ``table.md`` and ``table.tex`` from all JSONL in the
output folder, ``convergence.md`` (steps from the onset of motion to a lasting ASR_10
estimate, :mod:`hiddenkin.eval.convergence`) and one PNG per run (entropy and axis error
against the step).
"""

from __future__ import annotations

import argparse
import os
import sys
import time

__all__ = ["register", "run_table", "default_workers"]

# Rough relative cost of one episode per method (measured on the gripper, 80 steps), used
# only to start the longest runs first so that parallel workers finish together.
_COST = {"ours": 2.3, "hsaur": 1.6, "akm": 1.1, "wang": 1.0, "prior-only": 0.8}


def default_workers() -> int:
    """Worker processes for the grid: one per CPU core."""
    return max(1, os.cpu_count() or 1)


def _run_one(job: tuple, queue) -> str:
    """Worker process: one (method, split, kind, seed) run; progress goes to ``queue``."""
    import torch

    torch.set_num_threads(1)
    from hiddenkin.eval.harness import run_estimation

    m, s, k, seed, limit, out, robot, steps, tracker = job

    def cb(done: int, n: int, rec: dict | None) -> None:
        queue.put((job[:4], done, None if rec is None else _brief(rec)))

    return str(
        run_estimation(
            m,
            s,
            k,
            seed,
            limit=limit,
            out_dir=out,
            robot=robot,
            steps=steps,
            progress=cb,
            **_tracker_kw(tracker, robot),
        )
    )


def _tracker_kw(tracker: tuple, robot: str = "gripper") -> dict:
    """``run_estimation``'s tracker arguments from ``(name, (width, height), points)``:
    ``"icp"`` tracks the rendered depth with :mod:`hiddenkin.perception.live`, from the
    robot's default camera placement (``perception.record.CAMERA_OFFSETS``)."""
    name, size, points = tracker
    if name == "sim":
        return {}
    if name != "icp":
        raise ValueError(f"--tracker must be sim or icp, got {name!r}")

    def source():
        from hiddenkin.perception.live import LiveTrackConfig, RenderedTracks
        from hiddenkin.perception.record import RecordConfig
        from hiddenkin.perception.track import TrackConfig

        camera = RecordConfig(width=size[0], height=size[1], robot=robot)
        return RenderedTracks(LiveTrackConfig(camera, TrackConfig(points=points)))

    return {"tracker": name, "track_source": source}


def _brief(rec: dict) -> dict:
    """The fields of an episode record that the progress line shows."""
    return {k: rec[k] for k in ("object", "estimate", "type_correct", "asr10", "opening", "wall_s")}


def _fmt_s(s: float) -> str:
    s = int(max(s, 0))
    return f"{s // 3600:d}:{s % 3600 // 60:02d}:{s % 60:02d}"


def run_table(
    splits: list[str],
    kinds: list[str],
    seeds: int,
    methods: list[str],
    limit: int | None,
    out: str,
    steps: int = 80,
    robot: str = "gripper",
    stream=None,
    workers: int = 1,
    tracker: str = "sim",
    icp_size: tuple[int, int] = (320, 240),
    icp_points: int = 500,
) -> dict:
    """Run the grid, then build the tables and plots; returns paths and timing.

    With ``workers > 1`` the runs (one per method, split, kind and seed: each its own JSONL)
    go to that many worker processes, longest first; the episodes and their results are the
    same as in one process, since every episode is seeded by its object and seed alone.

    ``tracker="icp"`` gives every method the tracks of the RGB-D path instead of the
    simulated point tracker's: a camera renders ``icp_size`` (width, height) colour and
    depth each step, and ``icp_points`` points of the part are registered to every frame
    (:class:`hiddenkin.perception.live.RenderedTracks`).
    """
    # Looked up at call time: a default bound at import would outlive a replaced stdout.
    stream = stream if stream is not None else sys.stdout
    from pathlib import Path

    from hiddenkin.baselines.registry import METHODS
    from hiddenkin.eval.harness import SPLITS, jsonl_path, read_jsonl, run_estimation, split_objects
    from hiddenkin.eval.plots import plot_run
    from hiddenkin.eval.table import write_tables

    for m in methods:
        if m not in METHODS:
            raise ValueError(f"unknown method {m!r}; choose from {', '.join(METHODS)}")
    for s in splits:
        if s not in SPLITS:
            raise ValueError(f"unknown split {s!r}; choose from {', '.join(SPLITS)}")
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    if workers < 1:
        raise ValueError(f"--workers must be >= 1, got {workers}")
    from hiddenkin.eval.harness import TRACKERS

    if tracker not in TRACKERS:
        raise ValueError(f"--tracker must be one of {', '.join(TRACKERS)}, got {tracker!r}")
    if min(icp_size) < 16:
        raise ValueError(f"--icp-size must be at least 16x16, got {icp_size[0]}x{icp_size[1]}")
    if icp_points < 3:
        raise ValueError(f"--icp-points must be >= 3, got {icp_points}")
    track = (tracker, tuple(icp_size), int(icp_points))
    runs = [
        (m, s, k, seed) for seed in range(seeds) for s in splits for k in kinds for m in methods
    ]
    sizes = {(s, k): len(split_objects(s, k, limit)) for s in splits for k in kinds}
    total = sum(sizes[(s, k)] for _, s, k, _ in runs)
    state = {"done": 0, "ran": 0, "ran_s": 0.0}
    t0 = time.perf_counter()

    def progress(base: int):
        def cb(done: int, n: int, rec: dict | None) -> None:
            state["done"] = base + done
            if rec is not None:
                state["ran"] += 1
                state["ran_s"] += rec["wall_s"]
            left = total - state["done"]
            rate = (time.perf_counter() - t0) / max(state["ran"], 1)
            eta = _fmt_s(left * rate) if state["ran"] else "?"
            tag = (
                ""
                if rec is None
                else (
                    f" {rec['object']}: {rec['estimate']['type']} "
                    f"({'ok' if rec['type_correct'] else 'wrong'}), "
                    f"asr10={int(rec['asr10'])}, open={rec['opening']:.2f}"
                    if rec["opening"] is not None
                    else f" {rec['object']}: fault"
                )
            )
            print(
                f"[eval {_fmt_s(time.perf_counter() - t0)}] {state['done']}/{total} "
                f"episodes, ETA {eta}{tag}",
                file=stream,
                flush=True,
            )

        return cb

    def plot(path, m, s, k, seed) -> None:
        tag = "" if tracker == "sim" else f"  ({tracker} tracks)"
        plot_run(
            read_jsonl(path),
            Path(path).with_suffix(".png"),
            title=f"{m}  {s} {k}  seed {seed}{tag}",
        )

    workers = min(workers, len(runs))
    if workers == 1:
        base = 0
        for m, s, k, seed in runs:
            print(
                f"[eval] {m} {s} {k} seed {seed}: {sizes[(s, k)]} objects", file=stream, flush=True
            )
            path = run_estimation(
                m,
                s,
                k,
                seed,
                limit=limit,
                out_dir=out,
                robot=robot,
                steps=steps,
                progress=progress(base),
                **_tracker_kw(track, robot),
            )
            base += sizes[(s, k)]
            plot(path, m, s, k, seed)
    else:
        rest = (limit, out, robot, steps, track)
        _run_parallel(runs, sizes, workers, rest, progress, plot, stream)
    md, tex = write_tables(out)
    from hiddenkin.eval.convergence import write_convergence

    conv = write_convergence(out)
    wall = time.perf_counter() - t0
    print(Path(md).read_text(), file=stream)
    print(
        f"[eval] tables: {md}, {tex}, {conv}; wall {wall:.1f} s "
        f"({state['ran']} episodes run, {total - state['ran']} found written)",
        file=stream,
    )
    return {
        "table_md": str(md),
        "table_tex": str(tex),
        "convergence": str(conv),
        "wall_s": wall,
        "episodes_run": state["ran"],
        "jsonl": [str(jsonl_path(out, *r, tracker)) for r in runs],
    }


def _run_parallel(runs, sizes, workers, rest, progress, plot, stream) -> None:
    """The runs in ``workers`` processes, longest first; progress lines as in one process."""
    import multiprocessing as mp
    import queue as queue_mod
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    order = sorted(runs, key=lambda r: -sizes[(r[1], r[2])] * _COST.get(r[0], 1.0))
    done_per_run = {r: 0 for r in runs}
    cb = progress(0)
    print(f"[eval] {len(runs)} runs on {workers} worker processes", file=stream, flush=True)
    ctx = mp.get_context("spawn")  # fresh interpreters: no forked torch or MuJoCo state
    with ctx.Manager() as manager, ProcessPoolExecutor(workers, mp_context=ctx) as pool:
        q = manager.Queue()
        futs = {pool.submit(_run_one, (*r, *rest), q): r for r in order}
        pending = set(futs)

        def drain(block: bool) -> None:
            while True:
                try:
                    run, n_done, rec = q.get(timeout=0.5) if block else q.get_nowait()
                except queue_mod.Empty:
                    return
                block = False
                done_per_run[tuple(run)] = n_done
                cb(sum(done_per_run.values()), 0, rec)

        while pending:
            drain(block=True)
            finished, pending = wait(pending, timeout=0, return_when=FIRST_COMPLETED)
            for f in finished:
                path = f.result()  # re-raises a worker's error here
                m, s, k, seed = futs[f]
                plot(path, m, s, k, seed)
        drain(block=False)


def _estimation(args: argparse.Namespace) -> int:
    import torch

    # the tensors are small: extra OpenMP threads only spin against other processes
    torch.set_num_threads(args.threads)
    kinds = ["door", "drawer"] if args.objects == "both" else [args.objects]
    splits = [s.strip() for s in args.split.split(",") if s.strip()]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    run_table(
        splits,
        kinds,
        args.seeds,
        methods,
        args.limit,
        args.out,
        steps=args.steps,
        robot=args.robot,
        workers=args.workers or default_workers(),
        tracker=args.tracker,
        icp_size=args.icp_size,
        icp_points=args.icp_points,
    )
    return 0


def _size(text: str) -> tuple[int, int]:
    """``WIDTHxHEIGHT`` for ``--icp-size``."""
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected WIDTHxHEIGHT, got {text!r}") from None
    if w < 16 or h < 16:
        raise argparse.ArgumentTypeError(f"expected at least 16x16, got {text!r}")
    return w, h


def _manip_job(job: tuple) -> str:
    """Worker process: one (row, split, kind, seed) of the manipulation table."""
    import torch

    torch.set_num_threads(1)
    from hiddenkin.eval import manipulation as mt

    row, split, kind, seed, limit, out, robot, steps, ckpt, prior = job
    if row in mt.SCRIPTED:
        return str(mt.run_scripted(row, split, kind, seed, limit, out, robot, steps))
    return str(mt.run_learned(row, ckpt, split, kind, seed, limit, out, robot, steps, prior=prior))


def _run_jobs(fn, jobs: list[tuple], workers: int, note) -> None:
    """``fn(job)`` for every job, in this process (``workers <= 1``) or in ``workers``
    spawned processes; ``note(i, job, result)`` after the ``i``-th to finish."""
    from concurrent.futures import ProcessPoolExecutor, as_completed
    from multiprocessing import get_context

    if workers <= 1 or len(jobs) <= 1:
        for i, job in enumerate(jobs, 1):
            note(i, job, fn(job))
        return
    with ProcessPoolExecutor(min(workers, len(jobs)), mp_context=get_context("spawn")) as pool:
        futs = {pool.submit(fn, j): j for j in jobs}
        for i, f in enumerate(as_completed(futs), 1):
            note(i, futs[f], f.result())


def _train_job(job: tuple) -> tuple[str, str, float]:
    """Worker process: train (or resume, or reuse) one student run for the table."""
    import torch

    torch.set_num_threads(1)
    from hiddenkin.learning.config import preset
    from hiddenkin.learning.runner import train_run

    method, seed, run, robot, preset_name, overrides = job
    over = {k: dict(v) if isinstance(v, dict) else v for k, v in overrides.items()}
    over["env"] = {**over.get("env", {}), "robot": robot}
    cfg = preset(preset_name, method=method, seed=seed, stage="dagger", **over)
    os.makedirs(run, exist_ok=True)
    t0 = time.perf_counter()
    with open(os.path.join(run, "train.log"), "a") as log:
        path, what = train_run(cfg, run, stream=log)
    return str(path), what, time.perf_counter() - t0


def train_students(
    todo: list[tuple[str, int]],
    train_dir: str,
    robot: str,
    preset_name: str = "cpu",
    overrides: dict | None = None,
    workers: int = 1,
    stream=None,
) -> dict[tuple[str, int], str]:
    """Train every ``(method, seed)`` of ``todo`` into ``train_dir/METHOD_sSEED`` (finished
    runs reused, killed ones resumed; ``workers`` at a time, each logging to its
    ``train.log``) and return their ``policy.pt`` paths."""
    stream = stream if stream is not None else sys.stdout
    jobs = [
        (m, s, os.path.join(train_dir, f"{m}_s{s}"), robot, preset_name, dict(overrides or {}))
        for m, s in todo
    ]
    paths: dict[tuple[str, int], str] = {}
    if not jobs:
        return paths
    t0 = time.perf_counter()
    print(
        f"[train] {len(jobs)} student run(s) into {train_dir} ({preset_name} preset, {robot}) "
        f"on {workers} worker(s); progress in each run's train.log",
        file=stream,
        flush=True,
    )

    def note(i: int, job: tuple, res: tuple) -> None:
        paths[(job[0], job[1])] = res[0]
        print(
            f"[train {_fmt_s(time.perf_counter() - t0)}] {i}/{len(jobs)} {res[1]}: {job[2]} "
            f"({_fmt_s(res[2])})",
            file=stream,
            flush=True,
        )

    _run_jobs(_train_job, jobs, workers, note)
    return paths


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
    stream=None,
    train_dir: str | None = None,
    train_preset: str = "cpu",
    train_overrides: dict | None = None,
    train_workers: int = 1,
    priors: dict[str, str] | None = None,
) -> dict:
    """Run the manipulation grid (resumable), then write its tables and plot.

    ``priors`` maps a learned row to the belief prior it is evaluated with instead of its
    checkpoint's (``"oracle"``: every particle the true joint, a diagnostic).

    With ``train_dir``, every learned row without a checkpoint is first trained, one run
    per evaluation seed (:func:`train_students`), so that the whole table, trainings
    included, is one call; evaluation seed ``s`` runs training seed ``s``.
    """
    from hiddenkin.eval import manipulation as mt

    stream = stream if stream is not None else sys.stdout
    checkpoints = dict(checkpoints or {})
    for r in rows:
        mt.check_row(r)
        if "@" in r and r not in checkpoints:
            raise ValueError(f"--checkpoint {r}=PATH is needed for the variant row {r!r}")
    if seeds < 1:
        raise ValueError(f"--seeds must be >= 1, got {seeds}")
    priors = dict(priors or {})
    from hiddenkin.learning.config import prior_names

    for r, name in priors.items():
        if r not in rows or mt.base_method(r) not in mt.LEARNED:
            raise ValueError(f"--prior {r}=...: {r!r} is not a learned row of --methods")
        if name not in prior_names():
            raise ValueError(f"--prior {r}={name}: choose from {', '.join(prior_names())}")
    t_train = 0.0
    if train_dir is not None:
        todo = [
            (r, s) for r in rows if r in mt.LEARNED and r not in checkpoints for s in range(seeds)
        ]
        t0 = time.perf_counter()
        trained = train_students(
            todo, train_dir, robot, train_preset, train_overrides, train_workers, stream
        )
        t_train = time.perf_counter() - t0
        for r in {m for m, _ in todo}:
            checkpoints[r] = ",".join(trained[(r, s)] for s in range(seeds))
    for r in rows:
        if r in mt.LEARNED and r not in checkpoints:
            if r != "ours":
                raise ValueError(f"--checkpoint {r}=PATH is needed for the learned row {r!r}")
            from hiddenkin.learning.policy import shipped_policy_path

            checkpoints[r] = str(shipped_policy_path())
    # a learned row may have one checkpoint per training seed: evaluation seed s runs
    # checkpoint s (comma-separated), so that "3 seeds" are 3 trainings; "shipped" names
    # the package's policy
    per_seed: dict[str, list[str]] = {}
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
        per_seed[r] = paths if len(paths) == seeds else paths * seeds
    parts = [p for s in splits for p in mt.manip_parts(s)]
    jobs = [
        (
            r,
            s,
            k,
            seed,
            limit,
            out,
            robot,
            steps,
            per_seed[r][seed] if r in per_seed else None,
            priors.get(r),
        )
        for seed in range(seeds)
        for s, k in parts
        for r in rows
    ]
    t0 = time.perf_counter()
    print(
        f"[manip] {len(jobs)} runs ({len(rows)} methods x {len(parts)} split parts x "
        f"{seeds} seeds) on {workers} worker(s)",
        file=stream,
        flush=True,
    )

    def note(i: int, job: tuple, _result=None) -> None:
        el = time.perf_counter() - t0
        eta = el / i * (len(jobs) - i)
        print(
            f"[manip {_fmt_s(el)}<{_fmt_s(eta)}] {i}/{len(jobs)} done: {job[0]} {job[1]} "
            f"{job[2]} seed {job[3]}",
            file=stream,
            flush=True,
        )

    _run_jobs(_manip_job, jobs, workers, note)
    files = mt.write_outputs(out)
    wall = time.perf_counter() - t0
    print(open(files["table_md"]).read(), file=stream)
    print(f"[manip] {', '.join(files.values())}; wall {wall:.1f} s", file=stream)
    if train_dir is not None:
        print(
            f"[manip] trainings {t_train:.1f} s + evaluation {wall:.1f} s = {t_train + wall:.1f} s",
            file=stream,
        )
    return {**files, "wall_s": wall, "train_s": t_train}


def _assignments(items: list[str] | None, flag: str, value: str) -> dict[str, str]:
    """``METHOD=VALUE`` options (repeatable) as a dict."""
    out = {}
    for item in items or []:
        if "=" not in item:
            raise ValueError(f"{flag} takes METHOD={value}, got {item!r}")
        k, v = item.split("=", 1)
        out[k.strip()] = v.strip()
    return out


def _manipulation(args: argparse.Namespace) -> int:
    import torch

    torch.set_num_threads(1)
    ck = _assignments(args.checkpoint, "--checkpoint", "PATH")
    priors = _assignments(args.prior, "--prior", "PRIOR")
    rows = [m.strip() for m in args.methods.split(",") if m.strip()]
    splits = [s.strip() for s in args.split.split(",") if s.strip()]
    run_manipulation(
        rows,
        splits,
        args.seeds,
        args.limit,
        args.out,
        robot=args.robot,
        steps=args.steps,
        checkpoints=ck,
        workers=args.workers or 1,
        train_dir=args.train,
        train_preset=args.train_preset,
        train_overrides=(
            {"dagger": {"iterations": args.train_iterations}} if args.train_iterations else None
        ),
        train_workers=args.train_workers or default_workers(),
        priors=priors,
    )
    return 0


def register(subparsers) -> None:
    """Add the ``eval`` command group."""
    from hiddenkin.commands.argtypes import int_range

    p = subparsers.add_parser("eval", help="evaluation: the estimation table and its baselines")
    sub = p.add_subparsers(dest="eval_command", metavar="EVAL_COMMAND")
    e = sub.add_parser("estimation", help="articulation estimation (paper Table: Acc., ASR)")
    e.add_argument(
        "--split",
        default="train,val,riddle",
        help="train, val, riddle, or a comma list (default: all three)",
    )
    e.add_argument("--objects", choices=("door", "drawer", "both"), default="both")
    e.add_argument("--seeds", type=int_range(1, 10_000), default=3, help="evaluation seeds 0..S-1")
    e.add_argument(
        "--methods",
        default="ours,prior-only,wang,hsaur,akm",
        help="comma list of ours, prior-only, wang, hsaur, akm",
    )
    e.add_argument(
        "--limit", type=int_range(1), default=None, help="first N objects per split/kind"
    )
    e.add_argument("--out", default="runs/estimation", help="output folder")
    e.add_argument(
        "--steps", type=int_range(1, 100_000), default=80, help="control steps per episode"
    )
    e.add_argument("--robot", choices=("gripper", "franka"), default="gripper")
    e.add_argument("--threads", type=int_range(1, 1024), default=1, help="torch intra-op threads")
    e.add_argument(
        "--workers",
        type=int_range(1, 1024),
        default=None,
        help="worker processes running the runs in parallel (default: one per CPU core)",
    )
    e.add_argument(
        "--tracker",
        choices=("sim", "icp"),
        default="sim",
        help="tracks the methods see: the simulated point tracker (default), or the RGB-D "
        "path on rendered depth (a camera before the object, registration to frame 0)",
    )
    e.add_argument(
        "--icp-size",
        type=_size,
        default=(320, 240),
        metavar="WxH",
        help="--tracker icp: image size (default 320x240)",
    )
    e.add_argument(
        "--icp-points",
        type=int_range(3, 100_000),
        default=500,
        help="--tracker icp: part points registered to every frame, the tracks' M (default 500)",
    )
    e.set_defaults(func=_estimation)
    m = sub.add_parser("manipulation", help="manipulation success (paper Table: success rate)")
    m.add_argument(
        "--methods",
        default="expert,flow-following,wang,hsaur,akm,partmanip,nap-wo-post,obs-flow,ours",
        help="comma list of expert, flow-following, wang, hsaur, akm, partmanip, "
        "nap-wo-post, obs-flow, latent, ours; a learned row's other training as METHOD@NAME "
        "(e.g. ours@ppo-dq, with --checkpoint ours@ppo-dq=PATH[,PATH...])",
    )
    m.add_argument("--split", default="train_door,val_door,train_drawer,val_drawer,riddle")
    m.add_argument("--seeds", type=int, default=3, help="evaluation seeds 0..S-1")
    m.add_argument(
        "--limit",
        type=int,
        default=None,
        help="first N objects per split (ArticuRiddle: N doors and N drawers)",
    )
    m.add_argument("--robot", choices=("gripper", "franka"), default="franka")
    m.add_argument("--steps", type=int, default=200, help="control steps per episode")
    m.add_argument(
        "--checkpoint",
        action="append",
        metavar="METHOD=PATH[,PATH...]",
        help="policy of a learned row (repeatable; ours defaults to the shipped one); "
        "one path per seed (comma-separated) evaluates one training per seed: seed s runs "
        "the s-th",
    )
    m.add_argument(
        "--prior",
        action="append",
        metavar="METHOD=PRIOR",
        help="evaluate a learned row with another belief prior than its checkpoint's "
        "(repeatable): uniform, geometric, learned, or oracle, a diagnostic whose every "
        "particle is the true joint (e.g. --methods ours,ours@true-joint --checkpoint "
        "ours@true-joint=shipped --prior ours@true-joint=oracle)",
    )
    m.add_argument("--out", default="runs/manip", help="output folder")
    m.add_argument("--workers", type=int, default=None, help="worker processes (default 1)")
    m.add_argument(
        "--train",
        default=None,
        metavar="DIR",
        help="first train every learned row without --checkpoint, one run per seed, into "
        "DIR/METHOD_sSEED (finished runs are reused, killed ones resumed): the whole "
        "table in one command",
    )
    m.add_argument("--train-preset", dest="train_preset", default="cpu", choices=["cpu", "paper"])
    m.add_argument(
        "--train-iterations",
        dest="train_iterations",
        type=int_range(1),
        default=None,
        help="--train: DAgger iterations (the preset's otherwise)",
    )
    m.add_argument(
        "--train-workers",
        dest="train_workers",
        type=int_range(1, 64),
        default=None,
        help="--train: trainings at a time (default: one per CPU core)",
    )
    m.set_defaults(func=_manipulation)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
