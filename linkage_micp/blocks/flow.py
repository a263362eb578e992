"""Network flows of the MICP (paper Sec. 4, Eq. balance and Eq. balance2).

Both blocks route continuous flow along the chosen rods, from parent ``j`` to child ``i``
(``C[i, j] = 1``), with capacity ``(K-1) C[i, j]``. The parent graph is acyclic (parents come
first), so a flow that leaves a node must reach a node without children.

* :class:`InfluenceFlow` (Eq. balance): every used node other than the end effector sends one unit,
  ``out - in = U_n``; the only node that may absorb flow is the end effector ``K-1``. Hence every
  used node influences the end effector: no wasted structure.
* :class:`MotorFlow` (Eq. balance2): the motor is the only source; every movable node absorbs one
  unit, ``in - out = U_n - F_n``, and no flow leaves a fixed node (``g[i, j] <= (K-1)(1 - F_j)``).
  Hence every movable node is driven by the motor through movable nodes (no rigid sub-structure
  hanging on fixed pivots only).

Binaries: none (flows are continuous).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable, Mapping
from typing import TYPE_CHECKING

from pyomo.common.config import ConfigDict, ConfigValue
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, NonNegativeReals, Reference, Var

from linkage_micp.blocks.base import LibraryBlockData, set_value

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = ["InfluenceFlow", "InfluenceFlowData", "MotorFlow", "MotorFlowData"]


def _children(b, n):
    return [i for (i, j) in b.edges if j == n]


def _parents(b, n):
    return [j for (i, j) in b.edges if i == n]


def _capacity(b, i, j):
    return b.f[i, j] <= (b.node_count - 1) * b.C[i, j]


def _influence_balance(b, n):
    out = sum(b.f[i, n] for i in _children(b, n))
    inflow = sum(b.f[n, j] for j in _parents(b, n))
    return out - inflow == b.U[n]


def _not_from_fixed(b, i, j):
    return b.f[i, j] <= (b.node_count - 1) * (1 - b.F[j])


def _motor_balance(b, n):
    inflow = sum(b.f[n, j] for j in _parents(b, n))
    out = sum(b.f[i, n] for i in _children(b, n))
    return inflow - out == b.U[n] - b.F[n]


def _route(edges: Mapping[int, list[int]], start: int, goal: Callable[[int], bool]) -> list[int] | None:
    """A path from ``start`` to a node where ``goal(node)`` holds, along ``edges`` (BFS)."""
    previous, queue = {start: None}, deque([start])
    while queue:
        node = queue.popleft()
        if goal(node):
            path = [node]
            while previous[path[-1]] is not None:
                path.append(previous[path[-1]])
            return path[::-1]
        for nxt in edges.get(node, []):
            if nxt not in previous:
                previous[nxt] = node
                queue.append(nxt)
    return None


def _child_lists(parents: Mapping[int, tuple[int, int]]) -> dict[int, list[int]]:
    children: dict[int, list[int]] = {}
    for i, pair in parents.items():
        for j in pair:
            children.setdefault(j, []).append(i)
    return children


class _FlowData(LibraryBlockData):
    """Shared wiring: references to ``U``, ``F``, ``C`` and flow variables ``f[i, j]``."""

    CONFIG = ConfigDict()
    CONFIG.declare("used", ConfigValue(default=None, description="U: the used binaries per node (Eq. state)"))
    CONFIG.declare("fixed", ConfigValue(default=None, description="F: the fixed binaries per node (Eq. state)"))
    CONFIG.declare("connection", ConfigValue(default=None, description="C[i, j]: node j is a parent of i"))

    def _wire(self, options) -> None:
        cfg = self.options(options, "used", "fixed", "connection")
        self.U = Reference(cfg.used)
        self.F = Reference(cfg.fixed)
        self.C = Reference(cfg.connection)
        self.node_count = len(self.U)
        self.edges = list(self.C.keys())
        self.f = Var(self.edges, within=NonNegativeReals, bounds=(0, self.node_count - 1), initialize=0.0)
        self.capacity = Constraint(self.edges, rule=_capacity)

    def _assign_routes(self, edges: Mapping[int, list[int]], routes) -> None:
        """One unit along each ``(source, goal)`` route of ``routes``; the flows are left as they
        are when a route does not exist (the start then breaks the balance)."""
        flows = {key: 0.0 for key in self.f}
        for source, goal in routes:
            path = _route(edges, source, goal)
            if path is None:
                return
            for j, i in zip(path, path[1:]):
                flows[i, j] += 1.0
        for key, amount in flows.items():
            set_value(self.f[key], amount)


@declare_custom_block(name="InfluenceFlow", rule="build")
class InfluenceFlowData(_FlowData):
    """Eq. balance: every used node reaches the end effector ``K-1`` along chosen rods.

    Usage: ``m.influence = InfluenceFlow(used=m.state.U, fixed=m.state.F, connection=m.conn.C)``.
    """

    def build(self, *args, **options) -> None:
        self._wire(options)
        self.balance = Constraint(range(self.node_count - 1), rule=_influence_balance)

    def assign(self, start: Start) -> None:
        """One unit from every used node of the start down to the end effector."""
        end = self.node_count - 1
        self._assign_routes(_child_lists(start.parents), [(n, lambda x: x == end) for n in start.kinds])


@declare_custom_block(name="MotorFlow", rule="build")
class MotorFlowData(_FlowData):
    """Eq. balance2: every movable node is reached from the motor ``0`` through movable nodes.

    Usage: ``m.drive = MotorFlow(used=m.state.U, fixed=m.state.F, connection=m.conn.C)``.
    """

    def build(self, *args, **options) -> None:
        self._wire(options)
        self.not_from_fixed = Constraint(self.edges, rule=_not_from_fixed)
        self.balance = Constraint(range(1, self.node_count), rule=_motor_balance)

    def assign(self, start: Start) -> None:
        """One unit from the motor to every movable node of the start, through movable nodes."""
        kinds = start.kinds
        driving = {j: kids for j, kids in _child_lists(start.parents).items() if kinds.get(j) != "fixed"}
        movable = [n for n, kind in kinds.items() if kind == "movable"]
        self._assign_routes(driving, [(0, lambda x, n=n: x == n) for n in movable])
