import json
import shutil

import numpy as np
import pytest

from hiddenkin.perception.segment import HandlePixelSegmenter, MaskFile, check_mask
from hiddenkin.perception.sequence import (
    Intrinsics,
    SequenceError,
    open_sequence,
    write_frame,
)
from hiddenkin.perception.track import track_sequence


def test_roundtrip(door_folder):
    seq = open_sequence(door_folder)
    assert len(seq) == 6
    assert seq.color(0).shape == (120, 160, 3) and seq.color(0).dtype == np.uint8
    d = seq.depth_m(3)
    assert d.dtype == np.float32 and np.nanmin(d) > 0.5
    assert seq.mask(0).any() and seq.mask(1) is None
    assert json.loads((door_folder / "truth.json").read_text())["type"] == "revolute"


def _copy(src, tmp_path):
    dst = tmp_path / "seq"
    shutil.copytree(src, dst)
    return dst


def test_mismatched_size(door_folder, tmp_path):
    root = _copy(door_folder, tmp_path)
    write_frame(root, 2, np.zeros((60, 80, 3), np.uint8), None)
    seq = open_sequence(root)
    with pytest.raises(SequenceError, match="colour|color frame 2"):
        seq.color(2)


def test_missing_frame(door_folder, tmp_path):
    root = _copy(door_folder, tmp_path)
    (root / "depth" / "000003.png").unlink()
    with pytest.raises(SequenceError, match="missing frame 000003.png"):
        open_sequence(root)


def test_truncated_png(door_folder, tmp_path):
    root = _copy(door_folder, tmp_path)
    p = root / "depth" / "000002.png"
    p.write_bytes(p.read_bytes()[:100])
    seq = open_sequence(root)
    with pytest.raises(SequenceError, match="000002.png"):
        seq.depth_raw(2)


def test_missing_intrinsics_and_bad_json(door_folder, tmp_path):
    root = _copy(door_folder, tmp_path)
    (root / "intrinsics.json").write_text("{not json")
    with pytest.raises(SequenceError, match="intrinsics.json"):
        open_sequence(root)
    (root / "intrinsics.json").unlink()
    with pytest.raises(SequenceError, match="missing .*intrinsics.json"):
        open_sequence(root)


def test_all_zero_depth(door_folder, tmp_path):
    root = _copy(door_folder, tmp_path)
    write_frame(root, 0, None, np.zeros((120, 160), np.uint16))
    seq = open_sequence(root)
    with pytest.raises(ValueError, match="mask/000000.png: only 0 masked pixels have depth"):
        MaskFile().segment(seq)
    with pytest.raises(SequenceError, match="no reading"):
        track_sequence(seq, seq.mask(0))


def test_empty_and_background_masks(door_folder, tmp_path):
    root = _copy(door_folder, tmp_path)
    depth = open_sequence(root).depth_m(0)
    with pytest.raises(ValueError, match="empty"):
        check_mask(np.zeros_like(depth, bool), depth, "m.png")
    with pytest.raises(ValueError, match="covers 100%"):
        check_mask(np.ones_like(depth, bool), depth, "m.png")
    write_frame(root, 0, None, None, np.zeros((120, 160), bool))
    with pytest.raises(ValueError, match="mask/000000.png: the mask is empty"):
        MaskFile().segment(open_sequence(root))


def test_handle_pixel(door_folder):
    seq = open_sequence(door_folder)
    truth = seq.mask(0)
    rows, cols = np.nonzero(truth)
    # the handle: the masked pixels nearest the camera
    d = seq.depth_m(0)
    k = int(np.argmin(np.where(truth, d, np.inf)[rows, cols]))
    mask = HandlePixelSegmenter((int(cols[k]), int(rows[k]))).segment(seq)
    iou = (mask & truth).sum() / (mask | truth).sum()
    assert iou > 0.7 and (mask & truth).sum() > 0.95 * mask.sum()
    with pytest.raises(ValueError, match="handle-pixel 500,5: outside"):
        HandlePixelSegmenter((500, 5)).segment(seq)
    with pytest.raises(ValueError, match="handle-pixel 2,2"):  # on the wall: not a part
        HandlePixelSegmenter((2, 2)).segment(seq)


def test_intrinsics_validation():
    with pytest.raises(SequenceError, match="fx"):
        Intrinsics(64, 48, -1.0, 1.0, 0, 0)
