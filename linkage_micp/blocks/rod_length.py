"""Constant rod length by SO(2) sectors (beyond the paper; replaces Eq. equidistant + Eq. upper).

The paper keeps a rod's length constant by sandwiching one squared length between ``|D^d|^2``
and piecewise-linear upper bounds of the squares of the components (Eq. upper). That bound is off
by ``(h/2)^2`` per component, ``h = 4B / (S - 1)``: with ``B = 1.5``, ``S = 5`` a rod may shrink
to nothing at some samples, which lets a 3-node mechanism fake a four-bar's coupler curve.

This block uses the sector relaxation of SO(2) of Dai, Izatt and Tedrake ("Global inverse
kinematics via mixed-integer convex optimization", IJRR 2019) instead. The rod gets one length
``L`` (constant over the samples) and, at every sample ``d``, with ``x^d = sign * D^d``:

* outer, a regular polygon of ``P`` facets (linear, any MILP solver)::

      cos(2 pi k / P) x^d_x + sin(2 pi k / P) x^d_y <= L          k = 0..P-1

  so ``|x^d| <= L / cos(pi / P)``;
* inner: ``x^d`` lies in one of ``2M`` sectors of width ``w = pi / M`` (sector ``j`` holds the
  angles ``[j w, (j+1) w]``), chosen with ``ceil(log2(2M))`` binaries
  (:class:`~linkage_micp.blocks.sos.LogChoice`), and then its projection on the sector's bisector
  ``n_j`` (angle ``(j + 1/2) w``) is long enough::

      n_j . x^d  >=  L cos(w / 2)  -  big_m * gap_j

  with ``gap_j = 0`` exactly when sector ``j`` is chosen and the rod is active. With the outer
  polygon this confines ``x^d`` to the sector (a point of projection ``>= L cos(w/2)`` and norm
  ``<= L`` is within ``w/2`` of the bisector), so no cone constraints are needed.

Together ``L cos(w/2) <= |x^d| <= L / cos(pi/P)`` at every sample: the rod's length is constant
to the relative tolerances :func:`inner_error` ``= 1 - cos(w/2)`` (M = 8: 1.9 %, M = 16: 0.48 %)
and :func:`outer_error` ``= 1/cos(pi/P) - 1`` (P = 32: 0.48 %). Every mechanism whose rods keep
their length exactly is feasible (``L`` = its length, each sample in the sector holding it).

The polygon is linear on purpose: a second-order cone ``|x| <= L`` is ``x_x^2 + x_y^2 <= L^2``,
a non-convex quadratic as written that SCIP would only accept by detecting the cone, and HiGHS
not at all; 32 facets already beat the inner tolerance of M = 8.

Sharing binaries (option ``shared``): the sector cones of Eq. sectorFinal
(:class:`~linkage_micp.blocks.sectors.SectorCone`) already choose, per movable node and sample,
the sector of ``u = P1 - N = -D`` among ``2 M_c`` sectors. When ``M`` is a multiple ``f M_c``,
the block reuses that choice (``sign = -1``) and adds only ``ceil(log2 f)`` binaries per sample to
pick one of the ``f`` fine sectors inside the coarse one (none when ``M = M_c``).

Binaries per rod: ``ceil(log2(2M))`` per sample, or ``ceil(log2(M / M_c))`` with ``shared``.
Deliberately not added: anything tying the sectors of consecutive samples (a rod turns by any
angle between samples), and the minimum length for an inactive rod (``L <= L_max * active`` pins
it to 0 instead).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import TYPE_CHECKING, Any

from pyomo.common.config import ConfigDict, ConfigValue, In, NonNegativeFloat, PositiveFloat, PositiveInt
from pyomo.core.base.block import BlockData, declare_custom_block
from pyomo.environ import Constraint, Expression, Var, value

from linkage_micp.blocks.base import LibraryBlockData, current, label, parse_options
from linkage_micp.blocks.sos import LogChoice, LogChoiceData
from linkage_micp.errors import OptionsError

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = ["RodLengthSectors", "RodLengthSectorsData", "inner_error", "outer_error"]

AXES = (0, 1)


def inner_error(sectors: int) -> float:
    """``1 - cos(pi / (2M))``: how much shorter than ``L`` a rod may get with ``2M`` sectors."""
    return 1.0 - math.cos(math.pi / (2 * sectors))


def outer_error(facets: int) -> float:
    """``1 / cos(pi / P) - 1``: how much longer than ``L`` a rod may get with a ``P``-gon."""
    return 1.0 / math.cos(math.pi / facets) - 1.0


def _direction(angle: float) -> tuple[float, float]:
    """``(cos, sin)`` with round-off below 1e-15 snapped to 0 (clean LP coefficients)."""
    c, s = math.cos(angle), math.sin(angle)
    return (0.0 if abs(c) < 1e-15 else c, 0.0 if abs(s) < 1e-15 else s)


def _projection(b: "RodLengthSectorsData", d, n: tuple[float, float]):
    return sum(c * b.x[d, a] for c, a in zip(n, AXES) if c != 0.0)


def _outer_rule(b: "RodLengthSectorsData", d, k):
    return _projection(b, d, _direction(2 * math.pi * k / b.facets)) <= b.L


def _gap(b: "RodLengthSectorsData", d, j: int):
    """0 when fine sector ``j`` is chosen at sample ``d`` and the rod is active, else >= 1."""
    fine = b.choice[d]
    if b.coarse is None:
        return fine.indicator_gap(j) + (1 - b.switch)
    return b.coarse[d].indicator_gap(j // b.refine) + fine.indicator_gap(j % b.refine) + (1 - b.switch)


def _inner_rule(b: "RodLengthSectorsData", d, j):
    n = _direction((j + 0.5) * b.sector_width)
    return _projection(b, d, n) >= b.L * math.cos(b.sector_width / 2) - b.big_m * _gap(b, d, j)


def _limit_rule(b: "RodLengthSectorsData"):
    return b.L <= b.longest * b.switch


def _shortest_rule(b: "RodLengthSectorsData"):
    if b.min_length == 0:
        return Constraint.Skip
    return b.L >= b.min_length * b.switch


_CONFIG = ConfigDict()
_CONFIG.declare("vectors", ConfigValue(
    description="the rod vector at each sample: a mapping sample -> (x, y) (Vars / linear "
                "expressions) or a sequence of pairs (sample = position)",
))
_CONFIG.declare("sign", ConfigValue(
    default=1, domain=In([1, -1]),
    description="the sectors hold sign * vector (-1 to share the sectors of u = -D)",
))
_CONFIG.declare("sectors", ConfigValue(
    default=8, domain=PositiveInt,
    description="M: 2M sectors of width pi/M; length tolerance 1 - cos(pi/(2M)); M >= 2",
))
_CONFIG.declare("facets", ConfigValue(
    default=32, domain=PositiveInt,
    description="P: facets of the outer polygon |x| <= L; tolerance 1/cos(pi/P) - 1; P >= 4",
))
_CONFIG.declare("bound", ConfigValue(
    domain=PositiveFloat, description="R with |x|, |y| <= R for every vector (required)",
))
_CONFIG.declare("min_length", ConfigValue(
    default=0.0, domain=NonNegativeFloat, description="Lmin: L >= Lmin when active (Eq. miniLength)",
))
_CONFIG.declare("active", ConfigValue(
    default=1, description="1, or a binary / expression; L = 0 and no sector when it is 0",
))
_CONFIG.declare("shared", ConfigValue(
    default=None,
    description="mapping sample -> LogChoice over 2 M_c sectors of sign * vector, M a multiple "
                "of M_c (e.g. SectorCone.choice); default: own choices",
))


def _vectors(block: BlockData, given: Any) -> dict:
    pairs = dict(given) if isinstance(given, Mapping) else dict(enumerate(given))
    if not pairs or any(len(tuple(p)) != 2 for p in pairs.values()):
        raise OptionsError(f"{label(block)}: option 'vectors' must give one (x, y) pair per sample, "
                           f"got {given!r}")
    return {d: tuple(p) for d, p in pairs.items()}


def _coarse(block: "RodLengthSectorsData", shared: Any) -> tuple[dict | None, int]:
    """The shared coarse choices (checked) and the refinement factor ``M / M_c``."""
    if shared is None:
        return None, 1
    choices = dict(shared)
    if set(choices) != set(block.samples) or not all(isinstance(c, LogChoiceData) for c in choices.values()):
        raise OptionsError(f"{label(block)}: option 'shared' must map every sample {block.samples} to "
                           f"a LogChoice block, got keys {sorted(choices)}")
    counts = {c.n for c in choices.values()}
    n = counts.pop()
    if counts or n % 2 or (2 * block.sectors) % n:
        raise OptionsError(f"{label(block)}: option 'shared' chooses among {n} sectors; sectors={block.sectors} "
                           f"needs a number of sectors that divides {2 * block.sectors}; pick sectors "
                           "as a multiple of the shared choice's M or drop 'shared'")
    return choices, 2 * block.sectors // n


@declare_custom_block("RodLengthSectors", rule="build")
class RodLengthSectorsData(LibraryBlockData):
    """A rod of constant length ``L`` over the samples, by sectors (see the module docstring).

    Options: ``vectors``, ``sign`` (1), ``sectors`` (M = 8), ``facets`` (P = 32), ``bound``
    (required), ``min_length`` (0), ``active`` (1), ``shared`` (None). Usage::

        m.rod = RodLengthSectors(vectors={d: (m.dx[d], m.dy[d]) for d in m.T}, bound=3.0,
                                 sectors=16, min_length=0.1, active=m.used)

    Components: ``L`` (the length, in ``[0, sqrt(2) R]``), ``x[d, a]`` (``sign * vector``),
    ``choice[d]`` (LogChoice over the 2M sectors, or over the ``M / M_c`` fine sectors of the
    shared coarse one), constraints ``outer[d, k]``, ``inner[d, j]``, ``limit``
    (``L <= sqrt(2) R * active``), ``shortest`` (``L >= Lmin * active``, absent for Lmin = 0).

    Records: ``samples``, ``sign``, ``sectors``, ``facets``, ``sector_width`` (pi/M),
    ``refine`` (M / M_c, 1 without sharing), ``coarse`` (the shared choices or None),
    ``inner_error``, ``outer_error``, ``big_m``, ``n_binaries`` (binaries the block created).
    """

    CONFIG = _CONFIG

    def build(self, *index: Any, **options: Any) -> None:
        """Add the length, the sector choices and the constraints (options: see ``CONFIG``)."""
        cfg = parse_options(self, self.CONFIG, options)
        if cfg.vectors is None or cfg.bound is None:
            raise OptionsError(f"{label(self)}: options 'vectors' and 'bound' are required")
        if cfg.sectors < 2 or cfg.facets < 4:
            raise OptionsError(f"{label(self)}: need sectors >= 2 and facets >= 4, got sectors="
                               f"{cfg.sectors}, facets={cfg.facets}")
        given = _vectors(self, cfg.vectors)
        self.samples = sorted(given)
        self.sign, self.sectors, self.facets = cfg.sign, cfg.sectors, cfg.facets
        self.sector_width = math.pi / cfg.sectors
        self.inner_error, self.outer_error = inner_error(cfg.sectors), outer_error(cfg.facets)
        self.coarse, self.refine = _coarse(self, cfg.shared)
        self.longest = math.sqrt(2) * cfg.bound
        self.min_length = cfg.min_length
        if self.min_length > self.longest:
            raise OptionsError(f"{label(self)}: min_length={self.min_length} exceeds the longest vector "
                               f"sqrt(2) * bound = {self.longest:.6g}; lower min_length or raise bound")
        n_choices = 2 * cfg.sectors if self.coarse is None else self.refine
        self.big_m = self.longest * math.cos(self.sector_width / 2) + math.sqrt(2) * cfg.bound
        self.switch = Expression(expr=cfg.active)
        self.L = Var(bounds=(0, self.longest), initialize=0.0)
        self.x = Expression(self.samples, AXES,
                            initialize={(d, a): cfg.sign * given[d][a] for d in self.samples for a in AXES})
        self.choice = LogChoice(self.samples, n=n_choices)
        self.n_binaries = sum(c.n_binaries for c in self.choice.values())
        self.outer = Constraint(self.samples, range(cfg.facets), rule=_outer_rule)
        self.inner = Constraint(self.samples, range(2 * cfg.sectors), rule=_inner_rule)
        self.limit = Constraint(rule=_limit_rule)
        self.shortest = Constraint(rule=_shortest_rule)

    def sector_of(self, d) -> int:
        """The fine sector chosen at sample ``d`` by the current (rounded) binaries."""
        fine = self.choice[d].selected()
        return fine if self.coarse is None else self.coarse[d].selected() * self.refine + fine

    def assign(self, start: Start | None = None) -> None:
        """A start's length: ``L = |x|`` at the first sample's current vector
        (:meth:`assign_length`)."""
        self.assign_length(math.hypot(*(current(self.x[self.samples[0], a]) for a in AXES)))

    def assign_length(self, length: float) -> None:
        """Set ``L`` and the block's own binaries for a start: at each sample the fine sector
        (inside the shared coarse sector, whose binaries must be set already) whose bisector is
        closest to the current vector. Fixed variables are left alone."""
        if not self.L.fixed:
            self.L.set_value(float(length), skip_validation=True)
        for d in self.samples:
            x = [value(self.x[d, a], exception=False) or 0.0 for a in AXES]
            allowed = range(2 * self.sectors)
            if self.coarse is not None:
                first = self.coarse[d].selected() * self.refine
                allowed = range(first, first + self.refine)
            best = max(allowed, key=lambda j: sum(c * v for c, v in
                                                   zip(_direction((j + 0.5) * self.sector_width), x)))
            pick = best if self.coarse is None else best % self.refine
            for z, bit in zip(self.choice[d].binaries, self.choice[d].codes[pick]):
                if not z.fixed:
                    z.set_value(float(bit), skip_validation=True)
