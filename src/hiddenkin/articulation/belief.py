"""The articulation belief: a batched particle filter over the target part's joint.

A belief over N environments holds K weighted hypotheses each (:class:`Hypotheses`). An
update takes the current positions of M tracked points on the target part, scores every
hypothesis by how well its closed-form least-squares motion explains the observed motion
(:mod:`hiddenkin.articulation.fit`), re-weights in log space (paper Eq. posterior),
resamples when the effective sample size falls, and moves the particles so that a coarse
prior still converges to a precise estimate.

Two observation modes:

* ``"anchored"`` (default): the motion is scored from the first observation to the current
  one, as a tracker that registers every frame to the first (ICP, as in the paper) gives
  it. The posterior after frame t is ``prior(theta) * L(D_{0->t} | theta)^tau``; it is
  reached with incremental weights ``log L_t - log L_{t-1}`` per particle, and the moves
  are Metropolis-Hastings steps that leave exactly this posterior invariant: a random walk
  (axis on the sphere, pivot in the plane normal to the axis) and a data-driven
  independence proposal around the screw axis of a robust rigid fit of the observed
  motion. Independent per-frame noise is paid once, not per pair, and small motions
  accumulate instead of drowning in noise. An update that would collapse the weights (the
  first real motion seen from a broad prior) is tempered adaptively: taken in steps
  ``pi_t^(1-b) pi_{t+1}^b`` with resampling and moves between them, so that a joint type
  whose particles start far from the truth is not written off before its particles have
  been moved to where the data are (without this, a 6-degree hinge swing from the uniform
  prior was sometimes called a slide for good). A part that moved and came back (a door
  that swung shut) is not scored on its return: frames below ``hold_fraction`` of the
  largest motion so far leave the belief as it was, so its excursion keeps the evidence.
* ``"pairs"``: the paper's recursion over consecutive frames, ``w_k <- w_k L(D_t | theta_k)``,
  with regularising jitter after resampling (the posterior then has no closed form to
  anchor an acceptance test to).

Resampling is systematic and stratified by joint type: every type that still has mass keeps
at least ``min_type_fraction * K`` particles carrying exactly that mass, so a type that is
unlikely now (a door that has not moved yet looks fixed) can win later, and the type
probabilities pass through resampling unchanged.

Bad input: non-finite points count as not observed; an update with fewer than
``min_points`` correspondences, or with all points coincident, leaves that environment's
belief unchanged and says so in :class:`UpdateInfo`. From tracks alone, zero motion is
evidence (for "fixed") and is scored like any other motion: the likelihood does not see the
action. An update given the interaction (grasp point, commanded and achieved hand
displacement, whether the hand holds the part: :mod:`hiddenkin.articulation.pulls`) sees
it: a pull the hand transmitted that moved nothing is evidence against every hypothesis
that predicts motion along it (with a floor for a part that is locked or jammed), and a
still part under no transmitted pull (the hand reaching, an open hand) is no evidence at
all; a part that moves is scored exactly as from tracks alone.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import torch
from torch import Tensor

from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.inputs import as_real_tensor
from hiddenkin.articulation.joints import Hypotheses
from hiddenkin.articulation.state import BeliefState, UpdateInfo, init_belief, reset_rows
from hiddenkin.articulation.update import update_belief

__all__ = ["ArticulationBelief"]


class ArticulationBelief:
    """A stateful convenience wrapper over :func:`update_belief` and the belief readouts.

    Example:
        >>> belief = ArticulationBelief(prior_hypotheses, BeliefConfig(), seed=0)
        >>> for frame in tracks:            # (N, M, 3) per step, NaN where unobserved
        ...     belief.update(frame)
        >>> belief.estimate().type, belief.entropy()
    """

    def __init__(
        self,
        hypotheses: Hypotheses,
        config: BeliefConfig | None = None,
        *,
        seed: int | None = None,
        generator: torch.Generator | None = None,
    ) -> None:
        self.config = config or BeliefConfig()
        if generator is None:
            generator = torch.Generator(device=hypotheses.types.device)
            generator.manual_seed(0 if seed is None else seed)
        self.generator = generator
        self._state = init_belief(hypotheses)
        self._cache: dict[str, object] = {}

    @property
    def state(self) -> BeliefState:
        return self._state

    @state.setter
    def state(self, value: BeliefState) -> None:
        self._state = value
        self._cache = {}  # the readouts below are recomputed for the new state

    @property
    def hypotheses(self) -> Hypotheses:
        return self._state.hypotheses

    def update(self, points: Tensor | np.ndarray, interaction=None) -> UpdateInfo:
        """Fold in the current tracked-point positions ``(N, M, 3)`` (a tensor or NumPy array
        of float32 / float64; NaN where unobserved) and, optionally, what the hand did in
        the step that led to them: an :class:`~hiddenkin.articulation.pulls.Interaction`
        or the tuple ``(grasp (N, 3), commanded (N, 3), achieved (N, 3), holding (N,))``
        (:mod:`hiddenkin.articulation.pulls`; without it the tracks alone are scored)."""
        new_state, info = update_belief(
            self._state, points, self.config, self.generator, interaction=interaction
        )
        if new_state.hypotheses is not self._state.hypotheses:
            self.state = new_state
        else:  # nothing usable: the particles are unchanged, the readouts stay valid
            self._state = new_state
        return info

    def reset_rows(
        self, rows: Tensor, hypotheses: Hypotheses, anchor: Tensor | None = None
    ) -> None:
        """Start new episodes in the environments ``rows`` (see :func:`reset_rows`)."""
        self.state = reset_rows(self._state, rows, hypotheses, anchor)

    def entropy(self) -> Tensor:
        """``(N,)`` belief entropy (paper Eq. belief_entropy); computed once per state."""
        from hiddenkin.articulation.entropy import belief_entropy

        if "entropy" not in self._cache:
            self._cache["entropy"] = belief_entropy(self._state.hypotheses)
        return self._cache["entropy"].clone()

    def flow(self, points: Tensor | np.ndarray, mask: Tensor | np.ndarray | None = None) -> Tensor:
        """``(N, P, 3)`` articulation flow of the belief at ``points`` (zero off ``mask``);
        NumPy input is cast to the belief's dtype."""
        from hiddenkin.articulation.flow import belief_flow
        from hiddenkin.articulation.inputs import as_mask_tensor

        h = self.state.hypotheses
        dt = h.axis.dtype if isinstance(points, np.ndarray) else None
        points = as_real_tensor("points", points, device=h.axis.device, dtype=dt)
        if mask is not None:
            mask = as_mask_tensor("mask", mask, device=h.axis.device)
        return belief_flow(h, points, mask)

    def evidence(self, config=None) -> list:
        """Whether the observed tracks support an estimate, per environment
        (:mod:`hiddenkin.articulation.evidence`): ``status``, ``cause``, frames and points
        used, the noise estimate, the inlier fraction and the observed motion.

        Args:
            config: :class:`~hiddenkin.articulation.evidence.EvidenceConfig` thresholds.

        Returns:
            One :class:`~hiddenkin.articulation.evidence.Evidence` per environment.
        """
        from hiddenkin.articulation.evidence import assess_batch

        def host(t: Tensor | None) -> np.ndarray | None:
            return None if t is None else t.detach().cpu().numpy().astype(np.float64)

        s = self._state
        steps = s.steps.cpu().numpy()
        return assess_batch(host(s.anchor), host(s.previous), steps, self.config, config)

    def type_probs(self) -> Tensor:
        """``(N, 3)`` posterior mass of revolute, prismatic, fixed."""
        return self.state.hypotheses.type_probs()

    def estimate(self):
        """The point estimate (:class:`hiddenkin.articulation.metrics.JointEstimate`);
        computed once per state."""
        from hiddenkin.articulation.metrics import point_estimate

        if "estimate" not in self._cache:
            self._cache["estimate"] = point_estimate(self._state.hypotheses)
        e = self._cache["estimate"]
        return replace(
            e,
            type=e.type.clone(),
            type_probs=e.type_probs.clone(),
            axis=e.axis.clone(),
            pivot=e.pivot.clone(),
        )
