"""``hiddenkin eval``: the estimation and manipulation tables (argument parsing only).

``eval estimation`` runs :func:`hiddenkin.eval.estimation.run_table` (every method on every
split, kind and seed; one JSONL per run, resumed when rerun; ``table.md``, ``table.tex``,
``convergence.md`` and one PNG per run); ``eval manipulation`` runs
:func:`hiddenkin.eval.manipulation.run_manipulation`. ``--tracker icp`` hands the
estimation grid the RGB-D path of :mod:`hiddenkin.perception.live` as its track source;
``--sensor rgbd`` hands the manipulation grid :class:`RgbdStudent` (the real-robot loop,
:class:`hiddenkin.deploy.Deployment`, on a simulated camera) and the same stream's tracks.
"""

from __future__ import annotations

import argparse
import functools

__all__ = ["register"]


def icp_tracks(size: tuple[int, int], points: int, robot: str, sensor: str | None = None):
    """The RGB-D path's tracks (a :class:`hiddenkin.eval.harness.TrackSource`): a camera at
    the robot's default placement (``perception.record.CAMERA_OFFSETS``) renders ``size``
    (width, height) colour and depth each step (with the depth sensor preset ``sensor``'s
    errors, ``hiddenkin.sim.depth_sensor``; ``None``: none), ``points`` points of the part
    are registered to every frame (:class:`hiddenkin.perception.live.RenderedTracks`)."""
    from hiddenkin.perception.live import LiveTrackConfig, RenderedTracks
    from hiddenkin.perception.record import RecordConfig
    from hiddenkin.perception.track import TrackConfig

    camera = RecordConfig(width=size[0], height=size[1], robot=robot, sensor=sensor)
    return RenderedTracks(LiveTrackConfig(camera, TrackConfig(points=points)))


SEGMENTS = ("mask", "handle-pixel")
"""How the ``@rgbd`` rows find the part in the first frame: ``mask``, the part's mask as a
promptable segmenter (SAM 2) gives it, simulated by the renderer's segmentation of the
part (its pixels with a depth reading); ``handle-pixel``, the geometric region growing
from the clicked handle pixel (:class:`hiddenkin.perception.segment.HandlePixelSegmenter`),
which on these cabinets spreads onto the fronts beside the part."""


class RgbdStudent:
    """A student on a simulated RealSense-like camera through the real-robot loop (an
    :class:`hiddenkin.eval.rgbd.RgbdAgent`): each episode a
    :class:`hiddenkin.perception.live.SimulatedCamera` renders the scene with the depth
    sensor model, the part's mask (``segment="mask"``, :data:`SEGMENTS`) or the handle
    pixel a person would click, with that pixel for the handle cue, starts a
    :class:`hiddenkin.deploy.Deployment` (seeded by the episode; the floor out of the
    scene cloud, :func:`rgbd_stream`), and every step's frame and the robot's
    proprioception go through it; its commands drive the simulated arm.
    The safety layer runs at the policy's own limits, without smoothing
    (:meth:`hiddenkin.deploy.SafetyConfig.policy_box`): the row measures what the sensing
    changes, not what tighter limits would."""

    def __init__(self, checkpoint: str, sensor: str = "d455", segment: str = "mask") -> None:
        import json
        from dataclasses import replace

        from hiddenkin.deploy import SafetyConfig
        from hiddenkin.learning.checkpoint import POLICY_FORMAT, load_checkpoint
        from hiddenkin.learning.config import config_from_dict
        from hiddenkin.perception.live import RGBD_CAMERA, SimulatedCamera

        if segment not in SEGMENTS:
            raise ValueError(f"segment must be one of {', '.join(SEGMENTS)}, got {segment!r}")
        self.checkpoint = checkpoint
        self.segment = segment
        self.camera = SimulatedCamera(replace(RGBD_CAMERA, sensor=sensor))
        ck = load_checkpoint(checkpoint, POLICY_FORMAT)
        box = config_from_dict(json.loads(ck["config"]), stored=True).actions
        self.safety = SafetyConfig.policy_box(box.max_translation, box.max_rotation)
        self.dep = None

    @staticmethod
    def _proprio(env):
        p = env.proprioception()
        return p[: len(p) - 3]  # the robot's own entries; the part's centre is perceived

    def start(self, env, rng, seed: int):
        from hiddenkin.deploy import DeployConfig, Deployment

        rgb, raw, pixel, intr, pose, views = self.camera.start(env, rng)
        target = self.camera.part_mask if self.segment == "mask" else pixel
        cfg = DeployConfig(stream=rgbd_stream(), safety=self.safety, seed=int(seed))
        self.dep = Deployment(self.checkpoint, cfg)
        cmd = self.dep.reset(
            rgb, raw, target, intr, pose, self._proprio(env), views=views, handle_pixel=pixel
        )
        return cmd.target()

    def act(self, env):
        rgb, raw, views = self.camera.frame(env)
        return self.dep.act(rgb, raw, self._proprio(env), views).target()

    def readout(self) -> dict:
        s = self.dep.state
        return {"estimate": s.estimate, "entropy": s.entropy, "ms": s.ms}

    def close(self) -> None:
        self.camera.close()


FLOOR_CLEARANCE = 0.02
"""The ``@rgbd`` rows' scene clouds drop the points less than this high (m): the floor
(the simulated world's at ``z = 0``, with the depth noise), which the students' training
clouds never hold (``StreamConfig.min_height``)."""


def rgbd_stream(points: int = 500):
    """The ``@rgbd`` rows' :class:`hiddenkin.perception.stream.StreamConfig`: ``points``
    tracked points, the floor out of the scene cloud, the part's points as the cameras
    see them (``observed_part``)."""
    from hiddenkin.perception.stream import StreamConfig
    from hiddenkin.perception.track import TrackConfig

    return StreamConfig(
        track=TrackConfig(points=points), min_height=FLOOR_CLEARANCE, observed_part=True
    )


def rgbd_tracks(points: int = 500, sensor: str = "d455", segment: str = "mask"):
    """The ``flow-following@rgbd`` row's tracks: :class:`hiddenkin.perception.live.
    StreamTracks` on the closed loop's camera, ``points`` tracked points, the part found
    as ``segment`` says (:data:`SEGMENTS`)."""
    from dataclasses import replace

    from hiddenkin.perception.live import RGBD_CAMERA, StreamTracks

    if segment not in SEGMENTS:
        raise ValueError(f"segment must be one of {', '.join(SEGMENTS)}, got {segment!r}")
    cam = replace(RGBD_CAMERA, sensor=sensor)
    return StreamTracks(cam, rgbd_stream(points), segment=segment)


def _backend(args: argparse.Namespace):
    """The runs' backend of ``--backend`` / ``--address`` (``None``: local processes)."""
    if args.backend == "local":
        if args.address is not None:
            raise ValueError("--address needs --backend ray")
        return None
    from hiddenkin.eval.ray_backend import RayBackend, require_ray

    require_ray()
    return RayBackend(address=args.address)


def _backend_args(p: argparse.ArgumentParser) -> None:
    """``--backend`` and ``--address`` (the runs as local processes or Ray tasks)."""
    p.add_argument(
        "--backend",
        choices=("local", "ray"),
        default="local",
        help="run the runs in local worker processes (default) or as Ray tasks "
        "(pip install 'hiddenkin[dist]'; --workers: tasks at a time)",
    )
    p.add_argument(
        "--address",
        default=None,
        metavar="auto|HOST:PORT",
        help="--backend ray: the Ray cluster to join (default: start a local one)",
    )


def _estimation(args: argparse.Namespace) -> int:
    import torch

    from hiddenkin.commands.argtypes import robot_from_args
    from hiddenkin.eval.estimation import run_table
    from hiddenkin.eval.workers import default_workers

    args.robot = robot_from_args(args)
    # the tensors are small: extra OpenMP threads only spin against other processes
    torch.set_num_threads(args.threads)
    backend = _backend(args)
    kinds = ["door", "drawer"] if args.objects == "both" else [args.objects]
    splits = [s.strip() for s in args.split.split(",") if s.strip()]
    methods = [m.strip() for m in args.methods.split(",") if m.strip()]
    # a picklable factory: the worker processes build their own renderer
    source = None
    if args.tracker == "icp":
        if args.depth_sensor is not None:
            from hiddenkin.sim.depth_sensor import sensor_preset

            sensor_preset(args.depth_sensor)  # a bad name fails here, not in the workers
        source = functools.partial(
            icp_tracks, args.icp_size, args.icp_points, args.robot, args.depth_sensor
        )
    elif args.depth_sensor is not None:
        raise ValueError("--depth-sensor is for --tracker icp (the rendered depth images)")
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
        track_source=source,
        backend=backend,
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

    from hiddenkin.commands.argtypes import robot_from_args
    from hiddenkin.eval.manipulation import run_manipulation
    from hiddenkin.eval.workers import default_workers

    args.robot = robot_from_args(args)
    torch.set_num_threads(1)
    backend = _backend(args)
    ck = _assignments(args.checkpoint, "--checkpoint", "PATH")
    priors = _assignments(args.prior, "--prior", "PRIOR")
    methods = args.methods or (_RGBD_DEFAULT if args.sensor == "rgbd" else _METHODS_DEFAULT)
    rows = [m.strip() for m in methods.split(",") if m.strip()]
    rgbd = None
    if args.sensor == "rgbd":
        from hiddenkin.eval.manipulation import RgbdSources

        rows = [r if r.endswith("@rgbd") else f"{r}@rgbd" for r in rows]
        rgbd = RgbdSources(
            functools.partial(RgbdStudent, sensor=args.depth_sensor, segment=args.segment),
            functools.partial(rgbd_tracks, args.icp_points, args.depth_sensor, args.segment),
        )
    split = args.split or ("own" if args.objects_file else _MANIP_DEFAULT)
    splits = [s.strip() for s in split.split(",") if s.strip()]
    run_manipulation(
        rows,
        splits,
        args.seeds,
        args.limit,
        args.out,
        robot=args.robot,
        steps=args.steps,
        checkpoints=ck,
        workers=args.workers or (1 if backend is None else default_workers()),
        train_dir=args.train,
        train_preset=args.train_preset,
        train_overrides=(
            {"dagger": {"iterations": args.train_iterations}} if args.train_iterations else None
        ),
        train_workers=args.train_workers or default_workers(),
        priors=priors,
        objects_file=args.objects_file,
        backend=backend,
        rgbd=rgbd,
    )
    return 0


def _imitation(args: argparse.Namespace) -> int:
    import torch

    from hiddenkin.eval.imitation import run_imitation

    torch.set_num_threads(1)
    rows = [m.strip() for m in args.methods.split(",") if m.strip()]
    run_imitation(
        rows,
        [s.strip() for s in args.split.split(",") if s.strip()],
        args.seeds,
        args.limit,
        args.out,
        [e.strip() for e in args.executor.split(",") if e.strip()],
        checkpoints=_assignments(args.checkpoint, "--checkpoint", "PATH"),
        steps=args.steps,
        workers=args.workers,
        teacher=args.teacher,
    )
    return 0


_METHODS_DEFAULT = "expert,flow-following,wang,hsaur,akm,partmanip,nap-wo-post,obs-flow,ours"
_RGBD_DEFAULT = "flow-following,ours"
_MANIP_DEFAULT = "train_door,val_door,train_drawer,val_drawer,riddle"


def register(subparsers) -> None:
    """Add the ``eval`` command group."""
    from hiddenkin.commands.argtypes import add_robot_flags, int_range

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
    add_robot_flags(e, "gripper")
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
    e.add_argument(
        "--depth-sensor",
        default=None,
        metavar="PRESET",
        help="--tracker icp: a depth camera's errors on the rendered depth (d455; "
        "docs/sensor_model.md); default: none",
    )
    _backend_args(e)
    e.set_defaults(func=_estimation)
    m = sub.add_parser("manipulation", help="manipulation success (paper Table: success rate)")
    m.add_argument(
        "--methods",
        default=None,
        help=f"(default {_METHODS_DEFAULT}; with --sensor rgbd: {_RGBD_DEFAULT}) "
        "comma list of expert, flow-following, wang, hsaur, akm, partmanip, "
        "nap-wo-post, obs-flow, latent, ours, or any training recipe (hiddenkin recipes: "
        "ours-ppo-dh, ours-pull, ...; a learned row runs its recipe's committed checkpoints, "
        "one per seed); ROW@true-joint, ROW@zero-flow, ROW@still-pulls and ROW@hold "
        "evaluate a learned row another way (every particle the true joint; the belief "
        "inputs zeroed; a belief that also reads failed pulls; the fingers kept closed "
        "while they hold the handle); another training as METHOD@NAME with "
        "--checkpoint METHOD@NAME=PATH[,PATH...]",
    )
    m.add_argument(
        "--split",
        default=None,
        help=f"comma list (default {_MANIP_DEFAULT}; with --objects-file: own, its objects)",
    )
    m.add_argument(
        "--objects-file",
        dest="objects_file",
        default=None,
        metavar="FILE.json",
        help="your own objects, a JSON list of {path, joint, handle}: the split 'own' "
        "(table own_objects.md)",
    )
    m.add_argument("--seeds", type=int, default=3, help="evaluation seeds 0..S-1")
    m.add_argument(
        "--limit",
        type=int,
        default=None,
        help="first N objects per split (ArticuRiddle: N doors and N drawers)",
    )
    add_robot_flags(m, "franka")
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
    m.add_argument(
        "--sensor",
        choices=("sim", "rgbd"),
        default="sim",
        help="what the methods see: the simulator's clouds and tracks (default), or RGB-D in "
        "the loop: every row as ROW@rgbd (flow-following, ours, a recipe such as "
        "ours-sim2real), the cloud and the tracks from a camera's rendered depth through "
        "the real-robot loop (docs/deploy.md)",
    )
    m.add_argument(
        "--depth-sensor",
        dest="depth_sensor",
        default="d455",
        metavar="PRESET",
        help="--sensor rgbd: the camera's depth errors (d455, none; default d455)",
    )
    m.add_argument(
        "--segment",
        choices=SEGMENTS,
        default="mask",
        help="--sensor rgbd: how the part is found in the first frame: its mask as a "
        "promptable segmenter would give it (the renderer's, default), or the region grown "
        "from the handle pixel (which spreads onto the fronts beside the part)",
    )
    m.add_argument(
        "--icp-points",
        dest="icp_points",
        type=int_range(3, 100_000),
        default=500,
        help="--sensor rgbd: the part's points registered to every frame (default 500)",
    )
    m.add_argument("--out", default="runs/manip", help="output folder")
    m.add_argument(
        "--workers",
        type=int,
        default=None,
        help="worker processes (default 1; --backend ray: tasks at a time, default one per "
        "local CPU core)",
    )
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
    _backend_args(m)
    m.set_defaults(func=_manipulation)
    i = sub.add_parser(
        "imitation",
        help="a distilled student beside its teacher, phase by phase (docs/studies/imitation.md)",
    )
    i.add_argument(
        "--methods",
        default="ours",
        help="comma list of distilled rows (ours or a DAgger recipe; default ours)",
    )
    i.add_argument("--split", default="riddle,val_door,val_drawer", help="comma list of splits")
    i.add_argument(
        "--executor",
        default="teacher,student",
        help="whose actions are executed: teacher (its states), student (the student's "
        "own), or both (default)",
    )
    i.add_argument("--seeds", type=int, default=1, help="evaluation seeds (one training each)")
    i.add_argument("--limit", type=int, default=None, help="first N objects per split")
    i.add_argument("--steps", type=int, default=200, help="control steps per episode")
    i.add_argument(
        "--checkpoint", action="append", metavar="METHOD=PATH[,PATH...]", help="as for manipulation"
    )
    i.add_argument(
        "--teacher",
        choices=("state", "belief"),
        default=None,
        help="label (and execute) with this teacher instead of each checkpoint's; "
        "state: the episodes do not depend on the belief (use an --out of its own)",
    )
    i.add_argument("--workers", type=int, default=1, help="worker processes")
    i.add_argument("--out", default="runs/imitation", help="output folder")
    i.set_defaults(func=_imitation)
    p.set_defaults(func=lambda a: (p.print_help(), 2)[1])
