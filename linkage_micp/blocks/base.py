"""What every library block shares: its options, its label, and the record of what it built.

A library block is a ``declare_custom_block(name, rule="build")`` component (Pyomo's default
ctype, so every solver interface sees it) whose keyword options are declared in a ``CONFIG``
(:class:`~pyomo.common.config.ConfigDict`, one domain-checked :class:`ConfigValue` each) and
checked by :func:`parse_options`; a bad option raises :class:`~linkage_micp.errors.OptionsError`
naming the block and the valid options. One option name per kind of choice: ``method`` (how a
formulation is encoded, e.g. ``"log"`` or ``"native"``).

After building, :func:`record` stores on the block what it built (``block.record``, a
:class:`BuildRecord`: its own variables, constraints, binaries, and the method actually used,
never "auto"), in the manner of linopy's formulation handles. A block that owns variables of the
mechanism (or any of its own) can implement ``assign(start)``: write a MIP start (a
:class:`~linkage_micp.blocks.mechanism.Start`, model units) onto its own variables;
:func:`linkage_micp.extract.set_start` calls it on every block that has it and leaves the others
to the solver.
"""

from __future__ import annotations

import math
import functools
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar

from pyomo.common.config import ConfigDict, ConfigValue, In, PositiveFloat, PositiveInt
from pyomo.core.base.block import BlockData
from pyomo.core.base.indexed_component import IndexedComponent
from pyomo.environ import Constraint, SOSConstraint, Var, value

from linkage_micp.errors import OptionsError

__all__ = ["BuildRecord", "LibraryBlockData", "START_TOLERANCE", "current", "has_assign", "label", "parse_options", "record",
           "set_value", "var_list", "violations"]

START_TOLERANCE = 1e-6
"""Absolute tolerance of :func:`violations` (and so of a MIP start's check)."""


def label(block: BlockData) -> str:
    """``LogSOS2 'm.sos'``: the block's component class and name, for error messages."""
    kind = type(block.parent_component()).__name__
    return f"{kind.removeprefix('Scalar').removeprefix('Indexed')} '{block.name}'"


def parse_options(block: BlockData, config: ConfigDict, options: Mapping[str, Any]) -> ConfigDict:
    """Validate a block's keyword options against ``config``; raise :class:`OptionsError`."""
    try:
        return config(dict(options))
    except ValueError as err:
        raise OptionsError(
            f"{label(block)}: {err}. "
            f"Valid options: {', '.join(config.keys())}"
        ) from err


def var_list(block: BlockData, option: str, items: Any) -> tuple:
    """The variables of ``items`` (an indexed Var in index order, or an iterable of VarData)."""
    if isinstance(items, IndexedComponent):
        items = list(items.values())
    elif not isinstance(items, Iterable):
        items = [items]
    items = tuple(items)
    for v in items:
        if not getattr(v, "is_variable_type", lambda: False)():
            raise OptionsError(
                f"{label(block)}: option {option!r} must hold variables, "
                f"got {v!r}; pass a Var or a list of VarData"
            )
    return items


@dataclass(frozen=True)
class BuildRecord:
    """What one block built (its own components, sub-blocks included; References not counted).

    ``variables``: variables it declared; ``binaries``: how many of them are binary and free;
    ``constraints``: constraints (SOS constraints included); ``method``: the encoding used
    (e.g. "log", "native", "sector"), or None for a block with a single form.
    """

    variables: int
    binaries: int
    constraints: int
    method: str | None = None


def _own(block: BlockData, ctype) -> list:
    """Data objects of ``ctype`` that ``block`` (and its sub-blocks) declared itself."""
    out = []
    for component in block.component_objects(ctype, descend_into=True):
        if not component.is_reference():
            out.extend(component.values())
    return out


def record(block: BlockData, method: str | None = None) -> BuildRecord:
    """Count what ``block`` built, store it as ``block.record`` and return it."""
    variables = _own(block, Var)
    built = BuildRecord(
        variables=len(variables),
        binaries=sum(1 for v in variables if v.is_binary() and not v.fixed),
        constraints=len(_own(block, Constraint)) + len(_own(block, SOSConstraint)),
        method=method,
    )
    block.record = built
    return built


def has_assign(block: BlockData) -> bool:
    """True when ``block``'s class defines the MIP-start hook ``assign(start)``."""
    return callable(getattr(type(block), "assign", None))


def set_value(var, amount: float) -> None:
    """Set a variable's start value unless it is fixed (fixed values are the model's)."""
    if not var.fixed:
        var.set_value(float(amount), skip_validation=True)


def current(expr) -> float:
    """The value of ``expr`` at the current values (0 where a variable is unset)."""
    return float(value(expr, exception=False) or 0.0)


def violations(block: BlockData, tol: float = START_TOLERANCE, descend_into: bool = True) -> list[tuple[str, float]]:
    """Every active constraint, variable bound and integrality of ``block`` broken at the current
    values by more than ``tol``: ``(name, amount)`` pairs, worst first. Unset values count as
    broken. ``descend_into=False``: the block's own components only."""
    broken = []
    for c in block.component_data_objects(Constraint, active=True, descend_into=descend_into):
        body = value(c.body, exception=False)
        if body is None:
            broken.append((c.name, math.inf))
            continue
        lower = -math.inf if c.lower is None else value(c.lower)
        upper = math.inf if c.upper is None else value(c.upper)
        amount = max(lower - body, body - upper)
        if amount > tol:
            broken.append((c.name, amount))
    seen = set()
    for v in block.component_data_objects(Var, descend_into=descend_into):
        if id(v) in seen:
            continue
        seen.add(id(v))
        if v.value is None:
            broken.append((v.name, math.inf))
            continue
        amount = max((v.lb if v.lb is not None else -math.inf) - v.value,
                     v.value - (v.ub if v.ub is not None else math.inf))
        if v.is_integer():
            amount = max(amount, abs(v.value - round(v.value)))
        if amount > tol:
            broken.append((v.name, amount))
    return sorted(broken, key=lambda item: -item[1])


def _recorded(build):
    """``build`` followed by :func:`record` with the block's ``method`` (None without one)."""
    @functools.wraps(build)
    def wrapper(self, *args: Any, **options: Any) -> None:
        build(self, *args, **options)
        record(self, getattr(self, "method", None))
    return wrapper


class LibraryBlockData(BlockData):
    """Base of the library's blocks: each ``build`` (a ``declare_custom_block(..., rule="build")``
    rule) checks its keyword options against the class's ``CONFIG`` (:func:`parse_options`) and
    ends with :func:`record` (``block.record``); :meth:`required` names missing options."""

    CONFIG: ClassVar[ConfigDict] = ConfigDict()

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        if "build" in cls.__dict__:
            cls.build = _recorded(cls.__dict__["build"])

    def options(self, options: Mapping[str, Any], *required: str) -> ConfigDict:
        """``options`` checked against ``CONFIG``, with an :class:`OptionsError` for each of
        ``required`` left unset."""
        cfg = parse_options(self, self.CONFIG, options)
        missing = [name for name in required if cfg[name] is None]
        if missing:
            raise OptionsError(f"{label(self)}: option(s) {', '.join(map(repr, missing))} required")
        return cfg


def box_option(description: str) -> ConfigValue:
    """The ``box`` option that the MICP's blocks share: B, positions in ``[-B, B]^2`` (1.5)."""
    return ConfigValue(default=1.5, domain=PositiveFloat, description=description)


def breakpoints_option(description: str) -> ConfigValue:
    """The ``breakpoints`` option: S, breakpoints of a piecewise-linear square bound (9; Eq. upper)."""
    return ConfigValue(default=9, domain=PositiveInt, description=description)


def sos_option(description: str) -> ConfigValue:
    """The ``sos`` option: the encoding of an SOS constraint, ``"log"`` (Vielma and Nemhauser
    2011, binaries) or ``"native"`` (the solver's SOS)."""
    return ConfigValue(default="log", domain=In(["log", "native"]), description=description)
