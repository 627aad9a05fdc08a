"""Run folders: every step of a :class:`~hiddenkin.deploy.loop.Deployment` on disk, and
their replay.

A run folder ``RUN/`` holds::

    config.json        the deployment's settings, the checkpoint's path and SHA-256, the
                       intrinsics, the camera pose, the handle pixel (or mask.npz), the
                       handle frame when the caller gave it, torch's thread count, the
                       other views' intrinsics and poses
    mask.npz           the part mask of the first frame, when one was given
    steps/000000.npz   per step: rgb, depth (as given), the other views' frames, proprio,
                       the policy's action, the command (position, quaternion, fingers)
    run.json           written at close: the step count
    run.bag            optionally, the frames as a ROS 1 bag (``rosbags``)

Each file is written to a temporary name and renamed into place, so that a run killed
mid-step leaves whole files only. :func:`replay` runs the recorded frames through a fresh
:class:`Deployment` with the recorded settings and compares every command with the
recorded one, bit for bit (``hiddenkin replay RUN/``).
"""

from __future__ import annotations

import dataclasses
import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hiddenkin.deploy.safety import SafetyConfig
from hiddenkin.perception.register import RegistrationConfig
from hiddenkin.perception.sequence import Intrinsics
from hiddenkin.perception.stream import StreamConfig
from hiddenkin.perception.track import TrackConfig

__all__ = ["RUN_FORMAT", "RunRecorder", "ReplayResult", "replay", "config_to_json"]

RUN_FORMAT = "hiddenkin-run/1"


def _atomic_bytes(path: Path, data: bytes) -> None:
    tmp = path.with_name(f".{path.name}.tmp")
    with open(tmp, "wb") as f:
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
    os.replace(tmp, path)


def _atomic_json(path: Path, obj) -> None:
    _atomic_bytes(path, (json.dumps(obj, indent=1) + "\n").encode())


def _atomic_npz(path: Path, **arrays) -> None:
    import io

    buf = io.BytesIO()
    np.savez(buf, **arrays)
    _atomic_bytes(path, buf.getvalue())


def config_to_json(config) -> dict:
    """A :class:`~hiddenkin.deploy.loop.DeployConfig` as JSON."""
    return {
        "stream": dataclasses.asdict(config.stream),
        "safety": config.safety.to_json(),
        "seed": config.seed,
        "particles": config.particles,
        "motion_threshold": config.motion_threshold,
    }


def _tuples(d: dict, keys: tuple[str, ...]) -> dict:
    return {k: (tuple(v) if k in keys else v) for k, v in d.items()}


def config_from_json(d: dict):
    """The :class:`~hiddenkin.deploy.loop.DeployConfig` of :func:`config_to_json`."""
    from hiddenkin.deploy.loop import DeployConfig

    s = dict(d["stream"])
    tr = dict(s.pop("track"))
    reg = RegistrationConfig(**_tuples(tr.pop("registration"), ("max_corr",)))
    track = TrackConfig(**_tuples(tr, ("search_steps",)), registration=reg)
    return DeployConfig(
        stream=StreamConfig(track=track, **s),
        safety=SafetyConfig.from_json(d["safety"]),
        seed=int(d["seed"]),
        particles=d.get("particles"),
        motion_threshold=float(d["motion_threshold"]),
    )


class RunRecorder:
    """Writes a :class:`~hiddenkin.deploy.loop.Deployment`'s run to a folder (module
    docstring); pass it as the deployment's ``recorder``.

    Args:
        folder: the run folder (created; must be empty or absent).
        bag: also write the frames as ``run.bag`` at :meth:`close` (needs ``rosbags``).
    """

    def __init__(self, folder: str | Path, bag: bool = False) -> None:
        self.root = Path(folder)
        if self.root.exists() and any(self.root.iterdir()):
            raise ValueError(f"run folder {self.root} is not empty")
        if bag:
            try:
                import rosbags  # noqa: F401
            except ImportError:
                raise ValueError(
                    "recording a ROS bag needs the rosbags package: pip install rosbags"
                ) from None
        self.bag = bool(bag)
        (self.root / "steps").mkdir(parents=True, exist_ok=True)
        self.steps = 0
        self._intr: Intrinsics | None = None

    def start(
        self,
        dep,
        target,
        intrinsics: Intrinsics,
        camera_pose,
        handle_quat,
        views=(),
        handle_pixel=None,
    ):
        """Write ``config.json`` (and ``mask.npy``) at the deployment's reset."""
        import torch

        import hiddenkin

        self._intr, self._pose = intrinsics, np.asarray(camera_pose, np.float64)
        arr = np.asarray(target)
        tgt: dict = {}
        if arr.ndim == 2:
            _atomic_npz(self.root / "mask.npz", mask=arr.astype(bool))
            tgt["mask"] = "mask.npz"
            if handle_pixel is not None:
                tgt["handle_pixel"] = [float(v) for v in handle_pixel]
        else:
            tgt["pixel"] = [float(v) for v in arr]
        _atomic_json(
            self.root / "config.json",
            {
                "format": RUN_FORMAT,
                "hiddenkin": hiddenkin.__version__,
                "checkpoint": str(dep.checkpoint),
                "checkpoint_sha256": dep.checkpoint_sha256,
                "deploy": config_to_json(dep.config),
                "intrinsics": intrinsics.to_json(),
                "camera_pose": self._pose.tolist(),
                "target": tgt,
                "handle_quat": None if handle_quat is None else [float(v) for v in handle_quat],
                "torch_threads": torch.get_num_threads(),
                "views": [
                    {"intrinsics": v[2].to_json(), "camera_pose": np.asarray(v[3]).tolist()}
                    for v in views
                ],
            },
        )

    def step(self, t: int, rgb, depth, proprio, cmd, state, views=()) -> None:
        """Write step ``t``: the frames, the proprioception and the command."""
        extra = {}
        for i, (vr, vd) in enumerate(views):
            extra[f"view{i}_rgb"], extra[f"view{i}_depth"] = np.asarray(vr), np.asarray(vd)
        _atomic_npz(
            self.root / "steps" / f"{t:06d}.npz",
            **extra,
            rgb=np.asarray(rgb),
            depth=np.asarray(depth),
            proprio=np.asarray(proprio, np.float64),
            action=cmd.action,
            position=cmd.position,
            quaternion=cmd.quaternion,
            fingers=cmd.fingers,
            gripper=np.float64(cmd.gripper),
            clipped=np.bool_(cmd.clipped),
            entropy=np.float64(state.entropy),
        )
        self.steps = t + 1

    def close(self) -> None:
        """Write ``run.json`` (and ``run.bag``)."""
        _atomic_json(self.root / "run.json", {"format": RUN_FORMAT, "steps": self.steps})
        if self.bag and self._intr is not None:
            self._write_bag()

    def _write_bag(self) -> None:
        from hiddenkin.perception.bag import write_bag
        from hiddenkin.perception.sequence import RGBDSequence

        intr, steps = self._intr, self.root / "steps"

        def reader(kind: str, t: int):
            if kind == "mask":
                return None
            with np.load(steps / f"{t:06d}.npz") as z:
                if kind == "color":
                    return z["rgb"]
                d = z["depth"]
            if np.issubdtype(d.dtype, np.integer):
                return d.astype(np.uint16)
            d = np.nan_to_num(d / intr.depth_scale, nan=0.0, posinf=0.0)
            return np.clip(np.rint(d), 0, 65535).astype(np.uint16)

        seq = RGBDSequence(intr, self._pose, self.steps, str(self.root), reader)
        write_bag(seq, self.root / "run.bag")


@dataclass(frozen=True)
class ReplayResult:
    """What :func:`replay` found.

    Attributes:
        steps: steps recorded.
        replayed: steps replayed (up to and including the first that differs).
        first_mismatch: the first step whose command differs, or ``None``.
        detail: which field differs there, and both values.
    """

    steps: int
    replayed: int
    first_mismatch: int | None
    detail: str = ""

    @property
    def identical(self) -> bool:
        return self.first_mismatch is None and self.replayed == self.steps

    def line(self) -> str:
        """One printable line."""
        if self.identical:
            return f"replayed {self.steps} steps: every command identical, bit for bit"
        return f"step {self.first_mismatch}: {self.detail}"


_FIELDS = ("action", "position", "quaternion", "fingers", "gripper", "clipped")


def _read_run(root: Path) -> tuple[dict, list[Path]]:
    cfg_path = root / "config.json"
    if not cfg_path.is_file():
        raise ValueError(f"{root}: no config.json (not a run folder)")
    try:
        cfg = json.loads(cfg_path.read_text())
    except json.JSONDecodeError as e:
        raise ValueError(f"{cfg_path}: invalid JSON ({e})") from None
    if cfg.get("format") != RUN_FORMAT:
        raise ValueError(f"{cfg_path}: format {cfg.get('format')!r}, expected {RUN_FORMAT!r}")
    files = sorted((root / "steps").glob("[0-9]" * 6 + ".npz"))
    if not files:
        raise ValueError(f"{root / 'steps'}: no recorded steps")
    for i, f in enumerate(files):
        if f.name != f"{i:06d}.npz":
            raise ValueError(f"{root / 'steps'}: step {i:06d}.npz is missing")
    return cfg, files


def replay(run: str | Path, checkpoint: str | Path | None = None) -> ReplayResult:
    """Rerun a run folder's frames through a fresh deployment and compare its commands.

    Args:
        run: the run folder.
        checkpoint: the policy to replay with (default: the recorded path); its SHA-256
            must be the recorded one.

    Raises:
        ValueError: not a run folder, a missing step, or a checkpoint that is not the
            recorded one.
    """
    import torch

    from hiddenkin.deploy.loop import Deployment, file_sha256

    root = Path(run)
    cfg, files = _read_run(root)
    ck = Path(checkpoint) if checkpoint is not None else Path(cfg["checkpoint"])
    if not ck.is_file():
        raise ValueError(f"{root}: the recorded checkpoint {ck} does not exist (pass --checkpoint)")
    digest = file_sha256(ck)
    if digest != cfg["checkpoint_sha256"]:
        raise ValueError(
            f"{ck}: SHA-256 {digest[:12]}... is not the recorded checkpoint's "
            f"{cfg['checkpoint_sha256'][:12]}..."
        )
    threads = int(cfg.get("torch_threads", torch.get_num_threads()))
    if threads != torch.get_num_threads():
        torch.set_num_threads(threads)
    intr = Intrinsics(**cfg["intrinsics"])
    t = cfg["target"]
    if "mask" in t:
        with np.load(root / t["mask"]) as z:
            target = z["mask"]
    else:
        target = np.asarray(t["pixel"], dtype=np.float64)
    hpx = t.get("handle_pixel")
    hq = cfg.get("handle_quat")
    dep = Deployment(ck, config_from_json(cfg["deploy"]))
    view_cfg = cfg.get("views", [])
    for i, f in enumerate(files):
        with np.load(f) as z:
            rec = {k: z[k] for k in z.files}
        frames = [(rec[f"view{j}_rgb"], rec[f"view{j}_depth"]) for j in range(len(view_cfg))]
        if i == 0:
            views = [
                (*fr, Intrinsics(**v["intrinsics"]), np.asarray(v["camera_pose"]))
                for fr, v in zip(frames, view_cfg, strict=True)
            ]
            cmd = dep.reset(
                rec["rgb"],
                rec["depth"],
                target,
                intr,
                np.asarray(cfg["camera_pose"]),
                rec["proprio"],
                None if hq is None else np.asarray(hq),
                views,
                handle_pixel=None if hpx is None else np.asarray(hpx, dtype=np.float64),
            )
        else:
            cmd = dep.act(rec["rgb"], rec["depth"], rec["proprio"], frames)
        got = {
            "action": cmd.action,
            "position": cmd.position,
            "quaternion": cmd.quaternion,
            "fingers": cmd.fingers,
            "gripper": np.float64(cmd.gripper),
            "clipped": np.bool_(cmd.clipped),
        }
        for k in _FIELDS:
            a, b = np.asarray(rec[k]), np.asarray(got[k])
            if a.shape != b.shape or a.dtype != b.dtype or a.tobytes() != b.tobytes():
                return ReplayResult(
                    len(files),
                    i + 1,
                    i,
                    f"the {k} differs: recorded {a.tolist()}, replayed {b.tolist()}",
                )
    return ReplayResult(len(files), len(files), None)
