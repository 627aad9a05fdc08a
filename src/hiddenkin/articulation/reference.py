"""Reference implementations: the same likelihood with explicit per-point residuals.

These are slow on purpose -- a Python loop over particles, the explicit residual of every
point, and a numerical 1-D optimisation of the displacement (golden-section search, then a
finite-difference curvature for the Occam factor) -- and serve as the brute-force check of
:mod:`hiddenkin.articulation.fit` and as the baseline of ``hiddenkin bench belief``.
"""

from __future__ import annotations

import math

import numpy as np
import torch
from torch import Tensor

from hiddenkin.articulation.fit import far_pivot_log_prior
from hiddenkin.articulation.joints import JointType

__all__ = ["ReferenceScorer", "naive_log_likelihood", "golden_section"]

_PHI = (math.sqrt(5) - 1) / 2


def golden_section(f, lo: float, hi: float, iterations: int = 60) -> float:
    """Minimiser of a unimodal ``f`` on ``[lo, hi]``."""
    a, b = lo, hi
    c, d = b - _PHI * (b - a), a + _PHI * (b - a)
    fc, fd = f(c), f(d)
    for _ in range(iterations):
        if fc < fd:
            b, d, fd = d, c, fc
            c = b - _PHI * (b - a)
            fc = f(c)
        else:
            a, c, fc = c, d, fd
            d = a + _PHI * (b - a)
            fd = f(d)
    best = min((f(a), a), (f(b), b), (fc, c), (fd, d))
    return best[1]


def _move(jt: int, u: np.ndarray, p: np.ndarray, q: float, x: np.ndarray) -> np.ndarray:
    if jt == JointType.PRISMATIC:
        return x + q * u
    if jt == JointType.REVOLUTE:
        k = np.array([[0, -u[2], u[1]], [u[2], 0, -u[0]], [-u[1], u[0], 0]])
        r = np.eye(3) + math.sin(q) * k + (1 - math.cos(q)) * (k @ k)
        return (x - p) @ r.T + p
    return x


def naive_log_likelihood(
    x: np.ndarray,
    y: np.ndarray,
    w: np.ndarray,
    jt: int,
    u: np.ndarray,
    p: np.ndarray,
    sigma: float,
    *,
    temperature: float = 1.0,
    occam: str = "laplace",
    dq_range: tuple[float, float] = (math.pi, 0.6),
    bounds: tuple[tuple[float, float], tuple[float, float]] = ((0.0, math.pi), (0.0, 1.0)),
) -> tuple[float, float]:
    """Log-likelihood of one hypothesis from explicit residuals; returns ``(ll, dq)``."""
    u = u / np.linalg.norm(u)

    def sse(q: float) -> float:
        r = y - _move(jt, u, p, q, x)
        return float((w * (r * r).sum(-1)).sum())

    if jt == JointType.FIXED:
        return -temperature * sse(0.0) / (2 * sigma**2), 0.0
    lo, hi = bounds[0] if jt == JointType.REVOLUTE else bounds[1]
    q = golden_section(sse, lo, hi)
    e = sse(q)
    ll = -temperature * e / (2 * sigma**2)
    if occam == "laplace":
        h = 1e-4
        curv = (sse(q + h) - 2 * e + sse(q - h)) / (h * h)
        lam = max(temperature * curv / (2 * sigma**2), 1e-300)
        width = dq_range[0] if jt == JointType.REVOLUTE else dq_range[1]
        ll += min(0.0, 0.5 * (math.log(2 * math.pi) - math.log(lam)) - math.log(width))
    elif occam == "bic":
        ll -= 0.5 * math.log(max(3 * w.sum(), 1.0))
    return ll, q


class ReferenceScorer:
    """Drop-in for :class:`hiddenkin.articulation.scoring.ClosedFormScorer` (same interface),
    computing every particle's likelihood with :func:`naive_log_likelihood`."""

    def __init__(self, x: Tensor, y: Tensor, inliers: Tensor, stats, sigma: Tensor, cfg) -> None:
        self.x = torch.nan_to_num(x.double()).numpy()
        self.y = torch.nan_to_num(y.double()).numpy()
        self.w = inliers.double().numpy()
        self.sigma = sigma.double().numpy()
        self.cfg = cfg
        self.stats = stats
        self.reach = cfg.pivot_reach if cfg.mode == "anchored" else None
        lower, upper = cfg.limits
        if lower is None:
            self.bounds = ((-math.pi, math.pi), (-1.0, 1.0))
        else:
            self.bounds = ((lower[0], upper[0]), (lower[1], min(upper[1], 1.0)))

    def __call__(self, types: Tensor, axis: Tensor, pivot: Tensor) -> Tensor:
        n, k = types.shape
        out = np.zeros((n, k))
        t_np, a_np, p_np = types.numpy(), axis.double().numpy(), pivot.double().numpy()
        for i in range(n):
            for j in range(k):
                out[i, j], _ = naive_log_likelihood(
                    self.x[i],
                    self.y[i],
                    self.w[i],
                    int(t_np[i, j]),
                    a_np[i, j],
                    p_np[i, j],
                    float(self.sigma[i]),
                    temperature=self.cfg.temperature,
                    occam=self.cfg.occam,
                    dq_range=self.cfg.dq_range,
                    bounds=self.bounds,
                )
        out = torch.from_numpy(out)
        if self.reach:
            out = out + far_pivot_log_prior(self.stats, types, axis, pivot, self.reach)
        return out
