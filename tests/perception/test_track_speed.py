"""The tracker's speed goal (``make bench-test``): a 640x480 frame at M = 4000 points in
at most 30 ms (median), side by side with the same tracker registering all 4000 points.
Timed in CPU time (the tracker is single-threaded), which is its
wall time on a quiet core and stays so on a loaded machine."""

import time

import numpy as np
import pytest

from hiddenkin.perception.segment import MaskFile
from hiddenkin.perception.synthetic import synthetic_sequence
from hiddenkin.perception.track import PartTracker, TrackConfig


def _median_ms(seq, mask, cfg: TrackConfig) -> tuple[float, float]:
    tr = PartTracker(seq, mask, cfg)
    t0 = time.perf_counter()
    for t in range(1, len(seq)):
        tr.step(t)
    assert not any(r.lost for r in tr.reports)
    return float(np.median([r.cpu_ms for r in tr.reports])), time.perf_counter() - t0


@pytest.mark.bench
def test_tracking_speed_at_4000_points():
    seq, _ = synthetic_sequence("revolute", total=0.6, frames=10, size=(640, 480), hand=True)
    mask = MaskFile().segment(seq)
    for t in range(len(seq)):  # decode once: the goal times the tracker, not PNG reading
        seq.depth_m(t), seq.color(t)
    default = min(_median_ms(seq, mask, TrackConfig(points=4000))[0] for _ in range(3))
    everything = TrackConfig(points=4000, register_points=0)
    slow = min(_median_ms(seq, mask, everything)[0] for _ in range(3))
    assert default <= 30.0, f"{default:.1f} ms per frame"
    assert slow / default > 1.2, f"all points {slow:.1f} ms, the default {default:.1f} ms"
