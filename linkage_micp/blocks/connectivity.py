"""Connectivity of the MICP (paper Sec. 4, Eq. connectivity): the two parents of each movable node.

The paper writes ``C_ij`` (node ``j`` is a parent of node ``i``, ``j < i``) with an SOS1 structure.
Here each movable node ``i`` has two *parent slots* ``s in {0, 1}``, each choosing one earlier node
with plain binaries ``P[i, s, j]``:

* ``sum_j P[i, s, j] = U_i - F_i``: a used movable node fills both slots, a fixed or unused node
  none;
* ``P[i, 0, j] + P[i, 1, j] <= U_j``: the two parents are distinct and used;
* ``sum_j j P[i, 1, j] - sum_j j P[i, 0, j] >= U_i - F_i``: slot 0 holds the lower-numbered parent
  (symmetry breaking without big-M; it also fixes which rod is "first" for the orientation sign);
* node 1 has a single earlier node, so it cannot be movable: ``U_1 = F_1``.

``C[i, j] = P[i, 0, j] + P[i, 1, j]`` is exposed as an expression for the flow blocks.

Why plain binaries rather than a logarithmic "choose one of ``i``" per slot: the rod vectors of
``distance.py`` need an indicator per candidate parent anyway (``D = N_i - N_j`` when ``j`` is
chosen), and with ``K <= 8`` nodes a log code would save at most 2 binaries per slot while adding
the disaggregation. The slots make the rod vectors of a node two fixed variables, which is what
the sector block (Eq. sectorFinal) needs.

Binaries: ``sum_{i=2}^{K-1} 2 i = K(K-1) - 2``.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pyomo.common.config import ConfigDict, ConfigValue
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Binary, Constraint, Expression, Reference, Var

from linkage_micp.blocks.base import LibraryBlockData, set_value

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = ["Connectivity", "ConnectivityData"]

SLOTS = (0, 1)


def _candidates(count: int) -> list[tuple[int, int, int]]:
    return [(i, s, j) for i in range(2, count) for s in SLOTS for j in range(i)]


def _edges(count: int) -> list[tuple[int, int]]:
    return [(i, j) for i in range(2, count) for j in range(i)]


def _movable(b, i):
    return b.U[i] - b.F[i] if i > 0 else 0


def _connection(b, i, j):
    return b.P[i, 0, j] + b.P[i, 1, j]


def _slot_choice(b, i, s):
    return sum(b.P[i, s, j] for j in range(i)) == _movable(b, i)


def _distinct_used(b, i, j):
    return b.P[i, 0, j] + b.P[i, 1, j] <= b.U[j]


def _slot_order(b, i):
    first = sum(j * b.P[i, 0, j] for j in range(i))
    second = sum(j * b.P[i, 1, j] for j in range(i))
    return second - first >= _movable(b, i)


def _node1_static(b):
    return b.U[1] == b.F[1]


@declare_custom_block(name="Connectivity", rule="build")
class ConnectivityData(LibraryBlockData):
    """Eq. connectivity: parent-slot binaries ``P[i, s, j]`` and connections ``C[i, j]``.

    Usage: ``m.conn = Connectivity(used=m.state.U, fixed=m.state.F)``; the node count is the
    length of ``used``. Components: ``U``, ``F`` (references), ``P``, ``C``, constraints
    ``slot_choice``, ``distinct_used``, ``slot_order``, ``node1_static``.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("used", ConfigValue(default=None, description="U: the used binaries per node (Eq. state)"))
    CONFIG.declare("fixed", ConfigValue(default=None, description="F: the fixed binaries per node (Eq. state)"))

    def build(self, *args, **options) -> None:
        cfg = self.options(options, "used", "fixed")
        self.U = Reference(cfg.used)
        self.F = Reference(cfg.fixed)
        count = len(self.U)
        self.node_count = count
        self.P = Var(_candidates(count), within=Binary, initialize=0)
        self.C = Expression(_edges(count), rule=_connection)
        self.slot_choice = Constraint(range(2, count), SLOTS, rule=_slot_choice)
        self.distinct_used = Constraint(_edges(count), rule=_distinct_used)
        self.slot_order = Constraint(range(2, count), rule=_slot_order)
        self.node1_static = Constraint(rule=_node1_static)

    def assign(self, start: Start) -> None:
        """The start's parents: ``P[i, s, j] = 1`` exactly for parent ``j`` in slot ``s``."""
        for (i, s, j), var in self.P.items():
            pair = start.parents.get(i)
            set_value(var, 1.0 if pair is not None and pair[s] == j else 0.0)

    def parents_of(self, i: int) -> tuple[int, int] | None:
        """The two parents chosen for node ``i`` at the current values (``None`` if none)."""
        if i < 2:
            return None
        chosen = [max(range(i), key=lambda j: self.P[i, s, j].value or 0.0) for s in SLOTS]
        if any((self.P[i, s, chosen[s]].value or 0.0) < 0.5 for s in SLOTS):
            return None
        return chosen[0], chosen[1]
