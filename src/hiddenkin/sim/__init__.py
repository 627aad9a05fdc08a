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

# The names below load on first use (PEP 562), so that a module of this package that
# imports no MuJoCo (``joint_tables``, ``depth_sensor``) can be imported without it.
from typing import TYPE_CHECKING

from hiddenkin import lazy_names

if TYPE_CHECKING:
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

_LAZY = {
    "Arm": "hiddenkin.sim.robots",
    "ArmConfig": "hiddenkin.sim.robots",
    "CameraNoise": "hiddenkin.sim.cameras",
    "CameraSpec": "hiddenkin.sim.cameras",
    "DepthSensorModel": "hiddenkin.sim.depth_sensor",
    "FINGER_MAX": "hiddenkin.sim.robots",
    "FloatingGripper": "hiddenkin.sim.robots",
    "Franka": "hiddenkin.sim.robots",
    "FrankaConfig": "hiddenkin.sim.robots",
    "GripperConfig": "hiddenkin.sim.robots",
    "Placement": "hiddenkin.sim.placement",
    "PointCloud": "hiddenkin.sim.cameras",
    "PointTracker": "hiddenkin.sim.tracking",
    "Robot": "hiddenkin.sim.robots",
    "Scene": "hiddenkin.sim.scene",
    "SceneConfig": "hiddenkin.sim.scene",
    "TrackerConfig": "hiddenkin.sim.tracking",
    "build_scene": "hiddenkin.sim.scene",
    "default_cameras": "hiddenkin.sim.cameras",
    "default_placement": "hiddenkin.sim.placement",
    "downsample": "hiddenkin.sim.cameras",
    "randomize_cameras": "hiddenkin.sim.cameras",
    "render_point_cloud": "hiddenkin.sim.cameras",
}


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

__getattr__, __dir__ = lazy_names("hiddenkin.sim", _LAZY, globals())
