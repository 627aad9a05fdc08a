"""``hiddenkin estimate``: the belief on recorded tracks; ``hiddenkin synth-tracks``."""

from __future__ import annotations

import argparse
from pathlib import Path

from hiddenkin.articulation.belief import BeliefConfig


def _estimate(args: argparse.Namespace) -> int:
    from hiddenkin.articulation.estimate import estimate_from_tracks, load_tracks, plot_estimate

    if args.particles < 3:
        raise ValueError(f"--particles must be >= 3, got {args.particles}")
    cfg = BeliefConfig(
        mode=args.mode, temperature=args.temperature, opening_only=not args.both_directions
    )
    result = estimate_from_tracks(
        load_tracks(args.tracks),
        particles=args.particles,
        sigma=args.sigma,
        prior=args.prior,
        seed=args.seed,
        config=cfg,
    )
    if args.plot:
        Path(args.plot).parent.mkdir(parents=True, exist_ok=True)
        plot_estimate(result, args.plot)
    print(result.to_json())
    return 0


def _synth(args: argparse.Namespace) -> int:
    import numpy as np

    from hiddenkin.articulation.estimate import save_tracks
    from hiddenkin.articulation.joints import JointType
    from hiddenkin.articulation.synthetic import TrackNoise, make_tracks, random_joint, random_panel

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
            "type, type_probs, axis, pivot, entropy (per step), steps. TRACKS.npz holds "
            "'points' (T+1, M, 3) in metres, NaN where unobserved, and optionally "
            "'part_points' (P, 3)."
        ),
    )
    p.add_argument("tracks", help="path to TRACKS.npz")
    p.add_argument("--particles", type=int, default=200, help="number of particles K")
    p.add_argument(
        "--sigma",
        type=float,
        default=None,
        help="track noise std per coordinate in metres (default: estimated)",
    )
    p.add_argument("--prior", default="uniform", help="prior: uniform | geometric | learned")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument(
        "--mode",
        choices=("anchored", "pairs"),
        default="anchored",
        help="score motion from the first frame (default) or frame to frame",
    )
    p.add_argument(
        "--temperature",
        type=float,
        default=BeliefConfig().temperature,
        help="likelihood exponent in (0, 1] (calibration)",
    )
    p.add_argument(
        "--both-directions",
        action="store_true",
        help="do not assume the first frame is the least-open state",
    )
    p.add_argument("--plot", default=None, help="write entropy / type probabilities PNG here")
    p.set_defaults(func=_estimate)

    s = sub.add_parser("synth-tracks", help="write synthetic tracks of a moving panel")
    s.add_argument("--out", required=True)
    s.add_argument("--type", choices=("revolute", "prismatic", "fixed"), default="revolute")
    s.add_argument("--steps", type=int, default=20)
    s.add_argument("--points", type=int, default=300)
    s.add_argument("--opening", type=float, default=None, help="total displacement (rad or m)")
    s.add_argument("--noise", type=float, default=0.0015)
    s.add_argument("--glitch", type=float, default=0.1)
    s.add_argument("--missing", type=float, default=0.2)
    s.add_argument("--seed", type=int, default=0)
    s.set_defaults(func=_synth)
