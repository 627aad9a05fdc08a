"""Rerun recordings (``.rrd``) of the RGB-D path and the belief: ``--rerun FILE.rrd``.

Needs the ``viz`` extra (``rerun-sdk``); without it :func:`open_recording` raises a
one-line :class:`ValueError` naming ``pip install 'hiddenkin[viz]'``. Open a recording
with ``rerun FILE.rrd`` (the viewer ships with the package).

Every entity is logged on the ``frame`` timeline (the frame index of the sequence or the
tracks file), in the world frame of the tracks:

=========================== ===============================================================
``world/cloud``             the frame's coloured point cloud (every ``stride``-th pixel)
``world/part``              the part's points at frame 0 (static; a tracks file's input)
``world/tracks``            the tracked points vouched for in the frame
``world/hypotheses``        the belief's moving hypotheses as arrows along their axes
                            (from the pivot of a revolute one, from the part's centroid for
                            a prismatic one): red revolute, blue prismatic, opacity and
                            length by weight (the heaviest ``max_hypotheses``)
``world/flow``              the belief's articulation flow at the tracked points
``belief/entropy``          belief entropy (nats)
``belief/p_revolute`` ...   type probabilities (``p_revolute``, ``p_prismatic``,
                            ``p_fixed``)
=========================== ===============================================================

A recording of several episodes (``hiddenkin demo --rerun``: the riddle pair) puts each
under its own prefix (``RerunRecording.prefix``: ``original/world/cloud``, ...).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hiddenkin.articulation.joints import JointType
from hiddenkin.perception.geometry import backproject, to_world

__all__ = ["VizConfig", "RerunRecording", "open_recording", "read_recording", "INSTALL_HINT"]

INSTALL_HINT = "pip install 'hiddenkin[viz]'"

_TYPE_RGB = {int(JointType.REVOLUTE): (230, 60, 40), int(JointType.PRISMATIC): (40, 110, 230)}
_TYPE_NAMES = [jt.name.lower() for jt in JointType]


@dataclass(frozen=True)
class VizConfig:
    """What a recording holds.

    Attributes:
        stride: keep every this many pixels (rows and columns) of a frame's cloud.
        max_hypotheses: the heaviest moving hypotheses drawn per frame.
        axis_length: length (m) of the heaviest hypothesis' arrow; lighter ones scale
            with their weight down to a fifth of it.
        max_flow_points: tracked points at which the flow is drawn (evenly spread).
        flow_length: arrow length (m) of a flow vector of mean magnitude (the flow is
            normalised to mean magnitude 1 over the part).
    """

    stride: int = 4
    max_hypotheses: int = 200
    axis_length: float = 0.3
    max_flow_points: int = 300
    flow_length: float = 0.05

    def __post_init__(self) -> None:
        if self.stride < 1:
            raise ValueError(f"VizConfig.stride must be >= 1, got {self.stride}")
        if self.max_hypotheses < 1 or self.max_flow_points < 1:
            raise ValueError("VizConfig.max_hypotheses and max_flow_points must be >= 1")
        if not (self.axis_length > 0 and self.flow_length > 0):
            raise ValueError("VizConfig.axis_length and flow_length must be > 0")


def _import_rerun():
    try:
        import rerun
    except ImportError:
        raise ValueError(
            f"--rerun needs the rerun-sdk package (not installed): {INSTALL_HINT}"
        ) from None
    return rerun


def open_recording(
    path: str | Path, config: VizConfig | None = None, name: str = "hiddenkin"
) -> RerunRecording:
    """Start a recording written to ``path`` (its folder is created).

    Raises:
        ValueError: rerun-sdk is not installed (the message names the extra), or
            ``path`` does not end in ``.rrd``.
    """
    path = Path(path)
    if path.suffix != ".rrd":
        raise ValueError(f"--rerun expects a FILE.rrd path, got {str(path)!r}")
    rr = _import_rerun()
    path.parent.mkdir(parents=True, exist_ok=True)
    return RerunRecording(rr, path, config or VizConfig(), name)


class RerunRecording:
    """A ``.rrd`` file being written; :func:`open_recording` makes one. Use as a context
    manager or call :meth:`close` (which flushes the file)."""

    def __init__(self, rr: Any, path: Path, config: VizConfig, name: str) -> None:
        self.rr, self.path, self.config = rr, path, config
        self.stream = rr.RecordingStream(application_id=name)
        self.stream.save(str(path))

    def __enter__(self) -> RerunRecording:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    def close(self) -> None:
        """Flush and close the file."""
        self.stream.flush()
        self.stream.disconnect()

    prefix: str = ""
    """Put before every entity path (``"edited/"``: ``edited/world/cloud``, ...), so that
    several episodes share one recording."""

    def _e(self, path: str) -> str:
        return f"{self.prefix}{path}"

    def _at(self, t: int) -> None:
        self.stream.set_time("frame", sequence=int(t))

    def log_env_cloud(self, t: int, cloud: np.ndarray, mask: np.ndarray | None = None) -> None:
        """An environment's point cloud at step ``t``: ``(P, 6)`` xyz and rgb in [0, 1],
        the target part's points (``mask``) tinted red."""
        self._at(t)
        cloud = np.asarray(cloud, dtype=np.float32)
        ok = np.isfinite(cloud[:, :3]).all(-1)
        rgb = np.clip(cloud[:, 3:6], 0.0, 1.0)
        if mask is not None:
            m = np.asarray(mask).astype(bool)
            rgb[m] = 0.5 * rgb[m] + 0.5 * np.array([1.0, 0.1, 0.1], dtype=np.float32)
        colors = (rgb[ok] * 255).round().astype(np.uint8)
        self.stream.log(
            self._e("world/cloud"), self.rr.Points3D(cloud[ok, :3], colors=colors, radii=0.002)
        )

    def log_part(self, part_points: np.ndarray) -> None:
        """The part's points at frame 0, static."""
        pts = np.asarray(part_points, dtype=np.float32)
        pts = pts[np.isfinite(pts).all(-1)]
        self.stream.log(
            self._e("world/part"),
            self.rr.Points3D(pts, colors=(200, 200, 200), radii=0.002),
            static=True,
        )

    def log_tracks(self, t: int, points: np.ndarray) -> None:
        """The tracked points vouched for in frame ``t`` (``(M, 3)``, NaN elsewhere)."""
        self._at(t)
        pts = np.asarray(points, dtype=np.float32)
        pts = pts[np.isfinite(pts).all(-1)]
        self.stream.log(
            self._e("world/tracks"), self.rr.Points3D(pts, colors=(250, 200, 0), radii=0.003)
        )

    def log_cloud(self, t: int, seq) -> None:
        """Frame ``t`` of an :class:`~hiddenkin.perception.sequence.RGBDSequence` as a
        coloured cloud in the world frame."""
        s = self.config.stride
        self._at(t)
        xyz = backproject(seq.depth_m(t), seq.intrinsics)[::s, ::s].reshape(-1, 3)
        rgb = np.asarray(seq.color(t))[::s, ::s].reshape(-1, 3)
        ok = np.isfinite(xyz).all(-1)
        pts = to_world(xyz[ok], seq.camera_pose)
        self.stream.log(self._e("world/cloud"), self.rr.Points3D(pts, colors=rgb[ok], radii=0.002))

    def log_sequence(self, seq, tracks: np.ndarray | None = None) -> None:
        """Every frame's cloud, and its tracked points when ``tracks`` ``(T+1, M, 3)`` is
        given."""
        for t in range(len(seq)):
            self.log_cloud(t, seq)
            if tracks is not None:
                self.log_tracks(t, tracks[t])

    def log_belief(self, t: int, belief, points: np.ndarray, entropy: float) -> None:
        """The belief after frame ``t``: its hypotheses, its flow at the tracked points
        ``(M, 3)`` of the frame, its entropy and type probabilities.

        ``belief`` is an :class:`~hiddenkin.articulation.belief.ArticulationBelief` of one
        environment."""
        rr, c = self.rr, self.config
        self._at(t)
        h = belief.hypotheses
        types = h.types[0].cpu().numpy()
        w = h.weights[0].double().cpu().numpy()
        axis = h.axis[0].double().cpu().numpy()
        pivot = h.pivot[0].double().cpu().numpy()
        ref = h.reference[0].double().cpu().numpy()
        moving = np.flatnonzero(types != int(JointType.FIXED))
        if len(moving):
            sel = moving[np.argsort(-w[moving], kind="stable")[: c.max_hypotheses]]
            rel = w[sel] / max(w[sel].max(), 1e-300)
            origin = np.where((types[sel] == int(JointType.REVOLUTE))[:, None], pivot[sel], ref)
            length = c.axis_length * (0.2 + 0.8 * rel)
            rgb = np.array([_TYPE_RGB[int(tp)] for tp in types[sel]], dtype=np.float64)
            rgba = np.column_stack([rgb, 40 + 215 * rel]).round().astype(np.uint8)
            self.stream.log(
                self._e("world/hypotheses"),
                rr.Arrows3D(origins=origin, vectors=axis[sel] * length[:, None], colors=rgba),
            )
        else:
            self.stream.log(self._e("world/hypotheses"), rr.Clear(recursive=False))
        pts = np.asarray(points, dtype=np.float64)
        pts = pts[np.isfinite(pts).all(-1)]
        if len(pts):
            step = max(1, -(-len(pts) // c.max_flow_points))
            pts = pts[::step]
            flow = belief.flow(pts[None].astype(np.float32))[0].double().cpu().numpy()
            self.stream.log(
                self._e("world/flow"),
                rr.Arrows3D(origins=pts, vectors=flow * c.flow_length, colors=(40, 200, 90)),
            )
        self.stream.log(self._e("belief/entropy"), rr.Scalars(float(entropy)))
        for name, p in zip(_TYPE_NAMES, belief.type_probs()[0].tolist(), strict=True):
            self.stream.log(self._e(f"belief/p_{name}"), rr.Scalars(float(p)))


def read_recording(path: str | Path) -> dict[str, list[dict[str, Any]]]:
    """The rows of a recording per entity path: ``{entity: [{column: value}, ...]}`` with
    the ``frame`` index and the components as Python values (for tests and checks).

    Raises:
        ValueError: rerun-sdk is not installed.
        FileNotFoundError: ``path`` does not exist.
    """
    _import_rerun()
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no recording at {path}")
    out: dict[str, list[dict[str, Any]]] = {}
    for chunk in RrdReader(path).stream():
        batch = chunk.to_record_batch()
        names = [k for k in batch.schema.names if k == "frame" or ":" in k]
        out.setdefault(chunk.entity_path, []).extend(batch.select(names).to_pylist())
    for rows in out.values():
        rows.sort(key=lambda r: -1 if r.get("frame") is None else r["frame"])
    return out
