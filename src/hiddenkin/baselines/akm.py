"""AKM: an affordance map over contact points, updated after every interaction.

The loop of AKM: predict an affordance map over contact points on the target part, pick
the best-scoring contact point and a pull direction, execute, update the map from the
observed motion, repeat; the joint is fitted from the observed motion (as in Wang et al.,
:func:`hiddenkin.baselines.wang.fit_joint`).

**What stands in for what cannot be installed here.** AKM scores contact points by the
cosine similarity of DIFT (diffusion) features with those of a reference image retrieved
by RAM. Neither DIFT nor RAM can be installed from PyPI alone (model weights, a retrieval
memory). Here:

- the feature extractor is pluggable (:class:`FeatureExtractor`); the default,
  :class:`GeometricFeatures`, computes hand-crafted geometric features per contact point
  in the part's oriented box frame: distance to the nearest part edge, distance to the
  handle, handle-relative in-plane offsets (signed towards the handle), and how much the
  point lies on the front face;
- retrieval is replaced by a prior over handle-relative contact points: the reference
  feature is that of the handle itself (contacts are expected at the handle).

Execution: the shared grasp primitive takes the handle (every method gets the same
grasp), so the best contact point is executed at the grasp when it lies within
``grasp_radius`` of the handle (with the default features it always does); the
interaction is a pull of the grasp point along the chosen direction for ``act_steps``
steps. Pull directions are scored by a second map over the same candidate directions as
H-SAUR (initially favouring the outward normal); after each interaction the executed
direction's score becomes the fraction of the commanded motion that happened (spread to
similar directions by a kernel), and the contact map is scaled down around contacts that
produced little motion.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.baselines.hsaur import candidate_directions, oriented_box
from hiddenkin.baselines.wang import fit_joint
from hiddenkin.controllers.motion import MotionFollower, MotionLoopConfig, initial_part_observation

__all__ = ["AKMConfig", "AKM", "FeatureExtractor", "GeometricFeatures", "affordance_scores"]


class FeatureExtractor(Protocol):
    """Per-contact-point features (DIFT's role)."""

    def __call__(self, points: np.ndarray, handle: np.ndarray) -> np.ndarray:
        """``(P, F)`` features of ``(P, 3)`` part points given the handle ``(3,)``."""
        ...


class GeometricFeatures:
    """Hand-crafted geometric features in the part's box frame (module docstring)."""

    def __call__(self, points: np.ndarray, handle: np.ndarray) -> np.ndarray:
        centre, rot, half = oriented_box(points)
        loc = (points - centre) @ rot  # columns of rot sorted by extent: width, height, depth
        h = (handle - centre) @ rot
        size = float(np.linalg.norm(half[:2]))
        edge = np.min(half[:2] - np.abs(loc[:, :2]), axis=1) / max(float(half[:2].min()), 1e-6)
        dh = np.linalg.norm(loc[:, :2] - h[:2], axis=1) / size
        sgn = np.where(np.abs(h[:2]) > 1e-6, np.sign(h[:2]), 1.0)
        rel = (loc[:, :2] * sgn) / np.maximum(half[:2], 1e-6)
        front = np.abs(loc[:, 2]) / max(float(half[2]), 1e-6)
        return np.column_stack([edge, dh, rel, front])


def affordance_scores(feats: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``(P,)`` cosine similarity in ``[0, 1]`` of standardised features with ``ref``."""
    mu, sd = feats.mean(0), feats.std(0) + 1e-6
    f = (feats - mu) / sd
    r = (ref - mu) / sd
    cos = f @ r / (np.linalg.norm(f, axis=1) * np.linalg.norm(r) + 1e-9)
    return (cos + 1) / 2


@dataclass(frozen=True)
class AKMConfig(MotionLoopConfig):
    """Settings of AKM (motion fields as the flow follower's)."""

    num_contacts: int = 256
    """Contact candidates (part points of the first cloud, subsampled)."""
    grasp_radius: float = 0.1
    """A best contact within this of the handle is executed at the grasp (m)."""
    act_steps: int = 4
    """Control steps per interaction."""
    kernel_deg: float = 30.0
    """Angular width of the direction-map update kernel (deg)."""
    contact_kernel: float = 0.05
    """Spatial width of the contact-map update (m)."""
    min_angle: float = math.radians(4.0)
    """Joint fit: rotation needed for a revolute call (rad)."""
    min_motion: float = 0.005
    """Joint fit: motion below this counts as fixed (m)."""
    probe_steps: int = 1
    """One probe step per direction: AKM picks its contacts itself."""
    stall_steps: int = 12
    """A longer stall window than the loop's: each decision lasts several control steps."""

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.num_contacts < 3 or self.act_steps < 1:
            raise ValueError("AKMConfig: num_contacts >= 3, act_steps >= 1")
        for f in ("grasp_radius", "kernel_deg", "contact_kernel", "step", "lost_dist"):
            if not getattr(self, f) > 0:
                raise ValueError(f"AKMConfig.{f} must be > 0")


class AKM(MotionFollower):
    """Affordance-map interaction loop with a pluggable feature extractor (docstring).

    Args:
        config: settings.
        features: the feature extractor (default :class:`GeometricFeatures`).
    """

    name = "akm"
    probe = False

    def __init__(self, config: AKMConfig | None = None, features: FeatureExtractor | None = None):
        super().__init__(config or AKMConfig())
        self.features = features or GeometricFeatures()

    def start(self, obs: dict[str, np.ndarray], rng: np.random.Generator) -> None:
        c = self.config
        pts = initial_part_observation(obs, self.grasp).part_points[0].numpy()
        if len(pts) > c.num_contacts:
            pts = pts[rng.choice(len(pts), c.num_contacts, replace=False)]
        self.contacts = pts
        handle = self.grasp.handle_pos0
        feats = self.features(np.vstack([pts, handle[None]]), handle)
        self.contact_map = affordance_scores(feats[:-1], feats[-1])
        self.dirs0 = candidate_directions(self.grasp.normal0)
        self.dir_map = 0.5 + 0.5 * (self.dirs0 @ self.grasp.normal0)  # prefer pulling out
        self.choice: int | None = None
        self.t_action = 0
        self.g_start: np.ndarray | None = None
        self.frames = [np.asarray(obs["tracks"], float)]
        self._est: JointEstimate | None = None

    def observe(self, obs: dict[str, np.ndarray]) -> None:
        if hasattr(self, "frames"):
            self.frames = [self.frames[0], np.asarray(obs["tracks"], float)]
            self._est = None

    def best_contact(self) -> np.ndarray:
        """``(3,)`` the highest-scoring contact point."""
        return self.contacts[int(self.contact_map.argmax())]

    def _update_maps(self, g: np.ndarray) -> None:
        c = self.config
        if self.choice is None or self.g_start is None:
            return
        d = self.motion.rotation @ self.dirs0[self.choice]
        done = float((g - self.g_start) @ d) / (c.step * c.act_steps)
        eff = float(np.clip(done * 3.0, 0.0, 1.0))  # the hand lags: ~1/3 of the command
        sim = self.dirs0 @ self.dirs0[self.choice]
        k = np.exp((sim - 1) / (1 - math.cos(math.radians(c.kernel_deg))))
        self.dir_map = (1 - k) * self.dir_map + k * eff
        near = np.exp(
            -np.sum((self.contacts - self.best_contact()) ** 2, 1) / (2 * c.contact_kernel**2)
        )
        self.contact_map = self.contact_map * (1 - near * (1 - max(eff, 0.2)) * 0.5)

    def direction(self, grasp_point: np.ndarray, obs: dict[str, Any]) -> np.ndarray:
        c = self.config
        if self.choice is None or self.t_action >= c.act_steps:
            self._update_maps(grasp_point)
            # only the handle is graspable with the shared primitive: a best contact away
            # from it is counted, and the interaction still runs at the grasp
            far = np.linalg.norm(self.best_contact() - self.grasp.handle_pos0) > c.grasp_radius
            self.far_contacts = getattr(self, "far_contacts", 0) + int(far)
            self.choice = int(self.dir_map.argmax())
            self.g_start = grasp_point.copy()
            self.t_action = 0
        self.t_action += 1
        return self.motion.rotation @ self.dirs0[self.choice]

    def estimate(self) -> JointEstimate:
        if self._est is None:
            c = self.config
            self._est = fit_joint(
                self.frames[0], self.frames[-1], c.min_angle, 1.0, c.min_motion, self.grasp.normal0
            )
        return self._est
