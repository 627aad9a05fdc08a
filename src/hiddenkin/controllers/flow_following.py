"""A belief-driven controller without learning (FlowBot3D-style): follow the posterior flow.

Episode, per step:

1. ``grasp``: the grasp primitive (:class:`hiddenkin.controllers.grasp.GraspPrimitive`,
   the scripted expert's pre-grasp / approach / close phases) takes the handle. It reads
   the handle pose and the front normal (the same privileged grasp every method gets),
   never the joint.
2. ``probe``: until the tracks show motion, the grasp point is pulled straight out along
   the outward front normal (a small, safe motion that opens both doors and drawers
   from closed); if that moves nothing within ``probe_steps``, the pull tries the front's
   in-plane directions in turn (sideways both ways, up, down: a sliding door).
3. ``follow``: the grasp point moves by ``step`` along the normalised belief flow
   evaluated at the grasp point (re-evaluated every step); the hand turns with the part
   (the rotation of a robust rigid fit of the tracks since the first frame).
4. ``done``: the part is open (rigid-fit angle or slide past the goal), or it stalled.

Steps 1-4 are the loop every acting method shares
(:class:`hiddenkin.controllers.motion.MotionFollower`); what is particular to this method
is the direction (the belief's flow) and the estimate (the belief's).

The belief folds in the env's ``tracks`` at every step once the hand holds the handle
(the first observation is the anchor; while the hand reaches, no force acts on the part and
its frames are skipped, see ``FlowFollowingConfig.update_while_reaching``), together with
the hand's interaction in the step that led to them (``FlowFollowingConfig.interaction``,
:mod:`hiddenkin.articulation.pulls`): the grasp point (the hand's position when it
commanded the step), the commanded and the achieved hand displacement, and whether the
pull was transmitted (the grasp closed and the fingers closed on the handle with
contact, :meth:`~hiddenkin.controllers.grasp.GraspPrimitive.gripping`). A probe pull that
moves nothing then speaks against the joints that would have moved along it, and a part
that did not move under a hand that did not hold it says nothing (a grasp that closed on
nothing or slipped leaves the belief at its prior instead of calling the part ``fixed``).

The prior is ``get_prior(config.prior)`` sampled from the first observation: the target
part's points of the first cloud (world frame) and the handle cue of the grasp.

If the hand loses the handle (it is farther than ``lost_dist`` from where the tracks say
the grasp point is), the grasp primitive takes the handle again (``max_retries`` times).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np
import torch

from hiddenkin.articulation.belief import ArticulationBelief
from hiddenkin.articulation.config import BeliefConfig
from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.controllers.motion import (
    MotionFollower,
    MotionLoopConfig,
    PartMotion,
    initial_part_observation,
    rigid_motion,
)
from hiddenkin.priors import get_prior

__all__ = ["FlowFollowingConfig", "FlowFollowingController"]

_DT = torch.float64


@dataclass(frozen=True)
class FlowFollowingConfig(MotionLoopConfig):
    """Settings of the flow-following controller (the loop's fields in
    :class:`MotionLoopConfig`)."""

    prior: str = "geometric"
    """Prior name (``hiddenkin.priors.get_prior``)."""
    num_particles: int = 200
    """``K``, belief particles."""
    update_belief: bool = True
    """Fold in the tracks every step; ``False`` freezes the belief at the prior."""
    update_while_reaching: bool = False
    """Also fold in the frames while the grasp primitive reaches for the handle. Off by
    default: no force acts on the part then, so its standing still says nothing about the
    joint, yet the likelihood's Occam term reads it as evidence for ``fixed`` (the type
    mass collapses onto fixed within a few frames and must be won back after the grasp)."""
    belief: BeliefConfig = field(default_factory=BeliefConfig)
    """Particle-filter settings."""
    interaction: bool = True
    """Pass the hand's interaction with the part to every update after the anchor (module
    docstring): a transmitted pull that moved nothing is evidence, and a still part under
    no transmitted pull is none. ``False`` scores the tracks alone, as before the
    interaction existed."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if int(self.num_particles) < 1:
            raise ValueError("FlowFollowingConfig.num_particles must be >= 1")
        if not isinstance(self.belief, BeliefConfig):
            raise ValueError("FlowFollowingConfig.belief must be a BeliefConfig")


class FlowFollowingController(MotionFollower):
    """Follow the articulation belief's flow at the grasp point (module docstring).

    Args:
        config: settings.
    """

    name = "ours"

    def __init__(self, config: FlowFollowingConfig | None = None):
        super().__init__(config or FlowFollowingConfig())

    def start(self, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        c = self.config
        seed = int(rng.integers(2**62))
        gen = torch.Generator().manual_seed(seed)
        hyp = get_prior(c.prior).sample(
            initial_part_observation(obs, self.grasp), c.num_particles, gen
        )
        self.belief = ArticulationBelief(hyp.to(dtype=_DT), c.belief, generator=gen)
        self._anchored = False
        self._anchor_is_first = False
        self._fit = None
        self._pending: tuple[np.ndarray, np.ndarray, str] | None = None

    def act(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The loop's action; remembers what it commanded for the next frame's
        interaction (the hand's position now, the displacement, the phase)."""
        ee_p, _ = self.grasp.ee_pose()
        a = super().act(obs)
        self._pending = (np.asarray(ee_p, float).copy(), a[:3] - ee_p, self.phase)
        return a

    def _interaction(self):
        """The interaction of the step that led to the current frame (module docstring):
        ``(grasp, commanded, achieved, holding)`` with ``N = 1``; ``None`` with
        ``interaction=False``."""
        if not self.config.interaction or self.belief.config.mode != "anchored":
            return None
        ee_now = np.asarray(self.grasp.ee_pose()[0], float)
        if self._pending is None:
            z = np.zeros((1, 3))
            return ee_now[None], z, z, np.zeros(1, dtype=bool)
        ee_p, cmd, phase = self._pending
        held = phase in ("probe", "follow") and self.grasp.holding and self.grasp.gripping()
        return ee_p[None], cmd[None], (ee_now - ee_p)[None], np.array([held])

    def observe(self, obs: dict[str, np.ndarray]) -> None:
        self._fit = None
        if self._anchored and not self.config.update_belief:
            return
        self._shared_error(obs)
        tr = torch.as_tensor(np.asarray(obs["tracks"]), dtype=_DT)[None]
        if int(torch.isfinite(tr).all(-1).sum()) < self.belief.config.min_points:
            return
        if not self._anchored:
            self.belief.update(tr)  # the anchor frame
            self._anchored = True
            self._anchor_is_first = np.array_equal(
                np.asarray(obs["tracks"]), self.initial_tracks, equal_nan=True
            )
            return
        if self.phase == "grasp" and not self.config.update_while_reaching:
            return
        info = self.belief.update(tr, self._interaction())
        if (
            self._anchor_is_first
            and self.belief.config.mode == "anchored"
            and not bool(info.skipped[0])
            and int(info.points_used[0]) > 0  # the tracks were scored, not a still pull
        ):
            self._fit = info.rigid  # the belief's trimmed fit of first frame -> now

    def _shared_error(self, obs: dict[str, np.ndarray]) -> None:
        """Registered tracks (``obs["registration_sigma"]``, the registrations' shared error
        so far) carry one error shared by every point of a frame: score them with it as
        ``BeliefConfig.shared_sigma`` unless the configuration sets its own."""
        sigma = obs.get("registration_sigma")
        if sigma is None or self.config.belief.shared_sigma is not None:
            return
        sigma = float(sigma)
        if math.isfinite(sigma) and sigma > 0 and sigma != self.belief.config.shared_sigma:
            self.belief.config = replace(self.belief.config, shared_sigma=sigma)

    def part_motion(self, obs: dict[str, np.ndarray]) -> PartMotion:
        """Reuses the belief's trimmed rigid fit of this frame when it made one."""
        f = self._fit
        if f is None or int(f.inliers[0].sum()) < 6:
            return super().part_motion(obs)
        return rigid_motion(f.rotation[0].numpy(), f.translation[0].numpy())

    def direction(self, grasp_point: np.ndarray, obs: dict[str, np.ndarray]) -> np.ndarray:
        tr = np.asarray(obs["tracks"], float)
        pts = np.concatenate([tr[np.isfinite(tr).all(1)], grasp_point[None]], 0)
        f = self.belief.flow(
            torch.as_tensor(pts, dtype=_DT)[None], torch.ones(1, len(pts), dtype=torch.bool)
        )
        return f[0, -1].numpy()

    def estimate(self) -> JointEstimate:
        return self.belief.estimate()

    def readout(self) -> dict[str, Any]:
        return {"entropy": float(self.belief.entropy()[0]), "phase": self.phase}
