"""``hiddenkin track`` (RGB-D sequence -> TRACKS.npz) and ``hiddenkin record`` (simulated
RGB-D sequences); ``hiddenkin estimate SEQ/`` goes through :func:`tracks_from_sequence`."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

__all__ = ["register", "tracks_from_sequence", "is_sequence", "open_rerun", "add_rerun_flag"]

_TOPIC_FLAGS = ("color_topic", "depth_topic", "info_topic")
"""The bag-topic flags; unset (None) means :data:`hiddenkin.perception.bag.DEFAULT_TOPICS`
(read when a bag is opened, so that registering these commands imports nothing heavy)."""


def is_sequence(path: str | Path) -> bool:
    """Whether ``path`` names an RGB-D input (a sequence folder, with ``intrinsics.json`` or
    ``depth/``, or a ROS bag), not a file of tracks."""
    p = Path(path)
    if p.is_dir():
        return (
            (p / "intrinsics.json").exists()
            or (p / "metadata.yaml").exists()
            or (p / "depth").is_dir()
        )
    return p.suffix in (".bag", ".mcap", ".db3")


def _segmenter(args: argparse.Namespace):
    from hiddenkin.perception.segment import (
        HandlePixelSegmenter,
        MaskFile,
        Sam2Segmenter,
        parse_pixel,
    )

    spec = getattr(args, "mask_from", None)
    if spec:
        kind, value = spec
        if kind not in ("handle-pixel", "sam2"):
            raise ValueError(f"--mask-from must be 'handle-pixel X,Y' or 'sam2 X,Y', got {kind!r}")
        px = parse_pixel(value)
        if kind == "sam2":
            return Sam2Segmenter(px, getattr(args, "sam2_checkpoint", None)), px
        return HandlePixelSegmenter(px), px
    return MaskFile(getattr(args, "mask_dir", None)), None


def _open(args: argparse.Namespace, path: str):
    p = Path(path)
    if p.suffix in (".bag", ".mcap", ".db3") or (p.is_dir() and (p / "metadata.yaml").exists()):
        from hiddenkin.perception.bag import DEFAULT_TOPICS, open_bag

        given = (getattr(args, k, None) for k in _TOPIC_FLAGS)
        topics = [t or d for t, d in zip(given, DEFAULT_TOPICS, strict=True)]
        return open_bag(p, *topics)
    from hiddenkin.perception.sequence import open_sequence

    return open_sequence(p)


def tracks_from_sequence(
    args: argparse.Namespace, path: str, log=None, recording=None, with_tracks: bool = True
):
    """Segment and track an RGB-D input; returns the :class:`TrackResult`.

    ``recording`` (a :class:`hiddenkin.perception.viz.RerunRecording`) receives every
    frame's coloured cloud, and its tracked points when ``with_tracks``."""
    from hiddenkin.perception.register import RegistrationConfig
    from hiddenkin.perception.track import TrackConfig, track_sequence

    seq = _open(args, path)
    seg, px = _segmenter(args)
    mask = seg.segment(seq)
    cfg = TrackConfig(
        points=getattr(args, "points", 4000),
        registration=RegistrationConfig(method=getattr(args, "registration", "icp")),
    )
    res = track_sequence(seq, mask, cfg, handle_pixel=px, on_frame=log)
    if recording is not None:
        recording.log_sequence(seq, res.points if with_tracks else None)
    return res


def open_rerun(args: argparse.Namespace):
    """The recording ``--rerun FILE.rrd`` names, or None (opened before any work, so that
    a missing rerun-sdk or a bad path fails at once)."""
    path = getattr(args, "rerun", None)
    if not path:
        return None
    from hiddenkin.perception.viz import open_recording

    return open_recording(path)


def add_rerun_flag(p: argparse.ArgumentParser) -> None:
    """``--rerun FILE.rrd`` (the ``viz`` extra)."""
    p.add_argument(
        "--rerun",
        default=None,
        metavar="FILE.rrd",
        help="also write a Rerun recording: clouds, tracks, the belief's hypotheses and "
        "flow, entropy and type probabilities per frame (needs pip install "
        "'hiddenkin[viz]'; view with `rerun FILE.rrd`)",
    )


def _track(args: argparse.Namespace) -> int:
    rec = open_rerun(args)
    try:
        res = tracks_from_sequence(args, args.seq, log=lambda r: print(r.line()), recording=rec)
    finally:
        if rec is not None:
            rec.close()
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    res.save(out)
    if rec is not None:
        print(f"wrote {rec.path}")
    lost = sum(r.lost for r in res.reports)
    vouched = float((~__import__("numpy").isnan(res.points[1:, :, 0])).mean())
    print(
        f"wrote {out}: {res.points.shape[0]} frames x {res.points.shape[1]} points, "
        f"{vouched:.0%} vouched, {lost} frames lost, registration sigma "
        f"{res.registration_sigma * 1000:.2f} mm"
    )
    if args.plot:
        from hiddenkin.perception.plots import plot_tracking

        plot_tracking(res, args.plot)
    return 0


def _record(args: argparse.Namespace) -> int:
    from hiddenkin.perception.record import RecordConfig, record_split

    try:
        w, h = (int(v) for v in args.size.lower().split("x"))
    except ValueError:
        raise ValueError(f"--size expects WIDTHxHEIGHT, got {args.size!r}") from None
    cfg = RecordConfig(
        width=w,
        height=h,
        steps=args.steps,
        every=args.every,
        robot=args.robot,
        sensor=args.depth_sensor,
    )
    folders = record_split(args.split, args.out, args.limit, cfg, seed=args.seed)
    if args.bag:
        from hiddenkin.perception.bag import write_bag
        from hiddenkin.perception.sequence import open_sequence

        for f in folders:
            write_bag(open_sequence(f), f.with_suffix(".bag"))
            print(f"wrote {f.with_suffix('.bag')}")
    print(f"{len(folders)} sequences in {args.out}", file=sys.stderr)
    return 0


def add_input_flags(p: argparse.ArgumentParser) -> None:
    """Flags of an RGB-D input (segmentation, bag topics, tracker)."""
    g = p.add_argument_group("RGB-D input (a sequence folder or a ROS bag)")
    g.add_argument(
        "--mask-from",
        default=None,
        nargs=2,
        metavar=("KIND", "X,Y"),
        help="segment frame 0 from a pixel on the handle: 'handle-pixel X,Y' "
        "(geometric) or 'sam2 X,Y' (needs sam2 and --sam2-checkpoint); "
        "default: the mask file",
    )
    g.add_argument("--mask-dir", default=None, help="folder (or file) of the frame-0 mask")
    g.add_argument("--sam2-checkpoint", default=None, help="local SAM 2 checkpoint (.pt)")
    g.add_argument("--points", type=int, default=4000, help="points kept by FPS (M)")
    g.add_argument(
        "--registration",
        default="icp",
        choices=("icp", "plane", "gicp", "vgicp", "open3d-gicp", "open3d-plane", "naive"),
        help="registration backend (default: small_gicp point-to-point ICP)",
    )
    g.add_argument("--color-topic", default=None, help="bag colour topic")
    g.add_argument("--depth-topic", default=None, help="bag depth topic (aligned to colour)")
    g.add_argument("--info-topic", default=None, help="bag camera-info topic")


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "track",
        help="point tracks of the target part from an RGB-D sequence (folder or ROS bag)",
        description="Segment the part in frame 0, keep its front face, sample M points by "
        "FPS and register them to every frame; writes TRACKS.npz for "
        "`hiddenkin estimate` and prints per-frame fitness / inlier RMSE.",
    )
    p.add_argument("seq", help="sequence folder (see README) or ROS bag")
    p.add_argument("--out", required=True, help="TRACKS.npz to write")
    p.add_argument("--plot", default=None, help="PNG of the tracks and per-frame fitness")
    add_rerun_flag(p)
    add_input_flags(p)
    p.set_defaults(func=_track)

    r = sub.add_parser("record", help="record simulated RGB-D sequences (scripted expert)")
    r.add_argument(
        "--split",
        default="val_door",
        help="train_door | val_door | train_drawer | val_drawer | riddle",
    )
    r.add_argument("--limit", type=int, default=None, help="first N objects (riddle: spaced)")
    r.add_argument("--out", required=True, help="folder of sequences (one per object)")
    r.add_argument("--size", default="640x480", help="image WIDTHxHEIGHT")
    r.add_argument("--steps", type=int, default=160, help="control steps per episode (max)")
    r.add_argument("--every", type=int, default=2, help="frame every N steps while grasping")
    r.add_argument("--robot", default="gripper", choices=("gripper", "franka"))
    r.add_argument("--seed", type=int, default=0)
    r.add_argument("--bag", action="store_true", help="also write each sequence as a ROS bag")
    r.add_argument(
        "--depth-sensor",
        default=None,
        metavar="PRESET",
        help="a depth camera's errors on the depth images (d455; docs/sensor_model.md); "
        "default: none",
    )
    r.set_defaults(func=_record)
