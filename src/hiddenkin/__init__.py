"""hiddenkin: articulation beliefs, flow-conditioned policies and a MuJoCo benchmark.

Library modules report progress through :mod:`logging` (loggers under ``"hiddenkin"``, at
INFO) and print nothing themselves; :func:`log_to_console`, called by the ``hiddenkin``
command line and the modules' ``python -m`` entry points, shows those records as plain
lines on standard output.
"""

from __future__ import annotations

import importlib
import logging
import sys
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from typing import Any

try:
    __version__ = version("hiddenkin")
    """The installed distribution's version (written once, in ``pyproject.toml``)."""
except PackageNotFoundError:  # a source tree on sys.path without an install
    __version__ = "0+unknown"

__all__ = ["__version__", "lazy_names", "log_to_console"]


class _StdoutHandler(logging.StreamHandler):
    """A stream handler that writes to whatever ``sys.stdout`` is when a record arrives
    (so redirected or captured output receives it)."""

    def __init__(self) -> None:
        super().__init__(sys.stdout)

    @property
    def stream(self):
        return sys.stdout

    @stream.setter
    def stream(self, value) -> None:
        pass


def log_to_console(level: int = logging.INFO) -> None:
    """Show the ``hiddenkin`` loggers' records of ``level`` and above on standard output,
    one plain line each (the message alone), flushed per line. Idempotent."""
    logger = logging.getLogger("hiddenkin")
    logger.setLevel(level)
    if not any(isinstance(h, _StdoutHandler) for h in logger.handlers):
        handler = _StdoutHandler()
        handler.setFormatter(logging.Formatter("%(message)s"))
        logger.addHandler(handler)


def lazy_names(
    package: str, names: dict[str, str], namespace: dict[str, Any]
) -> tuple[Callable[[str], Any], Callable[[], list[str]]]:
    """A package's ``__getattr__`` and ``__dir__`` (PEP 562) that import each of ``names``
    (``{name: module}``) from its module on first use and keep it in ``namespace`` (the
    package's ``globals()``), so that importing the package imports none of them."""

    def __getattr__(name: str) -> Any:
        mod = names.get(name)
        if mod is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(mod), name)
        namespace[name] = value
        return value

    def __dir__() -> list[str]:
        return sorted(set(namespace) | set(names))

    return __getattr__, __dir__
