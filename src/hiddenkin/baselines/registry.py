"""The estimation methods by name: ``make_method(name, **config)`` (``METHODS``, the rows
of the estimation table; ``PRIVILEGED``, the rows of the manipulation table only).

It imports every method, so it sits above them (the methods import only
:mod:`hiddenkin.baselines.base`, :mod:`hiddenkin.controllers` and lower packages).
"""

from __future__ import annotations

from typing import Any

from hiddenkin.baselines.akm import AKM, AKMConfig
from hiddenkin.baselines.base import EstimationMethod
from hiddenkin.baselines.expert import PrivilegedExpert
from hiddenkin.baselines.hsaur import HSaur, HSaurConfig
from hiddenkin.baselines.prior_only import PriorOnly
from hiddenkin.baselines.wang import WangConfig, WangOnline
from hiddenkin.controllers.flow_following import FlowFollowingConfig, FlowFollowingController

__all__ = ["METHODS", "PRIVILEGED", "make_method"]


METHODS = ("ours", "prior-only", "wang", "hsaur", "akm")
"""Registered method names (the rows of the estimation table)."""

PRIVILEGED = ("expert",)
"""Methods that read the true joint (rows of the manipulation table only)."""


def make_method(name: str, **kw: Any) -> EstimationMethod:
    """The method registered as ``name``.

    Args:
        name: one of ``METHODS``.
        **kw: fields of that method's config dataclass.

    Raises:
        ValueError: for an unknown name (the message lists the choices).
    """
    if name == "ours":
        return FlowFollowingController(FlowFollowingConfig(**kw))
    if name == "prior-only":
        return PriorOnly(**kw)
    if name == "wang":
        return WangOnline(WangConfig(**kw))
    if name == "hsaur":
        return HSaur(HSaurConfig(**kw))
    if name == "akm":
        return AKM(AKMConfig(**kw))
    if name in PRIVILEGED:
        return PrivilegedExpert(**kw)
    raise ValueError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
