"""Recorded tracks on disk (``TRACKS.npz``): loading with one-line errors, units.

``TRACKS.npz`` format:

* ``points``: float ``(T+1, M, 3)``, world frame, metres: the positions of M tracked points
  on the target part in each of T+1 frames, the same point in the same row every frame
  (as a tracker registering every frame to the first gives them); NaN where a point is not
  observed in a frame. The first frame should be the least-open state (``opening_only``).
* ``part_points`` (optional): float ``(P, 3)`` points of the target part at the first frame,
  for the prior's reference and extent; defaults to the finite points of the first frame.
* ``object_points`` (optional): float ``(Q, 3)`` the rest of the object at the first frame;
  tells the geometric and learned priors which side of the part faces outward.
* ``handle_pos`` / ``handle_dir`` (optional): float ``(3,)`` the grasp point and the long
  direction of the handle, an appearance cue for the priors.
* ``registration_sigma`` (optional): float scalar, metres: the tracks come from a rigid
  registration whose error (of about this size per coordinate) is shared by every point of
  a frame; the belief then scores them with ``BeliefConfig.shared_sigma``.

Every way a file can fail to be such an archive (missing, a directory, empty, truncated,
a lone ``.npy``, a pickle, text, arrays of Python objects, strings or booleans) raises
:class:`TracksError` (a ``ValueError``) with one line naming the problem. Pickles are never
loaded: they can run code.

This module imports NumPy only.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

__all__ = [
    "Tracks",
    "TracksError",
    "UNITS",
    "MAX_EXTENT_M",
    "load_tracks",
    "save_tracks",
    "check_units",
]

UNITS = {"m": 1.0, "mm": 1e-3}
"""Length units ``--units`` accepts, as their size in metres."""

MAX_EXTENT_M = 5.0
"""Largest plausible extent (m) of a tracked part: beyond it the data are likely not in
metres."""

_SCALE_RATIO = 50.0
"""``points`` and ``part_points`` extents further apart than this are on different scales."""

_KEYS = ("points", "part_points", "object_points", "handle_pos", "handle_dir")


class TracksError(ValueError):
    """A tracks file or array that cannot be used, with a one-line reason."""


@dataclass(frozen=True)
class Tracks:
    """Recorded tracks: ``points`` ``(T+1, M, 3)`` and ``part_points`` ``(P, 3)``, metres."""

    points: np.ndarray
    part_points: np.ndarray
    object_points: np.ndarray | None = None
    handle_pos: np.ndarray | None = None
    handle_dir: np.ndarray | None = None
    registration_sigma: float | None = None

    def __post_init__(self) -> None:
        for name in _KEYS:
            v = getattr(self, name)
            if v is not None:
                object.__setattr__(self, name, _as_float(name, v))
        p = self.points
        if p.ndim != 3 or p.shape[-1] != 3:
            raise TracksError(f"points must have shape (T+1, M, 3), got {p.shape}")
        if p.shape[0] < 2:
            raise TracksError(f"points needs at least 2 frames, got {p.shape[0]}")
        if np.isinf(p).any():
            raise TracksError("points holds inf values; mark unobserved points with NaN")
        pp = self.part_points
        if pp.ndim != 2 or pp.shape[-1] != 3:
            raise TracksError(f"part_points must have shape (P, 3), got {pp.shape}")
        if np.isfinite(pp).all(-1).sum() < 3:
            raise TracksError("part_points needs at least 3 finite points")
        op = self.object_points
        if op is not None and (op.ndim != 2 or op.shape[-1] != 3):
            raise TracksError(f"object_points must have shape (Q, 3), got {op.shape}")
        for name in ("handle_pos", "handle_dir"):
            v = getattr(self, name)
            if v is not None and (v.shape != (3,) or not np.isfinite(v).all()):
                raise TracksError(f"{name} must be 3 finite numbers, got {v!r}")
        rs = self.registration_sigma
        if rs is not None:
            rs = float(np.asarray(_as_float("registration_sigma", rs)).reshape(-1)[0])
            if not (np.isfinite(rs) and rs >= 0):
                raise TracksError(f"registration_sigma must be finite and >= 0, got {rs!r}")
            object.__setattr__(self, "registration_sigma", rs)

    def scaled(self, factor: float) -> Tracks:
        """The same tracks with every length multiplied by ``factor`` (directions kept)."""
        if factor == 1.0:
            return self

        def mul(a: np.ndarray | None) -> np.ndarray | None:
            return None if a is None else a * factor

        return replace(
            self,
            points=self.points * factor,
            part_points=self.part_points * factor,
            object_points=mul(self.object_points),
            handle_pos=mul(self.handle_pos),
            registration_sigma=None
            if self.registration_sigma is None
            else self.registration_sigma * factor,
        )


def _as_float(name: str, value) -> np.ndarray:
    """``value`` as a float64 array; integers are accepted, booleans and the rest are not."""
    a = value.detach().cpu().numpy() if hasattr(value, "detach") else np.asarray(value)
    if a.dtype.kind in "fiu":
        return a.astype(np.float64, copy=False)
    raise TracksError(
        f"{name} must hold real numbers (float32 or float64 coordinates), got dtype {a.dtype}"
    )


def _extent(points: np.ndarray) -> float:
    """Largest side of the bounding box of the finite rows of ``points`` ``(..., 3)``."""
    q = points.reshape(-1, 3)
    q = q[np.isfinite(q).all(-1)]
    return float((q.max(0) - q.min(0)).max()) if len(q) else 0.0


def check_units(tracks: Tracks, units: str = "m") -> None:
    """Fail when the coordinates are implausible for metres.

    Args:
        tracks: tracks already converted to metres.
        units: the unit the caller said the file is in (named in the message).

    Raises:
        TracksError: the part spans more than :data:`MAX_EXTENT_M`, or ``points`` and
            ``part_points`` are on scales more than 50x apart.
    """
    hint = "pass --units mm (units='mm') if the file is in millimetres"
    if units != "m":
        hint = f"the file was read as {units}; check the unit of each array"
    for name in ("points", "part_points", "object_points"):
        a = getattr(tracks, name)
        ext = _extent(a) if a is not None else 0.0
        if ext > MAX_EXTENT_M:
            raise TracksError(
                f"{name} span {ext:.4g} m, implausible for a part of an object "
                f"(at most a few metres): {hint}"
            )
    # Only where both are measurable: too few observed points is the belief's to report.
    e_pts, e_part = _extent(tracks.points[0]), _extent(tracks.part_points)
    lo, hi = sorted((e_pts, e_part))
    if lo > 0 and hi / lo > _SCALE_RATIO:
        raise TracksError(
            f"points (extent {e_pts:.4g} m) and part_points (extent {e_part:.4g} m) are on "
            "different scales: give every array in the same unit (--units applies to all)"
        )


def _sniff(path: Path) -> None:
    """Fail with one line when ``path`` is not a readable zip archive."""
    if path.is_dir():
        raise TracksError(f"{path} is a directory, not a TRACKS.npz file")
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(8)
    except OSError as e:
        raise TracksError(f"cannot read {path}: {e.strerror or e}") from None
    if size == 0:
        raise TracksError(f"{path} is empty (0 bytes)")
    if head.startswith(b"\x93NUMPY"):
        raise TracksError(
            f"{path} is a single .npy array, not an .npz archive: write it with "
            "np.savez(path, points=...)"
        )
    if head[:1] == b"\x80":
        raise TracksError(
            f"{path} is a Python pickle, not an .npz archive; pickles are not loaded "
            "(they can run code): write the arrays with np.savez(path, points=...)"
        )
    if not head.startswith(b"PK"):
        kind = "text" if _looks_like_text(head) else "binary data"
        raise TracksError(
            f"{path} is not an .npz archive (it holds {kind}): write the arrays with "
            "np.savez(path, points=...)"
        )


def _looks_like_text(head: bytes) -> bool:
    try:
        head.decode("utf-8")
    except UnicodeDecodeError:
        return False
    return True


def _read_array(z, path: Path, key: str) -> np.ndarray:
    """One array of an open archive, every failure as one line."""
    try:
        return z[key]
    except ValueError as e:
        if "allow_pickle" in str(e) or "Object arrays" in str(e):
            raise TracksError(
                f"{path}: '{key}' holds Python objects, not numbers; pickled contents are "
                "not loaded (they can run code): store float arrays"
            ) from None
        raise TracksError(f"{path}: '{key}' is not a readable array ({e})") from None
    except (OSError, EOFError, zipfile.BadZipFile, KeyError) as e:
        raise TracksError(f"{path}: '{key}' is truncated or corrupt ({type(e).__name__})") from None


def load_tracks(path: str | Path, units: str = "m") -> Tracks:
    """Read a ``TRACKS.npz`` file (see the module docstring).

    Args:
        path: the file.
        units: ``"m"`` or ``"mm"``: the unit of every length in the file; the tracks are
            returned in metres.

    Returns:
        The tracks, in metres.

    Raises:
        FileNotFoundError: no file at ``path``.
        TracksError: anything else that keeps the file from being used (one line).
    """
    if units not in UNITS:
        raise TracksError(f"units must be one of {', '.join(UNITS)}, got {units!r}")
    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no tracks file at {path}")
    _sniff(path)
    try:
        z = np.load(path, allow_pickle=False)
    except (zipfile.BadZipFile, EOFError, OSError, ValueError) as e:
        raise TracksError(
            f"{path} is a truncated or corrupt .npz archive ({type(e).__name__})"
        ) from None
    with z:
        if "points" not in z.files:
            raise TracksError(f"{path} has no 'points' array (found {sorted(z.files)})")
        arrays = {k: _read_array(z, path, k) for k in _KEYS if k in z.files}
        if "registration_sigma" in z.files:
            rs = _read_array(z, path, "registration_sigma")
            if rs.size != 1:
                raise TracksError(f"{path}: 'registration_sigma' must be one number")
            arrays["registration_sigma"] = rs.reshape(())
    points = _as_float("points", arrays.pop("points"))
    if "part_points" not in arrays:
        if points.ndim != 3:
            raise TracksError(f"points must have shape (T+1, M, 3), got {points.shape}")
        arrays["part_points"] = points[0][np.isfinite(points[0]).all(-1)]
    tracks = Tracks(points, **arrays)
    return tracks.scaled(UNITS[units])


def save_tracks(path: str | Path, points: np.ndarray, part_points: np.ndarray | None = None):
    """Write a ``TRACKS.npz`` file."""
    arrays = {"points": np.asarray(points, dtype=np.float32)}
    if part_points is not None:
        arrays["part_points"] = np.asarray(part_points, dtype=np.float32)
    np.savez_compressed(path, **arrays)
