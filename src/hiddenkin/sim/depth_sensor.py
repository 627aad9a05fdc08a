"""A stereo / structured-light depth camera's errors, applied to a depth grid.

:class:`DepthSensorModel` turns an exact depth grid (a rendered depth image, or the ray
casts of one camera arranged on its pixel grid) into what a stereo depth camera such as a
RealSense D455 reports. Four effects, each off at its zero value:

- **Flying pixels**: a pixel beside a depth discontinuity (a 4-neighbour whose depth differs
  by more than ``edge_threshold``) is, with probability ``flying_prob``, replaced by a
  depth between its own and that neighbour's (``z + t (z_n - z)``, ``t ~ U(0, 1)``): the
  stereo matcher's window straddles foreground and background.
- **Axial noise** growing with depth, ``sigma(z) = sigma0 + sigma_quad z^2``: the
  disparity ``f b / z`` is estimated with a roughly constant sub-pixel error, so its depth
  error grows with the square of the depth.
- **Disparity quantisation**: the inverse depth is rounded to multiples of
  ``disparity_quantum`` (``q / (f b)`` for a disparity step of ``q`` pixels, focal length
  ``f`` pixels and baseline ``b`` m), so reported depths lie on the grid
  ``1 / (n disparity_quantum)`` whose step near ``z`` is about ``z^2 disparity_quantum``.
- **Dropout**: each pixel is lost with probability ``dropout``, plus up to
  ``grazing_dropout`` more at grazing incidence (ramping linearly from the incidence angle
  ``grazing_angle`` to 90 degrees; the angle comes from the grid's own surface normals,
  finite differences of the back-projected points), plus every reading outside
  ``[min_depth, max_depth]``.

Depth is the distance along the optical axis (a depth image's value), not along the ray.
The module is NumPy only (no MuJoCo): the ray-cast clouds of
:mod:`hiddenkin.sim.cameras` and the rendered depth images of the RGB-D path apply the
same model. ``docs/sensor_model.md`` describes the preset and its numbers.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

__all__ = ["DepthSensorModel", "SENSOR_PRESETS", "sensor_preset", "pixel_rays"]


@dataclass(frozen=True)
class DepthSensorModel:
    """The errors of a stereo depth camera; the defaults are all off (an exact sensor)."""

    sigma0: float = 0.0
    """Axial noise std at zero depth (m): the floor of ``sigma(z) = sigma0 + sigma_quad z^2``."""
    sigma_quad: float = 0.0
    """Growth of the axial noise std with depth squared (1/m)."""
    disparity_quantum: float = 0.0
    """Step of the inverse depth (1/m), ``q / (f b)``; the depth step near ``z`` is about
    ``z^2 disparity_quantum``. 0: no quantisation."""
    dropout: float = 0.0
    """Probability that a pixel with a surface gives no reading, everywhere."""
    grazing_dropout: float = 0.0
    """Extra dropout probability at 90 degrees incidence (linear from ``grazing_angle``)."""
    grazing_angle: float = math.radians(60.0)
    """Incidence angle (rad, between the ray and the surface normal) where the extra
    grazing dropout starts."""
    flying_prob: float = 0.0
    """Probability that a pixel beside a depth discontinuity becomes a flying pixel."""
    edge_threshold: float = 0.05
    """Depth difference (m) between 4-neighbours that counts as a discontinuity."""
    min_depth: float = 0.0
    """Readings nearer than this (m) are lost (the stereo pair's minimum range)."""
    max_depth: float | None = None
    """Readings farther than this (m) are lost (``None``: no limit)."""

    def __post_init__(self) -> None:
        for name in ("sigma0", "sigma_quad", "disparity_quantum", "min_depth"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and math.isfinite(v) and v >= 0):
                raise ValueError(f"DepthSensorModel.{name} must be finite and >= 0, got {v!r}")
        for name in ("dropout", "grazing_dropout", "flying_prob"):
            v = getattr(self, name)
            if not (isinstance(v, int | float) and 0.0 <= v <= 1.0):
                raise ValueError(f"DepthSensorModel.{name} is a probability in [0, 1], got {v!r}")
        a = self.grazing_angle
        if not (isinstance(a, int | float) and 0.0 <= a < math.pi / 2):
            raise ValueError(f"DepthSensorModel.grazing_angle must be in [0, pi/2) rad, got {a!r}")
        e = self.edge_threshold
        if not (isinstance(e, int | float) and math.isfinite(e) and e > 0):
            raise ValueError(f"DepthSensorModel.edge_threshold must be finite and > 0, got {e!r}")
        m = self.max_depth
        if m is not None and not (
            isinstance(m, int | float) and math.isfinite(m) and m > self.min_depth
        ):
            raise ValueError(
                f"DepthSensorModel.max_depth must be None or finite and > min_depth "
                f"({self.min_depth}), got {m!r}"
            )

    # -- construction -----------------------------------------------------------------
    @classmethod
    def none(cls) -> DepthSensorModel:
        """An exact sensor (every effect off): :meth:`apply` returns the depth unchanged."""
        return cls()

    @classmethod
    def d455(cls) -> DepthSensorModel:
        """A RealSense D455-like camera at 848 x 480 (see ``docs/sensor_model.md``).

        From the datasheet geometry (baseline ``b = 0.095`` m, 87 degrees horizontal field
        of view, so ``f = 424 / tan(43.5 deg) = 447`` pixels at 848 wide) and a sub-pixel
        disparity error of 0.08 pixel RMS (the order the maker's tuning guidance gives for
        a well-textured scene): ``sigma_quad = 0.08 / (f b) = 1.9e-3`` 1/m (1.9 mm at 1 m,
        7.5 mm at 2 m), over a 0.5 mm floor. The disparity step is taken as 1/16 pixel
        (``1.5e-3`` 1/m: 1.5 mm steps at 1 m, 5.9 mm at 2 m). The dropout (2% everywhere,
        up to 50% more past 70 degrees incidence) and the flying pixels (30% of the pixels
        along steps over 2 cm) are our estimates of what such a camera shows on furniture,
        not measurements; the range is 0.4 - 6 m.
        """
        f, b = 424.0 / math.tan(math.radians(43.5)), 0.095
        return cls(
            sigma0=0.0005,
            sigma_quad=round(0.08 / (f * b), 6),
            disparity_quantum=round((1.0 / 16.0) / (f * b), 6),
            dropout=0.02,
            grazing_dropout=0.5,
            grazing_angle=math.radians(70.0),
            flying_prob=0.3,
            edge_threshold=0.02,
            min_depth=0.4,
            max_depth=6.0,
        )

    @classmethod
    def from_dict(cls, d: dict) -> DepthSensorModel:
        """Rebuild from ``dataclasses.asdict`` output (unknown keys are an error naming them)."""
        names = {f.name for f in fields(cls)}
        bad = sorted(set(d) - names)
        if bad:
            raise ValueError(f"unknown DepthSensorModel field(s) {bad}")
        return cls(**d)

    # -- the model ----------------------------------------------------------------------
    @property
    def enabled(self) -> bool:
        """Whether any effect is on (a disabled model leaves depth untouched)."""
        return bool(
            self.sigma0
            or self.sigma_quad
            or self.disparity_quantum
            or self.dropout
            or self.grazing_dropout
            or self.flying_prob
            or self.min_depth
            or self.max_depth is not None
        )

    def sigma(self, z: np.ndarray | float) -> np.ndarray:
        """Axial noise std ``sigma0 + sigma_quad z^2`` (m) at depth ``z`` (m), same shape."""
        z = np.asarray(z)
        return self.sigma0 + self.sigma_quad * z * z

    def depth_step(self, z: np.ndarray | float) -> np.ndarray:
        """Spacing (m) of the quantised depths near ``z`` (m): ``z^2 q / (1 - z q)``
        upwards; ``~ z^2 disparity_quantum``. 0 without quantisation."""
        z = np.asarray(z)
        q = self.disparity_quantum
        return z * z * q / np.maximum(1.0 - z * q, 1e-12) if q else np.zeros_like(z)

    def apply(
        self,
        depth: np.ndarray,
        rng: np.random.Generator | None,
        rays: np.ndarray | None = None,
    ) -> np.ndarray:
        """What the sensor reports for an exact depth grid.

        Args:
            depth: ``(H, W)`` exact depth (m) along the optical axis; ``<= 0`` or non-finite:
                no surface (stays no reading).
            rng: generator of every draw (required when noise, dropout or flying pixels
                are on).
            rays: ``(H, W, 3)`` per-pixel directions scaled so that a pixel's point is
                ``depth * rays`` (any frame; the camera frame's ``(x/z, y/z, 1)``): used
                for the incidence angle of the grazing dropout. ``None``: no grazing
                term (only the base ``dropout``).

        Returns:
            ``(H, W)`` float32 reported depth (m), 0 where there is no reading. A disabled
            model returns the input as float32 with 0 for no surface, drawing nothing.
        """
        depth = np.asarray(depth)
        if depth.ndim != 2:
            raise ValueError(f"DepthSensorModel.apply: depth must be (H, W), got {depth.shape}")
        if rays is not None and rays.shape != (*depth.shape, 3):
            raise ValueError(
                f"DepthSensorModel.apply: rays must be {(*depth.shape, 3)}, got {rays.shape}"
            )
        valid = np.isfinite(depth) & (depth > 0)
        z = np.where(valid, depth, 0.0).astype(np.float32)
        if not self.enabled:
            return z
        draws = self.sigma0 or self.sigma_quad or self.flying_prob or self.dropout
        if rng is None and (draws or self.grazing_dropout):
            raise ValueError("DepthSensorModel.apply: a noisy sensor model needs an rng")
        exact = z
        if self.flying_prob > 0:
            z = self._flying(z, valid, rng)
        if self.sigma0 or self.sigma_quad:
            noise = rng.standard_normal(z.shape, dtype=np.float32)
            z = z + noise * self.sigma(z).astype(np.float32)
        if self.disparity_quantum:
            q = np.float32(self.disparity_quantum)
            n = np.rint(1.0 / (np.maximum(z, 1e-6) * q))
            z = (1.0 / (np.maximum(n, 1.0) * q)).astype(np.float32)
        keep = valid & (z >= self.min_depth) & (z > 0)
        if self.max_depth is not None:
            keep &= z <= self.max_depth
        if self.dropout or self.grazing_dropout:
            p = np.full(z.shape, self.dropout, dtype=np.float32)
            if self.grazing_dropout and rays is not None:
                angle = np.arccos(_incidence_cos(exact, valid, rays))
                ramp = (angle - self.grazing_angle) / (math.pi / 2 - self.grazing_angle)
                p = p + self.grazing_dropout * np.clip(ramp, 0.0, 1.0).astype(np.float32)
            keep &= rng.random(z.shape, dtype=np.float32) >= p
        return np.where(keep, z, np.float32(0.0))

    def _flying(self, z: np.ndarray, valid: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Flying pixels: each edge pixel, with ``flying_prob``, moves towards the
        4-neighbour across its largest discontinuity."""
        jump, other = edge_neighbours(z, valid, self.edge_threshold)
        u = rng.random(z.shape, dtype=np.float32)
        t = rng.random(z.shape, dtype=np.float32)
        fly = (jump > 0) & (u < self.flying_prob)
        return np.where(fly, z + t * (other - z), z).astype(np.float32)


def edge_neighbours(
    z: np.ndarray, valid: np.ndarray, threshold: float
) -> tuple[np.ndarray, np.ndarray]:
    """Per pixel, the largest depth jump to a valid 4-neighbour above ``threshold``.

    Args:
        z: ``(H, W)`` depth (m). valid: ``(H, W)`` bool, pixels with a surface.
        threshold: the smallest jump (m) that counts as a discontinuity.

    Returns:
        ``jump (H, W)``: the absolute jump (0 where no neighbour differs by more than
        ``threshold``, or the pixel has no surface) and ``other (H, W)``: that neighbour's
        depth (the pixel's own where ``jump`` is 0).
    """
    zp = np.pad(z, 1)
    vp = np.pad(valid, 1)
    jump = np.zeros(z.shape, dtype=np.float32)
    other = z.copy()
    h, w = z.shape
    for dr, dc in ((-1, 0), (1, 0), (0, -1), (0, 1)):  # four shifted views, not pixels
        zn = zp[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        vn = vp[1 + dr : 1 + dr + h, 1 + dc : 1 + dc + w]
        d = np.where(valid & vn, np.abs(zn - z), 0.0)
        better = (d > threshold) & (d > jump)
        jump = np.where(better, d, jump)
        other = np.where(better, zn, other)
    return jump, other


def _incidence_cos(z: np.ndarray, valid: np.ndarray, rays: np.ndarray) -> np.ndarray:
    """``(H, W)`` cosine of the angle between each pixel's ray and its surface normal,
    from central differences of the back-projected points (1 where a neighbour is
    missing: no grazing estimate)."""
    p = z[..., None] * rays
    gx = np.zeros_like(p)
    gy = np.zeros_like(p)
    gx[:, 1:-1] = p[:, 2:] - p[:, :-2]
    gy[1:-1] = p[2:] - p[:-2]
    ok = np.zeros(z.shape, dtype=bool)
    ok[1:-1, 1:-1] = valid[1:-1, 2:] & valid[1:-1, :-2] & valid[2:, 1:-1] & valid[:-2, 1:-1]
    n = np.cross(gx, gy)
    nn = np.linalg.norm(n, axis=-1)
    rn = np.linalg.norm(rays, axis=-1)
    ok &= nn > 0
    c = np.abs(np.einsum("hwk,hwk->hw", n, rays)) / np.maximum(nn * rn, 1e-12)
    return np.where(ok, np.clip(c, 0.0, 1.0), 1.0).astype(np.float32)


def pixel_rays(fx: float, fy: float, cx: float, cy: float, height: int, width: int) -> np.ndarray:
    """``(H, W, 3)`` float32 camera-frame rays ``((u - cx) / fx, (v - cy) / fy, 1)`` of a
    pinhole camera (OpenCV axes), for :meth:`DepthSensorModel.apply` on depth images."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float32)
    return np.stack([(u - cx) / fx, (v - cy) / fy, np.ones_like(u)], -1)


SENSOR_PRESETS = ("none", "d455")
"""Names of :func:`sensor_preset`."""


def sensor_preset(name: str) -> DepthSensorModel:
    """The named preset: ``"none"`` (exact) or ``"d455"`` (:meth:`DepthSensorModel.d455`)."""
    if name not in SENSOR_PRESETS:
        raise ValueError(
            f"unknown depth sensor preset {name!r}; choose from {', '.join(SENSOR_PRESETS)}"
        )
    return getattr(DepthSensorModel, name)()
