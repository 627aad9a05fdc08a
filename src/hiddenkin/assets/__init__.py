"""Benchmark objects: procedural cabinets, splits, ArticuRiddle edits, URDF/MJCF I/O.

Everything here builds MJCF text and metadata without compiling; MuJoCo is imported only
by the functions that compile (I/O, rendering).
"""

from hiddenkin.assets.io import load_urdf_folder, to_mjcf, to_urdf
from hiddenkin.assets.procedural import build_object, generate_object, sample_params
from hiddenkin.assets.riddle import articuriddle, riddle_entries, riddle_pairs
from hiddenkin.assets.spec import ArticulatedObject, HandleSpec, JointSpec
from hiddenkin.assets.splits import SPLIT_SIZES, load_split, split_entries, split_names

__all__ = [
    "ArticulatedObject",
    "HandleSpec",
    "JointSpec",
    "SPLIT_SIZES",
    "articuriddle",
    "build_object",
    "generate_object",
    "load_split",
    "load_urdf_folder",
    "riddle_entries",
    "riddle_pairs",
    "sample_params",
    "split_entries",
    "split_names",
    "to_mjcf",
    "to_urdf",
]
