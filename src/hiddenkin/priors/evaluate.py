"""Prior-only accuracy: how good is the belief before the robot touches anything?

The prior's point estimate is its MAP type and, within that type, the particle at the
weighted kernel-density mode (a weighted mean would average the four edge hinges of a
door into nonsense). It is scored as in the paper: the MAP type must be right; a revolute
estimate needs axis-line angle < x deg and pivot line-to-line distance < x cm, a prismatic
one axis angle < x deg (``ASR_x``).

Sizes: ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.priors.base import Prior
from hiddenkin.priors.data import PriorBatch

__all__ = [
    "point_estimate",
    "axis_angle_error",
    "pivot_line_distance",
    "PriorScores",
    "score_prior",
    "format_table",
]

_AXIS_BW = math.radians(5.0)
_PIVOT_BW = 0.02


def axis_angle_error(a: Tensor, b: Tensor) -> Tensor:
    """``(...)`` angle (deg) between the lines along unit ``a`` and ``b`` ``(..., 3)``."""
    c = (a * b).sum(-1).abs().clamp(max=1.0)
    return torch.rad2deg(torch.arccos(c))


def pivot_line_distance(u1: Tensor, p1: Tensor, u2: Tensor, p2: Tensor) -> Tensor:
    """``(...)`` distance (m) between lines ``p1 + s u1`` and ``p2 + t u2`` (parallel-safe)."""
    d = p2 - p1
    n = torch.linalg.cross(u1, u2, dim=-1)
    nn_ = n.norm(dim=-1)
    skew = (d * n).sum(-1).abs() / nn_.clamp_min(1e-12)
    par = (d - (d * u1).sum(-1, keepdim=True) * u1).norm(dim=-1)
    return torch.where(nn_ > 1e-6, skew, par)


def point_estimate(h: Hypotheses, chunk: int = 64) -> tuple[Tensor, Tensor, Tensor, Tensor]:
    """MAP type and the weighted-KDE mode particle of that type.

    Args:
        h: the hypotheses.
        chunk: environments per O(K^2) block (bounds memory).

    Returns:
        ``(N,)`` types, ``(N, 3)`` axes, ``(N, 3)`` pivots, ``(N,)`` MAP type mass.
    """
    tp = h.type_probs()
    t_map = tp.argmax(-1)
    out_i = []
    for s in range(0, h.num_envs, chunk):
        sl = slice(s, s + chunk)
        ax, pv, w = h.axis[sl], h.pivot[sl], h.weights[sl]
        same = h.types[sl] == t_map[sl, None]
        cos = (ax[:, :, None] * ax[:, None]).sum(-1).clamp(-1, 1)
        logk = -(1 - cos) / (_AXIS_BW**2)
        rev = (t_map[sl] == JointType.REVOLUTE)[:, None, None]
        dp = ((pv[:, :, None] - pv[:, None]) ** 2).sum(-1)
        logk = logk - torch.where(rev, dp / (2 * _PIVOT_BW**2), 0.0)
        wj = torch.where(same, w, 0.0)
        dens = (logk.exp() * wj[:, None]).sum(-1)
        dens = torch.where(same, dens, -1.0)
        out_i.append(dens.argmax(-1))
    i = torch.cat(out_i)
    ar = torch.arange(h.num_envs, device=i.device)
    return t_map, h.axis[ar, i], h.pivot[ar, i], tp[ar, t_map]


@dataclass(frozen=True)
class PriorScores:
    """Per-object scores of a prior's point estimate.

    Attributes:
        names: object names.
        true_type: ``(B,)`` true types.
        map_type: ``(B,)`` MAP types.
        confidence: ``(B,)`` mass of the MAP type.
        true_type_mass: ``(B,)`` mass of the true type.
        axis_err: ``(B,)`` axis-line angle (deg).
        pivot_err: ``(B,)`` pivot line distance (m; NaN unless both are revolute).
    """

    names: list[str]
    true_type: Tensor
    map_type: Tensor
    confidence: Tensor
    true_type_mass: Tensor
    axis_err: Tensor
    pivot_err: Tensor

    def asr(self, x: float) -> Tensor:
        """``(B,)`` bool: right under the ``ASR_x`` criterion."""
        ok_type = self.map_type == self.true_type
        ok_axis = self.axis_err < x
        ok_piv = torch.where(self.true_type == JointType.REVOLUTE,
                             torch.nan_to_num(self.pivot_err, nan=math.inf) < x / 100, True)
        return ok_type & ok_axis & ok_piv

    def summary(self) -> dict:
        """Aggregates: counts, type accuracy, ASR_10/20, confidences, median errors."""
        ok_type = self.map_type == self.true_type
        right = self.asr(10)
        piv = self.pivot_err[ok_type]
        return {
            "n": len(self.names),
            "type_acc": ok_type.float().mean().item(),
            "asr10": right.float().mean().item(),
            "asr20": self.asr(20).float().mean().item(),
            "mean_confidence": self.confidence.mean().item(),
            "mean_true_type_mass": self.true_type_mass.mean().item(),
            "confidence_when_wrong_type": (self.confidence[~ok_type].mean().item()
                                           if bool((~ok_type).any()) else None),
            "median_axis_err_deg": self.axis_err[ok_type].median().item()
            if bool(ok_type.any()) else None,
            "median_pivot_err_cm": 100 * torch.nanmedian(piv).item()
            if bool(torch.isfinite(piv).any()) else None,
        }


def score_prior(
    prior: Prior, batch: PriorBatch, num_particles: int = 200, seed: int = 0,
    chunk: int = 128,
) -> PriorScores:
    """Sample the prior on every observation of ``batch`` and score its point estimate.

    Args:
        prior: the prior.
        batch: observations with ground truth.
        num_particles: K.
        seed: sampling seed.
        chunk: environments per ``sample`` call.
    """
    g = torch.Generator().manual_seed(seed)
    obs = batch.obs
    b = obs.num_envs
    parts = []
    for s in range(0, b, chunk):
        sl = slice(s, s + chunk)
        sub = type(obs)(
            obs.part_points[sl],
            None if obs.object_points is None else obs.object_points[sl],
            None if obs.handle_pos is None else obs.handle_pos[sl],
            None if obs.handle_dir is None else obs.handle_dir[sl],
        )
        h = prior.sample(sub, num_particles, g)
        t, ax, pv, conf = point_estimate(h)
        tm = h.type_probs().gather(1, batch.types[sl, None].to(h.types.device))[:, 0]
        parts.append((t, ax, pv, conf, tm))
    t, ax, pv, conf, tm = (torch.cat(x) for x in zip(*parts, strict=True))
    u = batch.axis.to(ax.dtype)
    u = u / u.norm(dim=-1, keepdim=True)
    a_err = axis_angle_error(ax, u)
    both_rev = (t == JointType.REVOLUTE) & (batch.types == JointType.REVOLUTE)
    p_err = torch.where(both_rev, pivot_line_distance(ax, pv, u, batch.pivot.to(pv.dtype)),
                        torch.nan)
    return PriorScores(batch.names, batch.types, t, conf, tm, a_err, p_err)


def format_table(rows: dict[str, dict]) -> str:
    """A fixed-width table of ``{split: summary}``."""
    head = f"{'split':<14}{'n':>5}{'type acc':>10}{'ASR10':>8}{'ASR20':>8}{'conf':>7}" \
           f"{'P(true)':>9}{'axis deg':>10}{'pivot cm':>10}"
    lines = [head, "-" * len(head)]
    for split, s in rows.items():
        fmt = lambda v, spec: "-" if v is None else format(v, spec)  # noqa: E731
        lines.append(
            f"{split:<14}{s['n']:>5}{100 * s['type_acc']:>9.1f}%{100 * s['asr10']:>7.1f}%"
            f"{100 * s['asr20']:>7.1f}%{s['mean_confidence']:>7.2f}"
            f"{s['mean_true_type_mass']:>9.2f}{fmt(s['median_axis_err_deg'], '>10.2f')}"
            f"{fmt(s['median_pivot_err_cm'], '>10.2f')}"
        )
    return "\n".join(lines)
