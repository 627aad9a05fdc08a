"""The real-sensor path: an RGB-D recording in, point tracks of the target part out.

``hiddenkin.perception`` reads RGB-D sequence folders (and ROS bags), segments the target
part in the first image, lifts it to 3D, keeps its front face, samples it by farthest-point
sampling and registers it to every later frame (``small_gicp``), giving ``TRACKS.npz`` for
``hiddenkin estimate``. It imports neither MuJoCo nor a learning library, except
:mod:`hiddenkin.perception.record`, which renders simulated sequences.
"""

from hiddenkin.perception.register import RegistrationConfig, make_registrar
from hiddenkin.perception.segment import HandlePixelSegmenter, MaskFile, Sam2Segmenter
from hiddenkin.perception.sequence import (
    Intrinsics,
    RGBDSequence,
    SequenceError,
    open_sequence,
    write_sequence,
)
from hiddenkin.perception.track import TrackConfig, TrackResult, track_sequence

__all__ = [
    "Intrinsics",
    "RGBDSequence",
    "SequenceError",
    "open_sequence",
    "write_sequence",
    "MaskFile",
    "HandlePixelSegmenter",
    "Sam2Segmenter",
    "RegistrationConfig",
    "make_registrar",
    "TrackConfig",
    "TrackResult",
    "track_sequence",
]
