"""Observation spaces that admit NaN for unobserved entries.

Tracked points that the cameras do not see are NaN (never a stale or made-up position), so
the ``tracks`` group needs a ``Box`` whose membership test ignores NaN entries.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

__all__ = ["NanBox"]


class NanBox(spaces.Box):
    """A ``Box`` whose elements may be NaN (unobserved); finite entries must lie in bounds."""

    def contains(self, x: Any) -> bool:
        if not isinstance(x, np.ndarray):
            try:
                x = np.asarray(x, dtype=self.dtype)
            except (ValueError, TypeError, OverflowError):
                return False
        if not (np.can_cast(x.dtype, self.dtype) and x.shape == self.shape):
            return False
        seen = ~np.isnan(x)
        return bool(np.all((x >= self.low) | ~seen) and np.all((x <= self.high) | ~seen))

    def __repr__(self) -> str:
        return "Nan" + super().__repr__()
