"""Prior-only accuracy: how good is the belief before the robot touches anything?

The prior's point estimate is its MAP type and, within that type, either the project's
weighted mean (``hiddenkin.articulation.metrics.point_estimate``, the estimate every belief
is scored with) or the weighted kernel-density mode (``mode_estimate``: a prior's revolute
branch holds several edge hinges, whose mean can fall between them). It is scored with
``hiddenkin.articulation.metrics.asr``: the MAP type must be right; a revolute estimate
needs axis-line angle < x deg and pivot line-to-line distance < x cm, a prismatic one axis
angle < x deg.

Sizes: ``N`` environments, ``K`` particles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hiddenkin.articulation.joints import Hypotheses, JointType
from hiddenkin.articulation.metrics import (
    JointEstimate,
    asr,
    axis_angle_error,
    pivot_line_distance,
    point_estimate,
)
from hiddenkin.priors.base import Prior
from hiddenkin.priors.data import PriorBatch

__all__ = [
    "ESTIMATES",
    "mode_estimate",
    "PriorScores",
    "score_prior",
    "format_table",
]

#: Point estimates: ``"mean"`` is ``hiddenkin.articulation.metrics.point_estimate`` (the
#: project's estimate: weighted mean within the MAP type); ``"mode"`` the weighted-KDE mode.
ESTIMATES = ("mean", "mode")
_AXIS_BW = math.radians(5.0)
_PIVOT_BW = 0.02


def mode_estimate(h: Hypotheses, chunk: int = 64) -> JointEstimate:
    """MAP type and the weighted kernel-density mode particle of that type.

    A prior's revolute branch is multi-modal (a door's four edge hinges); its weighted
    mean lies between the modes, its mode on the dominant one.

    Args:
        h: the hypotheses.
        chunk: environments per O(K^2) block (bounds memory).

    Returns:
        The estimate (the pivot is canonical w.r.t. ``h.reference``).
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
    return JointEstimate(t_map, tp, h.axis[ar, i], h.pivot[ar, i])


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
        asr10: ``(B,)`` bool, right under ``ASR_10``.
        asr20: ``(B,)`` bool, right under ``ASR_20``.
    """

    names: list[str]
    true_type: Tensor
    map_type: Tensor
    confidence: Tensor
    true_type_mass: Tensor
    axis_err: Tensor
    pivot_err: Tensor
    asr10: Tensor
    asr20: Tensor

    def subset(self, mask: Tensor) -> PriorScores:
        """The scores of the objects where ``mask`` ``(B,)`` is True."""
        idx = torch.nonzero(mask)[:, 0]
        return PriorScores(
            [self.names[i] for i in idx.tolist()],
            *(
                getattr(self, f)[idx]
                for f in (
                    "true_type",
                    "map_type",
                    "confidence",
                    "true_type_mass",
                    "axis_err",
                    "pivot_err",
                    "asr10",
                    "asr20",
                )
            ),
        )

    def summary(self) -> dict:
        """Aggregates: counts, type accuracy, ASR_10/20, confidences, median errors."""
        ok_type = self.map_type == self.true_type
        piv = self.pivot_err[ok_type]
        f = lambda t: t.float().mean().item() if t.numel() else None  # noqa: E731
        return {
            "n": len(self.names),
            "type_acc": f(ok_type),
            "asr10": f(self.asr10),
            "asr20": f(self.asr20),
            "mean_confidence": f(self.confidence),
            "mean_true_type_mass": f(self.true_type_mass),
            "confidence_when_wrong_type": f(self.confidence[~ok_type]),
            "median_axis_err_deg": self.axis_err[ok_type].median().item()
            if bool(ok_type.any())
            else None,
            "median_pivot_err_cm": 100 * torch.nanmedian(piv).item()
            if bool(torch.isfinite(piv).any())
            else None,
        }


def score_prior(
    prior: Prior,
    batch: PriorBatch,
    num_particles: int = 200,
    seed: int = 0,
    estimate: str = "mean",
    chunk: int = 128,
) -> PriorScores:
    """Sample the prior on every observation of ``batch`` and score its point estimate.

    Args:
        prior: the prior.
        batch: observations with ground truth.
        num_particles: K.
        seed: sampling seed.
        estimate: ``"mean"`` or ``"mode"`` (``ESTIMATES``).
        chunk: environments per ``sample`` call.
    """
    if estimate not in ESTIMATES:
        raise ValueError(f"unknown estimate {estimate!r}; choose from {', '.join(ESTIMATES)}")
    g = torch.Generator().manual_seed(seed)
    obs = batch.obs
    ests, tms = [], []
    for s in range(0, obs.num_envs, chunk):
        sl = slice(s, s + chunk)
        sub = type(obs)(
            obs.part_points[sl],
            None if obs.object_points is None else obs.object_points[sl],
            None if obs.handle_pos is None else obs.handle_pos[sl],
            None if obs.handle_dir is None else obs.handle_dir[sl],
        )
        h = prior.sample(sub, num_particles, g)
        ests.append(point_estimate(h) if estimate == "mean" else mode_estimate(h))
        tms.append(h.type_probs().gather(1, batch.types[sl, None])[:, 0])
    est = JointEstimate(
        *(torch.cat([getattr(e, f) for e in ests]) for f in ("type", "type_probs", "axis", "pivot"))
    )
    tt = batch.types
    u = batch.axis.to(est.axis.dtype)
    piv = batch.pivot.to(est.axis.dtype)
    a_err = axis_angle_error(est.axis, u)
    both_rev = (est.type == JointType.REVOLUTE) & (tt == JointType.REVOLUTE)
    p_err = torch.where(both_rev, pivot_line_distance(est.axis, est.pivot, u, piv), torch.nan)
    conf = est.type_probs.gather(1, est.type[:, None])[:, 0]
    return PriorScores(
        batch.names,
        tt,
        est.type,
        conf,
        torch.cat(tms),
        a_err,
        p_err,
        asr(est, tt, u, piv, 10.0),
        asr(est, tt, u, piv, 20.0),
    )


def format_table(rows: dict[str, dict], width: int = 22) -> str:
    """A fixed-width table of ``{split: summary}`` (``width``: first column's width)."""
    head = (
        f"{'split':<{width}}{'n':>5}{'type acc':>10}{'ASR10':>8}{'ASR20':>8}{'conf':>7}"
        f"{'P(true)':>9}{'axis deg':>10}{'pivot cm':>10}"
    )
    lines = [head, "-" * len(head)]
    for split, s in rows.items():
        fmt = lambda v, spec: format("-", ">10") if v is None else format(v, spec)  # noqa: E731
        lines.append(
            f"{split:<{width}}{s['n']:>5}{100 * s['type_acc']:>9.1f}%{100 * s['asr10']:>7.1f}%"
            f"{100 * s['asr20']:>7.1f}%{s['mean_confidence']:>7.2f}"
            f"{s['mean_true_type_mass']:>9.2f}{fmt(s['median_axis_err_deg'], '>10.2f')}"
            f"{fmt(s['median_pivot_err_cm'], '>10.2f')}"
        )
    return "\n".join(lines)
