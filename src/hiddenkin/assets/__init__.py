"""Benchmark objects: procedural cabinets, splits, ArticuRiddle edits, URDF/MJCF I/O.

Every source returns an ``ArticulatedObject`` (``hiddenkin.assets.spec``): MJCF text of the
object alone plus the target part's ground truth in the object frame (root body at the
origin, z up, closed front facing +x, bottom on z = 0).

- ``generate_object(seed, kind, family)``: one procedural cabinet (``procedural``).
- ``load_split(name)`` / ``split_entries(name)``: ``train_door`` (363), ``val_door`` (63),
  ``train_drawer`` (200), ``val_drawer`` (40), ``riddle`` (100); validation families are
  never used in training (``splits``).
- ``articuriddle()``, ``riddle_pairs()``, ``riddle_object(i)``: ArticuRiddle (``riddle``).
- ``to_mjcf``, ``to_urdf``, ``load_urdf_folder``: files in and out (``io``).

Conventions shared by all objects: every MuJoCo name starts with ``<object name>/``; every
geom has ``contype=2, conaffinity=1`` (an object never collides with itself, and collides
with anything whose ``contype`` has bit 0, e.g. MuJoCo's defaults); parts whose joint
gravity would load are counterbalanced (``gravcomp=1``). Building metadata never compiles;
MuJoCo is imported only by the functions that compile (I/O, rendering).
"""

from hiddenkin.assets.io import load_urdf_folder, to_mjcf, to_urdf
from hiddenkin.assets.procedural import build_object, generate_object, sample_params
from hiddenkin.assets.riddle import articuriddle, riddle_entries, riddle_object, riddle_pairs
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
    "riddle_object",
    "riddle_pairs",
    "sample_params",
    "split_entries",
    "split_names",
    "to_mjcf",
    "to_urdf",
]
