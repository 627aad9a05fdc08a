"""The student on a robot: RGB-D frames and proprioception in, end-effector targets out.

:class:`Deployment` runs, per control step, what the student's training wrapper
(:class:`hiddenkin.learning.wrapper.BeliefVecEnv`) runs around the simulator, with the
simulator's observations replaced by a camera's:

- the part's points, tracks and the scene cloud from :class:`hiddenkin.perception.stream.
  RGBDStream` (the part segmented once from a handle pixel or a mask, farthest-point
  sampled, registered to every frame by ICP);
- the belief: ``K`` particles from the checkpoint's prior given the first frame's part
  points and the handle cue, one :class:`~hiddenkin.articulation.ArticulationBelief`
  update per frame once the part has moved (the wrapper's rule);
- the student's observation by the same :class:`hiddenkin.learning.observation.
  ObservationAssembler` (cloud in the base frame with its flow channels, proprioception
  with the handle cue and the stall memory);
- the policy's action as an absolute target (:func:`hiddenkin.learning.actions.
  delta_to_absolute`), through :class:`hiddenkin.deploy.safety.SafetyLayer`.

The robot's proprioception is its own ``2 J + 10`` entries in the simulated robot's order
(``qpos`` ``(J,)`` with the two finger openings last, ``qvel`` ``(J,)``, the base position,
the hand position and its wxyz orientation; world frame, m, rad); the part's centre that
the task appends is the tracked part's centroid. The handle cue is the handle pixel lifted
to 3D and a frame estimated from the part's front (:meth:`RGBDStream.handle_pose`), or the
caller's.

:meth:`Deployment.reset` takes the first frame and returns the first command;
:meth:`Deployment.act` takes each later frame. :attr:`Deployment.state` holds what the
last step saw and believed (estimate, entropy, per-point flow, tracks, per-stage times).
A :class:`hiddenkin.deploy.record.RunRecorder` writes every step to a run folder that
:func:`hiddenkin.deploy.record.replay` reruns bit for bit.
"""

from __future__ import annotations

import hashlib
import math
import time
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
import torch

from hiddenkin.articulation.belief import ArticulationBelief, BeliefConfig
from hiddenkin.articulation.metrics import JointEstimate
from hiddenkin.deploy.safety import SafetyConfig, SafetyLayer
from hiddenkin.perception.sequence import Intrinsics
from hiddenkin.perception.stream import RGBDStream, StreamConfig, StreamFrame

__all__ = ["DeployConfig", "Command", "StepState", "Deployment", "file_sha256"]

_DT = torch.float64
_PRIVILEGED_SIZE = 18
"""Width of the task's ``privileged`` group (the true joint and handle): zeros here."""


def file_sha256(path: str | Path) -> str:
    """The SHA-256 of a file's bytes (hex)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for chunk in iter(lambda: f.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


@dataclass(frozen=True)
class DeployConfig:
    """Settings of a deployment.

    Attributes:
        stream: the RGB-D stream (the tracked part's ``M`` points, the scene cloud).
        safety: the safety layer's limits.
        seed: seeds the prior's sample, the belief's moves and the cloud's draw; the same
            frames and seed give the same commands.
        particles: ``K`` (default: the checkpoint's ``BeliefSettings.num_particles``).
        motion_threshold: the belief folds in frames once the median track has moved
            this far from the first frame (m; the larger of this and the checkpoint's
            ``BeliefSettings.motion_threshold``). The ICP tracks of a still door wander
            by up to 8 mm at 1.2 m with the D455's depth errors; under the simulated
            tracker's 5 mm the belief took that wander for evidence, typed the still
            part fixed before the hand reached it, and the student, shown no flow,
            hovered before the handle instead of grasping it.
    """

    stream: StreamConfig = field(default_factory=StreamConfig)
    safety: SafetyConfig = field(default_factory=SafetyConfig)
    seed: int = 0
    particles: int | None = None
    motion_threshold: float = 0.02

    def __post_init__(self) -> None:
        if self.particles is not None and self.particles < 1:
            raise ValueError(f"DeployConfig.particles must be >= 1, got {self.particles}")
        if not (math.isfinite(self.motion_threshold) and self.motion_threshold >= 0):
            raise ValueError(
                f"DeployConfig.motion_threshold must be finite and >= 0, got "
                f"{self.motion_threshold!r}"
            )


@dataclass(frozen=True)
class Command:
    """What the robot is told to do this step.

    Attributes:
        position: ``(3,)`` hand target (world, m).
        quaternion: ``(4,)`` hand orientation target, wxyz.
        gripper: opening in ``[0, 1]`` (1 fully open).
        fingers: ``(2,)`` each finger's opening target (m), the simulated gripper's.
        action: ``(A,)`` the policy's raw action (before the box and the safety layer).
        clipped: a safety limit cut the target this step.
    """

    position: np.ndarray
    quaternion: np.ndarray
    gripper: float
    fingers: np.ndarray
    action: np.ndarray
    clipped: bool

    def target(self) -> np.ndarray:
        """``(9,)`` position, quaternion, fingers: the simulated task's action."""
        return np.concatenate([self.position, self.quaternion, self.fingers])


@dataclass(frozen=True)
class StepState:
    """What one step saw and believed.

    Attributes:
        t: frame number.
        estimate: the belief's point estimate (``N = 1``).
        entropy: the belief's entropy (nats).
        flow: ``(P, 3)`` the flow channels at the policy's cloud points (zero off the part).
        points: ``(P, 3)`` the policy's cloud points (world).
        part_mask: ``(P,)`` bool, which of them are the part's.
        tracks: ``(M, 3)`` the frame's tracks (world, NaN where not vouched for).
        lost: the registration lost the part in this frame.
        ms: wall time per stage (``segment`` at the first frame; ``icp``, ``fps``,
            ``belief``, ``flow``, ``policy``, and ``total``).
    """

    t: int
    estimate: JointEstimate
    entropy: float
    flow: np.ndarray
    points: np.ndarray
    part_mask: np.ndarray
    tracks: np.ndarray
    lost: bool
    ms: dict[str, float]


def _check_proprio(proprio, size: int) -> np.ndarray:
    p = np.asarray(proprio, dtype=np.float64)
    if p.shape != (size,):
        raise ValueError(
            f"proprio must be the robot's {size} entries (qpos, qvel, base, hand position, "
            f"hand quaternion), got shape {p.shape}"
        )
    if not np.isfinite(p).all():
        raise ValueError("proprio must be finite")
    return p


class Deployment:
    """The student in the loop on RGB-D frames (module docstring).

    Args:
        checkpoint: a policy checkpoint (default: the shipped ``ours`` student).
        config: the deployment's settings.
        recorder: writes every step (:class:`hiddenkin.deploy.record.RunRecorder`).
    """

    def __init__(
        self,
        checkpoint: str | Path | None = None,
        config: DeployConfig | None = None,
        recorder=None,
    ) -> None:
        from hiddenkin.learning.config import ORACLE_PRIOR
        from hiddenkin.learning.policy import StudentPolicy, shipped_policy_path
        from hiddenkin.priors import get_prior

        self.config = config or DeployConfig()
        path = Path(checkpoint) if checkpoint is not None else shipped_policy_path()
        if not path.is_file():
            raise ValueError(f"no policy checkpoint at {path}")
        self.checkpoint = path
        self.checkpoint_sha256 = file_sha256(path)
        self.policy = StudentPolicy.load(path)
        cfg = self.policy.config
        if cfg.belief.prior == ORACLE_PRIOR:
            raise ValueError(f"{path}: the oracle prior reads the true joint, which a robot lacks")
        if cfg.belief.still_pulls:
            raise ValueError(f"{path}: the still-pull evidence needs finger contacts (not here)")
        if cfg.actions.hold_grip:
            raise ValueError(f"{path}: the hold rule needs finger contacts (not here)")
        self.train_config = cfg
        self.prior = get_prior(cfg.belief.prior)
        self.belief_config = BeliefConfig(threads=cfg.belief.threads)
        self.particles = self.config.particles or cfg.belief.num_particles
        self.safety = SafetyLayer(self.config.safety)
        self.recorder = recorder
        self.stream: RGBDStream | None = None
        self.belief: ArticulationBelief | None = None
        self.state: StepState | None = None
        self._asm = None
        self._t = 0

    # -- the loop --------------------------------------------------------------------
    def reset(
        self,
        rgb: np.ndarray,
        depth: np.ndarray,
        target,
        intrinsics: Intrinsics,
        camera_pose: np.ndarray,
        proprio: np.ndarray,
        handle_quat: np.ndarray | None = None,
        views=(),
        handle_pixel=None,
    ) -> Command:
        """Start a run on the first frame; returns the first command.

        Args:
            rgb: ``(H, W, 3)`` uint8 colour, registered to the depth image.
            depth: ``(H, W)`` depth (integer units of ``intrinsics.depth_scale`` m, or
                float metres; 0 / NaN: no reading).
            target: ``(x, y)`` a pixel on the handle, or an ``(H, W)`` bool part mask.
            intrinsics: the depth image's intrinsics.
            camera_pose: ``(4, 4)`` camera-to-world (OpenCV axes) in the robot's world.
            proprio: the robot's ``2 J + 10`` entries (module docstring).
            handle_quat: ``(4,)`` the handle frame (wxyz: x the front's outward normal, z
                a bar's long direction), when known; default: estimated from the part.
            views: more cameras for the student's cloud, ``(rgb, depth, intrinsics,
                camera_pose)`` each (:class:`~hiddenkin.perception.stream.RGBDStream`);
                :meth:`act` then takes their ``(rgb, depth)`` in the same order.
            handle_pixel: ``(x, y)`` with a mask ``target``: the handle pixel that places
                the handle cue (without it, the part's pixels that stand out the most).
        """
        from hiddenkin.learning.observation import ObservationAssembler
        from hiddenkin.priors import PartObservation

        cfg, seed = self.train_config, int(self.config.seed)
        self._asm = asm = ObservationAssembler(cfg, 1, seed=seed)
        prop = _check_proprio(proprio, asm.layout.robot_size)
        if handle_quat is not None:
            hq = np.asarray(handle_quat, np.float64)
            if hq.shape != (4,) or not np.isfinite(hq).all() or np.linalg.norm(hq) < 1e-6:
                raise ValueError(f"handle_quat must be a nonzero finite (4,) wxyz, got {hq}")
            handle_quat = hq / np.linalg.norm(hq)
        self.stream = RGBDStream(self.config.stream)
        views = [tuple(v) for v in views]
        frame = self.stream.start(
            rgb, depth, target, intrinsics, camera_pose, views, handle_pixel=handle_pixel
        )
        hp, hq = self.stream.handle_pose()
        if handle_quat is not None:
            hq = handle_quat
        self.handle = (hp, hq)
        if self.recorder is not None:
            self.recorder.start(
                self, target, intrinsics, camera_pose, handle_quat, views, handle_pixel
            )
        t0 = time.perf_counter()
        raw = self._raw(frame, prop)
        gen = torch.Generator().manual_seed(seed)
        self.generator = gen
        obs = PartObservation(
            torch.as_tensor(frame.part, dtype=_DT)[None],
            handle_pos=torch.as_tensor(hp, dtype=_DT)[None],
            handle_dir=torch.as_tensor(_rotate_z(hq), dtype=_DT)[None],
        )
        sample = self.prior.sample(obs, self.particles, gen)
        self.belief = ArticulationBelief(sample, self.belief_config, generator=gen)
        self.belief.update(torch.as_tensor(raw["tracks"].astype(np.float64)))  # the anchor
        self._moved = False
        asm.start(raw, np.ones(1, bool))
        _set_cue(asm, hp, hq)
        self.safety.reset()
        self._t = 0
        ms = {**frame.ms, "belief": 1000 * (time.perf_counter() - t0)}
        return self._advance(raw, frame, prop, ms, rgb, depth, [v[:2] for v in views])

    def act(self, rgb: np.ndarray, depth: np.ndarray, proprio: np.ndarray, views=()) -> Command:
        """One control step on the next frame (``views``: the other cameras' ``(rgb,
        depth)``, as at :meth:`reset`); returns its command."""
        if self.stream is None or self._asm is None:
            raise RuntimeError("Deployment.act before reset")
        asm = self._asm
        prop = _check_proprio(proprio, asm.layout.robot_size)
        views = [tuple(v) for v in views]
        frame = self.stream.step(rgb, depth, views)
        self._t = frame.t
        raw = self._raw(frame, prop)
        asm.remember_motion(self._prev_raw, raw, self._prev_target)
        t0 = time.perf_counter()
        self._update_belief(raw)
        ms = {**frame.ms, "belief": 1000 * (time.perf_counter() - t0)}
        return self._advance(raw, frame, prop, ms, rgb, depth, views)

    # -- the pieces ------------------------------------------------------------------
    def _raw(self, frame: StreamFrame, prop: np.ndarray) -> dict[str, np.ndarray]:
        """The task's groups of one frame (``N = 1``), as the simulator would give them."""
        asm, cfg = self._asm, self.train_config
        lay = asm.layout
        proprio = np.zeros((1, lay.size), np.float32)
        proprio[0, : lay.robot_size] = prop
        proprio[0, lay.part_center] = frame.part.mean(0)
        m = min(cfg.env.num_tracks, len(frame.tracks))
        return {
            "pointcloud": frame.cloud[None].astype(np.float32),
            "pointcloud_mask": frame.cloud_mask[None].astype(np.int8),
            "proprio": proprio,
            "privileged": np.zeros((1, _PRIVILEGED_SIZE), np.float32),  # nothing is known
            "tracks": frame.tracks[None, :m].astype(np.float32),
        }

    def _update_belief(self, raw: dict[str, np.ndarray]) -> None:
        """The wrapper's rule: fold the frame in once the part has moved from the anchor
        (the median track beyond ``BeliefSettings.motion_threshold``); never for the
        ``prior`` flow source (its belief stays the prior's sample). The tracks' shared
        error is the stream's registration error so far."""
        from hiddenkin.learning.observation import median_distance

        if self._asm.flow_source == "prior":
            return
        anchor = self.belief.state.anchor
        if anchor is None:
            return
        med = median_distance(raw["tracks"], anchor.numpy())
        self.last_motion = float(med[0])
        thr = max(self.config.motion_threshold, self.train_config.belief.motion_threshold)
        self._moved |= bool(med[0] > thr)
        if self._moved:
            # every track of a frame moves by one registration: its error is shared
            # (BeliefConfig.shared_sigma, as the flow-following controller reads it)
            sigma = self.stream.registration_sigma
            if math.isfinite(sigma) and sigma > 0 and sigma != self.belief.config.shared_sigma:
                self.belief.config = replace(self.belief.config, shared_sigma=sigma)
            self.belief.update(torch.as_tensor(raw["tracks"].astype(np.float64)))

    def _advance(self, raw, frame: StreamFrame, prop, ms, rgb, depth, views) -> Command:
        """The student's observation of the frame, its action and the safe command."""
        from tensordict import TensorDict

        from hiddenkin.learning.actions import delta_to_absolute, pull_to_delta

        asm, cfg = self._asm, self.train_config
        t0 = time.perf_counter()
        sub = asm.subsample(raw)
        p = cfg.env.num_points
        if sub["pointcloud"].shape[1] != p:  # a configuration that casts exactly P points
            idx = np.sort(asm.rng.choice(sub["pointcloud"].shape[1], p, replace=False))
            sub = {
                **sub,
                "pointcloud": sub["pointcloud"][:, idx],
                "pointcloud_mask": sub["pointcloud_mask"][:, idx],
            }
        h = self.belief.hypotheses
        flow = asm.flow(sub, h)
        asm.grasp(sub, h)
        asm.commit_tracks(sub)
        t1 = time.perf_counter()
        groups = asm.groups(sub, flow)
        if asm.latent:
            est = self.belief.estimate()
            groups.update(asm.latent_groups(groups["proprio"], sub, est, commit=True))
        td = TensorDict(groups, batch_size=[1])
        self.observation = td
        a = self.policy.act(td).detach().to("cpu", torch.float64).numpy()
        if cfg.actions.pull:
            a7 = pull_to_delta(a, asm.grasp_direction, asm.grasp_turn, cfg.actions)
        else:
            a7 = a
        asm.last_action = np.clip(a7, -1.0, 1.0).astype(np.float32)
        ee_pos, ee_quat = asm.ee_pose(sub["proprio"])
        target = delta_to_absolute(a7, ee_pos, ee_quat, cfg.actions)[0]
        pos, quat = self.safety(target[:3], target[3:7], ee_pos[0], ee_quat[0])
        fingers = target[7:9].copy()
        t2 = time.perf_counter()
        gripper = 1.0 if a7[0, 6] >= 0 else 0.0
        if not cfg.actions.binary_gripper:
            gripper = float(np.clip(0.5 * (a7[0, 6] + 1.0), 0.0, 1.0))
        cmd = Command(pos, quat, gripper, fingers, a[0].copy(), self.safety.clipped)
        self._prev_raw = sub
        self._prev_target = cmd.target()[None]
        ms = {**ms, "flow": 1000 * (t1 - t0), "policy": 1000 * (t2 - t1)}
        ms["total"] = sum(v for k, v in ms.items() if k != "segment")
        pts = sub["pointcloud"][0, :, :3].astype(np.float64)
        self.state = StepState(
            t=self._t,
            estimate=self.belief.estimate(),
            entropy=float(self.belief.entropy()[0]),
            flow=np.zeros_like(pts) if flow is None else np.asarray(flow[0], np.float64),
            points=pts,
            part_mask=sub["pointcloud_mask"][0].astype(bool),
            tracks=frame.tracks,
            lost=bool(frame.report is not None and frame.report.lost),
            ms=ms,
        )
        if self.recorder is not None:
            self.recorder.step(self._t, rgb, depth, prop, cmd, self.state, views)
        return cmd

    def close(self) -> None:
        """Finish the run's record (when recording)."""
        if self.recorder is not None:
            self.recorder.close()


def _quat_to_mat(q: np.ndarray) -> np.ndarray:
    """The rotation matrix of a unit wxyz quaternion ``(4,)``."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def _rotate_z(q: np.ndarray) -> np.ndarray:
    """The z axis of the frame of wxyz quaternion ``q``."""
    return _quat_to_mat(q)[:, 2]


def _set_cue(asm, pos: np.ndarray, quat: np.ndarray) -> None:
    """The handle cue of the run's first frame (``N = 1``): what
    ``ObservationAssembler.start`` reads from the simulator's privileged handle pose (its
    position, and its frame's x and z axes), here from the camera."""
    r = _quat_to_mat(quat)
    asm._cue_pos[0] = pos
    asm._cue_axes[0] = np.concatenate([r[:, 0], r[:, 2]])
