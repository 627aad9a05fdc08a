"""Benchmark objects: procedural cabinets, splits, ArticuRiddle edits, URDF/MJCF I/O."""

from hiddenkin.assets.procedural import build_object, generate_object, sample_params
from hiddenkin.assets.spec import ArticulatedObject, HandleSpec, JointSpec

__all__ = [
    "ArticulatedObject",
    "HandleSpec",
    "JointSpec",
    "build_object",
    "generate_object",
    "sample_params",
]
