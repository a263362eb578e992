"""The crank (paper Sec. 4, Eq. rotation and Eq. distanceDefMotor).

The motor node ``0`` turns on a circle around the crank centre ``c`` (a continuous variable, not a
node) by a constant step ``theta = 2*pi/T`` per sample, in a direction chosen by the binary ``g``
(``g = 1``: counter-clockwise, ``direction = +1``). With ``V^d = N_0^d - c`` (the crank rod,
Eq. distanceDefMotor) the block adds, exactly and linearly (big-M in the infinity norm)::

    |V^{d+1} - R(+theta) V^d| <= M (1 - g)        |V^{d+1} - R(-theta) V^d| <= M g

cyclically (sample ``T-1`` turns into sample ``0``), with ``M = 2B (1 + |cos theta| + |sin theta|)``
the largest value of ``|a - R b|_inf`` over ``a, b`` in ``[-2B, 2B]^2``. The rotation keeps
``|V^d|`` constant, so the square of the crank radius needs bounds at one sample only: the block
bounds it from above by piecewise-linear squares (Eq. upper) at sample ``0`` (``all_samples=False``,
the default) or at every sample, as ``radius_upper[d]``; :class:`~linkage_micp.blocks.min_length.MinLength`
then keeps the radius above ``Lmin``.

Binaries: 1 (``g``), plus ``ceil(log2(S - 1))`` per axis and bounded sample with ``sos="log"``.

``rotation=False`` (free timing, ``docs/timing.md``) keeps the crank centre, ``g`` and ``V`` and
drops the fixed steps; :class:`~linkage_micp.blocks.crank_order.CrankOrder` then orders the samples.
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

from pyomo.common.config import Bool, ConfigDict, ConfigValue, NonNegativeInt
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Binary, Block, Constraint, Expression, Reference, Var

from linkage_micp.blocks.base import LibraryBlockData, box_option, breakpoints_option, parse_options, set_value, sos_option
from linkage_micp.blocks.squares import SquareUpperPWL

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = ["CrankRotation", "CrankRotationData"]

AXES = (0, 1)


def _arm(b, d, a):
    return b.N[b.config.node, d, a] - b.c[a]


def _rotated(b, d, a, sign):
    theta = sign * 2 * math.pi / len(b.samples)
    cos, sin = math.cos(theta), math.sin(theta)
    if a == 0:
        return cos * b.V[d, 0] - sin * b.V[d, 1]
    return sin * b.V[d, 0] + cos * b.V[d, 1]


def _gap(b, d, a, sign):
    nxt = b.samples[(b.samples.index(d) + 1) % len(b.samples)]
    return b.V[nxt, a] - _rotated(b, d, a, sign)


def _ccw_upper(b, d, a):
    return _gap(b, d, a, 1) <= b.big_m * (1 - b.g)


def _ccw_lower(b, d, a):
    return _gap(b, d, a, 1) >= -b.big_m * (1 - b.g)


def _cw_upper(b, d, a):
    return _gap(b, d, a, -1) <= b.big_m * b.g


def _cw_lower(b, d, a):
    return _gap(b, d, a, -1) >= -b.big_m * b.g


def _square_rule(b, d, a):
    owner = b.parent_block()
    reach = 2 * owner.config.box
    b.pwl = SquareUpperPWL(x=owner.V[d, a], lo=-reach, hi=reach,
                           breakpoints=owner.config.breakpoints, method=owner.config.sos)


def _radius_upper(b, d):
    return b.squares[d, 0].pwl.upper + b.squares[d, 1].pwl.upper


@declare_custom_block(name="CrankRotation", rule="build")
class CrankRotationData(LibraryBlockData):
    """Eq. rotation: ``N_0^{d+1} - c = R(+-2 pi/T) (N_0^d - c)``, exact linear big-M.

    Usage: ``m.crank = CrankRotation(positions=m.mechanism.N, centre=m.mechanism.c, node=0, box=B,
    breakpoints=9, sos="log", all_samples=False, rotation=True)``. Components: ``c[a]`` (crank
    centre, in ``[-B, B]``; a Reference to ``centre`` when given, else a Var of its own),
    ``g`` (1 = counter-clockwise), ``V[d, a]`` (crank rod expression), ``big_m``, constraints
    ``ccw_*``, ``cw_*``, ``squares[d, a].pwl`` and ``radius_upper[d]`` (upper bound of
    ``|V^d|^2``) for the bounded samples.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("node", ConfigValue(default=0, domain=NonNegativeInt, description="the motor node"))
    CONFIG.declare("box", box_option("B: positions and crank centre in [-B, B]^2"))
    CONFIG.declare("breakpoints", breakpoints_option("S, breakpoints of the radius square"))
    CONFIG.declare("sos", sos_option("SOS2 encoding of the PWL weights"))
    CONFIG.declare("all_samples", ConfigValue(default=False, domain=Bool,
                                              description="bound the radius square at every sample"))
    CONFIG.declare("rotation", ConfigValue(default=True, domain=Bool,
                                           description="the fixed steps R(+-2 pi/T) between samples "
                                                       "(False: free timing)"))

    def build(self, *args, positions, centre=None, **options) -> None:
        self.config = cfg = parse_options(self, self.CONFIG, options)
        self.method = cfg.sos
        self.N = Reference(positions)
        self.samples = sorted({d for (i, d, _) in self.N.keys() if i == cfg.node})
        theta = 2 * math.pi / len(self.samples)
        self.big_m = 2 * cfg.box * (1 + abs(math.cos(theta)) + abs(math.sin(theta)))
        if centre is None:
            self.c = Var(AXES, bounds=(-cfg.box, cfg.box), initialize=0.0)
        else:
            self.c = Reference(centre)
        self.g = Var(within=Binary, initialize=1)
        self.V = Expression(self.samples, AXES, rule=_arm)
        if cfg.rotation:
            self.ccw_upper = Constraint(self.samples, AXES, rule=_ccw_upper)
            self.ccw_lower = Constraint(self.samples, AXES, rule=_ccw_lower)
            self.cw_upper = Constraint(self.samples, AXES, rule=_cw_upper)
            self.cw_lower = Constraint(self.samples, AXES, rule=_cw_lower)
        bounded = self.samples if cfg.all_samples else self.samples[:1]
        self.squares = Block(bounded, AXES, rule=_square_rule)
        self.radius_upper = Expression(bounded, rule=_radius_upper)

    def assign(self, start: Start) -> None:
        """The turning binary ``g`` of the start's direction, and the centre when it is the
        block's own (the squares' weights are assigned by their blocks)."""
        set_value(self.g, 1.0 if start.direction > 0 else 0.0)
        if not self.c.is_reference():
            for a in AXES:
                set_value(self.c[a], start.centre[a])

    @property
    def direction(self) -> int:
        """``+1`` (counter-clockwise) or ``-1`` at the current value of ``g``."""
        return 1 if (self.g.value or 0.0) > 0.5 else -1
