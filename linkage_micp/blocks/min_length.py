"""Minimum rod length (paper Sec. 4, Eq. miniLength).

A used rod must not be shorter than ``Lmin``: ``l >= Lmin^2 * active`` for each squared length
``l`` (a rod of a movable node, or the crank radius). Since ``l`` is bounded above by
piecewise-linear squares (Eq. upper), this non-convex constraint becomes a convex one in the
SOS2 weights. Binaries: none.
"""

from __future__ import annotations

from pyomo.common.config import ConfigDict, ConfigValue, NonNegativeFloat
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, Reference

from linkage_micp.blocks.base import LibraryBlockData, parse_options

__all__ = ["MinLength", "MinLengthData"]


def _node_of(index) -> object:
    return index[0] if isinstance(index, tuple) else index


def _min_rule(b, *index):
    key = index if len(index) > 1 else index[0]
    switch = b.switch[_node_of(key)] if b.component("switch") is not None else 1
    return b.lengths[key] >= b.config.min_length**2 * switch


@declare_custom_block(name="MinLength", rule="build")
class MinLengthData(LibraryBlockData):
    """Eq. miniLength: ``lengths[k] >= Lmin^2 * active[node(k)]`` for every index ``k``.

    Usage: ``m.min_rod = MinLength(lengths=m.lengths.l, active=m.state.movable, min_length=0.1)``;
    ``lengths`` holds squared lengths, its index starts with the node (``(i, s)`` or ``(i, s, d)``)
    and ``active`` is indexed by node; without ``active`` the bound always holds
    (``MinLength(lengths=m.crank.radius_upper, min_length=0.1)``). Components: ``lengths``,
    ``switch`` (references), ``bound``.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("min_length", ConfigValue(default=0.0, domain=NonNegativeFloat,
                                             description="Lmin, the shortest allowed length"))

    def build(self, *args, lengths, active=None, **options) -> None:
        self.config = parse_options(self, self.CONFIG, options)
        self.lengths = Reference(lengths)
        if active is not None:
            self.switch = Reference(active)
        self.bound = Constraint(list(self.lengths.keys()), rule=_min_rule)
