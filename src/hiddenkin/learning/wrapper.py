"""Belief in the loop: the vector env with a particle belief per environment and O'_t.

:class:`BeliefVecEnv` wraps a point-cloud :class:`~hiddenkin.envs.vector.HiddenkinVecEnv`.
At every reset it samples ``K`` particles from the prior given the first observation (the
target part's points of the first cloud and the handle cue every method gets), and at
every step it folds each environment's tracks into its belief (one batched update: the
compiled kernels on CPU, the torch path on CUDA) and renders the flow at the cloud's
points. It is an ``rsl_rl.env.VecEnv``.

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
  (:func:`hiddenkin.learning.actions.absolute_to_delta`).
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
from hiddenkin.envs.rewards import term_weights, weighted_sum
from hiddenkin.envs.vector import HiddenkinVecEnv, config_dict
from hiddenkin.experts.teacher import TeacherParams
from hiddenkin.learning.actions import ACTION_DIM, absolute_to_delta, delta_to_absolute
from hiddenkin.learning.config import ORACLE_PRIOR, TrainConfig
from hiddenkin.priors import PartObservation, get_prior
from hiddenkin.sim.robots import FINGER_MAX, num_joints
from hiddenkin.sim.tracking import TrackerConfig
from hiddenkin.sim.transforms import quat_to_mat, rotate

try:  # rsl-rl is optional (extra "rl")
    from rsl_rl.env import VecEnv as _RslVecEnv
except ImportError:  # pragma: no cover - exercised only without rsl-rl
    _RslVecEnv = object

__all__ = [
    "BeliefVecEnv",
    "RunningScale",
    "reward_weights",
    "OBSERVED_FLOW_SCALE",
    "CUE_DIM",
    "STALL_DIMS",
    "RETURN_SIGNALS",
    "EpisodeRecord",
    "make_teacher",
]

CUE_DIM = 18
"""Proprioception entries the handle cue adds (``EnvSettings.handle_cue``)."""

STALL_DIMS = {"hand": 6, "part": 2}
"""Proprioception entries the motion memory adds (``EnvSettings.stall_memory``), per
``EnvSettings.stall_source``."""

OBSERVED_FLOW_SCALE = 0.01
"""Metres of observed displacement per step that read as 1 in the ``observed`` channels."""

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

    @property
    def estimate_type(self) -> int:
        return -1 if self.estimate is None else int(self.estimate.type[0])


class RunningScale:
    """Running standard deviation of a stream of values, with a floor."""

    def __init__(self, floor: float = 1e-3) -> None:
        self.floor = float(floor)
        self.count, self.mean, self.m2 = 0, 0.0, 0.0

    def update(self, values: np.ndarray) -> None:
        """Fold a batch in (the finite values; Chan et al.'s merge of two moments)."""
        v = np.asarray(values, np.float64).ravel()
        v = v[np.isfinite(v)]
        if not len(v):
            return
        n, m = len(v), float(v.mean())
        total = self.count + n
        d = m - self.mean
        self.m2 += float(((v - m) ** 2).sum()) + d * d * self.count * n / total
        self.mean += d * n / total
        self.count = total

    @property
    def std(self) -> float:
        var = self.m2 / (self.count - 1) if self.count > 1 else 1.0
        return max(math.sqrt(max(var, 0.0)), self.floor)

    def state_dict(self) -> dict:
        return {"count": int(self.count), "mean": float(self.mean), "m2": float(self.m2)}

    def load_state_dict(self, state: dict) -> None:
        self.count = int(state["count"])
        self.mean, self.m2 = float(state["mean"]), float(state["m2"])


def reward_weights(
    config: TrainConfig, task_reward
) -> tuple[dict[str, float], RunningScale | None]:
    """The reward a run pays: the task terms (``lambda_r, lambda_d, lambda_s``) and, for
    the ``ppo`` stage, its interaction term weighted by ``lambda_i`` (with the running
    scale that standardises an information term; ``None`` when it is paid as it is). A
    ``dagger`` run pays (and logs) ``R_task + 0.1 Delta H``, which it does not optimise.
    ``task_reward`` is the environment's ``RewardConfig``."""
    task = term_weights(task_reward)
    if config.stage != "ppo":
        return {**task, "info_gain": config.ppo.info_weight}, None
    p = config.ppo
    if p.info_signal == "none" or p.info_weight == 0:
        return task, None
    scale = RunningScale() if p.standardize_info and p.info_signal != "dq" else None
    return {**task, p.info_signal: p.info_weight}, scale


def make_teacher(kind: str = "state", turn_after: float = 0.0):
    """The teacher that labels the states the student reaches.

    ``"state"``: :class:`hiddenkin.experts.teacher.StateTeacher` (its label is a function of
    the privileged state alone; ``turn_after`` is its ``TeacherParams.turn_after``);
    ``"scripted"``: the scripted expert's phase machine run along the episode (it labels its
    own trajectory well, the student's less so).
    """
    if kind == "state":
        from hiddenkin.experts.teacher import StateTeacher

        return StateTeacher(params=TeacherParams(turn_after=turn_after))
    if turn_after:
        raise ValueError("turn_after is a parameter of the 'state' teacher")
    if kind == "scripted":
        return _ScriptedTeacher()
    raise ValueError(f"unknown teacher {kind!r}; choose 'state' or 'scripted'")


class _ScriptedTeacher:
    """The scripted expert's phase machine, one per scene (restarted on a new episode)."""

    def __init__(self) -> None:
        self._experts: dict[int, Any] = {}

    def restart(self, scene) -> None:
        from hiddenkin.experts.scripted import ScriptedExpert

        self._experts[id(scene)] = ScriptedExpert(scene)

    def label(self, scene):
        ex = self._experts.get(id(scene))
        if ex is None or ex.scene is not scene:
            self.restart(scene)
            ex = self._experts[id(scene)]
        p, q, f = ex.act()
        return np.concatenate([p, q, f])


def _teacher_action(teacher, scene) -> np.ndarray:
    out = teacher.label(scene)
    return np.asarray(getattr(out, "action", out), dtype=np.float64)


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
        if objects is not None:
            kw["objects"] = tuple(objects)
        else:
            kw["splits"] = tuple(e.splits)
            kw["max_objects"] = e.max_objects
        self.venv = HiddenkinVecEnv(e.num_envs, seed=seed, **kw)
        self.num_envs = e.num_envs
        self.num_actions = ACTION_DIM
        self.max_episode_length = e.episode_length
        self.device = torch.device(config.device)
        self.cfg = config_dict(self.venv.config)
        self.flow_source = config.flow_source
        self.channels = 6 if self.flow_source == "none" else 9
        self.oracle = config.belief.prior == ORACLE_PRIOR
        self.prior = None if self.oracle else get_prior(config.belief.prior)
        self.belief_config = BeliefConfig(threads=config.belief.threads)
        turn_after = 0.0
        if teacher == "config":
            teacher, turn_after = config.teacher, config.teacher_turn_after
        self.teacher = make_teacher(teacher, turn_after) if teacher is not None else None
        self.generator = torch.Generator().manual_seed(int(seed))
        self._rng = np.random.default_rng(int(seed))
        self._J = num_joints(e.robot)
        self.belief: ArticulationBelief | None = None
        self._obs: dict[str, torch.Tensor] | None = None
        self._raw: dict[str, np.ndarray] | None = None
        self._prev_tracks: np.ndarray | None = None
        self._entropy: torch.Tensor | None = None
        self._t = np.zeros(self.num_envs, np.int64)
        self._q_trace: list[list[float]] = [[] for _ in range(self.num_envs)]
        self._returns = np.zeros((self.num_envs, len(RETURN_SIGNALS)))  # summed signals
        self._names = [""] * self.num_envs  # each row's object (the env may have reset)
        self._moved = np.zeros(self.num_envs, bool)  # the part has moved this episode
        # the latent variant's groups: the history of what it observes (oldest first), the
        # previous action, and which rows start an episode (their history is the first frame)
        self.latent = config.method == "latent"
        self._history: np.ndarray | None = None
        self._last_action = np.zeros((self.num_envs, ACTION_DIM), np.float32)
        self._fresh = np.ones(self.num_envs, bool)
        # the handle cue of each episode's first frame: position (world) and frame axes
        self._cue_pos = np.zeros((self.num_envs, 3), np.float64)
        self._cue_axes = np.zeros((self.num_envs, 6), np.float64)
        # the last stall_memory steps, one row of STALL_DIMS[stall_source] entries each
        k, source = config.env.stall_memory, config.env.stall_source
        self._motion = np.zeros((self.num_envs, k, STALL_DIMS[source]), np.float64)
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
            self._rng = np.random.default_rng(int(seed))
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
        self._rng = np.random.default_rng(int(seeds[0]))
        obs = self.venv.reset_rows(
            list(range(self.num_envs)),
            list(seeds),
            [{"object_index": int(i)} for i in object_indices],
        )
        return self._start(obs, np.ones(self.num_envs, bool))

    def get_observations(self) -> Any:
        if self._obs is None:
            return self.reset()
        return self._groups(self._obs)

    def step(self, actions: torch.Tensor) -> tuple[Any, torch.Tensor, torch.Tensor, dict]:
        """Apply ``(N, 7)`` policy actions (see :mod:`hiddenkin.learning.actions`)."""
        if self._obs is None:
            raise RuntimeError("step() before reset()")
        a = actions.detach().to("cpu", torch.float64).numpy()
        if a.shape != (self.num_envs, ACTION_DIM):
            raise ValueError(f"actions must be (N, 7) = ({self.num_envs}, 7), got {a.shape}")
        if not np.isfinite(a).all():
            raise ValueError("actions must be finite (the policy produced NaN or inf)")
        prev = self._raw
        self._last_action = np.clip(a, -1.0, 1.0).astype(np.float32)
        target = delta_to_absolute(a, *self._ee_pose(prev["proprio"]), self.config.actions)
        obs, _, term, trunc, info = self.venv.step(target)
        done = (term | trunc).numpy()
        final = info["final_obs"]
        last = {k: v.numpy() for k, v in (final if final is not None else obs).items()}
        if self._motion.shape[1]:
            self._remember_motion(prev, last, target)
        # fold the step into every belief (the ended rows with their last frame)
        kl = np.zeros(self.num_envs)
        if self.use_belief:
            h_before = self.belief.hypotheses
            h_prev_entropy = self._entropy
            self._update_belief(last)
            h_after = self.belief.hypotheses
            ent = self.belief.entropy()
            gain = (h_prev_entropy - ent).numpy()
            if self._wants_kl and h_after is not h_before:
                kl = belief_kl(h_before, h_after).numpy()
        else:
            ent = torch.zeros(self.num_envs, dtype=_DT)
            gain = np.zeros(self.num_envs)
        q_prev = prev["privileged"][:, 9].astype(np.float64)
        dq = np.nan_to_num(last["privileged"][:, 9] - q_prev)
        self._t += 1
        self._returns += np.stack([gain, kl, dq], 1)
        for i, qi in enumerate(last["privileged"][:, 9]):
            self._q_trace[i].append(round(float(qi), 5))
        episodes = [self._record(i, last, info, ent) for i in np.flatnonzero(done)]
        terms = {k: v.numpy() for k, v in info["reward_terms"].items()}
        terms.update(info_gain=gain, kl=kl, dq=dq)
        reward = weighted_sum(self._paid(terms), self.reward_weights)
        self._entropy = ent
        # the same P points as the returned groups (the env casts oversample * P), and
        # the ended episodes' own handle cue: before the ended rows start over
        final_groups = None
        if final is not None:
            sub = self._subsample(last)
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
                part = raw["proprio"][i, None, 2 * self._J + 10 : 2 * self._J + 13].repeat(3, 0)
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
        return self.prior.sample(obs, self.config.belief.num_particles, self.generator)

    def _true_joint(self, raw: dict[str, np.ndarray], rows: np.ndarray, pts: np.ndarray):
        """The oracle diagnostic's particles: ``K`` copies of each row's true joint (the
        privileged type, signed axis and pivot), the canonical pivot's reference the
        centroid of the part points, as a prior's."""
        k = self.config.belief.num_particles
        priv = torch.as_tensor(raw["privileged"][rows].astype(np.float64))
        types = priv[:, :3].argmax(1)[:, None].expand(-1, k)
        ref = torch.as_tensor(np.nanmean(pts, 1), dtype=_DT)
        return Hypotheses.create(
            types.contiguous(),
            priv[:, None, 3:6].expand(-1, k, -1).contiguous(),
            priv[:, None, 6:9].expand(-1, k, -1).contiguous(),
            ref,
        )

    def _start(self, obs: dict[str, torch.Tensor], rows: np.ndarray) -> Any:
        """New episodes in ``rows``: prior samples, anchors, teacher restarts."""
        raw = {k: v.numpy() for k, v in obs.items()}
        idx = np.flatnonzero(rows)
        if self.use_belief:
            self._start_belief(raw, idx)
        self._t[idx] = 0
        self._fresh[idx] = True
        self._last_action[idx] = 0.0
        self._returns[idx] = 0.0
        self._moved[idx] = False
        self._motion[idx] = 0.0
        self._cue_pos[idx] = raw["privileged"][idx, 11:14]
        r = quat_to_mat(raw["privileged"][idx, 14:18].astype(np.float64))
        self._cue_axes[idx] = np.concatenate([r[:, :, 0], r[:, :, 2]], 1)
        for i in idx:
            self._q_trace[i] = []
            self._names[i] = self.venv.envs[i].scene.obj.name
        if self.teacher is not None and hasattr(self.teacher, "restart"):
            for i in idx:
                self.teacher.restart(self.venv.envs[i].scene)
        prev = self._prev_tracks
        self._prev_tracks = (
            raw["tracks"].copy()
            if prev is None
            else np.where(rows[:, None, None], raw["tracks"], prev)
        )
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

    def _update_belief(self, last: dict[str, np.ndarray]) -> None:
        if self.flow_source == "prior":
            return  # NAP w/o post.: the belief stays at its prior sample
        anchor = self.belief.state.anchor
        if anchor is None:
            return
        med = _median_distance(last["tracks"], anchor.numpy())
        self._moved |= med > self.config.belief.motion_threshold
        if self._moved.any():
            self.belief.update(torch.as_tensor(self._gated_tracks(last, self._moved)))

    # -- observation ---------------------------------------------------------------------
    def _advance(self, obs: dict[str, torch.Tensor], raw: dict | None = None) -> Any:
        raw = raw if raw is not None else {k: v.numpy() for k, v in obs.items()}
        raw = self._subsample(raw)
        flow = self._flow(raw)
        self._prev_tracks = raw["tracks"].copy()
        self._raw = raw
        self._obs = self._observation(raw, flow)
        if self.latent:
            self._obs.update(self._latent_groups(self._obs, raw, commit=True))
        if self.teacher is not None:
            self._obs["teacher"] = torch.as_tensor(self._labels(raw), dtype=torch.float32)
        return self._groups(self._obs)

    def _subsample(self, raw: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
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
            a = self._rng.choice(part, k, replace=len(part) < k) if k else part[:0]
            b = self._rng.choice(rest, p - k, replace=len(rest) < p - k) if p > k else rest[:0]
            idx[i] = np.concatenate([a, b])
        rows = np.arange(n)[:, None]
        return {
            **raw,
            "pointcloud": cloud[rows, idx],
            "pointcloud_mask": raw["pointcloud_mask"][rows, idx],
        }

    def _labels(self, raw: dict[str, np.ndarray]) -> np.ndarray:
        acts = np.stack([_teacher_action(self.teacher, e.scene) for e in self.venv.envs])
        return absolute_to_delta(acts, *self._ee_pose(raw["proprio"]), self.config.actions)

    def _remember_motion(self, prev: dict, last: dict, target: np.ndarray) -> None:
        """Push this step's row into the ``stall_memory`` window (module docstring):
        ``"hand"``, the commanded and the achieved ``ee`` translation; ``"part"``, the
        median displacement of the part's tracked points and whether the fingers are now
        less than ``TeacherParams.open_frac`` open."""
        if self.config.env.stall_source == "hand":
            ee_before = self._ee_pose(prev["proprio"])[0]
            ee_after = self._ee_pose(last["proprio"])[0]
            row = np.concatenate([target[:, :3] - ee_before, ee_after - ee_before], 1)
            row /= OBSERVED_FLOW_SCALE
        else:
            j = self._J
            fingers = last["proprio"][:, j - 2 : j]  # the last two joints
            closed = fingers.min(1) < TeacherParams.open_frac * FINGER_MAX
            part = _median_distance(last["tracks"], self._prev_tracks) / OBSERVED_FLOW_SCALE
            row = np.stack([part, closed], 1)
        self._motion = np.concatenate([self._motion[:, 1:], np.nan_to_num(row)[:, None]], 1)

    def _ee_pose(self, proprio: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        j = self._J
        return (
            proprio[:, 2 * j + 3 : 2 * j + 6].astype(np.float64),
            proprio[:, 2 * j + 6 : 2 * j + 10].astype(np.float64),
        )

    def _flow(self, raw: dict[str, np.ndarray]) -> np.ndarray | None:
        src = self.flow_source
        if src == "none":
            return None
        if not self.use_belief and src in ("posterior", "prior"):
            return np.zeros_like(raw["pointcloud"][:, :, :3], dtype=np.float64)
        pts = raw["pointcloud"][:, :, :3].astype(np.float64)
        mask = raw["pointcloud_mask"].astype(bool)
        if src in ("posterior", "prior"):
            # the belief of the "prior" source is never updated: its flow is the prior's
            h = self.belief.hypotheses
            from hiddenkin.articulation.flow import belief_flow

            f = belief_flow(h, torch.as_tensor(pts), torch.as_tensor(mask)).numpy()
            return np.where(mask[..., None], np.nan_to_num(f), 0.0)
        return _observed_flow(pts, mask, self._prev_tracks, raw["tracks"])

    def _observation(self, raw: dict, flow: np.ndarray | None) -> dict[str, torch.Tensor]:
        if isinstance(raw.get("proprio"), torch.Tensor):
            raw = {k: v.numpy() for k, v in raw.items()}
        j = self._J
        prop = raw["proprio"].astype(np.float32).copy()
        base = prop[:, 2 * j : 2 * j + 3].copy()
        prop[:, 2 * j + 3 : 2 * j + 6] -= base
        prop[:, 2 * j + 10 : 2 * j + 13] -= base
        if self.config.env.handle_cue:
            prop = np.concatenate([prop, self._cue_features(raw["proprio"])], 1)
        if self._motion.shape[1]:
            prop = np.concatenate([prop, self._motion.mean(1).astype(np.float32)], 1)
        cloud = raw["pointcloud"].astype(np.float32)
        xyz = cloud[:, :, :3] - base[:, None, :]
        parts = [xyz, cloud[:, :, 3:6]]
        if self.channels == 9:
            parts.append(np.zeros_like(xyz) if flow is None else flow.astype(np.float32))
        out = {
            "points": torch.as_tensor(np.concatenate(parts, -1)),
            "proprio": torch.as_tensor(prop),
            "privileged": torch.as_tensor(raw["privileged"].astype(np.float32)),
        }
        if self.teacher is not None and "teacher" not in out:
            out["teacher"] = torch.zeros(self.num_envs, ACTION_DIM)
        return out

    def _latent_groups(
        self, out: dict[str, torch.Tensor], raw: dict[str, np.ndarray], commit: bool
    ) -> dict[str, torch.Tensor]:
        """The latent variant's ``joint`` and ``history`` groups (module docstring); with
        ``commit``, the history advances by this frame."""
        j, n = self._J, self.num_envs
        base = raw["proprio"][:, 2 * j : 2 * j + 3].astype(np.float32)
        priv = raw["privileged"].astype(np.float32)
        joint = np.concatenate([priv[:, 6:9] - base, priv[:, 3:6], priv[:, 9:11], priv[:, :1]], 1)
        if self.use_belief and self.belief is not None:
            est = self.belief.estimate()
            belief = np.concatenate(
                [est.type_probs.numpy(), est.axis.numpy(), est.pivot.numpy() - base], 1
            )
        else:
            belief = np.zeros((n, 9))
        feats = np.concatenate([out["proprio"].numpy(), self._last_action, belief], 1)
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

    def _cue_features(self, proprio: np.ndarray) -> np.ndarray:
        """``CUE_DIM`` features of the handle cue (module docstring), float32."""
        j = self._J
        base = proprio[:, 2 * j : 2 * j + 3].astype(np.float64)
        ee, ee_q = self._ee_pose(proprio)
        r_ee = quat_to_mat(ee_q)
        feats = [
            self._cue_pos - base,
            self._cue_pos - ee,
            self._cue_axes,
            r_ee[:, :, 0],
            r_ee[:, :, 2],
        ]
        return np.nan_to_num(np.concatenate(feats, 1)).astype(np.float32)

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
        q = float(last["privileged"][i, 9])
        fault = bool(info["fault"][i])
        return EpisodeRecord(
            env=i,
            object=self._names[i],
            joint_type=int(np.argmax(last["privileged"][i, :3])),
            success=bool(info["success"][i]) and not fault,
            opening=q if math.isfinite(q) else float("nan"),
            steps=int(self._t[i]),
            estimate=row,
            entropy=float(entropy[i]),
            true_axis=[float(v) for v in last["privileged"][i, 3:6]],
            true_pivot=[float(v) for v in last["privileged"][i, 6:9]],
            fault=fault,
            q_trace=list(self._q_trace[i]),
            returns={k: float(v) for k, v in zip(RETURN_SIGNALS, self._returns[i], strict=True)},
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


def _median_distance(tracks: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``(N,)`` median distance between two ``(N, M, 3)`` sets of tracks over the points
    seen in both (NaN where unseen); 0 where none is."""
    d = np.linalg.norm(tracks.astype(np.float64) - ref, axis=-1)
    d = np.where(np.isfinite(d), d, np.nan)
    with np.errstate(all="ignore"):
        return np.nan_to_num(np.nanmedian(d, axis=1), nan=0.0)


def _observed_flow(
    pts: np.ndarray, mask: np.ndarray, prev: np.ndarray | None, tracks: np.ndarray
) -> np.ndarray:
    """``(N, P, 3)`` displacement of the nearest tracked point since the previous step."""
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
