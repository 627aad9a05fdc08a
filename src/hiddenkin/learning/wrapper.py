"""Belief in the loop: the vector env with a particle belief per environment and O'_t.

:class:`BeliefVecEnv` wraps a point-cloud :class:`~hiddenkin.envs.vector.HiddenkinVecEnv`.
At every reset it samples ``K`` particles from the prior given the first observation (the
target part's points of the first cloud and the handle cue every method gets), and at
every step it folds each environment's tracks into its belief (one batched update: the
compiled kernels on CPU, the torch path on CUDA) and renders the flow at the cloud's
points. It is an ``rsl_rl.env.VecEnv``.

Its observation groups (``points`` with the flow channels, ``proprio`` with the handle cue
and the stall memory, ``teacher``, ``privileged``, the latent variant's ``joint`` and
``history``) are assembled by :class:`hiddenkin.learning.observation.ObservationAssembler`;
that module's docstring describes each.

**Step info** (``extras``): ``time_outs`` (bool), ``final_obs`` (groups of the ended
episodes' last observations), ``log`` (means for TensorBoard), and ``terms``, the
per-environment reward terms of the step: the task's (``rot``, ``dist``, ``succ``), the
entropy drop ``info_gain`` = H[b_t] - H[b_{t+1}], the ``kl`` between consecutive beliefs,
the joint displacement ``dq`` (privileged, for the ablation), and ``episodes``, the records
of the episodes that ended (success, opening, the belief's final estimate).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch

from hiddenkin.articulation.belief import ArticulationBelief, BeliefConfig
from hiddenkin.articulation.entropy import belief_kl
from hiddenkin.articulation.joints import Hypotheses
from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.articulation.state import where_env
from hiddenkin.envs.config import RandomizationConfig
from hiddenkin.envs.layout import PRIVILEGED
from hiddenkin.envs.rewards import weighted_sum
from hiddenkin.envs.vector import HiddenkinVecEnv, config_dict
from hiddenkin.learning.actions import (
    absolute_to_delta,
    delta_to_absolute,
    delta_to_pull,
    pull_to_delta,
)
from hiddenkin.learning.config import ORACLE_PRIOR, TrainConfig
from hiddenkin.learning.observation import ObservationAssembler, median_distance
from hiddenkin.learning.reward import RunningScale, reward_weights
from hiddenkin.learning.teachers import belief_joints, make_teacher, reads_belief, teacher_action
from hiddenkin.priors import PartObservation, get_prior
from hiddenkin.sim.tracking import TrackerConfig
from hiddenkin.sim.transforms import rotate

try:  # rsl-rl is optional (extra "rl")
    from rsl_rl.env import VecEnv as _RslVecEnv
except ImportError:  # pragma: no cover - exercised only without rsl-rl
    _RslVecEnv = object

__all__ = [
    "BeliefVecEnv",
    "RunningScale",
    "reward_weights",
    "RETURN_SIGNALS",
    "EpisodeRecord",
    "make_teacher",
]

RETURN_SIGNALS = ("info_gain", "kl", "dq")
"""The interaction signals an :class:`EpisodeRecord` sums over its episode."""

_DT = torch.float64


@dataclass
class EpisodeRecord:
    """What one finished episode did (for logs and the evaluation).

    Attributes:
        env: the environment's row.
        object: the object's name.
        joint_type: the true joint type (``JointType`` value).
        success: the part was open past the success line when the episode ended.
        opening: the final joint coordinate (rad or m).
        steps: control steps taken.
        estimate: the belief's final point estimate (``N = 1``; None without a belief).
        entropy: the belief's final entropy.
        true_axis, true_pivot: the true joint (world).
        fault: the episode ended on a physics fault.
        q_trace: the joint coordinate after every step.
        returns: the episode's undiscounted sum of each interaction signal,
            ``{"info_gain": sum Delta H, "kl": sum KL, "dq": sum delta q}`` (the KL is 0
            where it was not computed: ``BeliefSettings.report_kl``).
        hold: under the hold rule (``DeltaActionConfig.hold_grip``), ``{"held": steps
            whose fingers held the handle, "overridden": those of them where the rule
            closed a hand the policy commanded open}``; else ``None``.
    """

    env: int
    object: str
    joint_type: int
    success: bool
    opening: float
    steps: int
    estimate: JointEstimate | None
    entropy: float
    true_axis: list[float]
    true_pivot: list[float]
    fault: bool
    q_trace: list[float]
    returns: dict[str, float] = field(default_factory=dict)
    hold: dict[str, int] | None = None

    @property
    def estimate_type(self) -> int:
        return -1 if self.estimate is None else int(self.estimate.type[0])


class BeliefVecEnv(_RslVecEnv):
    """The point-cloud vector env with a belief per environment (module docstring).

    Args:
        config: the run's configuration (environments, belief, action box, method).
        seed: environment ``i``'s first episode is seeded with ``seed + i``.
        objects: explicit objects instead of the configured splits (evaluation, tests).
        terminate_on_success: end an episode once the part has stayed open for
            ``env.success_hold`` steps (``None``: the configuration's
            ``env.terminate_on_success``).
        teacher: ``"config"`` (the configuration's, with its ``teacher_turn_after``),
            ``"state"`` (the default state teacher), ``"scripted"`` or ``None`` (no
            labels: evaluation).
        belief: keep a belief; ``False`` runs the same wrapper without one (no prior
            samples, updates or flow; zero information terms; no estimate in the
            episode records): the reference of ``hiddenkin bench train``.
    """

    def __init__(
        self,
        config: TrainConfig,
        *,
        seed: int = 0,
        objects: list | None = None,
        terminate_on_success: bool | None = None,
        teacher: str | None = "config",
        belief: bool = True,
    ) -> None:
        self.use_belief = bool(belief)
        e = config.env
        self.config = config
        kw: dict[str, Any] = dict(
            robot=e.robot,
            obs_mode="pointcloud",
            num_points=e.num_points * e.oversample,
            num_tracks=e.num_tracks,
            camera_size=e.camera_size,
            tracker=TrackerConfig(num_points=e.num_tracks, visibility_tol=e.visibility_tol),
            episode_length=e.episode_length,
            terminate_on_success=(
                e.terminate_on_success if terminate_on_success is None else terminate_on_success
            ),
            success_hold=e.success_hold,
        )
        if e.depth_sensor is not None:
            kw["randomization"] = RandomizationConfig(sensor=e.depth_sensor)
        if objects is not None:
            kw["objects"] = tuple(objects)
        else:
            kw["splits"] = tuple(e.splits)
            kw["max_objects"] = e.max_objects
        self.venv = HiddenkinVecEnv(e.num_envs, seed=seed, **kw)
        self.num_envs = e.num_envs
        self.num_actions = config.actions.dim
        self.max_episode_length = e.episode_length
        self.device = torch.device(config.device)
        self.cfg = config_dict(self.venv.config)
        # the observation groups and what they remember across steps
        self.assembler = ObservationAssembler(config, self.num_envs, seed=seed)
        self.flow_source = self.assembler.flow_source
        self.channels = self.assembler.channels
        self.latent = self.assembler.latent
        self.oracle = config.belief.prior == ORACLE_PRIOR
        self.prior = None if self.oracle else get_prior(config.belief.prior)
        self.belief_config = BeliefConfig(threads=config.belief.threads)
        turn_after = 0.0
        if teacher == "config":
            teacher, turn_after = config.teacher, config.teacher_turn_after
        self.teacher = make_teacher(teacher, turn_after) if teacher is not None else None
        self.generator = torch.Generator().manual_seed(int(seed))
        self.belief: ArticulationBelief | None = None
        self._contacts = None  # the still-pull evidence's finger-contact test
        self._obs: dict[str, torch.Tensor] | None = None
        self._raw: dict[str, np.ndarray] | None = None
        self._entropy: torch.Tensor | None = None
        self._t = np.zeros(self.num_envs, np.int64)
        self._q_trace: list[list[float]] = [[] for _ in range(self.num_envs)]
        self._returns = np.zeros((self.num_envs, len(RETURN_SIGNALS)))  # summed signals
        self._names = [""] * self.num_envs  # each row's object (the env may have reset)
        self._moved = np.zeros(self.num_envs, bool)  # the part has moved this episode
        # DAgger's released grasps (DaggerConfig.release_prob): steps left and direction
        d = config.dagger
        self._releases = bool(self.teacher is not None and config.stage == "dagger")
        self._releases &= d.release_prob > 0
        self._release_left = np.zeros(self.num_envs, np.int64)
        self._release_dir = np.zeros((self.num_envs, 3))
        self._release_rng = np.random.default_rng([int(seed), 0x5E1])
        # the hold rule (DeltaActionConfig.hold_grip): per episode, the steps whose fingers
        # held the handle and those where the rule closed a hand the policy would open
        self._held_steps = np.zeros(self.num_envs, np.int64)
        self._overridden = np.zeros(self.num_envs, np.int64)
        # each scene's finger-contact reading, made once per scene state (the hold rule
        # reads before a step the state the still-pull evidence read after the last one)
        self._scene_version = 0
        self._gripping_cache: tuple[int, np.ndarray] | None = None
        self.reward_weights, self.info_scale = reward_weights(config, self.venv.config.reward)
        # the KL between consecutive beliefs costs as much as the env step: computed when
        # asked for or when the reward pays it
        self._wants_kl = bool(config.belief.report_kl or self.reward_weights.get("kl", 0.0) > 0)

    # -- rsl-rl VecEnv -----------------------------------------------------------------
    @property
    def episode_length_buf(self) -> torch.Tensor:
        return self.venv.episode_length_buf

    @episode_length_buf.setter
    def episode_length_buf(self, value: torch.Tensor) -> None:
        self.venv.episode_length_buf = value.to(dtype=torch.long)

    def reset(self, seed: int | None = None) -> Any:
        """Reset every environment and its belief; returns the observation groups."""
        if seed is not None:
            self.generator.manual_seed(int(seed))
            self.assembler.reseed(int(seed))
            self._release_rng = np.random.default_rng([int(seed), 0x5E1])
        self._scene_version += 1
        obs, _ = self.venv.reset(seed=seed)
        return self._start(obs, np.ones(self.num_envs, bool))

    def reset_to(self, object_indices: list[int], seeds: list[int]) -> Any:
        """Start every environment on a given pool object with a given seed (evaluation).

        Args:
            object_indices: ``N`` pool indices.
            seeds: ``N`` episode seeds (the belief's generator is seeded by the first).
        """
        if len(object_indices) != self.num_envs or len(seeds) != self.num_envs:
            raise ValueError(f"reset_to needs {self.num_envs} object indices and seeds")
        self.generator.manual_seed(int(seeds[0]))
        self.assembler.reseed(int(seeds[0]))
        self._release_rng = np.random.default_rng([int(seeds[0]), 0x5E1])
        self._scene_version += 1
        obs = self.venv.reset_rows(
            list(range(self.num_envs)),
            list(seeds),
            [{"object_index": int(i)} for i in object_indices],
        )
        return self._start(obs, np.ones(self.num_envs, bool))

    def first_episodes(self, act, object_indices: list[int], seeds: list[int]) -> list:
        """Run one episode in every environment (evaluation): start them on the given pool
        objects and seeds (:meth:`reset_to`), act with ``act(observation groups) -> (N, A)``
        until each has ended one episode, and return each environment's first
        :class:`EpisodeRecord` in environment order."""
        td = self.reset_to(object_indices, seeds)
        recs: dict[int, EpisodeRecord] = {}
        for _ in range(self.max_episode_length):
            td, _, _, extras = self.step(act(td))
            for r in extras["episodes"]:
                recs.setdefault(r.env, r)
            if len(recs) == self.num_envs:
                break
        return [recs[i] for i in range(self.num_envs)]

    def get_observations(self) -> Any:
        if self._obs is None:
            return self.reset()
        return self._groups(self._obs)

    def step(self, actions: torch.Tensor) -> tuple[Any, torch.Tensor, torch.Tensor, dict]:
        """Apply ``(N, A)`` policy actions (see :mod:`hiddenkin.learning.actions`; ``A`` is
        7, or 8 with the pull along the belief)."""
        if self._obs is None:
            raise RuntimeError("step() before reset()")
        a = actions.detach().to("cpu", torch.float64).numpy()
        n, dim = self.num_envs, self.num_actions
        if a.shape != (n, dim):
            raise ValueError(f"actions must be (N, {dim}) = ({n}, {dim}), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (the policy produced NaN or inf)")
        if self.config.actions.hold_grip:
            a = self._hold(a)
        if self.config.actions.pull:
            asm = self.assembler
            a = pull_to_delta(a, asm.grasp_direction, asm.grasp_turn, self.config.actions)
        prev = self._raw
        if self._releases:
            a = self._release(a, prev)
        self.assembler.last_action = np.clip(a, -1.0, 1.0).astype(np.float32)
        ee_pose = self.assembler.ee_pose(prev["proprio"])
        target = delta_to_absolute(a, *ee_pose, self.config.actions)
        obs, _, term, trunc, info = self.venv.step(target)
        self._scene_version += 1
        done = (term | trunc).numpy()
        final = info["final_obs"]
        last = {k: v.numpy() for k, v in (final if final is not None else obs).items()}
        self.assembler.remember_motion(prev, last, target)
        # fold the step into every belief (the ended rows with their last frame)
        kl = np.zeros(self.num_envs)
        if self.use_belief:
            h_before = self.belief.hypotheses
            h_prev_entropy = self._entropy
            self._update_belief(last, self._interaction(prev, last, target, done))
            h_after = self.belief.hypotheses
            ent = self.belief.entropy()
            gain = (h_prev_entropy - ent).numpy()
            if self._wants_kl and h_after is not h_before:
                kl = belief_kl(h_before, h_after).numpy()
        else:
            ent = torch.zeros(self.num_envs, dtype=_DT)
            gain = np.zeros(self.num_envs)
        q_prev = prev["privileged"][:, PRIVILEGED.q].astype(np.float64)
        dq = np.nan_to_num(last["privileged"][:, PRIVILEGED.q] - q_prev)
        self._t += 1
        self._returns += np.stack([gain, kl, dq], 1)
        for i, qi in enumerate(last["privileged"][:, PRIVILEGED.q]):
            self._q_trace[i].append(round(float(qi), 5))
        episodes = [self._record(i, last, info, ent) for i in np.flatnonzero(done)]
        self._release_left[done] = 0
        terms = {k: v.numpy() for k, v in info["reward_terms"].items()}
        terms.update(info_gain=gain, kl=kl, dq=dq)
        reward = weighted_sum(self._paid(terms), self.reward_weights)
        self._entropy = ent
        # the same P points as the returned groups (the env casts oversample * P), and
        # the ended episodes' own handle cue: before the ended rows start over
        final_groups = None
        if final is not None:
            sub = self.assembler.subsample(last)
            fo = self._observation(sub, flow=None)
            if self.latent:
                fo.update(self._latent_groups(fo, sub, commit=False))
            final_groups = self._groups(fo)
        # the ended rows start over: a new prior sample anchored at their first frame
        groups = self._start(obs, done) if done.any() else self._advance(obs)
        log = {f"/reward/{k}": float(np.mean(v)) for k, v in terms.items()}
        log["/belief/entropy"] = float(ent.mean())
        if episodes:
            log["/episode/success"] = float(np.mean([r.success for r in episodes]))
        extras = {
            "time_outs": trunc.to(self.device),
            "log": log,
            "terms": terms,
            "episodes": episodes,
        }
        if final_groups is not None:
            extras["final_obs"] = final_groups
        return (
            groups,
            torch.as_tensor(reward, dtype=torch.float32, device=self.device),
            torch.as_tensor(done, dtype=torch.long, device=self.device),
            extras,
        )

    def _paid(self, terms: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        """The terms as the reward pays them: the information term divided by its running
        standard deviation where the configuration standardises it."""
        if self.info_scale is None:
            return terms
        name = self.config.ppo.info_signal
        self.info_scale.update(terms[name])
        return {**terms, name: terms[name] / self.info_scale.std}

    def close(self) -> None:
        self.venv.close()

    # -- belief --------------------------------------------------------------------------
    def _prior_sample(self, raw: dict[str, np.ndarray], rows: np.ndarray) -> Hypotheses:
        parts, hp, hd = [], [], []
        for i in rows:
            cloud, mask = raw["pointcloud"][i], raw["pointcloud_mask"][i].astype(bool)
            part = cloud[mask, :3]
            if len(part) < 3:
                tr = raw["tracks"][i]
                part = tr[np.isfinite(tr).all(1)]
            if len(part) < 3:  # nothing of the part in view: its centre stands in
                centre = self.assembler.layout.part_center
                part = raw["proprio"][i, None, centre].repeat(3, 0)
                part = part + np.eye(3) * 1e-3
            parts.append(part)
            if self.oracle:
                continue
            scene = self.venv.envs[i].scene
            p, q = scene.handle_world()
            hp.append(p)
            hd.append(rotate(q, np.array([0.0, 0.0, 1.0])))
        p_max = max(len(p) for p in parts)
        pts = np.full((len(rows), p_max, 3), np.nan)
        for j, p in enumerate(parts):
            pts[j, : len(p)] = p
        if self.oracle:
            return self._true_joint(raw, rows, pts)
        obs = PartObservation(
            torch.as_tensor(pts, dtype=_DT),
            handle_pos=torch.as_tensor(np.array(hp), dtype=_DT),
            handle_dir=torch.as_tensor(np.array(hd), dtype=_DT),
        )
        sample = self.prior.sample(obs, self.config.belief.num_particles, self.generator)
        b = self.config.belief
        if b.converged_fraction > 0:
            pick = torch.rand(len(rows), generator=self.generator) < b.converged_fraction
            if bool(pick.any()):
                true = self._true_joint(raw, rows, pts, jitter=True)
                sample = where_env(pick[:, None], true, sample)
        if b.misled_fraction > 0:
            sample = self._misled(raw, rows, obs, sample)
        return sample

    def _misled(
        self, raw: dict[str, np.ndarray], rows: np.ndarray, obs: PartObservation, sample
    ) -> Hypotheses:
        """``BeliefSettings.misled_fraction``'s episodes: ``misled_share`` of their particles
        moved to a panel joint that is not the true one (:mod:`hiddenkin.learning.misled`)."""
        from hiddenkin.learning.misled import misled_joints, mix_particles
        from hiddenkin.priors.panel import fit_panel

        b, g = self.config.belief, self.generator
        pick = torch.rand(len(rows), generator=g) < b.misled_fraction
        if not bool(pick.any()):
            return sample
        priv = torch.as_tensor(raw["privileged"][rows].astype(np.float64))
        wrong = misled_joints(
            fit_panel(obs),
            obs.handle_pos,
            priv[:, PRIVILEGED.joint_type].argmax(1),
            priv[:, PRIVILEGED.axis],
            priv[:, PRIVILEGED.pivot],
            b.num_particles,
            g,
            b.converged_axis_deg,
            b.converged_pivot_m,
        )
        take = torch.rand(sample.types.shape, generator=g) < b.misled_share
        return mix_particles(take & pick[:, None], wrong, sample)

    def _true_joint(
        self, raw: dict[str, np.ndarray], rows: np.ndarray, pts: np.ndarray, jitter: bool = False
    ):
        """The oracle diagnostic's particles: ``K`` copies of each row's true joint (the
        privileged type, signed axis and pivot), the canonical pivot's reference the
        centroid of the part points, as a prior's. ``jitter``: a converged belief's
        instead (``BeliefSettings.converged_fraction``): each axis turned by about
        ``converged_axis_deg``, each pivot moved by about ``converged_pivot_m``."""
        b = self.config.belief
        k = b.num_particles
        priv = torch.as_tensor(raw["privileged"][rows].astype(np.float64))
        types = priv[:, PRIVILEGED.joint_type].argmax(1)[:, None].expand(-1, k).contiguous()
        ref = torch.as_tensor(np.nanmean(pts, 1), dtype=_DT)
        axis = priv[:, None, PRIVILEGED.axis].expand(-1, k, -1).contiguous()
        pivot = priv[:, None, PRIVILEGED.pivot].expand(-1, k, -1).contiguous()
        if jitter:
            from hiddenkin.learning.misled import jitter_joints

            axis, pivot = jitter_joints(
                axis, pivot, self.generator, b.converged_axis_deg, b.converged_pivot_m
            )
        return Hypotheses.create(types, axis, pivot, ref)

    def _start(self, obs: dict[str, torch.Tensor], rows: np.ndarray) -> Any:
        """New episodes in ``rows``: prior samples, anchors, teacher restarts."""
        raw = {k: v.numpy() for k, v in obs.items()}
        idx = np.flatnonzero(rows)
        if self.use_belief:
            self._start_belief(raw, idx)
        self._t[idx] = 0
        self._returns[idx] = 0.0
        self._held_steps[idx] = 0
        self._overridden[idx] = 0
        self._moved[idx] = False
        self.assembler.start(raw, rows)
        for i in idx:
            self._q_trace[i] = []
            self._names[i] = self.venv.envs[i].scene.obj.name
        if self.teacher is not None and hasattr(self.teacher, "restart"):
            for i in idx:
                self.teacher.restart(self.venv.envs[i].scene)
        return self._advance(obs, raw)

    def _start_belief(self, raw: dict[str, np.ndarray], idx: np.ndarray) -> None:
        sample = self._prior_sample(raw, idx)
        anchor = torch.as_tensor(self._gated_tracks(raw, np.ones(self.num_envs, bool)))
        if self.belief is None or len(idx) == self.num_envs:
            full = sample if len(idx) == self.num_envs else None
            if full is None:  # pragma: no cover - the first start resets every row
                raise RuntimeError("the first start must reset every environment")
            self.belief = ArticulationBelief(full, self.belief_config, generator=self.generator)
            self.belief.update(anchor)  # records every anchor
        else:
            h = self.belief.hypotheses
            sel = torch.zeros(self.num_envs, dtype=torch.bool)
            sel[torch.as_tensor(idx)] = True
            full = _scatter(h, idx, sample)
            self.belief.reset_rows(sel, full, anchor)
        self._entropy = self.belief.entropy()

    def _gated_tracks(self, raw: dict[str, np.ndarray], rows: np.ndarray) -> np.ndarray:
        """The tracks of ``rows``; NaN (an unobserved frame) elsewhere."""
        tr = raw["tracks"].astype(np.float64)
        return np.where(rows[:, None, None], tr, np.nan)

    def _update_belief(self, last: dict[str, np.ndarray], interaction=None) -> None:
        """Fold the step's tracks into the belief. With ``interaction`` (the still-pull
        evidence, ``BeliefSettings.still_pulls``) every row's frame goes in with what its
        hand did, and the belief itself decides what is evidence (a still part only under
        a transmitted pull); without, only the rows whose part has moved."""
        if self.flow_source == "prior":
            return  # NAP w/o post.: the belief stays at its prior sample
        anchor = self.belief.state.anchor
        if anchor is None:
            return
        if interaction is not None:
            tracks = torch.as_tensor(last["tracks"].astype(np.float64))
            self.belief.update(tracks, interaction)
            return
        med = median_distance(last["tracks"], anchor.numpy())
        self._moved |= med > self.config.belief.motion_threshold
        if self._moved.any():
            self.belief.update(torch.as_tensor(self._gated_tracks(last, self._moved)))

    def _contact_test(self):
        """The state teacher whose finger-contact test says whether a hand holds its
        handle (:func:`hiddenkin.controllers.grasp.scene_gripping`), made once."""
        if self._contacts is None:
            from hiddenkin.experts.teacher import StateTeacher

            self._contacts = StateTeacher()
        return self._contacts

    def _gripping(self) -> np.ndarray:
        """``(N,)``: whether each environment's fingers hold its handle with contact in
        the scene's current state (:func:`hiddenkin.controllers.grasp.scene_gripping`),
        read once per state."""
        c = self._gripping_cache
        if c is None or c[0] != self._scene_version:
            from hiddenkin.controllers.grasp import scene_gripping

            contacts = self._contact_test()
            rows = np.array([scene_gripping(e.scene, contacts) for e in self.venv.envs])
            c = self._gripping_cache = (self._scene_version, rows)
        return c[1]

    def _hold(self, a: np.ndarray) -> np.ndarray:
        """The hold rule (``DeltaActionConfig.hold_grip``): the policy's ``(N, A)`` actions
        with the gripper command closed in the rows whose fingers hold the handle now
        (:func:`hiddenkin.controllers.grasp.scene_gripping`); each row's overridden
        opening commands are counted for its episode record."""
        rows = self._gripping()
        if not rows.any():
            return a
        self._held_steps += rows
        self._overridden += rows & (a[:, 6] >= 0.0)
        a = a.copy()
        a[rows, 6] = -1.0
        return a

    def _release(self, a: np.ndarray, prev: dict[str, np.ndarray]) -> np.ndarray:
        """DAgger's released grasps (``DaggerConfig.release_prob``): ``(N, 7)`` delta
        actions with the releasing rows' overridden (fingers open, the hand drawn back
        half a box per step along its release direction, no turn). A row starts a release
        with probability ``release_prob`` in a step where its fingers hold the handle
        (:func:`hiddenkin.controllers.grasp.scene_gripping`) and its part is away from
        closed (``|q| > 0.02``); the direction is away from the part's centre, drawn
        around the centre-to-hand ray."""
        from hiddenkin.controllers.grasp import scene_gripping

        d = self.config.dagger
        rng = self._release_rng
        draw = rng.random(self.num_envs) < d.release_prob
        q = np.abs(prev["privileged"][:, PRIVILEGED.q])
        for i in np.flatnonzero(draw & (self._release_left == 0) & (q > 0.02)):
            if not scene_gripping(self.venv.envs[i].scene, self._contact_test()):
                continue
            lay = self.assembler.layout
            out = (prev["proprio"][i, lay.ee_pos] - prev["proprio"][i, lay.part_center]).astype(
                np.float64
            )
            out /= max(float(np.linalg.norm(out)), 1e-9)
            v = out + 0.7 * rng.standard_normal(3)
            if v @ out < 0.2:  # keep it away from the part
                v += (0.2 - v @ out) * out
            self._release_dir[i] = v / max(float(np.linalg.norm(v)), 1e-9)
            self._release_left[i] = d.release_steps
        rows = self._release_left > 0
        if rows.any():
            a = a.copy()
            a[rows, 0:3] = 0.5 * self._release_dir[rows]
            a[rows, 3:6] = 0.0
            a[rows, 6] = 1.0
            self._release_left[rows] -= 1
        return a

    def _interaction(self, prev: dict, last: dict, target: np.ndarray, done: np.ndarray):
        """What each hand did in this step, for the still-pull evidence
        (:mod:`hiddenkin.articulation.pulls`): the grasp point (the hand before the step),
        the commanded and the achieved hand displacement, and whether the fingers hold the
        handle with contact now (:func:`hiddenkin.controllers.grasp.scene_gripping`; a
        row whose episode just ended holds nothing). ``None`` unless
        ``BeliefSettings.still_pulls``."""
        if not self.config.belief.still_pulls:
            return None
        before = self.assembler.ee_pose(prev["proprio"])[0]
        after = self.assembler.ee_pose(last["proprio"])[0]
        holding = self._gripping() & ~done.astype(bool)
        return (
            torch.as_tensor(before),
            torch.as_tensor(target[:, :3] - before),
            torch.as_tensor(after - before),
            torch.as_tensor(holding),
        )

    # -- observation ---------------------------------------------------------------------
    def _advance(self, obs: dict[str, torch.Tensor], raw: dict | None = None) -> Any:
        raw = raw if raw is not None else {k: v.numpy() for k, v in obs.items()}
        asm = self.assembler
        raw = asm.subsample(raw)
        h = self.belief.hypotheses if self.use_belief else None
        flow = asm.flow(raw, h)
        asm.grasp(raw, h)
        asm.commit_tracks(raw)
        self._raw = raw
        self._obs = self._observation(raw, flow)
        if self.latent:
            self._obs.update(self._latent_groups(self._obs, raw, commit=True))
        if self.teacher is not None:
            self._obs["teacher"] = torch.as_tensor(self._labels(raw), dtype=torch.float32)
        return self._groups(self._obs)

    def _labels(self, raw: dict[str, np.ndarray]) -> np.ndarray:
        joints: list = [None] * self.num_envs
        if reads_belief(self.teacher):
            if not self.use_belief or self.belief is None:
                raise ValueError("the 'belief' teacher needs a belief (method ours)")
            joints = belief_joints(self.belief.hypotheses)
        envs = self.venv.envs
        acts = np.stack(
            [teacher_action(self.teacher, e.scene, j) for e, j in zip(envs, joints, strict=True)]
        )
        ee_pose = self.assembler.ee_pose(raw["proprio"])
        label = absolute_to_delta(acts, *ee_pose, self.config.actions)
        if not self.config.actions.pull:
            return label
        asm = self.assembler
        return delta_to_pull(label, asm.grasp_direction, asm.grasp_turn, self.config.actions)

    def _observation(self, raw: dict, flow: np.ndarray | None) -> dict[str, torch.Tensor]:
        """The task's groups with the flow (a zero teacher label until it is computed)."""
        out = self.assembler.groups(raw, flow)
        if self.teacher is not None:
            out["teacher"] = torch.zeros(self.num_envs, self.num_actions)
        return out

    def _latent_groups(
        self, out: dict[str, torch.Tensor], raw: dict[str, np.ndarray], commit: bool
    ) -> dict[str, torch.Tensor]:
        est = self.belief.estimate() if self.use_belief and self.belief is not None else None
        return self.assembler.latent_groups(out["proprio"], raw, est, commit)

    def _groups(self, obs: dict[str, torch.Tensor]) -> Any:
        from tensordict import TensorDict

        return TensorDict(
            {k: v.to(self.device) for k, v in obs.items()},
            batch_size=[self.num_envs],
            device=self.device,
        )

    def _record(self, i: int, last: dict, info: dict, entropy: torch.Tensor) -> EpisodeRecord:
        row = None
        if self.use_belief:
            est = self.belief.estimate()
            row = JointEstimate(
                est.type[i : i + 1],
                est.type_probs[i : i + 1],
                est.axis[i : i + 1],
                est.pivot[i : i + 1],
            )
        priv = last["privileged"][i]
        q = float(priv[PRIVILEGED.q])
        fault = bool(info["fault"][i])
        return EpisodeRecord(
            env=i,
            object=self._names[i],
            joint_type=int(np.argmax(priv[PRIVILEGED.joint_type])),
            success=bool(info["success"][i]) and not fault,
            opening=q if math.isfinite(q) else float("nan"),
            steps=int(self._t[i]),
            estimate=row,
            entropy=float(entropy[i]),
            true_axis=[float(v) for v in priv[PRIVILEGED.axis]],
            true_pivot=[float(v) for v in priv[PRIVILEGED.pivot]],
            fault=fault,
            q_trace=list(self._q_trace[i]),
            returns={k: float(v) for k, v in zip(RETURN_SIGNALS, self._returns[i], strict=True)},
            hold=(
                {"held": int(self._held_steps[i]), "overridden": int(self._overridden[i])}
                if self.config.actions.hold_grip
                else None
            ),
        )


def _scatter(h: Hypotheses, rows: np.ndarray, sample: Hypotheses) -> Hypotheses:
    """``h`` with rows ``rows`` replaced by the rows of ``sample`` (``len(rows)`` of them)."""
    r = torch.as_tensor(rows, dtype=torch.long)
    types, axis, pivot = h.types.clone(), h.axis.clone(), h.pivot.clone()
    lw, ref = h.log_weights.clone(), h.reference.clone()
    types[r] = sample.types
    axis[r] = sample.axis.to(axis.dtype)
    pivot[r] = sample.pivot.to(pivot.dtype)
    lw[r] = sample.log_weights.to(lw.dtype)
    ref[r] = sample.reference.to(ref.dtype)
    return Hypotheses(types, axis, pivot, lw, ref)
