"""Array arguments of the public API: NumPy or torch in, a checked tensor out."""

from __future__ import annotations

import numpy as np
import torch
from torch import Tensor

__all__ = ["InputTypeError", "as_real_tensor", "as_mask_tensor"]


class InputTypeError(TypeError, ValueError):
    """An array argument of the wrong type or dtype (also a ``ValueError``, as the shape
    and value errors of the same arguments are)."""


_FLOATS = "float32 or float64"


def _to_tensor(name: str, value, expected: str) -> Tensor:
    if isinstance(value, Tensor):
        return value
    if isinstance(value, np.ndarray):
        if value.dtype.kind not in "biufc":
            raise InputTypeError(f"{name} must be a numeric array of {expected}, got {value.dtype}")
        return torch.from_numpy(np.ascontiguousarray(value))
    raise InputTypeError(
        f"{name} must be a torch.Tensor or numpy.ndarray of {expected}, got {type(value).__name__}"
    )


def as_real_tensor(
    name: str,
    value,
    *,
    device: torch.device | str | None = None,
    dtype: torch.dtype | None = None,
) -> Tensor:
    """``value`` (a tensor or NumPy array of real floats) as a tensor.

    Args:
        name: the argument's name, for the message.
        value: the array.
        device: move it there (NumPy input lands on the CPU otherwise).
        dtype: cast a floating input to this dtype (None keeps it).

    Returns:
        The tensor (the input itself when nothing needs to change).

    Raises:
        InputTypeError: not a tensor or array, or not of a real floating dtype.
    """
    t = _to_tensor(name, value, _FLOATS)
    if t.is_complex() or not t.is_floating_point():
        raise InputTypeError(f"{name} must have a real floating dtype ({_FLOATS}), got {t.dtype}")
    if device is not None and t.device != torch.device(device):
        t = t.to(device)
    if dtype is not None and t.dtype != dtype:
        t = t.to(dtype)
    return t


def as_mask_tensor(name: str, value, *, device: torch.device | str | None = None) -> Tensor:
    """``value`` (a bool tensor or NumPy array) as a bool tensor.

    Raises:
        InputTypeError: not a tensor or array, or not of dtype bool.
    """
    t = _to_tensor(name, value, "bool")
    if t.dtype != torch.bool:
        raise InputTypeError(f"{name} must have dtype bool, got {t.dtype}")
    if device is not None and t.device != torch.device(device):
        t = t.to(device)
    return t
