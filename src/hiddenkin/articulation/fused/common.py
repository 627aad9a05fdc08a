"""What every compiled kernel shares: the joint-type codes and the fast-math flags."""

from __future__ import annotations

__all__ = ["REV", "PRI", "FIX", "FASTMATH"]

REV, PRI, FIX = 0, 1, 2
"""``hiddenkin.articulation.joints.JointType`` values (the kernels do not import torch;
``tests/articulation/test_fused.py`` checks they agree)."""

FASTMATH = {"reassoc", "contract", "nsz"}
"""Fast-math flags of the reduction kernels: sums may be reordered; NaN and inf keep their
meaning."""
