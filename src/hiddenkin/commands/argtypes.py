"""Checked argument types for the command line: numbers with ranges, one-line errors.

``parser.add_argument("--seed", type=int_range(0, 2**32 - 1))`` rejects ``1e23``,
``-1`` and ``99999999999999999999999`` with argparse's usual one-line usage error naming
the range, instead of an overflow deep inside a library.
"""

from __future__ import annotations

import argparse
import dataclasses
import math
import types
import typing
from collections.abc import Callable, Mapping
from typing import Any

__all__ = [
    "int_range",
    "float_range",
    "SEED_MAX",
    "add_config_flags",
    "config_from_flags",
    "field_docs",
    "add_override_flags",
    "given_overrides",
    "add_robot_flags",
    "robot_from_args",
]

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


def _scalar_type(annotation: Any) -> type:
    """``int`` of ``int``, ``int | None`` and their string forms (``from __future__``)."""
    if isinstance(annotation, str):
        names = {n.strip() for n in annotation.split("|")} - {"None"}
        if len(names) == 1 and (name := names.pop()) in ("int", "float", "str"):
            return {"int": int, "float": float, "str": str}[name]
        raise TypeError(f"no command-line type for {annotation!r}")
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        args = [a for a in typing.get_args(annotation) if a is not type(None)]
        if len(args) == 1:
            return _scalar_type(args[0])
    if annotation in (int, float, str):
        return annotation
    raise TypeError(f"no command-line type for {annotation!r}")


def add_config_flags(
    parser: argparse.ArgumentParser, config: type, flags: Mapping[str, Mapping[str, Any]]
) -> None:
    """Add ``--field-name`` for each field of the dataclass ``config`` named in ``flags``,
    its default taken from ``config`` (the one place it is written) and its type from the
    field's annotation (``int``, ``float``, ``str``, or one of them ``| None``).

    Args:
        parser: where the flags go.
        config: a dataclass whose fields have plain defaults.
        flags: field name -> extra ``add_argument`` keywords (``help``, a checked ``type``).
    """
    fields = {f.name: f for f in dataclasses.fields(config)}
    for name, extra in flags.items():
        f = fields[name]
        if f.default is dataclasses.MISSING:
            raise TypeError(f"{config.__name__}.{name} has no plain default")
        kw = {"type": _scalar_type(f.type), "default": f.default, **extra}
        parser.add_argument("--" + name.replace("_", "-"), **kw)


def config_from_flags(config: type, args: argparse.Namespace, flags: Mapping[str, Any], **kw):
    """``config(**{field: args.field for field in flags}, **kw)``: the dataclass the flags of
    :func:`add_config_flags` describe, other fields at their defaults."""
    return config(**{name: getattr(args, name) for name in flags}, **kw)


def field_docs(config: type) -> dict[str, str]:
    """``{field: first sentence of its docstring}`` of a dataclass: the string literal under
    each field in its source (the one place a field is documented), ``""`` where none."""
    import ast
    import inspect
    import re
    import textwrap

    try:
        tree = ast.parse(textwrap.dedent(inspect.getsource(config)))
    except (OSError, TypeError):
        return {}
    body = tree.body[0].body if tree.body and isinstance(tree.body[0], ast.ClassDef) else []
    docs: dict[str, str] = {}
    for prev, node in zip(body, body[1:], strict=False):
        if (
            isinstance(prev, ast.AnnAssign)
            and isinstance(prev.target, ast.Name)
            and isinstance(node, ast.Expr)
            and isinstance(node.value, ast.Constant)
            and isinstance(node.value.value, str)
        ):
            text = " ".join(node.value.value.split())
            first = text.split(". ")[0].rstrip(".")
            first = re.sub(r":[a-z]+:`~?([^`]+)`", r"\1", first)
            docs[prev.target.id] = first.replace("``", "").replace("%", "%%")
    return docs


def add_override_flags(
    parser: argparse.ArgumentParser,
    config: type,
    flags: Mapping[str, Mapping[str, Any]],
    *,
    dest_prefix: str = "",
) -> dict[str, str]:
    """Add one flag per named field of the dataclass ``config`` that overrides the field
    only when given (its default is ``None``): ``--field-name`` (plus any ``aliases``), its
    type from the annotation unless ``type`` is given, its help the field's docstring
    unless ``help`` is given, and the field's default shown.

    Returns:
        ``{argparse dest: field name}``, for :func:`given_overrides`.
    """
    fields = {f.name: f for f in dataclasses.fields(config)}
    docs = field_docs(config)
    dests: dict[str, str] = {}
    for name, extra in flags.items():
        f = fields[name]
        extra = dict(extra)
        aliases = list(extra.pop("aliases", ()))
        default = f.default if f.default is not dataclasses.MISSING else None
        if "type" not in extra and "choices" not in extra and "action" not in extra:
            extra["type"] = _scalar_type(f.type)
        elif "choices" in extra and "type" not in extra:
            extra["type"] = _scalar_type(f.type)
        help_text = extra.pop("help", None) or docs.get(name, "")
        if default is not None and "default:" not in help_text:
            shown = ",".join(map(str, default)) if isinstance(default, tuple) else default
            help_text = f"{help_text} (default: {shown})" if help_text else f"default: {shown}"
        dest = dest_prefix + name
        if "choices" not in extra and "action" not in extra:
            extra.setdefault("metavar", name.upper())
        parser.add_argument(
            "--" + name.replace("_", "-"),
            *aliases,
            dest=dest,
            default=None,
            help=help_text,
            **extra,
        )
        dests[dest] = name
    return dests


def given_overrides(args: argparse.Namespace, dests: Mapping[str, str]) -> dict[str, Any]:
    """``{field: value}`` of the flags of :func:`add_override_flags` that were given."""
    return {
        field: getattr(args, dest)
        for dest, field in dests.items()
        if getattr(args, dest) is not None
    }


ROBOT_HELP = (
    "franka, gripper, ur6 (the project's 6-DoF arm) or an arm's MJCF file PATH.xml (docs/robots.md)"
)


def add_robot_flags(parser: argparse.ArgumentParser, default: str) -> None:
    """``--robot NAME|PATH.xml``, and for an arm's file ``--ee-site`` and
    ``--gripper-actuators`` (:func:`robot_from_args` joins them into one robot string)."""
    parser.add_argument("--robot", default=default, metavar="NAME|PATH.xml", help=ROBOT_HELP)
    parser.add_argument(
        "--ee-site",
        default=None,
        metavar="SITE",
        help="an arm's end-effector site (default: ee): z the approach, y the closing axis",
    )
    parser.add_argument(
        "--gripper-actuators",
        default=None,
        metavar="A[,B]",
        help="an arm's gripper actuators, finger 0 (+y) then finger 1 (default: the "
        "actuators that drive no arm joint)",
    )


def robot_from_args(args: argparse.Namespace) -> str:
    """The robot string of :func:`add_robot_flags`' flags, checked (a one-line
    ``ValueError`` naming the problem: an unknown name, a file without the site, ...)."""
    from hiddenkin.sim.robots import check_robot, robot_spec

    return check_robot(robot_spec(args.robot, args.ee_site, args.gripper_actuators))
