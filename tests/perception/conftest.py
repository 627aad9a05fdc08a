"""Small synthetic RGB-D sequences shared by the perception tests."""

import pytest

from hiddenkin.perception.sequence import write_sequence
from hiddenkin.perception.synthetic import synthetic_sequence


def _frames(seq):
    return [seq.color(t) for t in range(len(seq))], [seq.depth_raw(t) for t in range(len(seq))]


@pytest.fixture(scope="session")
def door_folder(tmp_path_factory):
    """A 160x120 door swinging 0.5 rad over 6 frames, written as a sequence folder."""
    seq, truth = synthetic_sequence("revolute", total=0.5, frames=6, size=(160, 120))
    colors, depths = _frames(seq)
    root = tmp_path_factory.mktemp("seq") / "door"
    write_sequence(root, seq.intrinsics, colors, depths, {0: seq.mask(0)}, seq.camera_pose, truth)
    return root
