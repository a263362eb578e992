"""Rod vectors of the MICP (paper Sec. 4, Eq. distanceDef).

For each movable candidate node ``i >= 2``, parent slot ``s`` and sample ``d``, the rod vector
``D[i, s, d, :]`` equals ``N_i^d - N_j^d`` for the parent ``j`` chosen in the slot
(``P[i, s, j] = 1``) and is zero when node ``i`` is not movable:

    |D[i, s, d, a] - (N[i, d, a] - N[j, d, a])| <= 4B (1 - P[i, s, j])
    |D[i, s, d, a]| <= 2B (U_i - F_i)

Range and big-M (measured fact, not the paper's value): positions lie in ``[-B, B]``, so
``N_i - N_j`` spans ``[-2B, 2B]``; ``D`` gets that range and the gap ``D - (N_i - N_j)`` spans
``[-4B, 4B]``, so ``4B`` is the smallest valid big-M (the paper's ``2B`` cuts off long rods).
The crank rod (Eq. distanceDefMotor) lives in :mod:`linkage_micp.blocks.rotation`.

Binaries: none (uses the connectivity binaries).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from pyomo.common.config import ConfigDict
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, Reference, Var

from linkage_micp.blocks.base import LibraryBlockData, box_option, parse_options, set_value

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = ["RodVectors", "RodVectorsData"]

AXES = (0, 1)
SLOTS = (0, 1)


def _gap(b, i, s, j, d, a):
    return b.D[i, s, d, a] - (b.N[i, d, a] - b.N[j, d, a])


def _def_upper(b, i, s, j, d, a):
    return _gap(b, i, s, j, d, a) <= 4 * b.config.box * (1 - b.P[i, s, j])


def _def_lower(b, i, s, j, d, a):
    return _gap(b, i, s, j, d, a) >= -4 * b.config.box * (1 - b.P[i, s, j])


def _inactive_upper(b, i, s, d, a):
    return b.D[i, s, d, a] <= 2 * b.config.box * (b.U[i] - b.F[i])


def _inactive_lower(b, i, s, d, a):
    return b.D[i, s, d, a] >= -2 * b.config.box * (b.U[i] - b.F[i])


@declare_custom_block(name="RodVectors", rule="build")
class RodVectorsData(LibraryBlockData):
    """Eq. distanceDef: rod vectors ``D[i, s, d, a] = N_i^d - N_parent^d`` with exact big-M ``4B``.

    Usage: ``m.rods = RodVectors(positions=m.state.N, parents=m.conn.P, used=m.state.U,
    fixed=m.state.F, box=B)``. Components: ``D``, ``rods`` (list of ``(i, s)``), constraints
    ``def_upper``, ``def_lower``, ``inactive_upper``, ``inactive_lower``.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("box", box_option("B: positions live in [-B, B]^2"))

    def build(self, *args, positions, parents, used, fixed, **options) -> None:
        self.config = cfg = parse_options(self, self.CONFIG, options)
        self.N = Reference(positions)
        self.P = Reference(parents)
        self.U = Reference(used)
        self.F = Reference(fixed)
        choices = list(self.P.keys())
        self.rods = sorted({(i, s) for (i, s, _) in choices})
        samples = sorted({d for (_, d, _) in self.N.keys()})
        self.samples = samples
        self.D = Var(self.rods, samples, AXES, bounds=(-2 * cfg.box, 2 * cfg.box), initialize=0.0)
        index = [(i, s, j, d, a) for (i, s, j) in choices for d in samples for a in AXES]
        self.def_upper = Constraint(index, rule=_def_upper)
        self.def_lower = Constraint(index, rule=_def_lower)
        self.inactive_upper = Constraint(self.rods, samples, AXES, rule=_inactive_upper)
        self.inactive_lower = Constraint(self.rods, samples, AXES, rule=_inactive_lower)

    def assign(self, start: Start) -> None:
        """``D[i, s, d] = N_i^d - N_p^d`` for parent ``p`` in slot ``s`` of the start (0 for a
        node without parents)."""
        for (i, s, d, a), var in self.D.items():
            pair = start.parents.get(i)
            set_value(var, start.positions[d, i, a] - start.positions[d, pair[s], a] if pair else 0.0)
