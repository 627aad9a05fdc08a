"""Typed, validated configuration of the part-opening task.

One frozen dataclass per concern: ``RandomizationConfig`` (what changes between episodes),
``RewardConfig`` (the paper's task reward and its thresholds) and ``OpenPartConfig`` (the
task as a whole). ``default_config()`` in ``hiddenkin.envs.task`` returns the defaults.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

from hiddenkin.assets.spec import ArticulatedObject
from hiddenkin.assets.split_table import SPLITS
from hiddenkin.sim.depth_sensor import DepthSensorModel, sensor_preset
from hiddenkin.sim.robots import check_robot
from hiddenkin.sim.tracking import TrackerConfig

__all__ = ["RandomizationConfig", "RewardConfig", "OpenPartConfig", "ROBOTS", "OBS_MODES"]

ROBOTS = ("franka", "gripper", "ur6")
"""The robots by name; an arm's MJCF file is named by its path (``hiddenkin.sim.arm``)."""
OBS_MODES = ("state", "pointcloud")


def _check_nonneg(name: str, value: float) -> None:
    if not math.isfinite(value) or value < 0:
        raise ValueError(f"{name} must be finite and >= 0, got {value}")


def _check_pos(name: str, value: float) -> None:
    if not math.isfinite(value) or value <= 0:
        raise ValueError(f"{name} must be finite and > 0, got {value}")


@dataclass(frozen=True)
class RandomizationConfig:
    """Per-episode randomisation of the scene and the sensors."""

    object_pos_range: float = 0.05
    """Half range (m) of the uniform offset of the object's root in x and y."""
    object_yaw_range: float = math.radians(15.0)
    """Half range (rad) of the uniform yaw of the object's root about world z."""
    camera_pos_jitter: float = 0.02
    """Standard deviation (m) of the per-episode camera position jitter."""
    camera_rot_jitter: float = math.radians(2.0)
    """Standard deviation (rad) of the per-episode camera orientation jitter."""
    depth_noise: float = 0.002
    """Standard deviation (m) of the per-ray depth noise."""
    calibration_pos_bias: float = 0.005
    """Standard deviation (m) of the per-episode extrinsic calibration bias (translation)."""
    calibration_rot_bias: float = math.radians(0.5)
    """Standard deviation (rad) of the per-episode extrinsic calibration bias (rotation)."""
    initial_q_range: float = 0.0
    """Upper end of the uniform initial joint state as a fraction of the joint's range."""
    sensor: DepthSensorModel | None = None
    """A stereo depth camera's errors on the point cloud's rays (depth-dependent noise,
    disparity quantisation, dropout, flying pixels; ``hiddenkin.sim.depth_sensor``), on
    top of ``depth_noise``. ``None``: off, the clouds of before. A dict of its fields or a
    preset name (``"d455"``) is accepted."""

    def __post_init__(self) -> None:
        s = self.sensor
        if isinstance(s, str):
            object.__setattr__(self, "sensor", sensor_preset(s))
        elif isinstance(s, dict):
            object.__setattr__(self, "sensor", DepthSensorModel.from_dict(s))
        elif s is not None and not isinstance(s, DepthSensorModel):
            raise ValueError(
                "sensor must be None, a DepthSensorModel, a dict of its fields or a preset "
                f"name, got {type(s).__name__}"
            )
        for name in (
            "object_pos_range",
            "object_yaw_range",
            "camera_pos_jitter",
            "camera_rot_jitter",
            "depth_noise",
            "calibration_pos_bias",
            "calibration_rot_bias",
            "initial_q_range",
        ):
            _check_nonneg(name, float(getattr(self, name)))
        if self.object_yaw_range > math.pi:
            raise ValueError(f"object_yaw_range must be <= pi, got {self.object_yaw_range}")
        if self.initial_q_range >= 1.0:
            raise ValueError(f"initial_q_range must be < 1, got {self.initial_q_range}")

    @classmethod
    def none(cls) -> RandomizationConfig:
        """No randomisation at all (a deterministic scene and noiseless sensors)."""
        return cls(0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)


@dataclass(frozen=True)
class RewardConfig:
    """The task reward ``R = lambda_r R_rot + lambda_d R_dist + lambda_s R_succ``."""

    lambda_rot: float = 0.2
    """Weight of the alignment term ``R_rot`` (paper: 0.2)."""
    lambda_dist: float = 2.0
    """Weight of the distance term ``R_dist`` (paper: 2)."""
    lambda_succ: float = 100.0
    """Weight of the one-off bonus ``R_succ`` (paper: 100)."""
    bonus_door: float = 0.7
    """Door opening (rad) at which ``R_succ`` is paid once (paper: 0.7 rad)."""
    bonus_drawer: float = 0.25
    """Drawer opening (m) at which ``R_succ`` is paid once. The paper's 0.7 m is longer
    than the travel of most procedural drawers; 0.25 m is past the 0.2 m success line
    and reachable. The threshold is further capped at 95% of the joint's upper limit."""
    success_door: float = math.radians(30.0)
    """Door opening (rad) above which the episode counts as a success (paper: 30 deg)."""
    success_drawer: float = 0.2
    """Drawer opening (m) above which the episode counts as a success (paper: 0.2 m)."""

    def __post_init__(self) -> None:
        for name in ("lambda_rot", "lambda_dist", "lambda_succ"):
            _check_nonneg(name, float(getattr(self, name)))
        for name in ("bonus_door", "bonus_drawer", "success_door", "success_drawer"):
            _check_pos(name, float(getattr(self, name)))


@dataclass(frozen=True)
class OpenPartConfig:
    """Configuration of ``OpenPartEnv``."""

    robot: str = "franka"
    """Which robot acts: the Franka Panda arm, a floating parallel gripper, the ``ur6`` arm,
    or an arm's MJCF file (``"PATH.xml?ee_site=NAME&gripper=A,B"``,
    :func:`hiddenkin.sim.robots.robot_spec`)."""
    splits: tuple[str, ...] = ("train_door",)
    """Object splits drawn from (``hiddenkin.assets.load_split`` names); ignored when
    ``objects`` is given."""
    objects: tuple[ArticulatedObject, ...] | None = None
    """Explicit objects to draw from instead of splits."""
    max_objects: int | None = None
    """Keep only the first this many objects of each split, or of ``objects``
    (``None``: all)."""
    obs_mode: Literal["state", "pointcloud"] = "pointcloud"
    """``"state"``: proprio, privileged and tracks only; ``"pointcloud"`` adds the fused
    coloured cloud and its target-part mask."""
    num_points: int = 4000
    """``P``, points in the fused cloud."""
    num_tracks: int = 256
    """``M``, tracked points on the target part (the tracker's default)."""
    tracker: TrackerConfig | None = None
    """Simulated tracker (noise, glitches, misses, visibility); ``None``: the tracker's
    defaults with ``num_points = num_tracks``. Its ``num_points`` must equal ``num_tracks``."""
    episode_length: int = 200
    """Control steps before truncation."""
    control_substeps: int = 10
    """Physics steps per control step."""
    timestep: float = 0.002
    """Physics timestep (s)."""
    randomization: RandomizationConfig = field(default_factory=RandomizationConfig)
    """Per-episode randomisation."""
    reward: RewardConfig = field(default_factory=RewardConfig)
    """Reward weights and thresholds."""
    terminate_on_success: bool = False
    """End the episode once the success condition has held for ``success_hold``
    consecutive control steps."""
    success_hold: int = 1
    """Consecutive successful steps that end the episode with ``terminate_on_success``
    (1: the first one)."""
    render_size: tuple[int, int] = (240, 320)
    """``(height, width)`` of ``render()`` images (``render_mode="rgb_array"``)."""
    camera_size: int | None = None
    """Rays per side of each of the three depth cameras (``None``: the simulation layer's
    default, ``hiddenkin.sim.cameras.default_cameras``)."""
    camera_fovy: float | None = None
    """Vertical field of view (deg) of the cameras (``None``: the simulation layer's)."""
    incremental_cast: bool = True
    """Point clouds re-cast per step only the rays that moving geoms can have changed
    (``hiddenkin.sim.cameras.IncrementalCaster``; the same cloud as a full cast, a few
    times cheaper). ``False``: every ray every step."""

    def __post_init__(self) -> None:
        check_robot(self.robot)
        if self.obs_mode not in OBS_MODES:
            raise ValueError(f"obs_mode must be one of {OBS_MODES}, got {self.obs_mode!r}")
        if self.objects is None:
            if not self.splits:
                raise ValueError("give at least one split or an explicit object list")
            bad = [s for s in self.splits if s not in SPLITS]
            if bad:
                raise ValueError(f"unknown split(s) {bad}; choose from {SPLITS}")
        elif len(self.objects) == 0:
            raise ValueError("objects must not be empty")
        if self.max_objects is not None and self.max_objects < 1:
            raise ValueError(f"max_objects must be >= 1, got {self.max_objects}")
        for name in (
            "num_points",
            "num_tracks",
            "episode_length",
            "control_substeps",
            "success_hold",
        ):
            v = getattr(self, name)
            if not isinstance(v, int) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        _check_pos("timestep", self.timestep)
        if len(self.render_size) != 2 or min(self.render_size) < 1:
            raise ValueError(f"render_size must be (height, width) >= 1, got {self.render_size}")
        if self.camera_size is not None and (
            not isinstance(self.camera_size, int) or self.camera_size < 1
        ):
            raise ValueError(f"camera_size must be an integer >= 1, got {self.camera_size!r}")
        if self.camera_fovy is not None and not 1.0 <= self.camera_fovy <= 170.0:
            raise ValueError(f"camera_fovy must be in [1, 170] degrees, got {self.camera_fovy}")
        if self.tracker is not None:
            if not isinstance(self.tracker, TrackerConfig):
                raise ValueError("tracker must be a hiddenkin.sim.tracking.TrackerConfig")
            if self.tracker.num_points != self.num_tracks:
                raise ValueError(
                    f"tracker.num_points ({self.tracker.num_points}) must equal num_tracks "
                    f"({self.num_tracks})"
                )
        if not isinstance(self.randomization, RandomizationConfig):
            raise ValueError("randomization must be a RandomizationConfig")
        if not isinstance(self.reward, RewardConfig):
            raise ValueError("reward must be a RewardConfig")
