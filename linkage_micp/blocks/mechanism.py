"""The mechanism's variables, declared once for the MICP and the refinement (paper Sec. 4).

Both models of a linkage, the MICP of :func:`linkage_micp.model.build_model` (Eq. MICP) and the
refinement of :func:`linkage_micp.refine.build_refine_model` (Eq. NLP), carry one
:class:`Mechanism` block, ``model.mechanism``, with the same component names:

* ``N[i, d, a]``: axis ``a`` of node ``i`` at sample ``d`` (model units), in ``[-box, box]``;
* ``c[a]``: the crank centre; ``motor``, ``end_effector``: their node indices;
* ``U[i]``, ``F[i]``: node ``i`` is used, is a fixed pivot (Eq. state). Binaries in the MICP
  (``kinds=None``: the topology is the solver's choice); Params 1/0 in the refinement
  (``kinds`` given: the topology is fixed). ``movable[i] = U_i - F_i`` (0 for the motor);
* ``r``, ``L[rod]``: the crank radius and the rod lengths; Vars with ``rods`` given (refinement,
  exact), or expressions bound by :meth:`MechanismData.bind_lengths` to the lengths of the
  MICP's sector relaxation (:mod:`linkage_micp.blocks.rod_length`); ``rod_node[rod]`` is the
  node a rod drives (its switch is ``movable[rod_node[rod]]``);
* ``scale``, ``offset``: the normalization, a user-unit point ``p`` is ``(p - offset) / scale``.

A constraint written against these names holds in both models: a term ``M (1 - U_i)`` vanishes
where ``U_i`` is the Param 1, and a choice that is a binary in the MICP is a fixed variable in
the refinement (:attr:`MechanismData.topology_fixed`). E.g. the crank centre on the left of the
pivot ``p`` (user units), in either model::

    def _left(b):
        mech = b.model().mechanism
        return mech.c[0] <= (p[0] - mech.offset[0]) / mech.scale

    m.left = pyo.Constraint(rule=_left)

:class:`Start` is a MIP start in model units, which each block writes onto its own variables
(its ``assign(start)``; :func:`linkage_micp.extract.set_start`).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from pyomo.common.config import ConfigDict, ConfigValue, NonNegativeFloat, NonNegativeInt, PositiveFloat, PositiveInt
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Binary, Expression, Param, Var

from linkage_micp.blocks.base import LibraryBlockData, parse_options, set_value
from linkage_micp.errors import OptionsError

__all__ = ["Mechanism", "MechanismData", "Start", "CIRCLE_POINTS", "KINDS"]

AXES = (0, 1)
KINDS = ("motor", "fixed", "movable", "unused")
CIRCLE_POINTS = 32
"""Angles at which a model without an exact crank radius (the MICP) holds the crank circle:
the 32-gon through them leaves at most ``r (1 - cos(pi / 32))``, 0.5 % of the radius, unchecked,
which the refinement (exact radius) then closes."""


@dataclass(frozen=True)
class Start:
    """A MIP start in model units, for the blocks' ``assign(start)`` hooks.

    ``positions`` ``(T, K, 2)``: every node at every sample (unused nodes at 0); ``kinds[i]``
    one of :data:`KINDS` per model node; ``parents[i]``: the two parents of movable node ``i``;
    ``centre``, ``direction`` (+1 counter-clockwise), ``angles`` ``(T,)``: the crank.
    """

    positions: np.ndarray
    kinds: Mapping[int, str]
    parents: Mapping[int, tuple[int, int]]
    centre: np.ndarray
    direction: int
    angles: np.ndarray = field(default_factory=lambda: np.zeros(0))


def _at_least_three(value: object) -> int:
    count = int(value)  # type: ignore[call-overload]
    if count != value or count < 3:
        raise OptionsError(f"nodes must be an integer >= 3 (motor, a fixed pivot, end effector), got {value!r}")
    return count


def _box(value: object) -> float | None:
    return None if value is None else PositiveFloat(value)


def _kinds(value: object) -> tuple[str, ...] | None:
    if value is None:
        return None
    kinds = tuple(value)  # type: ignore[call-overload]
    if any(k not in KINDS for k in kinds):
        raise OptionsError(f"kinds must be a sequence of {KINDS}, got {value!r}")
    return kinds


def _movable(b, i):
    """``U_i - F_i``: 1 exactly when node ``i`` is used and movable (the motor never is)."""
    if i == b.motor:
        return 0
    return b.U[i] - b.F[i]


def _bound_length(b, *key):
    return b.bound_lengths[key]


@declare_custom_block(name="Mechanism", rule="build")
class MechanismData(LibraryBlockData):
    """The mechanism's variables (module docstring).

    Usage: ``m.mechanism = Mechanism(nodes=K, samples=T, box=B, scale=s, offset=(x, y))`` (MICP)
    or ``Mechanism(nodes=K, samples=T, kinds=[...], motor=m, end_effector=e, rods=[(p, i), ...],
    min_length=l)`` (refinement). ``record``: what it built.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("nodes", ConfigValue(domain=_at_least_three, description="K, the number of nodes"))
    CONFIG.declare("samples", ConfigValue(domain=PositiveInt, description="T, the number of samples"))
    CONFIG.declare("box", ConfigValue(default=1.5, domain=_box,
                                      description="B: positions and crank centre in [-B, B]^2 (None: unbounded)"))
    CONFIG.declare("kinds", ConfigValue(default=None, domain=_kinds,
                                        description="the fixed topology, one kind per node (None: binaries U, F)"))
    CONFIG.declare("motor", ConfigValue(default=0, domain=NonNegativeInt, description="the motor node"))
    CONFIG.declare("end_effector", ConfigValue(default=None, description="the end effector (default K-1)"))
    CONFIG.declare("rods", ConfigValue(default=None, description="(parent, node) keys of exact rod lengths L"))
    CONFIG.declare("min_length", ConfigValue(default=0.0, domain=NonNegativeFloat,
                                             description="lower bound of r and L (with rods)"))
    CONFIG.declare("scale", ConfigValue(default=1.0, domain=PositiveFloat, description="normalization scale"))
    CONFIG.declare("offset", ConfigValue(default=(0.0, 0.0), description="normalization offset (x, y)"))

    def build(self, *args, **options) -> None:
        self.config = cfg = parse_options(self, self.CONFIG, options)
        if cfg.nodes is None or cfg.samples is None:
            raise OptionsError(f"{self.name}: Mechanism needs nodes=K and samples=T")
        if cfg.kinds is not None and len(cfg.kinds) != cfg.nodes:
            raise OptionsError(f"{self.name}: kinds has {len(cfg.kinds)} entries for {cfg.nodes} nodes; "
                               "give one kind per node")
        self.motor = cfg.motor
        self.end_effector = cfg.nodes - 1 if cfg.end_effector is None else int(cfg.end_effector)
        self.scale, self.offset = float(cfg.scale), tuple(float(v) for v in cfg.offset)
        self.box = cfg.box
        nodes = range(cfg.nodes)
        self._declare_topology(nodes)
        self.movable = Expression(nodes, rule=_movable)
        bounds = (None, None) if cfg.box is None else (-cfg.box, cfg.box)
        self.N = Var(nodes, range(cfg.samples), AXES, bounds=bounds, initialize=0.0)
        self.c = Var(AXES, bounds=bounds, initialize=0.0)
        if cfg.rods is not None:
            rods = [tuple(rod) for rod in cfg.rods]
            self.r = Var(bounds=(cfg.min_length, None))
            self.L = Var(rods, bounds=(cfg.min_length, None))
            self.rod_node = {rod: rod[1] for rod in rods}

    def _declare_topology(self, nodes: range) -> None:
        """``U``, ``F``: binaries (motor and end effector pinned used and moving), or Params."""
        if self.config.kinds is not None:
            kinds = self.config.kinds
            self.U = Param(nodes, initialize={i: 0 if kinds[i] == "unused" else 1 for i in nodes})
            self.F = Param(nodes, initialize={i: 1 if kinds[i] == "fixed" else 0 for i in nodes})
            return
        self.U = Var(nodes, within=Binary)
        self.F = Var(nodes, within=Binary)
        for i in (self.motor, self.config.nodes - 1):
            self.U[i].fix(1)
            self.F[i].fix(0)

    @property
    def nodes(self) -> range:
        """The node indices ``0 .. K-1``."""
        return range(self.config.nodes)

    @property
    def samples(self) -> range:
        """The sample indices ``0 .. T-1``."""
        return range(self.config.samples)

    @property
    def topology_fixed(self) -> bool:
        """True when the topology is given (refinement): a choice is then fixed, not a binary."""
        return self.config.kinds is not None

    @property
    def exact_lengths(self) -> bool:
        """True when ``r`` and ``L`` are exact variables (refinement), not relaxed lengths."""
        return self.config.rods is not None

    def bind_lengths(self, radius, lengths: Mapping[tuple[int, int], object]) -> None:
        """Name the MICP's relaxed crank radius and rod lengths ``r`` and ``L[i, s]`` (node ``i``,
        slot ``s``), e.g. the ``L`` of :class:`~linkage_micp.blocks.rod_length.RodLengthSectors`."""
        if self.exact_lengths:
            raise OptionsError(f"{self.name}: the mechanism already declares exact lengths (rods=...)")
        self.bound_lengths = dict(lengths)
        self.r = Expression(expr=radius)
        self.L = Expression(list(self.bound_lengths), rule=_bound_length)
        self.rod_node = {key: key[0] for key in self.bound_lengths}

    def has_lengths(self) -> bool:
        """True when the model names its crank radius and rod lengths (``r``, ``L``)."""
        return self.component("L") is not None

    def arm(self, a: int):
        """Axis ``a`` of the crank rod at sample 0, ``N_motor^0 - c`` (linear)."""
        return self.N[self.motor, 0, a] - self.c[a]

    def circle_support(self, normal: Sequence[float], sign: int) -> list:
        """Expressions that stand for the extreme of ``n . p`` over the crank circle, the largest
        (``sign = +1``) or the smallest (``-1``): stating ``all <= b`` (``all >= b``) keeps the
        circle inside (beyond) the half-plane ``n . p <= b``.

        Exact lengths: ``[n . c + sign r]`` (``|n| = 1``). Otherwise (the MICP) the
        :data:`CIRCLE_POINTS` points ``c + R(phi_j) V^0`` of the circle, linear in ``c`` and the
        crank rod ``V^0`` (Eq. rotation): the circle's 32-gon."""
        centre = sum(float(normal[k]) * self.c[k] for k in AXES)
        if self.exact_lengths:
            return [centre + sign * self.r]
        vx, vy = self.arm(0), self.arm(1)
        out = []
        for j in range(CIRCLE_POINTS):
            cos, sin = math.cos(2 * math.pi * j / CIRCLE_POINTS), math.sin(2 * math.pi * j / CIRCLE_POINTS)
            out.append(centre + float(normal[0]) * (cos * vx - sin * vy) + float(normal[1]) * (sin * vx + cos * vy))
        return out

    def position(self, i: int, d: int = 0) -> tuple[float | None, float | None]:
        """Node ``i`` at sample ``d`` at the current values (None where unset)."""
        return self.N[i, d, 0].value, self.N[i, d, 1].value

    def to_unit(self, point: Sequence[float]) -> np.ndarray:
        """A user-unit point in model units, ``(p - offset) / scale``."""
        return (np.asarray(point, dtype=float) - np.asarray(self.offset)) / self.scale

    def assign(self, start: Start) -> None:
        """Write ``start``'s topology (MICP), poses and crank centre onto the block's variables."""
        if not self.topology_fixed:
            for i in self.nodes:
                kind = start.kinds.get(i, "unused")
                set_value(self.U[i], 0.0 if kind == "unused" else 1.0)
                set_value(self.F[i], 1.0 if kind == "fixed" else 0.0)
        for (i, d, a), var in self.N.items():
            set_value(var, start.positions[d, i, a])
        for a in AXES:
            set_value(self.c[a], start.centre[a])

