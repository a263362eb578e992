"""Constant rod lengths (paper Sec. 4, Eq. equidistant and Eq. upper).

A rod keeps its length over the cycle. With rod vectors ``D^d`` (one per sample), the block
introduces a squared length ``l`` per rod and sandwiches it at EVERY sample::

    |D^d|^2  <=  l  <=  PWL(D^d_x) + PWL(D^d_y)        for all d

where ``PWL`` is the piecewise-linear (chord) upper bound of a square over ``S`` breakpoints
(:class:`~linkage_micp.blocks.squares.SquareUpperPWL`, SOS2 weights) and the left inequality is
exact ("conic") or tangent cuts ("tangent"), :class:`~linkage_micp.blocks.squares.SquareLowerBound`.
Written with ``q^d_a >= (D^d_a)^2`` per component: ``q^d_x + q^d_y <= l`` and
``l <= PWL(D^d_x) + PWL(D^d_y)``.

This per-sample form is valid and strictly tighter than the paper's consecutive-sample form, and
it stops lengths from drifting around the cycle (needed at T = 10). With
``per_sample=False`` the block builds the paper's form instead: one ``l^d`` per sample, bounded by
the squares of samples ``d`` and ``d+1`` (cyclic), so lengths may drift around the cycle.

Rod vectors range over ``[-2B, 2B]`` (positions in ``[-B, B]``), and so do the breakpoints.
A rod of a node that is not movable has ``l <= 8B^2 * active = 0`` (pinned).

Binaries: ``ceil(log2(S - 1))`` per rod, sample and axis with ``method="log"``, none with
``"native"`` (SOS2 constraints instead).
"""

from __future__ import annotations

from pyomo.common.config import Bool, ConfigDict, ConfigValue, In, PositiveInt
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Block, Constraint, Reference, Var

from linkage_micp.blocks.base import LibraryBlockData, box_option, breakpoints_option, current, parse_options, set_value, sos_option
from linkage_micp.blocks.squares import DEFAULT_TANGENTS, SquareLowerBound, SquareUpperPWL

__all__ = ["Equidistance", "EquidistanceData"]

AXES = (0, 1)


def _square_rule(b, i, s, d, a):
    owner = b.parent_block()
    cfg = owner.config
    x = owner.D[i, s, d, a]
    reach = 2 * cfg.box
    b.pwl = SquareUpperPWL(x=x, lo=-reach, hi=reach, breakpoints=cfg.breakpoints, method=cfg.sos)
    b.lower = SquareLowerBound(x=x, s=owner.q[i, s, d, a], lo=-reach, hi=reach,
                               method=cfg.lower, tangents=cfg.tangents)


def _length(b, i, s, d):
    return b.l[i, s] if b.config.per_sample else b.l[i, s, d]


def _samples_of(b, d):
    """Samples whose squares bound the length indexed at ``d``: ``d`` itself (with per-sample
    lengths the one ``l`` of the rod is bounded at every ``d``), or ``d`` and ``d+1``."""
    if b.config.per_sample:
        return (d,)
    return (d, b.samples[(b.samples.index(d) + 1) % len(b.samples)])


def _lower_rule(b, i, s, d, k):
    e = _samples_of(b, d)[k]
    return b.q[i, s, e, 0] + b.q[i, s, e, 1] <= _length(b, i, s, d)


def _upper_rule(b, i, s, d, k):
    e = _samples_of(b, d)[k]
    return _length(b, i, s, d) <= b.squares[i, s, e, 0].pwl.upper + b.squares[i, s, e, 1].pwl.upper


def _inactive_rule(b, *index):
    return b.l[index] <= 8 * b.config.box**2 * b.switch[index[0]]


@declare_custom_block(name="Equidistance", rule="build")
class EquidistanceData(LibraryBlockData):
    """Eq. equidistant + Eq. upper: one squared length per rod, sandwiched at every sample.

    Usage: ``m.lengths = Equidistance(vectors=m.rods.D, active=m.state.movable, box=B,
    breakpoints=9, sos="log", lower="tangent", tangents=65, per_sample=True)``.
    ``vectors`` is indexed ``(i, s, d, a)`` (node, slot, sample, axis), ``active`` by node.
    Components: ``l`` (indexed ``(i, s)``, or ``(i, s, d)`` without per-sample lengths),
    ``q``, ``squares[i, s, d, a]`` (``.pwl``: SquareUpperPWL, ``.lower``: SquareLowerBound),
    constraints ``lower[i, s, d, k]``, ``upper[i, s, d, k]`` (``k`` over the bounding samples of
    ``d``: itself, and ``d+1`` without per-sample lengths) and ``inactive``.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("box", box_option("B: positions in [-B, B], rod vectors in [-2B, 2B]"))
    CONFIG.declare("breakpoints", breakpoints_option("S, breakpoints of the PWL upper bound"))
    CONFIG.declare("sos", sos_option("SOS2 encoding of the PWL weights"))
    CONFIG.declare("lower", ConfigValue(default="tangent", domain=In(["tangent", "conic"]),
                                        description="|D|^2 <= l as tangent cuts or a quadratic"))
    CONFIG.declare("tangents", ConfigValue(default=DEFAULT_TANGENTS, domain=PositiveInt,
                                           description="tangent cuts per square"))
    CONFIG.declare("per_sample", ConfigValue(default=True, domain=Bool,
                                             description="one length per rod bounded at every sample"))

    def build(self, *args, vectors, active, **options) -> None:
        self.config = cfg = parse_options(self, self.CONFIG, options)
        self.method = cfg.sos
        self.D = Reference(vectors)
        self.switch = Reference(active)
        keys = list(self.D.keys())
        self.rods = sorted({(i, s) for (i, s, _, _) in keys})
        self.samples = sorted({d for (_, _, d, _) in keys})
        reach = 2 * cfg.box
        self.q = Var(keys, bounds=(0, reach**2), initialize=0.0)
        self.squares = Block(keys, rule=_square_rule)
        index3 = [(i, s, d) for (i, s) in self.rods for d in self.samples]
        if cfg.per_sample:
            self.l = Var(self.rods, bounds=(0, 2 * reach**2), initialize=0.0)
            self.inactive = Constraint(self.rods, rule=_inactive_rule)
        else:
            self.l = Var(index3, bounds=(0, 2 * reach**2), initialize=0.0)
            self.inactive = Constraint(index3, rule=_inactive_rule)
        bounds = range(1 if cfg.per_sample else 2)
        self.lower = Constraint(index3, bounds, rule=_lower_rule)
        self.upper = Constraint(index3, bounds, rule=_upper_rule)

    def assign(self, start=None) -> None:
        """Squares ``q = D^2`` at the current rod vectors and each squared length ``l`` at the
        largest ``|D^d|^2`` of the samples that bound it (the PWL weights are their blocks')."""
        for key, var in self.q.items():
            set_value(var, current(self.D[key]) ** 2)
        for key, var in self.l.items():
            i, s = key[0], key[1]
            samples = self.samples if self.config.per_sample else _samples_of(self, key[2])
            set_value(var, max(current(self.q[i, s, d, 0]) + current(self.q[i, s, d, 1]) for d in samples))
