"""The objective of the MICP (paper Sec. 4, Eq. MICP).

    minimize   sum_d |N_E^d - target_d|^2  +  w * sum_i U_i

the squared trajectory error of the end effector ``E`` at the ``T`` samples plus a cost ``w`` per
used node (``w > 0`` is decisive for speed: an incumbent with ``n`` nodes prunes every branch
with more nodes). With the error ``e[d, a] = N_E^d_a - target_d_a``:

* ``lower="conic"``: epigraph variables with the convex quadratic constraints
  ``s[d, a] >= e[d, a]^2``, exact at the optimum (SCIP, Gurobi). The objective itself stays
  linear (``sum s``): SCIP's LP reader turns a quadratic objective into an extra column.
* ``lower="tangent"``: the same epigraph variables, bounded by tangent cuts
  ``s >= 2 a e - a^2``: a valid lower bound of the true objective that any MILP solver (HiGHS)
  takes; :meth:`TrajectoryObjectiveData.exact_fit` gives the exact squares afterwards.

The tangent points are geometric (:func:`objective_tangent_points`), not equally spaced: the
node cost ``w`` must dominate the cut error, or a mechanism with fewer nodes and a poor fit wins on
the lower bound. Measured on a four-bar target (K = 4, T = 8, w = 1e-3): 65 equally spaced cuts
let a 3-node mechanism with exact error 0.004 score 0.0005 and beat the exact four-bar; the
geometric points bound the error relatively (about 2% of ``e^2`` with 65 points) and absolutely
(``(a_min/2)^2`` near 0).

Binaries: none.
"""

from __future__ import annotations

import numpy as np
from pyomo.common.config import ConfigDict, ConfigValue, In, NonNegativeFloat, NonNegativeInt, PositiveInt
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, Expression, NonNegativeReals, Objective, Reference, Var, minimize, value

from linkage_micp.blocks.base import LibraryBlockData, box_option, current, parse_options, set_value
from linkage_micp.blocks.squares import DEFAULT_TANGENTS
from linkage_micp.errors import OptionsError

__all__ = ["TrajectoryObjective", "TrajectoryObjectiveData", "objective_tangent_points"]

AXES = (0, 1)
SMALLEST_TANGENT = 1e-3
"""Smallest nonzero tangent point of the objective's cuts (normalized units)."""


def _error_bounds(b, d, a):
    t = b.target[d][a]
    return (-b.config.box - t, b.config.box - t)


def _error_def(b, d, a):
    return b.e[d, a] == b.N[b.config.node, d, a] - b.target[d][a]


def objective_tangent_points(reach: float, count: int, smallest: float = SMALLEST_TANGENT) -> tuple[float, ...]:
    """``count`` tangent points on ``[-reach, reach]``: 0 and ``+-`` a geometric sequence from
    ``smallest`` to ``reach`` (relative cut error ``((rho - 1)/2)^2`` for ratio ``rho``)."""
    side = max((count - 1) // 2, 1)
    ratio = (reach / smallest) ** (1.0 / max(side - 1, 1))
    positive = [smallest * ratio**k for k in range(side)]
    return tuple(sorted({0.0, *positive, *(-p for p in positive)}))


def _square(b, d, a):
    return b.e[d, a] ** 2 <= b.s[d, a]


def _cut(b, d, a, k):
    point = b.tangent_points[k]
    return b.s[d, a] >= 2 * point * b.e[d, a] - point**2


@declare_custom_block(name="TrajectoryObjective", rule="build")
class TrajectoryObjectiveData(LibraryBlockData):
    """Eq. MICP objective: squared end-effector error at the samples + ``w`` per used node.

    Usage: ``m.objective = TrajectoryObjective(positions=m.state.N, used=m.state.U,
    target=target_unit, node=K-1, weight=1e-3, lower="tangent", box=B)``; ``target`` is a
    ``(T, 2)`` array in the units of ``positions``. Components: ``e[d, a]`` (error),
    ``fit`` (the modelled squared error: exact for "conic", tangent lower bound for "outer"),
    ``node_cost``, ``obj`` (the Objective), and for "outer" ``s[d, a]``, ``tangent_points``,
    ``cuts[d, a, k]``.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("node", ConfigValue(domain=NonNegativeInt, description="the end-effector node"))
    CONFIG.declare("weight", ConfigValue(default=1e-3, domain=NonNegativeFloat,
                                         description="w, the cost of a used node"))
    CONFIG.declare("lower", ConfigValue(default="tangent", domain=In(["tangent", "conic"]),
                                        description="s >= e^2 as tangent cuts (any MILP solver) or a "
                                                    "quadratic (SCIP); the spelling of Equidistance"))
    CONFIG.declare("tangents", ConfigValue(default=DEFAULT_TANGENTS, domain=PositiveInt,
                                           description="tangent cuts per error component"))
    CONFIG.declare("box", box_option("B: positions in [-B, B]^2"))

    def build(self, *args, positions, used, target, **options) -> None:
        self.config = cfg = parse_options(self, self.CONFIG, options)
        self.method = cfg.lower
        self.N = Reference(positions)
        self.U = Reference(used)
        array = np.asarray(target, dtype=float)
        samples = sorted({d for (_, d, _) in self.N.keys()})
        if cfg.node is None or array.shape != (len(samples), 2):
            raise OptionsError(f"{self.name}: TrajectoryObjective needs node=<end effector> and a target "
                               f"of shape ({len(samples)}, 2), got node={cfg.node!r}, target {array.shape}")
        self.target = tuple(tuple(float(v) for v in row) for row in array)
        self.e = Var(samples, AXES, bounds=_error_bounds, initialize=0.0)
        self.error_def = Constraint(samples, AXES, rule=_error_def)
        self.s = Var(samples, AXES, within=NonNegativeReals, initialize=0.0)
        if cfg.lower == "conic":
            self.tangent_points = ()
            self.square = Constraint(samples, AXES, rule=_square)
        else:
            reach = cfg.box + max(abs(v) for row in self.target for v in row)
            self.tangent_points = objective_tangent_points(reach, cfg.tangents)
            self.cuts = Constraint(samples, AXES, range(len(self.tangent_points)), rule=_cut)
        self.fit = Expression(expr=sum(self.s[d, a] for d in samples for a in AXES))
        self.node_cost = Expression(expr=cfg.weight * sum(self.U[i] for i in self.U))
        self.obj = Objective(expr=self.fit + self.node_cost, sense=minimize)

    def assign(self, start=None) -> None:
        """Errors ``e = N_E - target`` and their squares ``s`` at the current positions."""
        for (d, a), var in self.e.items():
            err = current(self.N[self.config.node, d, a]) - self.target[d][a]
            set_value(var, err)
            set_value(self.s[d, a], err**2)

    def exact_fit(self) -> float:
        """The exact ``sum_d |N_E^d - target_d|^2`` at the current positions."""
        return float(sum((value(self.N[self.config.node, d, a]) - self.target[d][a]) ** 2
                         for d in range(len(self.target)) for a in AXES))
