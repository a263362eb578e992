"""Convex bounds of a square: the piecewise-linear upper bound (Eq. upper) and a lower bound.

The MICP of the paper keeps squared distances convex by sandwiching every square ``x**2`` of a
bounded linear quantity ``x`` in ``[lo, hi]``:

* from above by the piecewise-linear interpolant through ``S`` breakpoints ``b_k`` (Eq. upper):
  ``x == sum(lambda_k b_k)``, ``x**2 <= sum(lambda_k b_k**2)`` with ``lambda`` SOS2. The paper
  bounds a squared rod length ``dx**2 + dy**2`` from above by the sum of the two components'
  interpolants. :class:`SquareUpperPWL`.
* from below by ``s >= x**2``, either as a true convex quadratic constraint (SCIP) or by tangent
  cuts (HiGHS, which has no quadratic constraints). :class:`SquareLowerBound`.

Usage (options are keyword arguments)::

    m.sq = SquareUpperPWL(x=m.dx, lo=-2, hi=2, breakpoints=9)    # m.sq.upper >= m.dx**2
    m.lb = SquareLowerBound(x=m.dx, s=m.s, lo=-2, hi=2)         # 65 tangent cuts s >= dx**2
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np

from pyomo.common.config import ConfigDict, ConfigValue, In, PositiveInt
from pyomo.core.base.block import BlockData, declare_custom_block
from pyomo.environ import Constraint, Expression, Var

from linkage_micp.blocks.base import LibraryBlockData, current, label, parse_options, set_value
from linkage_micp.blocks.sos import LogSOS2
from linkage_micp.encodings import breakpoints
from linkage_micp.errors import OptionsError

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = [
    "DEFAULT_TANGENTS",
    "SquareLowerBound",
    "SquareLowerBoundData",
    "SquareUpperPWL",
    "SquareUpperPWLData",
    "interpolation_error",
]

#: Tangent cuts of :class:`SquareLowerBound` by default. Measured on the project's machines: 65
#: tangent cuts instead of one cut per square breakpoint made the HiGHS solve about 2.7x faster.
DEFAULT_TANGENTS = 65


def interpolation_error(lo: float, hi: float, count: int) -> float:
    """Largest gap between ``x**2`` and its chords or tangents at ``count`` equally spaced points.

    Both the chord interpolant (above) and the tangent envelope (below) are off by at most
    ``(h / 2)**2`` with ``h = (hi - lo) / (count - 1)``, reached at the middle of a piece.
    """
    grid = breakpoints(lo, hi, count)
    return float((grid[1] - grid[0]) / 2) ** 2


def _required(block: BlockData, cfg: ConfigDict, names: tuple[str, ...]) -> None:
    for name in names:
        if cfg[name] is None:
            raise OptionsError(f"{label(block)}: option {name!r} is required")


_UPPER_CONFIG = ConfigDict()
_UPPER_CONFIG.declare("x", ConfigValue(
    description="the squared quantity: a Var, VarData or linear expression",
))
_UPPER_CONFIG.declare("lo", ConfigValue(domain=float, description="lower bound of x"))
_UPPER_CONFIG.declare("hi", ConfigValue(domain=float, description="upper bound of x"))
_UPPER_CONFIG.declare("breakpoints", ConfigValue(
    domain=PositiveInt, description="S, the number of breakpoints (>= 2; S - 1 pieces)",
))
_UPPER_CONFIG.declare("method", ConfigValue(
    default="log", domain=In(["log", "native"]),
    description="SOS2 encoding: 'log' (Vielma-Nemhauser binaries) or 'native' (SCIP, Gurobi)",
))
_UPPER_CONFIG.declare("binaries", ConfigValue(
    default=None, description="caller-made SOS2 binaries, ceil(log2(S - 1)) of them",
))


@declare_custom_block("SquareUpperPWL", rule="build")
class SquareUpperPWLData(LibraryBlockData):
    """Piecewise-linear upper bound of ``x**2`` on ``[lo, hi]`` (paper Eq. upper).

    Options: ``x``, ``lo``, ``hi``, ``breakpoints`` (S >= 2), ``method`` ("log" default or
    "native"), ``binaries`` (caller-made, ``ceil(log2(S - 1))`` of them).

    With breakpoints ``b_0 = lo < ... < b_{S-1} = hi`` and weights ``lam`` (``.lam``, SOS2 via the
    sub-block ``.sos``, a :class:`~linkage_micp.blocks.sos.LogSOS2`) the block adds::

        link:   x == sum(lam[k] * b_k)
        upper = sum(lam[k] * b_k**2)          # an Expression, not a constraint

    so ``x`` is confined to ``[lo, hi]`` and ``upper`` equals the chord interpolant of ``x**2``
    at ``x``; hence ``x**2 <= upper <= x**2 + max_error`` with ``max_error = (h/2)**2``,
    ``h = (hi - lo) / (S - 1)``. Method "log" creates ``ceil(log2(S - 1))`` binaries (none
    when ``binaries`` is given), "native" none.

    Records: ``method``, ``n_binaries``, ``binaries``, ``points`` (the breakpoints), ``max_error``.
    Deliberately not added: any bound on ``upper`` itself (the caller writes e.g.
    ``l2 <= sq_x.upper + sq_y.upper``), and an ``active`` switch (an inactive SOS2 would force
    ``x == 0``).
    """

    CONFIG = _UPPER_CONFIG

    def build(self, *index: Any, **options: Any) -> None:
        """Add the weights, the SOS2 and the link (keyword options: see ``CONFIG``)."""
        cfg = parse_options(self, self.CONFIG, options)
        _required(self, cfg, ("x", "lo", "hi", "breakpoints"))
        points = breakpoints(cfg.lo, cfg.hi, cfg.breakpoints)
        self.points = tuple(float(b) for b in points)
        self.max_error = interpolation_error(cfg.lo, cfg.hi, cfg.breakpoints)
        self.lam = Var(range(len(points)), bounds=(0, 1))
        self.sos = LogSOS2(weights=self.lam, method=cfg.method, binaries=cfg.binaries)
        self.method = self.sos.method
        self.n_binaries = self.sos.n_binaries
        self.binaries = self.sos.binaries
        weighted = enumerate(self.points)
        self.x = Expression(expr=cfg.x)
        self.link = Constraint(expr=cfg.x == sum(self.lam[k] * b for k, b in weighted))
        self.upper = Expression(expr=sum(self.lam[k] * b**2 for k, b in enumerate(self.points)))

    def assign(self, start: Start | None = None) -> None:
        """SOS2 weights of the two breakpoints around the current ``x`` (exact interpolation;
        the binaries are the SOS2 block's to assign)."""
        points, x = self.points, current(self.x)
        k = int(np.clip(np.searchsorted(points, x) - 1, 0, len(points) - 2))
        t = float(np.clip((x - points[k]) / (points[k + 1] - points[k]), 0.0, 1.0))
        for j in range(len(points)):
            set_value(self.lam[j], 0.0)
        set_value(self.lam[k], 1.0 - t)
        set_value(self.lam[k + 1], t)


_LOWER_CONFIG = ConfigDict()
_LOWER_CONFIG.declare("x", ConfigValue(description="the squared quantity (Var or expression)"))
_LOWER_CONFIG.declare("s", ConfigValue(description="the bound: s >= x**2 (Var or expression)"))
_LOWER_CONFIG.declare("lo", ConfigValue(domain=float, description="lower bound of x"))
_LOWER_CONFIG.declare("hi", ConfigValue(domain=float, description="upper bound of x"))
_LOWER_CONFIG.declare("method", ConfigValue(
    default="tangent", domain=In(["tangent", "conic"]),
    description="'tangent': linear cuts, no binaries (HiGHS); 'conic': s >= x**2 itself (SCIP)",
))
_LOWER_CONFIG.declare("tangents", ConfigValue(
    default=DEFAULT_TANGENTS, domain=PositiveInt,
    description="number of tangent points on [lo, hi] (>= 2) for method 'tangent'",
))


def _tangent_rule(b: "SquareLowerBoundData", i: int):
    a = b.tangent_points[i]
    return b.s >= 2 * a * b.x - a * a


@declare_custom_block("SquareLowerBound", rule="build")
class SquareLowerBoundData(LibraryBlockData):
    """Lower bound ``s >= x**2`` for ``x`` in ``[lo, hi]``, exact or by tangent cuts.

    Options: ``x``, ``s``, ``lo``, ``hi``, ``method`` ("tangent" default or "conic"),
    ``tangents`` (n >= 2, default :data:`DEFAULT_TANGENTS` = 65).

    Method "conic" adds the convex quadratic constraint ``.square``: ``x**2 <= s`` (exact; SCIP,
    Gurobi, Ipopt; not HiGHS). Method "tangent" adds ``.cuts[i]``: ``s >= 2 a_i x - a_i**2`` at
    ``n`` equally spaced points ``a_i`` from ``lo`` to ``hi``: valid for every ``x``, and on
    ``[lo, hi]`` it under-approximates ``x**2`` by at most ``max_error = (h/2)**2``,
    ``h = (hi - lo) / (n - 1)``. No binaries either way.

    Records: ``method``, ``n_binaries`` (0), ``tangent_points`` (empty for "conic"),
    ``max_error`` (0.0 for "conic"), and ``x``, ``s`` as Expressions.
    Deliberately not added: ``lo <= x <= hi`` (the cuts stay valid outside, only looser).
    """

    CONFIG = _LOWER_CONFIG

    def build(self, *index: Any, **options: Any) -> None:
        """Add the quadratic constraint or the tangent cuts (keyword options: see ``CONFIG``)."""
        cfg = parse_options(self, self.CONFIG, options)
        _required(self, cfg, ("x", "s", "lo", "hi"))
        self.method = cfg.method
        self.n_binaries = 0
        self.x = Expression(expr=cfg.x)
        self.s = Expression(expr=cfg.s)
        if cfg.method == "conic":
            breakpoints(cfg.lo, cfg.hi, 2)  # validates the interval
            self.tangent_points = ()
            self.max_error = 0.0
            self.square = Constraint(expr=self.x**2 <= self.s)
            return
        self.tangent_points = tuple(float(a) for a in breakpoints(cfg.lo, cfg.hi, cfg.tangents))
        self.max_error = interpolation_error(cfg.lo, cfg.hi, cfg.tangents)
        self.cuts = Constraint(range(cfg.tangents), rule=_tangent_rule)
