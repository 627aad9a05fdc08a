"""RGB-D sequence folders: read, validate and write.

A sequence folder ``SEQ/`` holds::

    intrinsics.json   {"width", "height", "fx", "fy", "cx", "cy", "depth_scale"}
    camera_pose.json  optional 4x4 camera-to-world (OpenCV axes: x right, y down, z forward)
    color/000000.png  8-bit RGB, one per frame, in order
    depth/000000.png  16-bit unsigned depth in ``depth_scale`` metres per unit, 0 = no reading
    mask/000000.png   optional 8-bit, nonzero = target part (frame 0 is enough)
    truth.json        optional ground truth of a simulated recording (not read here)

Frames are numbered from 0 without gaps; colour and depth must have the same frames and
the size given in ``intrinsics.json``. Every malformed input raises :class:`SequenceError`
(a ``ValueError``) naming the file.
"""

from __future__ import annotations

import json
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = [
    "Intrinsics",
    "SequenceError",
    "RGBDSequence",
    "open_sequence",
    "write_sequence",
    "write_frame",
    "read_png",
]

_FRAME = re.compile(r"^(\d{6})\.png$")


class SequenceError(ValueError):
    """A sequence folder (or bag) that cannot be read as documented."""


@dataclass(frozen=True)
class Intrinsics:
    """Pinhole intrinsics of the depth image (colour is registered to depth).

    Attributes:
        width, height: image size (pixels).
        fx, fy: focal lengths (pixels).
        cx, cy: principal point (pixels).
        depth_scale: metres per depth unit (0.001 for millimetre PNGs).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    depth_scale: float = 0.001

    def __post_init__(self) -> None:
        if self.width < 2 or self.height < 2:
            raise SequenceError(
                f"intrinsics: width and height must be >= 2, got {self.width} x {self.height}"
            )
        for name in ("fx", "fy", "depth_scale"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise SequenceError(f"intrinsics: {name} must be finite and > 0, got {v!r}")
        for name in ("cx", "cy"):
            if not np.isfinite(getattr(self, name)):
                raise SequenceError(f"intrinsics: {name} must be finite")

    @classmethod
    def from_fov(cls, width: int, height: int, fovy_deg: float, depth_scale: float = 0.001):
        """Square pixels with vertical field of view ``fovy_deg``, centred principal point."""
        f = 0.5 * height / np.tan(np.deg2rad(fovy_deg) / 2)
        return cls(
            width, height, float(f), float(f), (width - 1) / 2, (height - 1) / 2, depth_scale
        )

    def to_json(self) -> dict:
        """The ``intrinsics.json`` object."""
        return dict(self.__dict__)


def read_png(path: Path, kind: str) -> np.ndarray:
    """Read one PNG frame.

    Args:
        path: the file.
        kind: ``"color"`` (8-bit RGB, ``(H, W, 3)`` uint8), ``"depth"`` (16-bit, ``(H, W)``
            uint16) or ``"mask"`` (8-bit, ``(H, W)`` bool, nonzero = part).

    Raises:
        SequenceError: unreadable, truncated or of the wrong bit depth.
    """
    from PIL import Image, UnidentifiedImageError

    try:
        with Image.open(path) as im:
            im.load()
            mode = im.mode
            arr = np.asarray(im)
    except FileNotFoundError:
        raise SequenceError(f"missing frame {path}") from None
    except (OSError, UnidentifiedImageError, SyntaxError, ValueError) as e:
        raise SequenceError(f"cannot read {path} (truncated or not a PNG?): {e}") from None
    if kind == "color":
        if arr.ndim == 2:
            arr = np.repeat(arr[..., None], 3, -1)
        if arr.dtype != np.uint8 or arr.shape[-1] not in (3, 4):
            raise SequenceError(f"{path}: colour must be 8-bit RGB, got mode {mode}")
        return np.ascontiguousarray(arr[..., :3])
    if kind == "depth":
        if arr.ndim != 2 or arr.dtype not in (np.uint16, np.int32, np.uint32, np.int64):
            raise SequenceError(
                f"{path}: depth must be a 16-bit single-channel PNG, got mode {mode}"
            )
        if arr.dtype != np.uint16:
            if arr.min() < 0 or arr.max() > 65535:
                raise SequenceError(f"{path}: depth values outside 16 bits")
            arr = arr.astype(np.uint16)
        return arr
    if kind == "mask":
        if arr.ndim == 3:
            arr = arr[..., 0]
        return arr != 0
    raise ValueError(f"unknown frame kind {kind!r}")


def _read_json(path: Path) -> object:
    try:
        return json.loads(path.read_text())
    except json.JSONDecodeError as e:
        raise SequenceError(f"{path}: invalid JSON ({e})") from None


def _frame_numbers(folder: Path) -> list[int]:
    if not folder.is_dir():
        return []
    nums = sorted(int(m.group(1)) for p in folder.iterdir() if (m := _FRAME.match(p.name)))
    return nums


class RGBDSequence:
    """An RGB-D sequence (a folder, or frames held in memory).

    Frames are read lazily from disk; :meth:`depth_m` gives metric depth with NaN where the
    sensor gave no reading.

    Attributes:
        intrinsics: the camera intrinsics.
        camera_pose: ``(4, 4)`` camera-to-world (OpenCV axes).
        num_frames: ``T + 1``.
        source: where the frames come from (for error messages).
    """

    def __init__(
        self, intrinsics: Intrinsics, camera_pose: np.ndarray, num_frames: int, source: str, reader
    ) -> None:
        self.intrinsics = intrinsics
        self.camera_pose = np.asarray(camera_pose, dtype=np.float64)
        self.num_frames = int(num_frames)
        self.source = source
        self._reader = reader

    def __len__(self) -> int:
        return self.num_frames

    def color(self, t: int) -> np.ndarray:
        """``(H, W, 3)`` uint8 colour of frame ``t``."""
        return self._checked(self._reader("color", t), t, "color")

    def depth_raw(self, t: int) -> np.ndarray:
        """``(H, W)`` uint16 depth of frame ``t`` in ``depth_scale`` units."""
        return self._checked(self._reader("depth", t), t, "depth")

    def depth_m(self, t: int) -> np.ndarray:
        """``(H, W)`` float32 depth of frame ``t`` in metres, NaN where there is no reading."""
        d = self.depth_raw(t).astype(np.float32) * np.float32(self.intrinsics.depth_scale)
        d[d <= 0] = np.nan
        return d

    def mask(self, t: int = 0) -> np.ndarray | None:
        """``(H, W)`` bool target-part mask of frame ``t``, or None when there is none."""
        m = self._reader("mask", t)
        return None if m is None else self._checked(m, t, "mask")

    def _checked(self, arr: np.ndarray, t: int, kind: str) -> np.ndarray:
        h, w = self.intrinsics.height, self.intrinsics.width
        if arr.shape[:2] != (h, w):
            raise SequenceError(
                f"{self.source}: {kind} frame {t} is {arr.shape[1]} x {arr.shape[0]}, the "
                f"intrinsics say {w} x {h}"
            )
        return arr


def _parse_intrinsics(path: Path) -> Intrinsics:
    if not path.exists():
        raise SequenceError(f"missing {path}")
    d = _read_json(path)
    keys = ("width", "height", "fx", "fy", "cx", "cy")
    if not isinstance(d, dict) or any(k not in d for k in keys):
        raise SequenceError(f"{path}: needs keys {', '.join(keys)} (and depth_scale)")
    try:
        return Intrinsics(
            int(d["width"]),
            int(d["height"]),
            float(d["fx"]),
            float(d["fy"]),
            float(d["cx"]),
            float(d["cy"]),
            float(d.get("depth_scale", 0.001)),
        )
    except (TypeError, ValueError) as e:
        if isinstance(e, SequenceError):
            raise SequenceError(f"{path}: {e}") from None
        raise SequenceError(f"{path}: {e}") from None


def _parse_pose(path: Path) -> np.ndarray:
    if not path.exists():
        return np.eye(4)
    try:
        pose = np.asarray(_read_json(path), dtype=np.float64)
    except (TypeError, ValueError) as e:
        raise SequenceError(f"{path}: must be a 4x4 matrix ({e})") from None
    if pose.shape != (4, 4) or not np.isfinite(pose).all():
        raise SequenceError(f"{path}: must be a finite 4x4 matrix, got shape {pose.shape}")
    r = pose[:3, :3]
    if not np.allclose(r @ r.T, np.eye(3), atol=1e-4) or np.linalg.det(r) < 0:
        raise SequenceError(f"{path}: the rotation block is not a rotation")
    return pose


def open_sequence(folder: str | Path) -> RGBDSequence:
    """Open a sequence folder (see the module docstring) and check its layout.

    Raises:
        SequenceError: a missing or malformed file, missing or mismatched frames.
    """
    root = Path(folder)
    if not root.is_dir():
        raise SequenceError(f"no sequence folder at {root}")
    intr = _parse_intrinsics(root / "intrinsics.json")
    pose = _parse_pose(root / "camera_pose.json")
    color, depth = _frame_numbers(root / "color"), _frame_numbers(root / "depth")
    if not depth:
        raise SequenceError(f"{root / 'depth'}: no frames (000000.png, 000001.png, ...)")
    if not color:
        raise SequenceError(f"{root / 'color'}: no frames (000000.png, 000001.png, ...)")
    for name, nums in (("depth", depth), ("color", color)):
        missing = sorted(set(range(max(nums) + 1)) - set(nums))
        if missing:
            raise SequenceError(
                f"{root / name}: missing frame {missing[0]:06d}.png ({len(missing)} missing)"
            )
    if len(color) != len(depth):
        raise SequenceError(f"{root}: {len(color)} colour frames but {len(depth)} depth frames")
    if len(depth) < 2:
        raise SequenceError(f"{root}: needs at least 2 frames, found {len(depth)}")
    masks = set(_frame_numbers(root / "mask"))

    def reader(kind: str, t: int):
        if kind == "mask" and t not in masks:
            return None
        return read_png(root / kind / f"{t:06d}.png", kind)

    return RGBDSequence(intr, pose, len(depth), str(root), reader)


def write_frame(
    root: Path,
    t: int,
    color: np.ndarray | None,
    depth: np.ndarray | None,
    mask: np.ndarray | None = None,
) -> None:
    """Write frame ``t`` of a sequence folder (any of the images may be omitted).

    Args:
        root: the sequence folder.
        t: frame number.
        color: ``(H, W, 3)`` uint8.
        depth: ``(H, W)`` uint16 depth in ``depth_scale`` units.
        mask: ``(H, W)`` bool.
    """
    from PIL import Image

    name = f"{t:06d}.png"
    if color is not None:
        (root / "color").mkdir(parents=True, exist_ok=True)
        Image.fromarray(np.ascontiguousarray(color, dtype=np.uint8)).save(root / "color" / name)
    if depth is not None:
        if depth.dtype != np.uint16:
            raise ValueError("depth must be uint16 (depth_scale units)")
        (root / "depth").mkdir(parents=True, exist_ok=True)
        Image.fromarray(depth).save(root / "depth" / name)
    if mask is not None:
        (root / "mask").mkdir(parents=True, exist_ok=True)
        Image.fromarray((np.asarray(mask) != 0).astype(np.uint8) * 255).save(root / "mask" / name)


def write_sequence(
    root: str | Path,
    intrinsics: Intrinsics,
    colors: list[np.ndarray],
    depths: list[np.ndarray],
    masks: dict[int, np.ndarray] | None = None,
    camera_pose: np.ndarray | None = None,
    truth: dict | None = None,
) -> Path:
    """Write a whole sequence folder.

    Args:
        root: the folder (created).
        intrinsics: camera intrinsics.
        colors: ``T + 1`` images ``(H, W, 3)`` uint8.
        depths: ``T + 1`` images ``(H, W)`` uint16.
        masks: frame number -> ``(H, W)`` bool.
        camera_pose: ``(4, 4)`` camera-to-world (OpenCV axes); identity when omitted.
        truth: written as ``truth.json`` when given.

    Returns:
        The folder.
    """
    root = Path(root)
    root.mkdir(parents=True, exist_ok=True)
    write_meta(root, intrinsics, camera_pose, truth)
    for t, (c, d) in enumerate(zip(colors, depths, strict=True)):
        write_frame(root, t, c, d, (masks or {}).get(t))
    return root


def write_meta(
    root: Path, intrinsics: Intrinsics, camera_pose: np.ndarray | None, truth: dict | None = None
) -> None:
    """Write ``intrinsics.json``, ``camera_pose.json`` and (when given) ``truth.json``."""
    root.mkdir(parents=True, exist_ok=True)
    (root / "intrinsics.json").write_text(json.dumps(intrinsics.to_json(), indent=1))
    if camera_pose is not None:
        (root / "camera_pose.json").write_text(json.dumps(np.asarray(camera_pose).tolist()))
    if truth is not None:
        (root / "truth.json").write_text(json.dumps(truth, indent=1))
