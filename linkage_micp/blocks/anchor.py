"""Anchor cuts: the error bounds of what the end effector hangs from (beyond the paper).

:mod:`linkage_micp.anchor_bounds` proves, for a target, that every linkage whose end effector
``E`` hangs from a fixed node has squared error at least ``fixed_anchor`` (its path is a circle),
and every one whose ``E`` hangs from the motor node at least ``crank_pin``. This block adds both
to an MICP as linear cuts on the modelled error ``fit`` (Eq. MICP) and the connections of ``E``
(Eq. connectivity)::

    fit >= fixed_anchor * (C[E, j] + F_j - 1)      for every candidate parent j >= 1
    fit >= crank_pin * C[E, 0]

Each right-hand side is the bound when the parent is chosen (and fixed) and at most 0 otherwise,
so the cuts remove no linkage: an exact linkage's squared error is at least the bound of its
class. They remove what the relaxation admits and no linkage can do: a 3-node "mechanism" that
fits a curve which is not a circle (its rods shrink between samples).

Small linkages have no choice of anchor. With 3 nodes the third node is fixed (a movable node needs
two used parents below it) and the end effector hangs from it; with 4 nodes the end effector
hangs from a fixed node or, if not, from the motor node (its parents are the motor and a movable
node hung from the motor and the fixed node: a four-bar's coupler point). So, with ``n =
sum_i U_i`` the number of used nodes (Eq. state), the cuts also hold in the count::

    fit >= fixed_anchor * (4 - n)
    fit >= min(fixed_anchor / 2, crank_pin) * (5 - n)       (when crank_pin > 0)

which are the bound at ``n = 3`` (resp. ``n = 4``), at most the bound at 3 nodes for the second,
and at most 0 for more nodes. Their strength is in the LP relaxation: a fractional node count
between 3 and 4 already pays ``fixed_anchor * (4 - n)``, so with ``fixed_anchor > w`` the root
bound is ``4 w``, where the connection cuts need the branching on ``C`` and ``F`` first.

Binaries: none.
"""

from __future__ import annotations

from pyomo.common.config import ConfigDict, ConfigValue, NonNegativeFloat, NonNegativeInt
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, Expression, Reference

from linkage_micp.blocks.base import LibraryBlockData, parse_options
from linkage_micp.errors import OptionsError

__all__ = ["EndEffectorAnchorCuts", "EndEffectorAnchorCutsData"]


def _fixed_rule(b, j):
    if b.config.fixed_anchor == 0:
        return Constraint.Skip
    return b.fit >= b.config.fixed_anchor * (b.C[b.config.node, j] + b.F[j] - 1)


def _count_rule(b, nodes):
    """``fit >= bound * (nodes + 1 - n)``: the bound of every linkage of at most ``nodes``."""
    bound = b.config.fixed_anchor if nodes == 3 else min(b.config.fixed_anchor / 2, b.config.crank_pin)
    if bound == 0:
        return Constraint.Skip
    return b.fit >= bound * (nodes + 1 - sum(b.U[i] for i in b.U))


def _crank_pin_rule(b):
    if b.config.crank_pin == 0:
        return Constraint.Skip
    return b.fit >= b.config.crank_pin * b.C[b.config.node, 0]


@declare_custom_block(name="EndEffectorAnchorCuts", rule="build")
class EndEffectorAnchorCutsData(LibraryBlockData):
    """The anchor cuts of the module docstring.

    Usage: ``m.anchor = EndEffectorAnchorCuts(fit=m.objective.fit, connection=m.connectivity.C,
    fixed=m.state.F, used=m.state.U, node=K-1, fixed_anchor=0.18, crank_pin=0.0)``.
    ``connection`` is indexed ``(i, j)`` with ``j < i``
    (:class:`~linkage_micp.blocks.connectivity.Connectivity`'s ``C``), ``fixed`` and ``used`` by
    node (``used`` optional: without it, no count cuts). Components: ``fit`` (the error
    expression), ``C``, ``F``, ``U`` (references), constraints ``fixed_parent[j]``,
    ``crank_pin_parent`` and ``count[3]``, ``count[4]`` (each absent for a bound of 0).
    """

    CONFIG = ConfigDict()
    CONFIG.declare("node", ConfigValue(domain=NonNegativeInt, description="the end-effector node E"))
    CONFIG.declare("fixed_anchor", ConfigValue(default=0.0, domain=NonNegativeFloat,
                                               description="error bound of an end effector hung from a fixed node"))
    CONFIG.declare("crank_pin", ConfigValue(default=0.0, domain=NonNegativeFloat,
                                            description="error bound of an end effector hung from the motor node"))

    def build(self, *args, fit, connection, fixed, used=None, **options) -> None:
        self.config = cfg = parse_options(self, self.CONFIG, options)
        self.C = Reference(connection)
        self.F = Reference(fixed)
        if cfg.node is None or (cfg.node, 0) not in self.C:
            raise OptionsError(f"{self.name}: option 'node' must be a node with candidate parents in "
                               f"'connection', got node={cfg.node!r}")
        self.fit = Expression(expr=fit)
        self.fixed_parent = Constraint(range(1, cfg.node), rule=_fixed_rule)
        self.crank_pin_parent = Constraint(rule=_crank_pin_rule)
        if used is not None:
            self.U = Reference(used)
            self.count = Constraint([3, 4], rule=_count_rule)
