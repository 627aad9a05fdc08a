"""Simulation layer: MuJoCo scenes, robots (floating gripper, Franka, any arm), depth cameras,
tracks.

Public API::

    from hiddenkin.sim import build_scene, Placement, default_placement, Scene
    from hiddenkin.sim import CameraSpec, CameraNoise, default_cameras, randomize_cameras
    from hiddenkin.sim import render_point_cloud, downsample, PointTracker, TrackerConfig
    from hiddenkin.sim import DepthSensorModel

See ``scene`` (composition, ground-truth accessors, stepping with fault flags), ``robots``
(shared end-effector frame convention and action), ``arm`` (any serial arm from an MJCF
file; ``ur6`` the project's own 6-DoF arm), ``cameras``, ``depth_sensor`` (a
stereo depth camera's errors) and ``tracking``.
"""

from hiddenkin.sim.cameras import (
    CameraNoise,
    CameraSpec,
    PointCloud,
    default_cameras,
    downsample,
    randomize_cameras,
    render_point_cloud,
)
from hiddenkin.sim.depth_sensor import DepthSensorModel
from hiddenkin.sim.placement import Placement, default_placement
from hiddenkin.sim.robots import (
    FINGER_MAX,
    Arm,
    ArmConfig,
    FloatingGripper,
    Franka,
    FrankaConfig,
    GripperConfig,
    Robot,
)
from hiddenkin.sim.scene import Scene, SceneConfig, build_scene
from hiddenkin.sim.tracking import PointTracker, TrackerConfig

__all__ = [
    "FINGER_MAX",
    "Arm",
    "ArmConfig",
    "CameraNoise",
    "CameraSpec",
    "DepthSensorModel",
    "FloatingGripper",
    "Franka",
    "FrankaConfig",
    "GripperConfig",
    "Placement",
    "PointCloud",
    "PointTracker",
    "Robot",
    "Scene",
    "SceneConfig",
    "TrackerConfig",
    "build_scene",
    "default_cameras",
    "default_placement",
    "downsample",
    "randomize_cameras",
    "render_point_cloud",
]
