"""Target-part masks for the first frame: from a file, from one pixel on the handle
(geometric region growing), or from SAM 2 where it is installed with a local checkpoint.

Every segmenter has the interface ``segment(seq) -> (H, W) bool`` (frame 0) and raises a
``ValueError`` naming the flag or the file when it cannot give a usable mask.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numba import njit

from hiddenkin.perception.geometry import backproject, pixel_normals
from hiddenkin.perception.sequence import RGBDSequence, SequenceError, read_png

__all__ = [
    "MaskFile",
    "HandlePixelSegmenter",
    "Sam2Segmenter",
    "parse_pixel",
    "check_mask",
]


def parse_pixel(text: str) -> tuple[int, int]:
    """``"X,Y"`` (column, row) -> ``(x, y)``; a ``ValueError`` naming the flag otherwise."""
    try:
        x, y = (int(round(float(v))) for v in text.split(","))
    except ValueError:
        raise ValueError(
            f"--mask-from handle-pixel expects X,Y (column,row), got {text!r}"
        ) from None
    return x, y


def check_mask(mask: np.ndarray, depth: np.ndarray, what: str, min_pixels: int = 50) -> np.ndarray:
    """A usable part mask: enough masked pixels with depth; ``what`` names the source."""
    if mask.shape != depth.shape:
        raise ValueError(
            f"{what}: mask is {mask.shape[1]} x {mask.shape[0]}, the depth "
            f"{depth.shape[1]} x {depth.shape[0]}"
        )
    n = int(mask.sum())
    if n == 0:
        raise ValueError(f"{what}: the mask is empty (no nonzero pixel)")
    if n > 0.9 * mask.size:
        raise ValueError(
            f"{what}: the mask covers {n / mask.size:.0%} of the image "
            "(all background or inverted?)"
        )
    ok = int((mask & np.isfinite(depth)).sum())
    if ok < min_pixels:
        raise ValueError(f"{what}: only {ok} masked pixels have depth (need {min_pixels})")
    return mask


@dataclass(frozen=True)
class MaskFile:
    """The mask of frame 0 from a file (``SEQ/mask/000000.png`` or ``--mask-dir``)."""

    path: Path | None = None

    def segment(self, seq: RGBDSequence) -> np.ndarray:
        if self.path is None:
            m = seq.mask(0)
            what = f"{seq.source}/mask/000000.png"
            if m is None:
                raise ValueError(
                    f"{seq.source}: no mask/000000.png; pass --mask-dir or "
                    "--mask-from handle-pixel X,Y"
                )
        else:
            p = Path(self.path)
            p = p / "000000.png" if p.is_dir() else p
            what = str(p)
            if not p.exists():
                raise ValueError(f"--mask-dir: no mask at {p}")
            m = read_png(p, "mask")
            if m.shape != (seq.intrinsics.height, seq.intrinsics.width):
                raise SequenceError(
                    f"{p}: mask is {m.shape[1]} x {m.shape[0]}, the "
                    f"intrinsics say {seq.intrinsics.width} x "
                    f"{seq.intrinsics.height}"
                )
        return check_mask(m, seq.depth_m(0), what)


@njit(cache=True)
def _grow(
    cand: np.ndarray, xyz: np.ndarray, seeds_r: np.ndarray, seeds_c: np.ndarray, max_step: float
) -> np.ndarray:
    """4-connected region of ``cand`` pixels from the seeds; neighbours join only when
    their 3D points are within ``max_step`` (a depth edge stops the growth)."""
    h, w = cand.shape
    out = np.zeros((h, w), dtype=np.bool_)
    stack_r = np.empty(h * w, dtype=np.int64)
    stack_c = np.empty(h * w, dtype=np.int64)
    top = 0
    for i in range(seeds_r.shape[0]):
        r, c = seeds_r[i], seeds_c[i]
        if cand[r, c] and not out[r, c]:
            out[r, c] = True
            stack_r[top], stack_c[top] = r, c
            top += 1
    s2 = max_step * max_step
    while top > 0:
        top -= 1
        r, c = stack_r[top], stack_c[top]
        for k in range(4):
            rr = r + (1 if k == 0 else (-1 if k == 1 else 0))
            cc = c + (1 if k == 2 else (-1 if k == 3 else 0))
            if rr < 0 or rr >= h or cc < 0 or cc >= w or out[rr, cc] or not cand[rr, cc]:
                continue
            d = 0.0
            for j in range(3):
                d += (xyz[rr, cc, j] - xyz[r, c, j]) ** 2
            if d <= s2:
                out[rr, cc] = True
                stack_r[top], stack_c[top] = rr, cc
                top += 1
    return out


@dataclass(frozen=True)
class HandlePixelSegmenter:
    """Geometric segmentation from one pixel on the handle.

    The front plane is fitted to the surface around the handle (points 4-15 cm from the
    handle point, dominant normal); the pixel must stand out of it (a bar or knob handle).
    The part is the connected region of pixels on that plane (within ``band``, normals
    within ``max_angle_deg``) grown from the pixels next to the handle, stopped by depth
    edges (the gaps around a door or a drawer front), plus the handle itself (pixels in
    front of the plane near the handle point).

    Attributes:
        pixel: ``(x, y)`` column and row of a pixel on the handle in frame 0.
        band: half thickness of the front plane (m).
        max_angle_deg: normal agreement with the plane.
        max_step: largest 3D step between neighbouring pixels of the region (m); raised
            to 2.5 pixel footprints at the handle's depth for coarse images.
    """

    pixel: tuple[int, int]
    band: float = 0.01
    max_angle_deg: float = 20.0
    max_step: float = 0.006

    def segment(self, seq: RGBDSequence) -> np.ndarray:
        flag = f"--mask-from handle-pixel {self.pixel[0]},{self.pixel[1]}"
        intr = seq.intrinsics
        x, y = self.pixel
        if not (0 <= x < intr.width and 0 <= y < intr.height):
            raise ValueError(f"{flag}: outside the {intr.width} x {intr.height} image")
        depth = seq.depth_m(0)
        xyz = backproject(depth, intr)
        r0, c0 = _nearest_valid(depth, y, x, 6)
        if r0 < 0:
            raise ValueError(f"{flag}: no depth reading at or near the pixel")
        h = xyz[r0, c0].astype(np.float64)
        normals = pixel_normals(xyz)
        dist = np.linalg.norm(xyz - h, axis=-1)
        ring = (dist > 0.04) & (dist < 0.15) & np.isfinite(normals).all(-1)
        if ring.sum() < 30:
            raise ValueError(
                f"{flag}: too little surface around the pixel to find the part's "
                "front (is the pixel on the object?)"
            )
        n = _dominant(normals[ring], self.max_angle_deg)
        off = float(np.median(xyz[ring] @ n))
        sd = xyz @ n - off
        if not sd[r0, c0] > self.band:
            raise ValueError(
                f"{flag}: the pixel does not stand out of the surface around it "
                f"({1000 * sd[r0, c0]:.0f} mm in front of it); click the handle"
            )
        cos = np.cos(np.deg2rad(self.max_angle_deg))
        plane = (np.abs(sd) < self.band) & (normals @ n > cos)
        plane &= np.isfinite(sd)
        handle = (sd > -self.band) & (sd < 0.12) & (dist < 0.12)
        seeds = np.argwhere(plane & (dist > 0.03) & (dist < 0.08))
        if len(seeds) == 0:
            raise ValueError(f"{flag}: no planar front around the pixel")
        step = max(self.max_step, 2.5 * float(h[2]) / min(intr.fx, intr.fy))
        region = _grow(
            plane | handle,
            np.nan_to_num(xyz, nan=1e6).astype(np.float64),
            seeds[:, 0].astype(np.int64),
            seeds[:, 1].astype(np.int64),
            step,
        )
        valid = np.isfinite(depth)
        if region.sum() > 0.5 * valid.sum():
            raise ValueError(
                f"{flag}: the region grown from the pixel covers "
                f"{region.sum() / valid.sum():.0%} of the image; the pixel does "
                "not seem to be on a part's handle"
            )
        return check_mask(region, depth, flag)


def _nearest_valid(depth: np.ndarray, r: int, c: int, radius: int) -> tuple[int, int]:
    h, w = depth.shape
    r0, r1, c0, c1 = (
        max(r - radius, 0),
        min(r + radius + 1, h),
        max(c - radius, 0),
        min(c + radius + 1, w),
    )
    win = depth[r0:r1, c0:c1]
    ok = np.argwhere(np.isfinite(win))
    if len(ok) == 0:
        return -1, -1
    d = (ok[:, 0] + r0 - r) ** 2 + (ok[:, 1] + c0 - c) ** 2
    rr, cc = ok[int(np.argmin(d))]
    return int(rr + r0), int(cc + c0)


def _dominant(normals: np.ndarray, max_angle_deg: float) -> np.ndarray:
    cos = np.cos(np.deg2rad(max_angle_deg))
    cand = normals[:: max(1, len(normals) // 256)]
    u = cand[int(np.argmax(((cand @ normals.T) > cos).sum(1)))]
    for _ in range(3):
        u = normals[normals @ u > cos].mean(0)
        u /= np.linalg.norm(u)
    return u


@dataclass(frozen=True)
class Sam2Segmenter:
    """SAM 2 prompted by a handle pixel (the ``sam2`` package and a local checkpoint).

    Attributes:
        pixel: ``(x, y)`` prompt point.
        checkpoint: path of the SAM 2 checkpoint (``.pt``).
        config: the model config name matching the checkpoint.
    """

    pixel: tuple[int, int]
    checkpoint: str | None
    config: str = "configs/sam2.1/sam2.1_hiera_s.yaml"

    def segment(self, seq: RGBDSequence) -> np.ndarray:
        if not self.checkpoint or not Path(self.checkpoint).is_file():
            raise ValueError(
                "--mask-from sam2 needs --sam2-checkpoint PATH (a local SAM 2 "
                f"checkpoint file); got {self.checkpoint!r}"
            )
        try:
            from sam2.build_sam import build_sam2
            from sam2.sam2_image_predictor import SAM2ImagePredictor
        except ImportError:
            raise ValueError("--mask-from sam2 needs the sam2 package (pip install sam2)") from None
        predictor = SAM2ImagePredictor(build_sam2(self.config, self.checkpoint, device="cpu"))
        predictor.set_image(seq.color(0))
        masks, scores, _ = predictor.predict(
            point_coords=np.array([self.pixel], dtype=np.float32),
            point_labels=np.array([1]),
            multimask_output=True,
        )
        m = np.asarray(masks[int(np.argmax(scores))]) > 0
        return check_mask(m, seq.depth_m(0), "--mask-from sam2")
