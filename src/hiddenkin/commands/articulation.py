"""``hiddenkin estimate``: the belief on recorded tracks; ``hiddenkin synth-tracks``."""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from hiddenkin.commands.argtypes import SEED_MAX, float_range, int_range
from hiddenkin.commands.perception import add_rerun_flag, open_rerun

# Exit status of ``hiddenkin estimate`` when the data cannot support an estimate
# (status insufficient_points or poor_fit); 2 is a usage or input error.
EXIT_NO_ESTIMATE = 3
_MAX_PARTICLES = 20_000  # hiddenkin.estimate.MAX_PARTICLES (checked there too)


def _plot_path(path: str | None) -> Path | None:
    """The plot's path, checked before any computation so that a bad one fails first."""
    if path is None:
        return None
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    p = Path(path)
    if p.is_dir():
        raise ValueError(f"--plot {p} is a directory; give a file name such as est.png")
    kinds = FigureCanvasAgg.get_supported_filetypes()
    ext = p.suffix.lower().lstrip(".")
    if ext not in kinds:
        raise ValueError(f"--plot {p}: unknown image type {ext!r}; use one of {', '.join(kinds)}")
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise ValueError(f"--plot {p}: cannot create its folder ({e.strerror or e})") from None
    if not os.access(p.parent, os.W_OK) or (p.exists() and not os.access(p, os.W_OK)):
        raise ValueError(f"--plot {p}: not writable")
    return p


def _progress(particles: int):
    """A callback printing one progress line to stderr every few seconds of a long run."""
    last = [0.0]

    def report(done: int, total: int, elapsed: float) -> None:
        if elapsed < 2.0 or (elapsed - last[0] < 2.0 and done < total):
            return
        last[0] = elapsed
        left = elapsed / done * (total - done)
        print(
            f"hiddenkin estimate: frame {done}/{total} (K = {particles}), {elapsed:.0f} s, "
            f"about {left:.0f} s left",
            file=sys.stderr,
            flush=True,
        )

    return report


def _estimate(args: argparse.Namespace) -> int:
    rec = open_rerun(args)
    try:
        return _run_estimate(args, rec)
    finally:
        if rec is not None:
            rec.close()


def _run_estimate(args: argparse.Namespace, rec) -> int:
    from hiddenkin.articulation.tracks import check_units

    tracks = _load_input(args, rec)
    check_units(tracks, args.units)
    plot = _plot_path(args.plot)
    from hiddenkin.articulation.config import BeliefConfig
    from hiddenkin.articulation.evidence import HARD_STATUSES
    from hiddenkin.estimate import estimate_from_tracks, plot_estimate

    kw = {} if args.temperature is None else {"temperature": args.temperature}
    if args.pivot_reach is not None:
        kw["pivot_reach"] = args.pivot_reach
    cfg = BeliefConfig(mode=args.mode, opening_only=not args.both_directions, **kw)
    result = estimate_from_tracks(
        tracks,
        particles=args.particles,
        sigma=args.sigma,
        prior=args.prior,
        seed=args.seed,
        config=cfg,
        progress=_progress(args.particles),
        on_step=None if rec is None else _log_step(rec, tracks.points),
    )
    print(result.to_json(), flush=True)
    if rec is not None:
        print(f"hiddenkin estimate: wrote {rec.path}", file=sys.stderr)
    if plot is not None:
        try:
            plot_estimate(result, plot)
        except (OSError, ValueError) as e:
            print(f"hiddenkin estimate: error: cannot write --plot {plot}: {e}", file=sys.stderr)
            return 2
    if result.status in HARD_STATUSES:
        print(f"hiddenkin estimate: {result.status}: {result.cause}", file=sys.stderr)
        return EXIT_NO_ESTIMATE
    return 0


def _log_step(rec, points):
    """The ``on_step`` of a recording: the frame's tracks and the belief after it."""

    def log(i: int, belief, entropy: float) -> None:
        rec.log_tracks(i, points[i])
        rec.log_belief(i, belief, points[i], entropy)

    return log


def _load_input(args: argparse.Namespace, rec=None):
    """Tracks from a ``TRACKS.npz``, or tracked from an RGB-D sequence folder / ROS bag;
    a recording ``rec`` gets the sequence's clouds, or the file's part points."""
    from hiddenkin.articulation.tracks import Tracks, load_tracks
    from hiddenkin.commands.perception import is_sequence, tracks_from_sequence

    if not is_sequence(args.tracks):
        tracks = load_tracks(args.tracks, units=args.units)
        if rec is not None and tracks.part_points is not None:
            rec.log_part(tracks.part_points)
        return tracks
    res = tracks_from_sequence(args, args.tracks, recording=rec, with_tracks=False)
    return Tracks(
        **{k: v for k, v in res.arrays().items() if k != "registration_sigma"},
        registration_sigma=res.registration_sigma,
    )


def _synth(args: argparse.Namespace) -> int:
    import numpy as np

    from hiddenkin.articulation.joints import JointType
    from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel
    from hiddenkin.articulation.tracks import save_tracks

    rng = np.random.default_rng(args.seed)
    pts, frame = random_panel(rng, args.points)
    jt = JointType[args.type.upper()]
    joint = random_joint(rng, pts, frame, jt)
    total = args.opening if args.opening is not None else (0.6 if jt == JointType.REVOLUTE else 0.2)
    dq = np.linspace(0.0, total, args.steps + 1)
    noise = TrackNoise(sigma=args.noise, glitch_prob=args.glitch, missing_prob=args.missing)
    tracks = make_tracks(pts, joint, dq, noise, rng)
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    save_tracks(args.out, tracks, pts)
    print(
        f"wrote {args.out}: {jt.name.lower()} joint, axis {np.round(joint.axis, 4).tolist()}, "
        f"pivot {np.round(joint.pivot, 4).tolist()}, {args.steps} steps, {args.points} points"
    )
    return 0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "estimate",
        help="estimate the joint of a part from recorded point tracks (TRACKS.npz)",
        description=(
            "Run the articulation belief over recorded tracks and print one JSON object: "
            "status (ok | no_motion_observed | insufficient_points | poor_fit), cause, type "
            "(null when nothing was observed), type_probs, axis, pivot, entropy (per step), "
            "steps, frames_used, points_used, points_valid, sigma, inlier_fraction, motion. "
            "TRACKS.npz holds 'points' (T+1, M, 3), NaN where unobserved, and optionally "
            "'part_points' (P, 3). Exit status: 0 (ok, no_motion_observed), 2 (bad input), "
            f"{EXIT_NO_ESTIMATE} (insufficient_points, poor_fit; the JSON is printed)."
        ),
    )
    p.add_argument(
        "tracks",
        help="path to TRACKS.npz, or an RGB-D sequence folder / ROS bag "
        "(tracked first with `hiddenkin track`'s defaults)",
    )
    p.add_argument(
        "--units",
        choices=("m", "mm"),
        default="m",
        help="unit of every length in the file (default m); coordinates implausible for "
        "metres are an error",
    )
    p.add_argument(
        "--particles",
        type=int_range(3, _MAX_PARTICLES),
        default=200,
        help=f"number of particles K in [3, {_MAX_PARTICLES}] (the entropy costs O(K^2))",
    )
    p.add_argument(
        "--sigma",
        type=float_range(0.0, 1.0, lo_open=True),
        default=None,
        help="track noise std per coordinate in metres, in (0, 1] (default: estimated)",
    )
    p.add_argument("--prior", default="uniform", help="prior: uniform | geometric | learned")
    p.add_argument("--seed", type=int_range(0, SEED_MAX), default=0, help=f"in [0, {SEED_MAX}]")
    p.add_argument(
        "--mode",
        choices=("anchored", "pairs"),
        default="anchored",
        help="score motion from the first frame (default) or frame to frame",
    )
    p.add_argument(
        "--temperature",
        type=float_range(0.0, 1.0, lo_open=True),
        default=None,
        help="likelihood exponent in (0, 1] (calibration; default: BeliefConfig's)",
    )
    p.add_argument(
        "--pivot-reach",
        type=float_range(0.0, 100.0),
        default=None,
        help="scale in metres of the prior against a hinge beyond the tracked part "
        "(BeliefConfig.pivot_reach; 0 disables it; default: BeliefConfig's)",
    )
    p.add_argument(
        "--both-directions",
        action="store_true",
        help="do not assume the first frame is the least-open state",
    )
    p.add_argument(
        "--plot", default=None, help="write entropy / type probabilities here (after the JSON)"
    )
    add_rerun_flag(p)
    p.set_defaults(func=_estimate)

    s = sub.add_parser("synth-tracks", help="write synthetic tracks of a moving panel")
    s.add_argument("--out", required=True)
    s.add_argument("--type", choices=("revolute", "prismatic", "fixed"), default="revolute")
    s.add_argument("--steps", type=int_range(1, 100_000), default=20)
    s.add_argument("--points", type=int_range(3, 1_000_000), default=300)
    s.add_argument(
        "--opening",
        type=float_range(0.0, 10.0),
        default=None,
        help="total displacement (rad or m)",
    )
    s.add_argument("--noise", type=float_range(0.0, 1.0), default=0.0015)
    s.add_argument("--glitch", type=float_range(0.0, 1.0), default=0.1)
    s.add_argument("--missing", type=float_range(0.0, 1.0), default=0.2)
    s.add_argument("--seed", type=int_range(0, SEED_MAX), default=0)
    s.set_defaults(func=_synth)
