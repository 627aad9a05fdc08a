"""Which implementation runs a step of the belief: batched torch, or compiled CPU kernels.

Every public function of the belief that has two implementations (the trimmed fit, the
update, the entropy, the flow) takes ``backend`` (:data:`Backend`) and asks this module:

- ``"torch"``: batched torch operations, on any device;
- ``"fused"``: the Numba kernels of :mod:`hiddenkin.articulation.fused`; CPU tensors
  without gradients only, and a clear error where they are not available or do not cover
  the request;
- ``"auto"`` (the default): the kernels where they apply, torch otherwise.

The compiled update covers the anchored mode with the closed-form likelihood;
``mode="pairs"`` (and a reference likelihood passed as ``scorer``) run on torch, which
``"auto"`` chooses and ``"fused"`` refuses (:func:`check_update`).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from torch import Tensor

__all__ = [
    "Backend",
    "BACKENDS",
    "fused_available",
    "use_fused",
    "check_update",
    "use_fused_update",
    "to_numpy",
]

Backend = Literal["auto", "torch", "fused"]
BACKENDS = ("auto", "torch", "fused")

_FUSED_OK: bool | None = None


def fused_available() -> bool:
    """Whether the compiled CPU kernels (:mod:`hiddenkin.articulation.fused`) can be used."""
    global _FUSED_OK
    if _FUSED_OK is None:
        try:
            import hiddenkin.articulation.fused  # noqa: F401  (optional: needs numba)
        except ImportError:
            _FUSED_OK = False
        else:
            _FUSED_OK = True
    return _FUSED_OK


def use_fused(backend: str, *tensors: Tensor) -> bool:
    """Resolve a backend choice: ``"auto"`` takes the compiled kernels for CPU tensors that
    need no gradient when Numba is installed; ``"fused"`` insists on them."""
    if backend not in BACKENDS:
        raise ValueError(f"backend must be 'auto', 'torch' or 'fused', got {backend!r}")
    if backend == "torch":
        return False
    cpu = all(t.device.type == "cpu" and not t.requires_grad for t in tensors)
    if backend == "fused":
        if not cpu:
            raise ValueError("the fused backend runs on CPU tensors without gradients only")
        if not fused_available():
            raise ValueError("the fused backend needs numba (pip install numba)")
        return True
    return cpu and fused_available()


def check_update(backend: str, mode: str, closed_form: bool = True) -> None:
    """Refuse an update the compiled path does not implement when it is asked for by name.

    Raises:
        ValueError: ``backend="fused"`` with ``mode="pairs"`` or a likelihood other than
            the closed form (``"auto"`` runs those on torch).
    """
    if backend != "fused":
        return
    if mode != "anchored":
        raise ValueError(
            f"backend='fused' runs the anchored update only, not mode={mode!r}; "
            "use backend='auto' or 'torch' for it"
        )
    if not closed_form:
        raise ValueError(
            "backend='fused' scores with the closed-form likelihood only; use "
            "backend='torch' with another scorer"
        )


def use_fused_update(backend: str, mode: str, closed_form: bool, *tensors: Tensor) -> bool:
    """Whether an update runs in the compiled kernel (:func:`check_update` first)."""
    check_update(backend, mode, closed_form)
    return mode == "anchored" and closed_form and use_fused(backend, *tensors)


def to_numpy(t: Tensor, dtype=None) -> np.ndarray:
    """A contiguous NumPy view of a CPU tensor for the kernels (a converted copy when
    ``dtype`` differs from its own)."""
    a = t.detach().numpy()
    if dtype is not None and a.dtype != dtype:
        return np.ascontiguousarray(a, dtype=dtype)
    return np.ascontiguousarray(a)
