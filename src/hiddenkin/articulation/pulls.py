"""Evidence from a pull that moves nothing (torch; the compiled twin is
:mod:`hiddenkin.articulation.fused.pulls`).

The tracks say how the part moved; they cannot say that it did not move *although it was
pulled*. When the hand holds the part and commands a displacement, and the grasp point
stays where it was, every hypothesis that predicts motion along the command is less
likely. An update given an :class:`Interaction` (per environment: the grasp point, the
commanded and the achieved hand displacement, whether the hand verifiably holds the part)
folds that in.

A still pull ``b`` is a grasp point ``g_b``, a unit pull direction ``c_b`` and a count
of the steps it was repeated (at most ``StillPullConfig.max_repeats``), of which the
first ``settle`` count for nothing (the hand's force builds up over the first step of a
pull, and a part about to move lets the grasp point stand still that long): ``n_b`` is
the rest. A hypothesis predicts the motion direction ``v(g)`` at the grasp point:
``u x (g - p)`` normalised for a revolute joint, ``u`` for a prismatic one, none for
``fixed``. Its share of the pull is ``q_b = max(0, c_b . v(g_b))`` (with
``BeliefConfig.opening_only`` the part rests at its least-open state, so only a pull with
a component along the opening motion would move it; otherwise ``|c_b . v(g_b)|``), and
for a hinge whose axis passes at a distance ``d = |u x (g - p)|`` below
``StillPullConfig.lever`` from the grasp point it is scaled by ``d / lever`` (a hand of
limited force turns a hinge beside its grasp point slowly or not at all: a handle by the
hinge barely moves while the door turns). The fixed joint has ``q = 0``. The
log-likelihood of the still pulls of an episode is::

    log L_pull = log( eps + (1 - eps) exp(-Q) ),    Q = sum_b n_b q_b^2 / (2 s^2)

with ``eps = StillPullConfig.floor`` and ``s = StillPullConfig.width``. The second term
is the chance that a *free* joint stays still under every pull: 1 for a pull orthogonal to
its motion, falling as the pull turns towards it. The floor ``eps`` is the chance that the
part is locked or jammed, in which case nothing moves whatever the joint: one latent for
the whole episode, so all still pulls together lower a moving hypothesis by at most
``log eps`` against ``fixed`` (and against a moving hypothesis whose motion they leave
open). Without it a part that sticks would annihilate every moving hypothesis; with it
``fixed`` is favoured gently, and a later motion outweighs it. The term is not tempered
(``BeliefConfig.temperature``): it is bounded already, and it is one observation, not
thousands of point residuals. It is computed as ``log1p(-(1 - eps) (-expm1(-Q)))``, so
an empty record scores exactly ``-0.0``, which adds nothing to any float.

Which frames are evidence, in an update with an interaction (per environment):

- a pull is *still* when the hand holds the part, the command is at least
  ``min_command`` long and the achieved displacement is at most ``still_fraction`` of it
  and at most ``still_dist`` (the hand lags its target: a free part lets it cover 6-20%
  of the command per step at the start of a pull, and a door being followed moves a few
  millimetres against a 5 cm command; a stuck one 0.0-1.0 mm): it is recorded;
- the part has *moved* once the median displacement of its tracks from the first frame
  reaches ``part_still`` (in this frame or a frame the belief used before); from then on
  its tracks are scored exactly as without an interaction (the anchored likelihood scores
  the motion from the first frame, so the frames skipped before lose nothing);
- until then the tracks are no evidence: a still part says nothing unless a transmitted
  pull failed to move it, and then the still pull is what it says. Scoring its tracks too
  would let the Occam factor of the free displacement call it ``fixed`` outright whatever
  was pulled, and a hand that moved while the part did not has slipped, not pulled.

So an update whose interaction holds nothing (the approach, an open hand) leaves a still
part's belief untouched, and a part that moves under its pull is scored exactly as from
tracks alone.

A new still pull re-weights the particles by the change of ``log L_pull`` in tempered
steps (``StillPullConfig.tempering_ess``), with resampling and moves between them whose
target is the whole posterior (the tracks' frame last scored plus the still pulls). A
joint no particle holds cannot gain mass, so these moves include *births*: a prismatic
particle that the pulls contradict (``log L_pull <= log 1/2``, ``layout.BIRTH_LOGLIK``)
is redrawn with an axis from a girdle about the great circle orthogonal to a remembered
pull (``girdle_deg``; a pull is picked in proportion to its count). The redraw must be
orthogonal to every remembered pull (its ``log L_pull`` with ``|c . v|`` for ``q`` above
the same bound: never an axis into the object, which the opening convention would leave
open), and it is kept with probability ``min(1, pi(new) / pi(old))`` under the tempered
target. A first pass of births runs before any re-weighting, under the target before the
pull (``beta = 0``): there a contradicted particle and its redraw are equally likely
unless the tracks tell them apart, so a type whose particles can all be moved to where
the pull leaves motion open keeps its mass, and the pull's evidence lands on the types
that cannot explain it. A panel that looked like a door or a drawer and did not come out
under an outward pull thus gets sideways and vertical slides. Births are a rejuvenation,
not a reversible Metropolis-Hastings move: they place particles in the plane a slide of
the panel would take rather than sample the target's flat region uniformly. Revolute
particles keep the prior's hinges and take the random walk only (their alternatives, a
hinge on another edge, are the prior's own); with no tracks scored yet the target is flat
wherever no pull contradicts it, and there no random walk runs, so the prior's structure
is not blurred by moves that no evidence steers.

A batched caller passes one interaction per step for all ``N`` environments (every step,
held or not: rows that do not hold contribute nothing, and their tracks count once the
part has moved), e.g. ``ArticulationBelief.update(tracks, (grasp, commanded, achieved,
holding))``; ``UpdateInfo.still_pull`` says where a still pull was folded in. The full
account, with the measurements behind the defaults: ``docs/still_pull.md``. Sizes: ``N``
environments, ``K`` particles, ``B`` remembered pulls.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import torch
from torch import Tensor

from hiddenkin.articulation.config import StillPullConfig
from hiddenkin.articulation.inputs import as_mask_tensor, as_real_tensor
from hiddenkin.articulation.joints import JointType, dot3
from hiddenkin.articulation.layout import BIRTH_LOGLIK

__all__ = [
    "Interaction",
    "PullRecord",
    "PullProposal",
    "pull_frames",
    "record_pulls",
    "pull_log_likelihood",
    "pull_proposal",
    "contradicted",
    "orthogonal",
    "pull_sample",
    "as_interaction",
]

_F64 = torch.float64
_REACH_EPS = 1e-9


@dataclass(frozen=True)
class Interaction:
    """What the hand did in the step that led to an update's frame, per environment.

    Attributes:
        grasp: ``(N, 3)`` where the hand holds the part (world, m): the grasp point.
        commanded: ``(N, 3)`` the hand displacement the step commanded (m).
        achieved: ``(N, 3)`` the hand displacement the step achieved (m).
        holding: ``(N,)`` bool: the hand verifiably held the part, so that the pull was
            transmitted (fingers closed on the handle with contact, or a force reading).
            False is no evidence at all.
    """

    grasp: Tensor
    commanded: Tensor
    achieved: Tensor
    holding: Tensor

    @classmethod
    def create(cls, grasp, commanded, achieved, holding, *, device=None) -> Interaction:
        """Check and convert (NumPy or torch; float64 vectors, bool ``holding``); a row with
        a non-finite vector does not hold.

        Raises:
            ValueError: wrong shapes or dtypes.
        """
        vecs = [
            as_real_tensor(name, v, device=device, dtype=_F64)
            for name, v in (("grasp", grasp), ("commanded", commanded), ("achieved", achieved))
        ]
        hold = as_mask_tensor("holding", holding, device=device).reshape(-1)
        n = hold.shape[0]
        for name, v in zip(("grasp", "commanded", "achieved"), vecs, strict=True):
            if v.shape != (n, 3):
                raise ValueError(
                    f"interaction {name} must be (N, 3) = ({n}, 3), got {tuple(v.shape)}"
                )
        finite = torch.stack([torch.isfinite(v).all(-1) for v in vecs]).all(0)
        return cls(*vecs, hold & finite)

    @property
    def num_envs(self) -> int:
        return int(self.holding.shape[0])


@dataclass(frozen=True)
class PullRecord:
    """The still pulls an environment remembers (float64; unused slots have weight 0).

    Attributes:
        points: ``(N, B, 3)`` grasp points.
        directions: ``(N, B, 3)`` unit pull directions.
        weights: ``(N, B)`` repeat counts (0 for a free slot; the likelihood reads
            :meth:`effective`).
    """

    points: Tensor
    directions: Tensor
    weights: Tensor

    @classmethod
    def empty(cls, n: int, slots: int, device=None) -> PullRecord:
        z = torch.zeros(n, slots, 3, dtype=_F64, device=device)
        return cls(z, z.clone(), torch.zeros(n, slots, dtype=_F64, device=device))

    @property
    def active(self) -> Tensor:
        """``(N,)`` environments that remember a still pull."""
        return (self.weights > 0).any(-1)

    def effective(self, settle: int) -> Tensor:
        """``(N, B)`` the counts ``n_b`` the likelihood reads: the repeats beyond the first
        ``settle`` (``StillPullConfig.settle``)."""
        return (self.weights - settle).clamp_min(0.0)

    def where(self, sel: Tensor, other: PullRecord) -> PullRecord:
        """Rows ``sel`` ``(N,)`` from this record, the others from ``other``."""
        return PullRecord(
            torch.where(sel[:, None, None], self.points, other.points),
            torch.where(sel[:, None, None], self.directions, other.directions),
            torch.where(sel[:, None], self.weights, other.weights),
        )


def pull_frames(inter: Interaction, cfg: StillPullConfig) -> tuple[Tensor, Tensor]:
    """``(pulled, still)`` per environment (module docstring): the hand held the part and
    commanded a pull; and that pull moved nothing."""
    c = torch.linalg.vector_norm(inter.commanded, dim=-1)
    a = torch.linalg.vector_norm(inter.achieved, dim=-1)
    pulled = inter.holding & (c >= cfg.min_command)
    still = pulled & (a <= cfg.still_fraction * c) & (a <= cfg.still_dist)
    return pulled, still


def record_pulls(
    record: PullRecord | None, inter: Interaction, cfg: StillPullConfig
) -> tuple[PullRecord | None, Tensor]:
    """Remember this step's still pulls.

    A still pull repeats a remembered one within ``merge_dist`` and ``merge_deg`` (its
    count grows up to ``max_repeats``), takes a free slot otherwise, and repeats the
    remembered pull nearest in direction when no slot is free.

    Returns:
        The record (``record`` itself, possibly ``None``, when nothing changed) and ``(N,)``
        bool, the environments whose record changed.
    """
    _, still = pull_frames(inter, cfg)
    n = inter.num_envs
    if not bool(still.any()):
        return record, torch.zeros(n, dtype=torch.bool, device=still.device)
    if record is None:
        record = PullRecord.empty(n, cfg.slots, still.device)
    w = record.weights
    c = inter.commanded / torch.linalg.vector_norm(inter.commanded, dim=-1, keepdim=True)
    used = w > 0
    cos = dot3(record.directions, c[:, None])
    near = torch.linalg.vector_norm(record.points - inter.grasp[:, None], dim=-1)
    same = used & (near <= cfg.merge_dist) & (cos >= math.cos(math.radians(cfg.merge_deg)))
    has_same = same.any(-1)
    has_free = (~used).any(-1)
    slots = torch.arange(w.shape[1], device=w.device)
    first_same = torch.where(same, slots, w.shape[1]).min(-1).values
    first_free = torch.where(~used, slots, w.shape[1]).min(-1).values
    nearest = torch.where(used, cos, -math.inf).argmax(-1)
    slot = torch.where(has_same, first_same, torch.where(has_free, first_free, nearest))
    new_slot = still & ~has_same & has_free
    old_w = w.gather(1, slot[:, None]).squeeze(1)
    grow = still & ~new_slot & (old_w < cfg.max_repeats)
    changed = new_slot | grow
    if not bool(changed.any()):
        return record, changed
    onehot = torch.nn.functional.one_hot(slot, w.shape[1]).to(torch.bool)
    put = onehot & new_slot[:, None]
    add = onehot & grow[:, None]
    points = torch.where(put[..., None], inter.grasp[:, None], record.points)
    dirs = torch.where(put[..., None], c[:, None], record.directions)
    weights = torch.where(put, 1.0, torch.where(add, w + 1.0, w))
    return PullRecord(points, dirs, weights), changed


def _pull_shares(
    record: PullRecord,
    types: Tensor,
    axis: Tensor,
    pivot: Tensor,
    opening_only: bool,
    lever: float,
) -> Tensor:
    """``(N, K, B)`` share ``q`` of each remembered pull along each particle's motion at
    the pull's grasp point."""
    u = axis.to(_F64)[:, :, None]  # (N, K, 1, 3)
    g = record.points[:, None]  # (N, 1, B, 3)
    r = g - pivot.to(_F64)[:, :, None]
    v_rev = torch.linalg.cross(u.expand_as(r), r)
    n_rev = torch.linalg.vector_norm(v_rev, dim=-1)
    cv_rev = dot3(v_rev, record.directions[:, None]) / n_rev.clamp_min(1e-300)
    cv_rev = torch.where(n_rev > _REACH_EPS, cv_rev, 0.0) * (n_rev / lever).clamp_max(1.0)
    u_unit = u / torch.linalg.vector_norm(u, dim=-1, keepdim=True)
    cv_pri = dot3(u_unit, record.directions[:, None])  # (N, K, B)
    t = types[..., None]
    cv = torch.where(
        t == JointType.REVOLUTE, cv_rev, torch.where(t == JointType.PRISMATIC, cv_pri, 0.0)
    )
    return cv.clamp_min(0.0) if opening_only else cv.abs()


def pull_log_likelihood(
    record: PullRecord | None,
    types: Tensor,
    axis: Tensor,
    pivot: Tensor,
    cfg: StillPullConfig,
    opening_only: bool = True,
) -> Tensor:
    """``(N, K)`` float64 log-likelihood of the remembered still pulls (module docstring);
    exactly 0 for an environment that remembers none (and everywhere for ``None``)."""
    if record is None:
        return torch.zeros(types.shape, dtype=_F64, device=types.device)
    q = _pull_shares(record, types, axis, pivot, opening_only, cfg.lever)
    n = record.effective(cfg.settle)
    big_q = (n[:, None] * q * q).sum(-1) / (2 * cfg.width**2)
    return torch.log1p(-(1 - cfg.floor) * -torch.expm1(-big_q))


# --- births: prismatic axes orthogonal to the failed pulls ------------------------------


@dataclass(frozen=True)
class PullProposal:
    """Where a still-pull update's births draw from (module docstring): per environment, a
    mixture over the remembered pulls of a girdle about the great circle orthogonal to
    each pull direction.

    Attributes:
        record: the still pulls remembered after the update.
        shares: ``(N, B)`` mixture weights of the girdles (their counts, normalised).
        sigma: girdle spread (rad, of ``c . u`` about 0).
        walk: ``(N,)`` bool: take the random-walk step too (a frame has been scored).
        cfg: the still-pull settings (the contradiction test reads the floor and width).
        opening_only: ``BeliefConfig.opening_only``.
    """

    record: PullRecord
    shares: Tensor
    sigma: float
    walk: Tensor
    cfg: StillPullConfig
    opening_only: bool


def pull_proposal(
    record: PullRecord, walk: Tensor, cfg: StillPullConfig, opening_only: bool = True
) -> PullProposal:
    """The births' proposal of a pull update from the new record."""
    w = record.effective(cfg.settle)
    tot = w.sum(-1, keepdim=True)
    # an environment that remembers no pull draws nothing from it; any shares do
    shares = torch.where(tot > 0, w / tot.clamp_min(1e-300), 1.0 / w.shape[-1])
    sigma = math.radians(cfg.girdle_deg)
    return PullProposal(record, shares, sigma, walk, cfg, opening_only)


def contradicted(types: Tensor, axis: Tensor, pivot: Tensor, prop: PullProposal) -> Tensor:
    """``(N, K)`` prismatic particles whose still-pull log-likelihood is at most
    ``layout.BIRTH_LOGLIK``: the ones a birth may redraw."""
    ll = pull_log_likelihood(prop.record, types, axis, pivot, prop.cfg, prop.opening_only)
    return (types == JointType.PRISMATIC) & (ll <= BIRTH_LOGLIK)


def orthogonal(types: Tensor, axis: Tensor, pivot: Tensor, prop: PullProposal) -> Tensor:
    """``(N, K)`` particles whose motion is orthogonal enough to every remembered pull, in
    either direction (``|c . v|``), to be born: their still-pull log-likelihood under the
    symmetric share stays above ``layout.BIRTH_LOGLIK``."""
    ll = pull_log_likelihood(prop.record, types, axis, pivot, prop.cfg, opening_only=False)
    return ll > BIRTH_LOGLIK


def pull_sample(types: Tensor, axis: Tensor, prop: PullProposal, gen: torch.Generator) -> Tensor:
    """``(N, K, 3)`` birth axes for the prismatic particles (the others keep ``axis``): a
    remembered pull drawn by its share, ``t = c . u`` from a normal of spread ``sigma``
    truncated to ``[-1, 1]`` (by inversion) and the azimuth about ``c`` uniform."""
    n, k = types.shape
    dev = types.device
    pick = torch.multinomial(prop.shares, k, replacement=True, generator=gen)  # (N, K)
    c = prop.record.directions.gather(1, pick[..., None].expand(n, k, 3))
    s = prop.sigma
    e = math.erf(1 / (s * math.sqrt(2)))
    v = torch.rand(n, k, generator=gen, dtype=_F64, device=dev)
    t = (s * math.sqrt(2) * torch.erfinv((2 * v - 1) * e)).clamp(-1.0, 1.0)
    g = torch.randn(n, k, 3, generator=gen, dtype=_F64, device=dev)
    g = g - dot3(g, c)[..., None] * c
    g = g / dot3(g, g).sqrt().clamp_min(1e-12)[..., None]
    u = t[..., None] * c + torch.sqrt((1 - t * t).clamp_min(0.0))[..., None] * g
    u = u / dot3(u, u).sqrt()[..., None]
    pri = (types == JointType.PRISMATIC)[..., None]
    return torch.where(pri, u, axis.to(_F64))


def as_interaction(value, n: int, device) -> Interaction:
    """An :class:`Interaction` for ``n`` environments on ``device`` (a tuple
    ``(grasp, commanded, achieved, holding)`` is converted)."""
    if isinstance(value, Interaction):
        inter = Interaction.create(
            value.grasp, value.commanded, value.achieved, value.holding, device=device
        )
    elif isinstance(value, tuple | list) and len(value) == 4:
        inter = Interaction.create(*value, device=device)
    else:
        raise ValueError(
            "interaction must be an Interaction or (grasp, commanded, achieved, holding), "
            f"got {type(value).__name__}"
        )
    if inter.num_envs != n:
        raise ValueError(f"interaction is for {inter.num_envs} environments, the belief has {n}")
    return inter
