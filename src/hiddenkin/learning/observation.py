"""The student's observation O'_t, assembled from the task's groups and the belief's flow.

:class:`ObservationAssembler` turns one step of the point-cloud task's raw groups
(:class:`hiddenkin.envs.task.OpenPartEnv`: ``pointcloud``, ``proprio``, ``privileged``,
``tracks``) into the groups the student and its critic read, and keeps what they remember
across steps: the handle cue of each episode's first frame, the motion window of the stall
memory, the previous tracks (the observed flow), and the latent variant's history.
:class:`hiddenkin.learning.wrapper.BeliefVecEnv` runs it beside the belief; the task's
fields are taken by name (:mod:`hiddenkin.envs.layout`).

**Observation groups** (a ``TensorDict``, batch ``[N]``):

- ``"points"`` ``(N, P, C)``: O'_t, the cloud in the robot-base frame (world axes, origin
  at the robot's base: xyz in m), its colour (rgb in [0, 1]) and, for ``C = 9``, the flow
  channels; ``C = 6`` for the ``none`` source (PartManip).
- ``"proprio"`` ``(N, 2 J + 13 + 18)``: the environment's proprioception with the ``ee``
  position and the part centre expressed relative to the base, then the **handle cue**
  (``EnvSettings.handle_cue``; without it ``2 J + 13``): the handle's position at the
  episode's first frame relative to the base (3) and to the current hand (3), the handle
  frame's x and z axes at that frame (6), and the hand frame's x and z axes now (6). The
  cue is what every method of the tables gets at the start of an episode, the same cue
  the prior is conditioned on and the grasp primitive of the controllers reaches for (on
  a robot: the handle pixel a person clicks, lifted to 3D by the depth). It is never
  updated after the first frame: where the handle went since, the cloud says. With
  ``EnvSettings.stall_memory = k > 0``, then ``STALL_DIMS[stall_source]`` entries of the
  last ``k`` steps' motion (means per step; translations in world axes and in units of
  ``OBSERVED_FLOW_SCALE``: 1 cm per step reads 1; steps before the episode began count as
  standing still): for ``"hand"`` the commanded and the achieved ``ee`` translation (a
  hand that pulls and does not move reads as a large commanded and a small achieved
  mean); for ``"part"`` the median displacement of the part's tracked points and the
  share of steps with the fingers less than three quarters open (a hand that has held a
  part that does not move for ``k`` steps: a share of 1, a displacement near 0). ``"part"``
  holds none of the policy's own commands: a student given its past actions learns to
  repeat them (measured with ``"hand"``: after a lost grasp it kept its last pull).
- ``"teacher"`` ``(N, 7)``: the teacher's label of the current state, as a policy action
  (:func:`hiddenkin.learning.actions.absolute_to_delta`; the wrapper's).
- ``"privileged"`` ``(N, 18)``: the true joint and handle (for a critic; never the actor).
- ``latent`` variant only: ``"joint"`` ``(N, 9)``, its privileged encoder's input (pivot
  relative to the base, signed axis, ``q``, ``dq``, 1 for a revolute joint), read while
  training only; ``"history"`` ``(N, H, D)``, its adaptation module's input: for each of
  the last ``H = LatentConfig.history`` steps (oldest first; a new episode repeats its first
  frame) the ``proprio`` group, the previous action (zero at the first frame) and the
  belief's point estimate (type probabilities, axis, pivot relative to the base).

**Flow channels** (zero off the target part, by the cloud's part mask):

- ``posterior``: the belief's flow (:func:`hiddenkin.articulation.flow.belief_flow`): each
  particle's field is divided by its mean magnitude over the part, so a field is
  dimensionless with unit mean norm per particle, and the weighted vector sum has norm
  <= 1 on average (smaller where the particles disagree).
- ``prior``: the same for the belief frozen at its prior sample.
- ``observed``: the displacement of the tracked points since the previous step, given to
  each cloud point of the part from its nearest tracked point, in units of
  ``OBSERVED_FLOW_SCALE`` (1 cm per step reads 1), clipped to ``[-3, 3]``; zero where the
  nearest track is unobserved in either frame.
"""

from __future__ import annotations

import warnings

import numpy as np
import torch

from hiddenkin.articulation.joints import Hypotheses
from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.learning.actions import ACTION_DIM
from hiddenkin.learning.config import TrainConfig

__all__ = [
    "ObservationAssembler",
    "CUE_DIM",
    "STALL_DIMS",
    "OBSERVED_FLOW_SCALE",
    "median_distance",
    "observed_flow",
]

CUE_DIM = 18
"""Proprioception entries the handle cue adds (``EnvSettings.handle_cue``)."""

CUE_AXES = slice(6, 12)
"""The cue's handle-frame x and z axes (``EnvSettings.cue_axes_while_held``)."""

STALL_DIMS = {"hand": 6, "part": 2}
"""Proprioception entries the motion memory adds (``EnvSettings.stall_memory``), per
``EnvSettings.stall_source``."""

OBSERVED_FLOW_SCALE = 0.01
"""Metres of observed displacement per step that read as 1 in the ``observed`` channels."""

Raw = dict[str, np.ndarray]
"""One step of the task's groups as NumPy arrays, batch ``N`` first."""


class ObservationAssembler:
    """The observation groups of ``N`` environments and what they remember (module
    docstring).

    Args:
        config: the run's configuration (the robot, ``P``, the flow source, the handle cue,
            the stall memory, the latent variant's history).
        num_envs: ``N``.
        seed: seed of the generator that draws the ``P`` points (:meth:`subsample`).

    Attributes:
        layout: the ``proprio`` group's named slices (the robot's joint count ``J``).
        flow_source: ``"posterior"``, ``"prior"``, ``"observed"`` or ``"none"``.
        channels: ``C``, the ``points`` group's width (6 without flow channels, else 9).
        last_action: ``(N, 7)`` the previous policy action of each row (zero at an
            episode's first frame), the latent variant's history reads it.
    """

    def __init__(self, config: TrainConfig, num_envs: int, seed: int = 0) -> None:
        from hiddenkin.envs.layout import ProprioLayout

        self.config = config
        self.num_envs = n = int(num_envs)
        self.layout = ProprioLayout.for_robot(config.env.robot)
        self.flow_source = config.flow_source
        self.channels = 6 if self.flow_source == "none" else 9
        self.latent = config.method == "latent"
        self.rng = np.random.default_rng(int(seed))
        self._prev_tracks: np.ndarray | None = None
        # the latent variant's groups: the history of what it observes (oldest first), the
        # previous action, and which rows start an episode (their history is the first frame)
        self._history: np.ndarray | None = None
        self.last_action = np.zeros((n, ACTION_DIM), np.float32)
        self._fresh = np.ones(n, bool)
        # the handle cue of each episode's first frame: position (world) and frame axes
        self._cue_pos = np.zeros((n, 3), np.float64)
        self._cue_axes = np.zeros((n, 6), np.float64)
        # the last stall_memory steps, one row of STALL_DIMS[stall_source] entries each
        k, source = config.env.stall_memory, config.env.stall_source
        self._motion = np.zeros((n, k, STALL_DIMS[source]), np.float64)
        # the pull action's input: the belief's predicted direction and turn at the hand
        self.pull = bool(config.actions.pull)
        self.zero_flow = bool(config.belief.zero_flow)
        self.grasp_direction = np.zeros((n, 3), np.float64)
        self.grasp_turn = np.zeros((n, 3), np.float64)

    # -- episodes --------------------------------------------------------------------------
    def reseed(self, seed: int) -> None:
        """Restart the generator that draws the ``P`` points."""
        self.rng = np.random.default_rng(int(seed))

    def start(self, raw: Raw, rows: np.ndarray) -> None:
        """New episodes in ``rows`` (``(N,)`` bool): their handle cue is this frame's
        handle, their memories (motion, history, previous action) start empty, and their
        previous tracks are this frame's."""
        from hiddenkin.envs.layout import PRIVILEGED
        from hiddenkin.sim.transforms import quat_to_mat

        idx = np.flatnonzero(rows)
        self._fresh[idx] = True
        self.last_action[idx] = 0.0
        self._motion[idx] = 0.0
        priv = raw["privileged"]
        self._cue_pos[idx] = priv[idx, PRIVILEGED.handle_pos]
        r = quat_to_mat(priv[idx, PRIVILEGED.handle_quat].astype(np.float64))
        self._cue_axes[idx] = np.concatenate([r[:, :, 0], r[:, :, 2]], 1)
        prev = self._prev_tracks
        self._prev_tracks = (
            raw["tracks"].copy()
            if prev is None
            else np.where(rows[:, None, None], raw["tracks"], prev)
        )

    def commit_tracks(self, raw: Raw) -> None:
        """This frame's tracks become the previous ones (after :meth:`flow`)."""
        self._prev_tracks = raw["tracks"].copy()

    # -- the task's groups -----------------------------------------------------------------
    def ee_pose(self, proprio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``(N, 3)`` position and ``(N, 4)`` wxyz quaternion of the hand, float64."""
        lay = self.layout
        return proprio[:, lay.ee_pos].astype(np.float64), proprio[:, lay.ee_quat].astype(np.float64)

    def subsample(self, raw: Raw) -> Raw:
        """``P`` of the environment's ``oversample * P`` points, ``part_fraction`` of them
        from the target part (drawn with replacement where the part has fewer)."""
        e = self.config.env
        if e.oversample == 1 and e.part_fraction == 0:
            return raw
        cloud, mask = raw["pointcloud"], raw["pointcloud_mask"].astype(bool)
        n, q = mask.shape
        p = e.num_points
        idx = np.empty((n, p), np.int64)
        for i in range(n):
            part, rest = np.flatnonzero(mask[i]), np.flatnonzero(~mask[i])
            k = int(round(e.part_fraction * p)) if len(part) else 0
            if not len(rest):
                k = p
            a = self.rng.choice(part, k, replace=len(part) < k) if k else part[:0]
            b = self.rng.choice(rest, p - k, replace=len(rest) < p - k) if p > k else rest[:0]
            idx[i] = np.concatenate([a, b])
        rows = np.arange(n)[:, None]
        return {
            **raw,
            "pointcloud": cloud[rows, idx],
            "pointcloud_mask": raw["pointcloud_mask"][rows, idx],
        }

    def remember_motion(self, prev: Raw, last: Raw, target: np.ndarray) -> None:
        """Push this step's row into the ``stall_memory`` window (module docstring):
        ``"hand"``, the commanded (``target``, the absolute action) and the achieved ``ee``
        translation; ``"part"``, the median displacement of the part's tracked points and
        whether the fingers are now less than ``TeacherParams.open_frac`` open. A no-op
        without a stall memory."""
        if not self._motion.shape[1]:
            return
        if self.config.env.stall_source == "hand":
            ee_before = self.ee_pose(prev["proprio"])[0]
            ee_after = self.ee_pose(last["proprio"])[0]
            row = np.concatenate([target[:, :3] - ee_before, ee_after - ee_before], 1)
            row /= OBSERVED_FLOW_SCALE
        else:
            from hiddenkin.experts.teacher import TeacherParams
            from hiddenkin.sim.robots import FINGER_MAX

            fingers = last["proprio"][:, self.layout.fingers]
            closed = fingers.min(1) < TeacherParams.open_frac * FINGER_MAX
            part = median_distance(last["tracks"], self._prev_tracks) / OBSERVED_FLOW_SCALE
            row = np.stack([part, closed], 1)
        self._motion = np.concatenate([self._motion[:, 1:], np.nan_to_num(row)[:, None]], 1)

    # -- the groups ------------------------------------------------------------------------
    def flow(self, raw: Raw, hypotheses: Hypotheses | None) -> np.ndarray | None:
        """``(N, P, 3)`` flow channels at the (subsampled) cloud's points; ``None`` for the
        ``none`` source. ``hypotheses``: the belief's particles (``None`` without a belief:
        the belief's sources read zero)."""
        src = self.flow_source
        if src == "none":
            return None
        if self.zero_flow:
            return np.zeros_like(raw["pointcloud"][:, :, :3], dtype=np.float64)
        if hypotheses is None and src in ("posterior", "prior"):
            return np.zeros_like(raw["pointcloud"][:, :, :3], dtype=np.float64)
        pts = raw["pointcloud"][:, :, :3].astype(np.float64)
        mask = raw["pointcloud_mask"].astype(bool)
        if src in ("posterior", "prior"):
            # the belief of the "prior" source is never updated: its flow is the prior's
            from hiddenkin.articulation.flow import belief_flow

            f = belief_flow(hypotheses, torch.as_tensor(pts), torch.as_tensor(mask)).numpy()
            return np.where(mask[..., None], np.nan_to_num(f), 0.0)
        return observed_flow(pts, mask, self._prev_tracks, raw["tracks"])

    def grasp(self, raw: Raw, hypotheses: Hypotheses | None) -> None:
        """The belief's predicted motion at the hand (:func:`~hiddenkin.articulation.grasp.
        grasp_motion`), which the pull action follows and ``proprio`` shows: zeros without
        a belief, for the sources without one (``observed``, ``none``) and under
        ``BeliefSettings.zero_flow``."""
        n = self.num_envs
        if not self.pull or hypotheses is None or self.zero_flow:
            self.grasp_direction, self.grasp_turn = np.zeros((n, 3)), np.zeros((n, 3))
            return
        from hiddenkin.articulation.grasp import grasp_motion

        ee = torch.as_tensor(self.ee_pose(raw["proprio"])[0], dtype=hypotheses.axis.dtype)
        d, w = grasp_motion(hypotheses, ee)
        self.grasp_direction = np.nan_to_num(d.double().numpy())
        self.grasp_turn = np.nan_to_num(w.double().numpy())

    def groups(self, raw: Raw, flow: np.ndarray | None) -> dict[str, torch.Tensor]:
        """The ``points``, ``proprio`` and ``privileged`` groups (module docstring)."""
        if isinstance(raw.get("proprio"), torch.Tensor):
            raw = {k: v.numpy() for k, v in raw.items()}
        lay = self.layout
        prop = raw["proprio"].astype(np.float32).copy()
        base = prop[:, lay.base_pos].copy()
        prop[:, lay.ee_pos] -= base
        prop[:, lay.part_center] -= base
        if self.config.env.handle_cue:
            cue = self.cue_features(raw["proprio"])
            if not self.config.env.cue_axes_while_held:
                cue[self.last_action[:, 6] < 0.0, CUE_AXES] = 0.0
            prop = np.concatenate([prop, cue], 1)
        if self._motion.shape[1]:
            prop = np.concatenate([prop, self._motion.mean(1).astype(np.float32)], 1)
        if self.pull:
            a = self.config.actions
            d, turn = self.grasp_direction, self.grasp_turn * (a.max_translation / a.max_rotation)
            if a.pull_residual is not None:  # the held pull: shown after a closed command
                held = (self.last_action[:, 6:7] < 0.0).astype(np.float64)
                d, turn = d * held, turn * held
            prop = np.concatenate([prop, d, turn], 1).astype(np.float32)
        cloud = raw["pointcloud"].astype(np.float32)
        xyz = cloud[:, :, :3] - base[:, None, :]
        parts = [xyz, cloud[:, :, 3:6]]
        if self.channels == 9:
            parts.append(np.zeros_like(xyz) if flow is None else flow.astype(np.float32))
        return {
            "points": torch.as_tensor(np.concatenate(parts, -1)),
            "proprio": torch.as_tensor(prop),
            "privileged": torch.as_tensor(raw["privileged"].astype(np.float32)),
        }

    def cue_features(self, proprio: np.ndarray) -> np.ndarray:
        """``(N, CUE_DIM)`` features of the handle cue (module docstring), float32."""
        from hiddenkin.sim.transforms import quat_to_mat

        base = proprio[:, self.layout.base_pos].astype(np.float64)
        ee, ee_q = self.ee_pose(proprio)
        r_ee = quat_to_mat(ee_q)
        feats = [
            self._cue_pos - base,
            self._cue_pos - ee,
            self._cue_axes,
            r_ee[:, :, 0],
            r_ee[:, :, 2],
        ]
        return np.nan_to_num(np.concatenate(feats, 1)).astype(np.float32)

    def latent_groups(
        self,
        proprio: torch.Tensor,
        raw: Raw,
        estimate: JointEstimate | None,
        commit: bool,
    ) -> dict[str, torch.Tensor]:
        """The latent variant's ``joint`` and ``history`` groups (module docstring).

        Args:
            proprio: this frame's ``proprio`` group (:meth:`groups`).
            raw: this frame's task groups.
            estimate: the belief's point estimate (``None`` without a belief: zeros).
            commit: the history advances by this frame (``False``: the final observation
                of an ended episode, which the next episode does not remember).
        """
        from hiddenkin.envs.layout import PRIVILEGED

        n = self.num_envs
        base = raw["proprio"][:, self.layout.base_pos].astype(np.float32)
        priv = raw["privileged"].astype(np.float32)
        joint = np.concatenate(
            [
                priv[:, PRIVILEGED.pivot] - base,
                priv[:, PRIVILEGED.axis],
                priv[:, PRIVILEGED.joint_state],
                priv[:, PRIVILEGED.revolute],
            ],
            1,
        )
        if estimate is not None:
            belief = np.concatenate(
                [estimate.type_probs.numpy(), estimate.axis.numpy(), estimate.pivot.numpy() - base],
                1,
            )
        else:
            belief = np.zeros((n, 9))
        feats = np.concatenate([proprio.numpy(), self.last_action, belief], 1)
        feats = np.nan_to_num(feats).astype(np.float32)
        steps = self.config.latent.history
        h = self._history
        fresh = self._fresh.copy()
        if h is None:
            h, fresh = np.repeat(feats[:, None], steps, 1), np.ones(n, bool)
        new = np.concatenate([h[:, 1:], feats[:, None]], 1)
        new[fresh] = feats[fresh, None]
        if commit:
            self._history = new
            self._fresh[:] = False
        return {
            "joint": torch.as_tensor(np.nan_to_num(joint)),
            "history": torch.as_tensor(new.copy()),
        }


def median_distance(tracks: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``(N,)`` median distance between two ``(N, M, 3)`` sets of tracks over the points
    seen in both (NaN where unseen); 0 where none is."""
    d = np.linalg.norm(tracks.astype(np.float64) - ref, axis=-1)
    d = np.where(np.isfinite(d), d, np.nan)
    with np.errstate(all="ignore"), warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # a row with no track seen in both
        return np.nan_to_num(np.nanmedian(d, axis=1), nan=0.0)


def observed_flow(
    pts: np.ndarray, mask: np.ndarray, prev: np.ndarray | None, tracks: np.ndarray
) -> np.ndarray:
    """``(N, P, 3)`` displacement of the nearest tracked point since the previous step, in
    units of :data:`OBSERVED_FLOW_SCALE`, clipped to ``[-3, 3]``; zero off ``mask``
    ``(N, P)`` and where that track is unseen in either frame.

    Args:
        pts: ``(N, P, 3)`` cloud points.
        mask: ``(N, P)`` the target part's points.
        prev: ``(N, M, 3)`` the previous step's tracks (``None``: no previous step, zero).
        tracks: ``(N, M, 3)`` this step's tracks (NaN where unseen).
    """
    out = np.zeros_like(pts)
    if prev is None:
        return out
    disp = (tracks - prev).astype(np.float64)  # NaN where unseen in either frame
    for i in range(len(pts)):
        sel = np.flatnonzero(mask[i])
        ok = np.isfinite(tracks[i]).all(1)
        if len(sel) == 0 or not ok.any():
            continue
        tr = tracks[i][ok].astype(np.float64)
        d2 = ((pts[i, sel, None, :] - tr[None]) ** 2).sum(-1)
        near = np.argmin(d2, 1)
        v = disp[i][ok][near]
        out[i, sel] = np.clip(np.nan_to_num(v) / OBSERVED_FLOW_SCALE, -3.0, 3.0)
    return out
