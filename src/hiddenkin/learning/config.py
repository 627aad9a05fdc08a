"""Typed configuration of the learned policy: environments, belief, network, DAgger, presets.

A run is fully described by one :class:`TrainConfig`; the run folder stores it resolved
(``config.json``), and a checkpoint carries it, so a policy is rebuilt from its checkpoint
alone. Two presets:

- ``cpu``: sized so that the whole pipeline trains on a 2-core laptop CPU. Measured on
  one (Franka, point-cloud observation, one thread): an environment step costs 2.8 ms with
  3 x 32 x 32 rays and P = 256 points (3.8 ms at 40 x 40 rays and P = 512), a belief
  update about 1 ms at K = 100, the PointNet (9-64-128, max-pool) forward 0.4 ms and a
  training step about 1.2 ms per sample at P = 256 (1.5 / 4.6 ms for 9-64-128-256 at
  P = 512). With 8 environments, 32 steps per iteration and 8 minibatches of 256 samples
  from the aggregated data per iteration, an iteration spends about as long stepping as
  training.
- ``paper``: the paper's sizes (P = 4000 points, K = 200 particles, 9-64-128-256 encoder),
  for a GPU.

Length (about 630 lines): every field of a run is declared and documented here, once; the
command line's flags, their help and the recipes' validation all derive from these
dataclasses.
"""

from __future__ import annotations

import dataclasses
import json
import math
from dataclasses import dataclass, field
from typing import Any

from hiddenkin.learning.actions import DeltaActionConfig

__all__ = [
    "METHODS",
    "DEPTH_SENSORS",
    "FLOW_SOURCES",
    "EnvSettings",
    "BeliefSettings",
    "ORACLE_PRIOR",
    "prior_names",
    "NetworkConfig",
    "LatentConfig",
    "DaggerConfig",
    "PPOConfig",
    "INFO_SIGNALS",
    "STAGES",
    "TEACHERS",
    "ROBOTS",
    "STALL_SOURCES",
    "TrainConfig",
    "PRESETS",
    "preset",
    "config_to_dict",
    "config_from_dict",
]

METHODS = ("ours", "nap-wo-post", "obs-flow", "partmanip", "latent")
"""The learned variants: one network, four flow channels, and the latent variant (no flow;
a learned latent of the joint instead, :class:`LatentConfig`)."""

FLOW_SOURCES = {
    "ours": "posterior",
    "nap-wo-post": "prior",
    "obs-flow": "observed",
    "partmanip": "none",
    "latent": "none",
}
"""What each variant appends to the cloud: the belief's flow (``posterior``), the frozen
prior's flow (``prior``), the raw displacement of the tracked points between consecutive
observations (``observed``), or nothing (``none``: 6 channels; ``latent`` appends its
joint latent to the fused features instead)."""

STAGES = ("dagger", "ppo")
"""Training stages: distil the teacher (DAgger), then fine-tune with RL (PPO)."""

TEACHERS = ("state", "belief", "scripted")
"""The labelling teachers (:attr:`TrainConfig.teacher`)."""

ROBOTS = ("franka", "gripper", "ur6")
"""The robots a student is trained for by name (:attr:`EnvSettings.robot`); an arm's MJCF
file is named by its path."""

STALL_SOURCES = ("hand", "part")
"""What the stall memory remembers (:attr:`EnvSettings.stall_source`)."""

ORACLE_PRIOR = "oracle"
"""``BeliefSettings.prior`` of the true-joint diagnostic (every particle the true joint)."""


def prior_names() -> tuple[str, ...]:
    """What ``BeliefSettings.prior`` may name: the registered priors and ``ORACLE_PRIOR``."""
    from hiddenkin.priors import PRIORS

    return (*PRIORS, ORACLE_PRIOR)


def _positive(name: str, v: float) -> None:
    if not (isinstance(v, int | float) and math.isfinite(v) and v > 0):
        raise ValueError(f"{name} must be finite and > 0, got {v!r}")


def _count(name: str, v: int, low: int = 1) -> None:
    if not isinstance(v, int) or isinstance(v, bool) or v < low:
        raise ValueError(f"{name} must be an integer >= {low}, got {v!r}")


def check_action_weights(w: tuple[float, ...]) -> None:
    """``DaggerConfig.action_weights``: 7 finite weights >= 0, not all 0."""
    if (
        len(w) != 7
        or not all(isinstance(x, int | float) and math.isfinite(x) and x >= 0 for x in w)
        or sum(w) <= 0
    ):
        raise ValueError(
            "DaggerConfig.action_weights must be 7 finite weights >= 0, not all 0 "
            f"(translation 3, rotation 3, gripper 1), got {w!r}"
        )


DEPTH_SENSORS = ("none", "d455")
"""The depth sensor presets (``hiddenkin.sim.depth_sensor.SENSOR_PRESETS``, named here so
that the configuration imports no simulator)."""


@dataclass(frozen=True)
class EnvSettings:
    """The environments the policy acts in."""

    robot: str = "franka"
    """``"franka"`` (the paper's robot), ``"gripper"``, ``"ur6"`` (the project's 6-DoF arm)
    or an arm's MJCF file (``"PATH.xml?ee_site=NAME&gripper=A,B"``, checked when the
    environments are built; docs/robots.md). A checkpoint records it, and a student acts
    only on the robot it was trained on."""
    splits: tuple[str, ...] = ("train_door", "train_drawer")
    """Training splits; the paper trains on doors and drawers jointly."""
    num_envs: int = 8
    """``N``, environments stepped together."""
    num_points: int = 256
    """``P``, points of the fused cloud the policy sees."""
    camera_size: int | None = 32
    """Rays per side of each depth camera (``None``: the simulation's default, 48)."""
    num_tracks: int = 128
    """``M``, tracked points on the target part (the belief's evidence)."""
    episode_length: int = 200
    """Control steps per episode (the environments' default)."""
    max_objects: int | None = None
    """First this many objects of each split only (``None``: all)."""
    visibility_tol: float = 0.06
    """Tracker visibility tolerance (m), as in the estimation harness."""
    part_fraction: float = 0.5
    """Share of the ``P`` points drawn from the target part's mask (the rest from the
    scene). The part covers about 15% of a uniform sample of the fused cloud, so at
    P = 256 a handle would be a handful of points; the paper's policy sees 4000. 0 keeps
    the environment's uniform sample."""
    oversample: int = 4
    """The environment casts ``oversample * P`` points, from which ``P`` are drawn."""
    handle_cue: bool = True
    """Append the handle cue of the episode's first frame to the proprioception
    (:class:`hiddenkin.learning.wrapper.BeliefVecEnv`): the handle's pose as every
    controller of the tables reads it to grasp, and as the prior is conditioned on. Without
    it the student must find the handle in the ``P`` points alone; measured at P = 256 it
    then stopped about 14 cm short of the handle (its actions averaged over where the handle
    might be)."""
    cue_axes_while_held: bool = True
    """Whether the handle cue's two handle-frame axes (entries 6-11 of the cue: the look
    of the handle, a vertical or a horizontal bar) are shown after a closed gripper
    command. ``False``: they read zero from the step after the policy commands the fingers
    closed until it opens them, so that the pull of a held part cannot be read off the
    handle's look and must come from the cloud, its flow and the part's motion. The
    approach and a retake see the whole cue."""
    stall_memory: int = 0
    """Append a memory of the last ``stall_memory`` steps' motion to the proprioception
    (what it holds: ``stall_source``; :class:`hiddenkin.learning.wrapper.BeliefVecEnv`,
    ``STALL_DIMS`` entries); 0: off. One frame cannot tell a hand that has just closed on
    a handle from one that has pulled there for twenty steps with nothing moving, which is
    what the belief-driven controller's stall timer reads before it probes another
    direction (a door that slides instead of swinging). A part that does not move leaves
    the belief at its prior, so the flow cannot say it either."""
    stall_source: str = "hand"
    """What the ``stall_memory`` window remembers: ``"hand"``, the commanded and the
    achieved ``ee`` translation; ``"part"``, the tracked part's own displacement and how
    long the fingers were closed, none of the policy's own commands (the belief-driven
    controller's stall test reads the part, not the hand). Measured with ``"hand"``
    (docs/measurements.md): its students typed more ArticuRiddle doors right and lost
    train doors, repeating their last pull after a lost grasp."""
    depth_sensor: str | None = None
    """A stereo depth camera's errors on the environments' clouds
    (``hiddenkin.sim.depth_sensor``, one of :data:`DEPTH_SENSORS`: ``"d455"``); ``None``:
    off, exact ray casts with the environment's own depth noise (docs/sensor_model.md)."""
    terminate_on_success: bool = True
    """End a training episode once the part has stayed past the success line (30 deg /
    0.2 m) for ``success_hold`` consecutive steps; ``False`` runs every episode its full
    length."""
    success_hold: int = 30
    """Steps past the success line that end a training episode. The table scores the
    opening at the *end* of 200 steps, so the student must see parts opened past the line
    and the teacher's hold there (``done``: keep the pose, fingers closed). Measured
    (docs/measurements.md): ending at the line itself (1), 15% of the students' evaluation
    episodes opened the part past it and then pushed it back below it; running every
    episode its full length, half of the samples were holds and the student never moved the
    part in 23% of its evaluation episodes (8% before)."""

    def __post_init__(self) -> None:
        if not 0 <= self.part_fraction < 1:
            raise ValueError(
                f"EnvSettings.part_fraction must be in [0, 1), got {self.part_fraction!r}"
            )
        _count("EnvSettings.oversample", self.oversample)
        base = self.robot.partition("?")[0] if isinstance(self.robot, str) else ""
        if not (base in ROBOTS or base.lower().endswith(".xml")):
            raise ValueError(
                f"robot must be one of {', '.join(ROBOTS)} or an MJCF file (.xml), "
                f"got {self.robot!r}"
            )
        for f in ("num_envs", "num_points", "num_tracks", "episode_length", "success_hold"):
            _count(f"EnvSettings.{f}", getattr(self, f))
        _count("EnvSettings.stall_memory", self.stall_memory, 0)
        if self.stall_source not in STALL_SOURCES:
            raise ValueError(
                f"EnvSettings.stall_source must be one of {', '.join(STALL_SOURCES)}, "
                f"got {self.stall_source!r}"
            )
        if self.camera_size is not None:
            _count("EnvSettings.camera_size", self.camera_size)
        if self.max_objects is not None:
            _count("EnvSettings.max_objects", self.max_objects)
        _positive("EnvSettings.visibility_tol", self.visibility_tol)
        if self.depth_sensor is not None and self.depth_sensor not in DEPTH_SENSORS:
            raise ValueError(
                f"EnvSettings.depth_sensor must be None or one of {', '.join(DEPTH_SENSORS)}, "
                f"got {self.depth_sensor!r}"
            )


@dataclass(frozen=True)
class BeliefSettings:
    """The belief carried along each episode."""

    prior: str = "learned"
    """Prior sampled at every reset (``hiddenkin.priors.get_prior``): the learned
    generative prior stands in for NAP. ``"oracle"`` is a diagnostic, not a prior: every
    particle is the true joint (read from the privileged state), so the flow is the true
    joint's from the first frame; evaluated with it, a policy's failures are its own and
    not its belief's (``hiddenkin eval manipulation --prior ROW=oracle``)."""
    num_particles: int = 100
    """``K``."""
    motion_threshold: float = 0.005
    """Frames are folded into an environment's belief from the first one in which its
    tracked points have moved this far (median displacement from the episode's first
    frame, m) on: before the robot moves the part, its standing still says nothing about
    the joint, yet the likelihood's Occam term reads it as evidence for ``fixed`` and the
    flow would fade to zero as the hand approaches (measured: a hand resting on a closed
    drawer collapsed the type mass onto ``fixed`` within a few frames). Once the part has
    moved, every frame counts, stalls included. A part that never moves keeps the prior."""
    threads: int = 1
    """Threads of the compiled belief kernels (the result does not depend on it)."""
    still_pulls: bool = False
    """Pass the hand's interaction with the part to every belief update (the grasp point,
    the commanded and achieved hand displacement, whether the fingers hold the handle with
    contact): a transmitted pull that moves nothing is then evidence against every joint
    that would have moved along it (:mod:`hiddenkin.articulation.pulls`), and its entropy
    drop is paid by the information reward. ``False``: the tracks alone, the frames
    folded in once the part has moved (every committed student's)."""
    converged_fraction: float = 0.0
    """Share of the training episodes whose belief starts converged: every particle the
    true joint (privileged) with its axis turned by about ``converged_axis_deg`` and its
    pivot moved by about ``converged_pivot_m``, instead of the prior's sample. The student
    then sees flows of every certainty, from the prior's to a converged belief's: on the
    paper's objects the prior's flow agrees with the look, and a student that never saw a
    flow the look does not predict learns to read the look alone (measured: with the
    true joint's flow it opened no more ArticuRiddle joint edits than with its own). 0:
    the prior always (the paper's)."""
    converged_axis_deg: float = 5.0
    """Standard deviation of a converged belief's axis about the true one (deg, per
    component)."""
    converged_pivot_m: float = 0.02
    """Standard deviation of a converged belief's pivot about the true one (m, per
    component)."""
    misled_fraction: float = 0.0
    """Share of the training episodes whose belief starts misled
    (:mod:`hiddenkin.learning.misled`): ``misled_share`` of its particles on one of the
    part's panel joints that is not the true one (a hinge at another edge, a flap's hinge,
    a slide outward or sideways: the joints ArticuRiddle's edits give a part), the rest the
    prior's sample. With the belief's teacher the label then follows a flow that the look
    does not predict, until the evidence turns the belief. 0: the prior always (the
    paper's). Drawn after ``converged_fraction``'s episodes are chosen; an episode may be
    both (its converged particles are then mixed with the misled ones)."""
    misled_share: float = 0.7
    """Share of a misled belief's particles on the wrong joint (the others keep the prior's
    sample, so the true joint's neighbourhood can regain the mass)."""
    zero_flow: bool = False
    """Diagnostic, not a setting to train with: the policy reads zeros where the belief's
    flow channels (and, with ``DeltaActionConfig.pull``, the belief's motion at the hand)
    would be; the belief runs and records its estimate as usual. A policy that acts on its
    belief loses where the look misleads (``hiddenkin eval manipulation --zero-flow
    ROW``)."""
    report_kl: bool = False
    """Also compute the KL between consecutive beliefs every step (the ``kl`` term of the
    reward ablation). Off by default: on particle sets it costs about 2.4 ms per
    environment and step (K = 100), as much as the environment step, and DAgger does not
    use it. A PPO run that pays it (``PPOConfig.info_signal = "kl"``) computes it
    whatever this says."""

    def evaluated(self) -> BeliefSettings:
        """The settings an evaluation runs with: the training episodes' other starts
        (``converged_fraction``, ``misled_fraction``) off, every episode from the prior."""
        return dataclasses.replace(self, converged_fraction=0.0, misled_fraction=0.0)

    def __post_init__(self) -> None:
        if self.prior not in prior_names():
            raise ValueError(
                f"BeliefSettings.prior must be one of {', '.join(prior_names())}, "
                f"got {self.prior!r}"
            )
        _count("BeliefSettings.num_particles", self.num_particles, 2)
        _count("BeliefSettings.threads", self.threads)
        _positive("BeliefSettings.motion_threshold", self.motion_threshold)
        if not 0 <= self.converged_fraction <= 1:
            raise ValueError(
                f"BeliefSettings.converged_fraction must be in [0, 1], "
                f"got {self.converged_fraction!r}"
            )
        for f in ("misled_fraction", "misled_share"):
            v = getattr(self, f)
            if not (math.isfinite(v) and 0 <= v <= 1):
                raise ValueError(f"BeliefSettings.{f} must be in [0, 1], got {v!r}")
        for f in ("converged_axis_deg", "converged_pivot_m"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"BeliefSettings.{f} must be finite and >= 0, got {v!r}")


@dataclass(frozen=True)
class NetworkConfig:
    """Sizes of the student (PointNet encoder, proprioception MLP, fused head)."""

    point_widths: tuple[int, ...] = (64, 128)
    """Widths of the shared per-point MLP; the last is the pooled feature size."""
    proprio_widths: tuple[int, ...] = (64,)
    """Widths of the proprioception MLP."""
    head_widths: tuple[int, ...] = (128, 64)
    """Widths of the actor's (and the critic's) MLP over the fused features."""
    init_std: float = 0.05
    """Initial standard deviation of the Gaussian actor (in action units of [-1, 1]; 0.05
    is 3 mm of hand motion per step). DAgger samples the student's actions from it; a wide
    Gaussian (0.3: 18 mm a step) makes the student miss every handle while it learns."""
    hand_relative: bool = True
    """Each point also sees its position relative to the hand
    (``PointNetModel(relative_to=...)``)."""

    def __post_init__(self) -> None:
        for f in ("point_widths", "proprio_widths", "head_widths"):
            v = getattr(self, f)
            if not v or any(not isinstance(w, int) or w < 1 for w in v):
                raise ValueError(f"NetworkConfig.{f} must be non-empty positive integers")
        _positive("NetworkConfig.init_std", self.init_std)


@dataclass(frozen=True)
class LatentConfig:
    """The ``latent`` variant (the paper's "Latent" row, after Watch-Less-style adaptation):
    no flow channels; instead a 16-d latent ``z`` of the joint is fused with the cloud and
    proprioception features. During training ``z`` comes from a privileged encoder (an MLP
    over pivot (3), axis (3), joint position and velocity (2) and a door / drawer bit (1),
    then a LayerNorm without affine parameters, which fixes ``|z|`` and keeps it from
    collapsing); at evaluation a temporal 1-D CNN predicts ``z~`` from the last
    ``history`` steps of proprioception, previous action and the belief's point estimate
    (type probabilities, axis, pivot: the same noisy estimate the particle filter gives
    ``ours``). Encoder, adaptation module and policy are trained together: DAgger's
    behaviour loss through ``z`` plus ``weight * ||z~ - z||^2``."""

    dim: int = 16
    """Size of ``z``."""
    history: int = 10
    """Steps of history the adaptation module reads."""
    encoder_widths: tuple[int, ...] = (64,)
    """Hidden widths of the privileged encoder."""
    adapter_channels: tuple[int, ...] = (32, 32)
    """Channels of the adaptation module's 1-D convolutions (kernel ``kernel``, stride 1)."""
    kernel: int = 3
    """Temporal kernel size."""
    weight: float = 1.0
    """Weight of the latent-matching term."""

    def __post_init__(self) -> None:
        _count("LatentConfig.dim", self.dim)
        _count("LatentConfig.kernel", self.kernel)
        for f in ("encoder_widths", "adapter_channels"):
            v = getattr(self, f)
            if not v or any(not isinstance(w, int) or w < 1 for w in v):
                raise ValueError(f"LatentConfig.{f} must be non-empty positive integers")
        need = len(self.adapter_channels) * (self.kernel - 1) + 1
        _count("LatentConfig.history", self.history, need)
        _positive("LatentConfig.weight", self.weight)


@dataclass(frozen=True)
class DaggerConfig:
    """DAgger: the student acts, the teacher labels the states it reaches, the student
    regresses the labels of everything gathered so far (bounded)."""

    learning_rate: float = 1e-3
    """Adam learning rate. The ``paper`` preset uses the paper's 3e-4 with its larger
    batches and more minibatch steps; with the ``cpu`` preset's 8 steps of 256 samples per
    iteration 3e-4 underfits the labels (measured, Franka: behaviour loss 0.057 vs 0.032
    with 1e-3 at iteration 50, and an MLP fitted offline to the same aggregated data
    reached 0.009, so the gap was optimisation, not information)."""
    iterations: int = 600
    """Iterations (each: ``num_steps_per_env`` steps of every environment, then
    ``updates_per_iteration`` minibatch steps)."""
    num_steps_per_env: int = 32
    """Steps each environment takes per iteration."""
    buffer_size: int = 16384
    """Samples kept in the aggregated data set (oldest dropped first)."""
    batch_size: int = 256
    """Samples per minibatch."""
    updates_per_iteration: int = 8
    """Minibatch steps per iteration (with the defaults: each sample is trained on about
    ``8 * 256 / 256 = 8`` times while it is among the newest rollout, and about as often
    again while it stays in the buffer)."""
    beta0: float = 1.0
    """Probability that the teacher's action is executed instead of the student's at
    iteration 0 (per environment and step)."""
    beta_decay: float = 0.95
    """``beta`` at iteration ``i`` is ``beta0 * beta_decay ** i``."""
    max_grad_norm: float = 1.0
    """Gradient clipping."""
    save_interval: int = 20
    """Iterations between checkpoints (the environments are reseeded at each, so that a
    resumed run continues exactly as an uninterrupted one)."""
    action_weights: tuple[float, ...] = (1.0,) * 7
    """Weight of each action component's squared error in the behaviour loss (translation
    3, rotation 3, gripper 1; the loss is the mean over the batch of
    ``sum_j w_j (a_j - label_j)^2 / 7``, the library's mean squared error when all are 1).
    Where the fingers close, the gripper's +1 / -1 label dominates the plain loss
    (measured on ours' seed-1 aggregated buffer: its squared error there 0.077 against
    0.005-0.021 for each rotation component, the worst-fitted outputs), and a student that
    turns a held strip a few degrees per step where the teacher holds it still loses it.
    Weighting the rotation four times did not fix that and cost every column (measured:
    81.2 / 77.1 / 93.8 / 87.5 / 65.6 against 83.3 / 89.6 / 95.8 / 91.7 / 70.8), so the
    default weighs them alike."""
    release_prob: float = 0.0
    """Per step, the probability that a hand holding the target part away from closed lets
    go (``0``: never, every shipped student). The executed action is then overridden for
    ``release_steps`` steps: the fingers open and the hand draws back half a box per step
    in a random direction away from the part, while the teacher keeps labelling the states
    reached, so the aggregated data holds what to do after a lost grasp on a part that
    has started to move (reach it again where it now is, and take it). Only DAgger's
    rollout is perturbed, never an evaluation."""
    release_steps: int = 4
    """Steps a release lasts (see ``release_prob``)."""

    def __post_init__(self) -> None:
        _positive("DaggerConfig.learning_rate", self.learning_rate)
        if not (math.isfinite(self.release_prob) and 0 <= self.release_prob <= 1):
            raise ValueError(
                f"DaggerConfig.release_prob must be in [0, 1], got {self.release_prob!r}"
            )
        check_action_weights(self.action_weights)
        for f in (
            "iterations",
            "num_steps_per_env",
            "buffer_size",
            "batch_size",
            "updates_per_iteration",
            "save_interval",
            "release_steps",
        ):
            _count(f"DaggerConfig.{f}", getattr(self, f))
        if not 0 <= self.beta0 <= 1 or not 0 <= self.beta_decay <= 1:
            raise ValueError("DaggerConfig.beta0 and beta_decay must be in [0, 1]")
        _positive("DaggerConfig.max_grad_norm", self.max_grad_norm)


INFO_SIGNALS = ("info_gain", "kl", "dq", "none")
"""The interaction term of the RL reward (the paper's reward ablation): the belief's
entropy drop ``Delta H`` (``info_gain``, ours), the KL between consecutive beliefs, the
joint displacement ``delta q``, or none (the task reward alone)."""


@dataclass(frozen=True)
class PPOConfig:
    """RL fine-tuning of a distilled student (the paper's Eq. objective): PPO on
    ``R_task + info_weight * R_info``, with the teacher kept as a regulariser
    (``da_weight``: the DAgger regression on the labels of the states PPO reaches)."""

    init: str = "shipped"
    """The distilled student the actor starts from: a ``policy.pt`` of a DAgger run, or
    ``"shipped"`` (the packaged ``ours`` student). Its method, network and environment
    settings must be this run's."""
    iterations: int = 100
    """Iterations (each: ``num_steps_per_env`` steps of every environment, then the
    PPO epochs and the regulariser's steps)."""
    num_steps_per_env: int = 32
    """Steps each environment takes per iteration (the rollout length of GAE)."""
    actor_lr: float = 1e-4
    """Adam learning rate of the actor (the paper's 1e-4)."""
    critic_lr: float = 3e-4
    """Adam learning rate of the critic (the paper's 3e-4)."""
    num_learning_epochs: int = 4
    num_mini_batches: int = 4
    clip_param: float = 0.2
    gamma: float = 0.99
    lam: float = 0.95
    value_loss_coef: float = 1.0
    entropy_coef: float = 0.0
    """0: the student's Gaussian starts narrow (``NetworkConfig.init_std``) and an entropy
    bonus would only widen it into missing the handle."""
    max_grad_norm: float = 1.0
    reward_scale: float = 1.0
    """Factor on the reward PPO learns from (the logs report it unscaled). Advantages are
    normalised per batch, so it changes only the critic's targets: with the success bonus
    of 100 they reach about 100, while the clipped value loss moves a value by at most
    ``clip_param`` per iteration."""
    info_signal: str = "info_gain"
    """:data:`INFO_SIGNALS`."""
    info_weight: float = 0.1
    """``lambda_i`` (the paper's 0.1)."""
    standardize_info: bool = True
    """Divide the interaction term by its running standard deviation before weighting
    (the paper standardises both information rewards). It is scaled, not centred: a
    centred entropy drop would pay standing still once the belief has converged."""
    da_weight: float = 1.0
    """``lambda_DA``: weight of the teacher-regression loss, minimised in
    ``da_updates`` minibatch steps after each PPO update (0: pure PPO)."""
    da_updates: int = 4
    da_decay: float = 1.0
    """Factor on ``lambda_DA`` per update after the critic's warm-up: the regulariser's
    weight is ``da_weight * da_decay ** k`` after ``k`` updates (1: constant, as the paper
    writes it; 0.999 halves it every 693 updates, 0.9982 takes it to 0.1 in 1280). A
    regulariser held at full weight pins the fine-tuned actor to the teacher it was
    distilled from, so that RL can change little."""
    da_floor: float = 0.0
    """The decay stops here: ``lambda_DA`` is ``max(da_floor, da_weight * da_decay ** k)``
    (0: decay all the way). Measured without a floor (``ours-ppo-dh-1m``, decayed to 0.04):
    the fine-tuned student ended 18 points below the one it started from on ArticuRiddle,
    its rollouts' success falling as the regulariser faded."""
    critic_warmup: int = 5
    """Iterations at the start in which only the critic learns (the actor's learning rate
    is 0): a fresh critic's advantages are noise, and the distilled actor would follow it."""
    save_interval: int = 10
    """Iterations between checkpoints (the environments are reseeded at each)."""

    def __post_init__(self) -> None:
        for f in ("actor_lr", "critic_lr", "clip_param", "max_grad_norm", "reward_scale"):
            _positive(f"PPOConfig.{f}", getattr(self, f))
        for f in ("iterations", "num_steps_per_env", "num_learning_epochs", "num_mini_batches"):
            _count(f"PPOConfig.{f}", getattr(self, f))
        _count("PPOConfig.save_interval", self.save_interval)
        for f in ("da_updates", "critic_warmup"):
            _count(f"PPOConfig.{f}", getattr(self, f), 0)
        for f in ("gamma", "lam", "da_decay"):
            if not 0 <= getattr(self, f) <= 1:
                raise ValueError(f"PPOConfig.{f} must be in [0, 1]")
        for f in ("value_loss_coef", "entropy_coef", "info_weight", "da_weight", "da_floor"):
            v = getattr(self, f)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"PPOConfig.{f} must be finite and >= 0, got {v}")
        if self.info_signal not in INFO_SIGNALS:
            raise ValueError(
                f"info_signal must be one of {', '.join(INFO_SIGNALS)}, got {self.info_signal!r}"
            )
        if not self.init:
            raise ValueError(
                "PPOConfig.init: name the distilled student (a policy.pt or 'shipped')"
            )


@dataclass(frozen=True)
class TrainConfig:
    """One training run."""

    method: str = "ours"
    """One of :data:`METHODS`."""
    stage: str = "dagger"
    """Training stage: ``"dagger"`` (distil the teacher) or ``"ppo"`` (fine-tune a
    distilled student with RL, :class:`PPOConfig`)."""
    preset: str = "cpu"
    """The preset this configuration came from (for the record)."""
    recipe: str = ""
    """``NAME@VERSION`` of the recipe the run was made from (for the record;
    :mod:`hiddenkin.learning.recipes`); ``""``: none."""
    seed: int = 0
    """Seed of everything random in the run."""
    env: EnvSettings = field(default_factory=EnvSettings)
    belief: BeliefSettings = field(default_factory=BeliefSettings)
    network: NetworkConfig = field(default_factory=NetworkConfig)
    latent: LatentConfig = field(default_factory=LatentConfig)
    """The ``latent`` variant's modules (unused by the other methods)."""
    dagger: DaggerConfig = field(default_factory=DaggerConfig)
    ppo: PPOConfig = field(default_factory=PPOConfig)
    actions: DeltaActionConfig = field(default_factory=DeltaActionConfig)
    device: str = "cpu"
    """Device of the networks (and of the belief on CUDA)."""
    teacher: str = "state"
    """The labelling teacher: ``"state"`` (a function of the privileged state, labels any
    state), ``"belief"`` (the same, opening along the student's belief's estimate instead
    of the true joint while it holds the handle: :mod:`hiddenkin.learning.teachers`) or
    ``"scripted"`` (the scripted expert's phase machine run along the episode)."""
    eval_interval: int = 0
    """Every this many iterations (and at the last), evaluate the policy's mean actions on
    ``eval_objects`` fixed training objects, 200 steps each as the tables score them
    (episodes never end at the success line), and log their success as ``Eval/success``
    beside the rollouts' own ``success_recent`` (0: never). It costs about one
    iteration's rollout per 8 objects and changes nothing the run trains."""
    eval_objects: int = 16
    """Objects of the evaluation, spread evenly over the training pool."""
    teacher_turn_after: float = 0.0
    """The ``"state"`` teacher's ``TeacherParams.turn_after`` (rad): over this much door
    angle its holding label's lead of the hand's turn grows from none at the closed door to
    all of it. ``0``, the default, leads from the first step: the teacher every shipped
    student was distilled from."""

    def __post_init__(self) -> None:
        if self.teacher not in TEACHERS:
            raise ValueError(f"teacher must be one of {', '.join(TEACHERS)}, got {self.teacher!r}")
        t = self.teacher_turn_after
        if not (isinstance(t, int | float) and math.isfinite(t) and t >= 0):
            raise ValueError(f"TrainConfig.teacher_turn_after must be >= 0 (rad), got {t!r}")
        if t and self.teacher not in ("state", "belief"):
            raise ValueError("teacher_turn_after is a parameter of the 'state' teacher")
        if self.method not in METHODS:
            raise ValueError(f"method must be one of {', '.join(METHODS)}, got {self.method!r}")
        if self.stage not in STAGES:
            raise ValueError(f"stage must be one of {', '.join(STAGES)}, got {self.stage!r}")
        if self.stage == "ppo" and self.method == "latent":
            raise ValueError(
                "the latent variant is distilled only (--stage dagger): its PPO fine-tuning "
                "would need the adaptation module in the rollout, which is not built"
            )
        _count("TrainConfig.seed", self.seed, 0)
        _count("TrainConfig.eval_interval", self.eval_interval, 0)
        _count("TrainConfig.eval_objects", self.eval_objects)

    @property
    def iterations(self) -> int:
        """The iteration budget of the run's stage."""
        return self.ppo.iterations if self.stage == "ppo" else self.dagger.iterations

    @property
    def flow_source(self) -> str:
        """What the cloud's extra channels hold (:data:`FLOW_SOURCES`)."""
        return FLOW_SOURCES[self.method]


PRESETS: dict[str, dict[str, Any]] = {
    "cpu": {},
    "paper": {
        "env": {
            "num_envs": 64,
            "num_points": 4000,
            "camera_size": None,
            "part_fraction": 0.0,
            "oversample": 1,
        },
        "belief": {"num_particles": 200},
        "network": {"point_widths": (64, 128, 256), "head_widths": (256, 128)},
        "dagger": {
            "buffer_size": 65536,
            "batch_size": 1024,
            "updates_per_iteration": 16,
            "learning_rate": 3e-4,
        },
        "device": "cuda",
    },
}
"""Overrides of the defaults per preset (the defaults are the ``cpu`` preset)."""


def preset(name: str, **overrides: Any) -> TrainConfig:
    """The configuration of a preset, with top-level fields replaced.

    Args:
        name: ``"cpu"`` or ``"paper"``.
        **overrides: ``TrainConfig`` fields (``method``, ``seed``, ...); nested settings
            as dicts of their fields (``env={"robot": "gripper"}``).
    """
    if name not in PRESETS:
        raise ValueError(f"unknown preset {name!r}; choose from {', '.join(PRESETS)}")
    base = {k: dict(v) if isinstance(v, dict) else v for k, v in PRESETS[name].items()}
    for k, v in overrides.items():
        if isinstance(v, dict) and isinstance(base.get(k), dict):
            base[k] = {**base[k], **v}
        else:
            base[k] = v
    return config_from_dict({**base, "preset": name})


_NESTED = {
    "env": EnvSettings,
    "belief": BeliefSettings,
    "network": NetworkConfig,
    "latent": LatentConfig,
    "dagger": DaggerConfig,
    "ppo": PPOConfig,
    "actions": DeltaActionConfig,
}


def config_to_dict(cfg: TrainConfig) -> dict[str, Any]:
    """A JSON-friendly dict of a configuration (tuples as lists)."""
    return json.loads(json.dumps(dataclasses.asdict(cfg)))


_BEFORE: dict[str, dict[str, Any]] = {"env": {"terminate_on_success": True, "success_hold": 1}}
"""Values of fields added to the configuration, for the runs written before them."""


def config_from_dict(d: dict[str, Any], *, stored: bool = False) -> TrainConfig:
    """Rebuild a configuration from :func:`config_to_dict` output (unknown keys are an
    error naming them).

    Args:
        d: the fields; missing ones take their defaults.
        stored: ``d`` was written by a run (a checkpoint's configuration): a field added
            since then takes the value those runs used, not the new default
            (``_BEFORE``: the episodes ended at the success line).
    """
    names = {f.name for f in dataclasses.fields(TrainConfig)}
    bad = sorted(set(d) - names)
    if bad:
        raise ValueError(f"unknown TrainConfig field(s) {bad}")
    kw: dict[str, Any] = {}
    if stored and isinstance(d.get("env"), dict):
        # fields added since: the values the runs written before them used
        d = {**d, "env": {**_BEFORE["env"], **d["env"]}}
    for k, v in d.items():
        cls = _NESTED.get(k)
        if cls is not None and isinstance(v, dict):
            fields = {f.name: f for f in dataclasses.fields(cls)}
            unknown = sorted(set(v) - set(fields))
            if unknown:
                raise ValueError(f"unknown {cls.__name__} field(s) {unknown}")
            v = cls(**{n: tuple(x) if isinstance(x, list) else x for n, x in v.items()})
        kw[k] = v
    return TrainConfig(**kw)
