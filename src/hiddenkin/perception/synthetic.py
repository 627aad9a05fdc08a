"""Synthetic RGB-D sequences rendered analytically (ray-box intersection in NumPy): a
cabinet with a door panel and a bar handle in front of a wall, the panel moving by a known
joint, optionally with a "hand" box holding the handle. No simulator needed: tests and
``hiddenkin bench perception`` run the real-sensor path on them.

The camera is the world frame (OpenCV axes: x right, y down, z forward).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hiddenkin.perception.sequence import Intrinsics, RGBDSequence

__all__ = ["Box", "SyntheticScene", "synthetic_sequence", "MOTIONS"]

MOTIONS = ("revolute", "prismatic", "slide", "fixed")


@dataclass(frozen=True)
class Box:
    """An axis-aligned box (in its body frame) with a colour; ``moving``: on the part."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    rgb: tuple[float, float, float]
    moving: bool = False
    part: bool = False


def _default_boxes(hand: bool) -> list[Box]:
    boxes = [
        Box((-2.0, -2.0, 2.0), (2.0, 2.0, 2.1), (0.5, 0.5, 0.52)),  # wall
        Box((-0.45, -0.35, 1.2), (0.45, 0.35, 1.6), (0.55, 0.35, 0.25)),  # cabinet
        Box((-0.25, -0.25, 1.175), (0.25, 0.25, 1.195), (0.2, 0.45, 0.7), True, True),  # panel
        Box((0.14, -0.1, 1.135), (0.18, 0.1, 1.175), (0.9, 0.9, 0.9), True, True),  # handle
    ]
    if hand:
        boxes.append(Box((0.12, -0.03, 1.06), (0.2, 0.03, 1.13), (0.1, 0.1, 0.1), True, False))
    return boxes


@dataclass(frozen=True)
class SyntheticScene:
    """The scene and its joint (camera frame)."""

    boxes: list[Box]
    motion: str
    axis: np.ndarray
    pivot: np.ndarray

    def transform(self, q: float) -> np.ndarray:
        """``(4, 4)`` pose of the part at displacement ``q`` (rad or m)."""
        t = np.eye(4)
        if self.motion == "revolute":
            u = self.axis
            k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
            r = np.eye(3) + np.sin(q) * k + (1 - np.cos(q)) * k @ k
            t[:3, :3], t[:3, 3] = r, self.pivot - r @ self.pivot
        elif self.motion in ("prismatic", "slide"):
            t[:3, 3] = q * self.axis
        return t


def _scene(motion: str, hand: bool) -> SyntheticScene:
    if motion not in MOTIONS:
        raise ValueError(f"motion must be one of {MOTIONS}, got {motion!r}")
    axis = {
        "revolute": (0.0, 1.0, 0.0),
        "prismatic": (0.0, 0.0, -1.0),
        "slide": (-1.0, 0.0, 0.0),
        "fixed": (0.0, 0.0, 1.0),
    }[motion]
    return SyntheticScene(
        _default_boxes(hand), motion, np.array(axis, dtype=float), np.array([-0.25, 0.0, 1.195])
    )


def _render(
    scene: SyntheticScene,
    pose: np.ndarray,
    intr: Intrinsics,
    bias: np.ndarray,
    shade: float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    h, w = intr.height, intr.width
    v, u = np.mgrid[0:h, 0:w]
    d = np.stack([(u - intr.cx) / intr.fx, (v - intr.cy) / intr.fy, np.ones_like(u, float)], -1)
    d = d.reshape(-1, 3)
    best = np.full(d.shape[0], np.inf)
    rgb = np.zeros((d.shape[0], 3))
    part = np.zeros(d.shape[0], dtype=bool)
    inv = np.linalg.inv(pose @ bias)
    for b in scene.boxes:
        if b.moving:
            o, dd = inv[:3, 3], d @ inv[:3, :3].T
        else:
            o, dd = np.zeros(3), d
        with np.errstate(divide="ignore", invalid="ignore"):
            t1 = (np.asarray(b.lo) - o) / dd
            t2 = (np.asarray(b.hi) - o) / dd
        tn = np.nanmax(np.minimum(t1, t2), 1)
        tf = np.nanmin(np.maximum(t1, t2), 1)
        hit = (tn <= tf) & (tn > 0) & (tn < best)
        best[hit] = tn[hit]
        rgb[hit] = np.asarray(b.rgb) * (shade if b.moving else 1.0)
        part[hit] = b.part
    z = np.where(np.isfinite(best), best, 0.0)  # d has unit z: the ray parameter is z
    return z.reshape(h, w), rgb.reshape(h, w, 3), part.reshape(h, w)


def synthetic_sequence(
    motion: str = "revolute",
    total: float | None = None,
    frames: int = 12,
    size: tuple[int, int] = (160, 120),
    depth_noise: float = 0.002,
    hand: bool = True,
    bias: float = 0.0,
    seed: int = 0,
    occluder: bool = False,
    shading: float = 0.0,
) -> tuple[RGBDSequence, dict]:
    """An in-memory RGB-D sequence of the part moving by ``motion``.

    Args:
        motion: ``revolute`` (door hinged at its left edge), ``prismatic`` (drawer, toward
            the camera), ``slide`` (panel sliding in its own plane) or ``fixed``.
        total: final displacement (rad or m); default 0.6 rad / 0.2 m / 0.
        frames: ``T + 1``.
        size: ``(width, height)``.
        depth_noise: depth noise std at 1 m (m), growing with depth squared.
        hand: a box holding the handle, moving with the part (occludes it).
        bias: a steady offset (m) of the rendered part from frame 1 on, along x and y
            (what a biased registration reports for a still part).
        seed: noise seed.
        occluder: from frame 1 on, a still grey box 20 cm before the panel hides its
            left half and the handle's left end (an arm that reached in after frame 0).
        shading: the moving part's colours darken by this fraction over the motion (a
            face that turns away from the light: its brightness changes, its alignment
            does not).

    Returns:
        The sequence (frame-0 mask included) and its truth ``{"type", "axis", "pivot",
        "q"}`` (``type`` is ``prismatic`` for a slide).
    """
    scene = _scene(motion, hand)
    if total is None:
        total = {"revolute": 0.6, "prismatic": 0.2, "slide": 0.2, "fixed": 0.0}[motion]
    w, h = size
    intr = Intrinsics.from_fov(w, h, 58.0)
    rng = np.random.default_rng(seed)
    qs = np.linspace(0.0, total, frames)
    colors, depths, mask = [], [], None
    for i, q in enumerate(qs):
        off = np.eye(4)
        if i > 0 and bias:
            off[:3, 3] = [bias / np.sqrt(2), bias / np.sqrt(2), 0.0]
        shown = scene
        if occluder and i > 0:
            arm = Box((-0.3, -0.3, 0.95), (0.0, 0.3, 1.0), (0.35, 0.35, 0.35))
            shown = SyntheticScene([*scene.boxes, arm], scene.motion, scene.axis, scene.pivot)
        shade = 1.0 - shading * (i / max(frames - 1, 1))
        z, rgb, part = _render(shown, scene.transform(q), intr, off, shade)
        noisy = z + rng.normal(0, 1, z.shape) * depth_noise * z * z
        raw = np.where(z > 0, np.clip(np.rint(noisy / intr.depth_scale), 0, 65535), 0)
        depths.append(raw.astype(np.uint16))
        col = np.clip(rgb + rng.normal(0, 0.01, rgb.shape), 0, 1)
        colors.append((col * 255).round().astype(np.uint8))
        if i == 0:
            mask = part

    def reader(kind: str, t: int):
        if kind == "mask":
            return mask if t == 0 else None
        return (colors if kind == "color" else depths)[t]

    seq = RGBDSequence(intr, np.eye(4), frames, f"synthetic:{motion}", reader)
    jtype = {"slide": "prismatic"}.get(motion, motion)
    return seq, {
        "type": jtype,
        "motion": motion,
        "axis": scene.axis.tolist(),
        "pivot": scene.pivot.tolist(),
        "q": qs.tolist(),
    }
