"""Checked argument types for the command line: numbers with ranges, one-line errors.

``parser.add_argument("--seed", type=int_range(0, 2**32 - 1))`` rejects ``1e23``,
``-1`` and ``99999999999999999999999`` with argparse's usual one-line usage error naming
the range, instead of an overflow deep inside a library.
"""

from __future__ import annotations

import argparse
import math
from collections.abc import Callable

__all__ = ["int_range", "float_range", "SEED_MAX"]

SEED_MAX = 2**32 - 1
"""Largest seed every random generator used here accepts."""


def int_range(lo: int, hi: int | None = None) -> Callable[[str], int]:
    """An argparse ``type`` for integers in ``[lo, hi]`` (``hi = None``: no upper bound)."""
    where = f"in [{lo}, {hi}]" if hi is not None else f">= {lo}"

    def parse(text: str) -> int:
        try:
            v = int(text, 10)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected an integer {where}, got {text!r}") from None
        if v < lo or (hi is not None and v > hi):
            raise argparse.ArgumentTypeError(f"expected an integer {where}, got {text}")
        return v

    parse.__name__ = "integer"
    return parse


def float_range(
    lo: float = -math.inf, hi: float = math.inf, *, lo_open: bool = False, hi_open: bool = False
) -> Callable[[str], float]:
    """An argparse ``type`` for finite floats in the interval from ``lo`` to ``hi``."""
    where = f"{'(' if lo_open else '['}{lo:g}, {hi:g}{')' if hi_open else ']'}"

    def parse(text: str) -> float:
        try:
            v = float(text)
        except ValueError:
            msg = f"expected a number in {where}, got {text!r}"
            raise argparse.ArgumentTypeError(msg) from None
        ok = (
            math.isfinite(v)
            and (v > lo if lo_open else v >= lo)
            and (v < hi if hi_open else v <= hi)
        )
        if not ok:
            raise argparse.ArgumentTypeError(f"expected a finite number in {where}, got {text}")
        return v

    parse.__name__ = "number"
    return parse
