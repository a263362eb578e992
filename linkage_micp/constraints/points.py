"""Pinned points: the crank centre (:class:`FixedCentre`) or a fixed pivot (:class:`FixedPivot`)
at a point the designer gives, stated once on the mechanism's variables."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
import pyomo.environ as pyo

from ..blocks.mechanism import MechanismData, Start
from ..errors import OptionsError
from ..kinematics import Simulation
from ..linkage import FIXED
from ..topology import Topology
from .base import AXES, CHECK_TOLERANCE, DesignConstraint, DesignConstraintBlockData, chosen, reach, settle, settled

if TYPE_CHECKING:
    from ..incumbent import FitSetup

__all__ = ["FixedCentre", "FixedPivot"]


def _centre_pin_rule(b, k):
    """``low_k <= c_k <= high_k`` (an equality for ``tol = 0``)."""
    return pyo.inequality(b.low[k], b.mechanism.c[k], b.high[k])


class _PinnedPoint(DesignConstraint):
    """A point of the mechanism at ``(x, y)``, or within the box of half-side ``tol`` around it
    (user units): the shared part of :class:`FixedCentre` and :class:`FixedPivot`."""

    def __init__(self, x: float, y: float, tol: float = 0.0) -> None:
        values = (x, y, tol)
        if not all(isinstance(v, (int, float)) and math.isfinite(v) for v in values) or tol < 0:
            raise OptionsError(f"{type(self).__name__}: x, y must be finite and tol >= 0, got x={x!r}, "
                               f"y={y!r}, tol={tol!r}")
        self.point, self.tol = (float(x), float(y)), float(tol)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.point[0]!r}, {self.point[1]!r}, tol={self.tol!r})"

    def _unit_in_box(self, mechanism: MechanismData) -> np.ndarray:
        """The point in model units; an error when it is outside the model's box."""
        unit = mechanism.to_unit(self.point)
        tol = self.tol / mechanism.scale
        if mechanism.box is not None and np.max(np.abs(unit)) - tol > mechanism.box:
            raise OptionsError(f"{self!r}: the point is {np.max(np.abs(unit)):.4g} normalized units from "
                               f"the target's centre, outside the model's box of half-side {mechanism.box}; "
                               "raise MICPOptions.box (or refine's box) or move the point")
        return unit

    def _off_by(self, points: np.ndarray) -> float:
        """The least infinity-norm distance from the point to any of ``points`` ``(n, 2)``."""
        if not len(points):
            return math.inf
        return float(np.min(np.max(np.abs(points - np.asarray(self.point)), axis=1)))

    def _slack(self) -> float:
        return self.tol + CHECK_TOLERANCE * max(1.0, float(np.max(np.abs(self.point))))


class FixedCentre(_PinnedPoint):
    """The crank centre at ``(x, y)``, or within the box of half-side ``tol`` around it (user units)."""

    def build(self, block: DesignConstraintBlockData) -> None:
        """``low_k <= c_k <= high_k`` on the crank centre ``mechanism.c`` (model units; one
        ranged row per axis, an equality for ``tol = 0``)."""
        mech = block.mechanism
        unit, tol = self._unit_in_box(mech), self.tol / mech.scale
        block.low = {k: float(unit[k] - tol) for k in AXES}
        block.high = {k: float(unit[k] + tol) for k in AXES}
        block.pin = pyo.Constraint(AXES, rule=_centre_pin_rule)

    def build_fit(self, fit: FitSetup) -> None:
        """The crank centre a fixed parameter at the point (also with ``tol > 0``: the point is
        inside its box); each start turns and scales about it."""
        fit.pin_centre(self.point)

    def violations(self, simulation: Simulation) -> list[str]:
        centre = np.asarray(simulation.linkage.motor.center)
        gap = self._off_by(centre[None, :])
        if gap > self._slack():
            return [f"crank centre {centre.tolist()} is {gap:.6g} from {list(self.point)} "
                    f"(allowed: {self.tol:.6g})"]
        return []


def _pick_rule(b):
    """``sum_i a_i = 1``: one node at the point (dropped when the topology made the choice)."""
    if settled(*b.a.values()):
        return pyo.Constraint.Skip
    return sum(b.a[i] for i in b.candidates) == 1


def _pick_fixed_rule(b, i):
    """``a_i <= F_i``: the node at the point is a fixed pivot."""
    if settled(b.a[i]):
        return pyo.Constraint.Skip
    return b.a[i] <= b.mechanism.F[i]


def _near_rule(b, i, k, side):
    """``side (N_i^0 - p_k) <= tol + M (1 - a_i)``: the chosen node within ``tol`` of the point.
    With the choice settled the two sides are one ranged row (an equality for ``tol = 0``: an
    interior-point solver wants that, not two opposite inequalities); a node not chosen has none."""
    if not chosen(b.a[i]):
        return pyo.Constraint.Skip
    gap = b.mechanism.N[i, 0, k] - b.unit[k]
    if settled(b.a[i]):
        return pyo.inequality(-b.tol_unit, gap, b.tol_unit) if side > 0 else pyo.Constraint.Skip
    return side * gap <= b.tol_unit + b.big_m[k] * (1 - b.a[i])


def _nearest(mechanism: MechanismData, nodes, unit: np.ndarray) -> int | None:
    """The fixed node (at the current values of ``F``) whose position at sample 0 is nearest
    ``unit``; None when none is."""
    best, best_gap = None, math.inf
    for i in nodes:
        xy = mechanism.position(i)
        if (pyo.value(mechanism.F[i], exception=False) or 0.0) > 0.5 and None not in xy:
            gap = float(np.max(np.abs(np.asarray(xy, dtype=float) - unit)))
            best, best_gap = (i, gap) if gap < best_gap else (best, best_gap)
    return best


class FixedPivot(_PinnedPoint):
    """One of the fixed pivots at ``(x, y)``, or within the box of half-side ``tol`` around it
    (user units): a mounting point the designer gives. Which fixed node sits there is a binary
    per node ``a_i`` in the MICP (Eq. state's ``F_i`` bounds it) and, with the topology fixed
    (refinement), the fixed node nearest the point at the start values; the incumbent engine
    fits topologies with a fixed pivot only."""

    def admits(self, topology: Topology) -> bool:
        return FIXED in topology.kinds

    def build(self, block: DesignConstraintBlockData) -> None:
        """Binaries ``a_i <= F_i`` with ``sum_i a_i = 1`` choose the node; for the chosen one
        ``|N_i^0 - p|_inf <= tol`` (big-M ``B + |p_k| + tol``; a fixed node stays at ``N_i^0``).
        The binaries start at the fixed node nearest the current positions (:meth:`assign`), so
        a start written beforehand stays complete; with the topology fixed they are fixed there
        (no fixed node: nothing is pinned, verification rejects the linkage)."""
        mech = block.mechanism
        unit = self._unit_in_box(mech)
        block.unit, block.tol_unit = {k: float(unit[k]) for k in AXES}, self.tol / mech.scale
        block.big_m = {k: reach(mech) + abs(float(unit[k])) + block.tol_unit for k in AXES}
        block.candidates = [i for i in mech.nodes if i not in (mech.motor, mech.end_effector)]
        block.a = pyo.Var(block.candidates, within=pyo.Binary, initialize=0)
        self.assign(block, None)
        settle(mech, block.a)
        block.pick = pyo.Constraint(rule=_pick_rule)
        block.pick_fixed = pyo.Constraint(block.candidates, rule=_pick_fixed_rule)
        block.near = pyo.Constraint(block.candidates, AXES, (-1, 1), rule=_near_rule)

    def assign(self, block: DesignConstraintBlockData, start: Start | None) -> None:
        """``a`` at the fixed node nearest the point at the mechanism's current values (the first
        candidate when there is none, unless the topology is fixed)."""
        if settled(*block.a.values()):
            return
        mech = block.mechanism
        node = _nearest(mech, block.candidates, np.asarray([block.unit[k] for k in AXES]))
        if node is None and not mech.topology_fixed:
            node = block.candidates[0]
        for i, var in block.a.items():
            var.set_value(1 if i == node else 0)

    def build_fit(self, fit: FitSetup) -> None:
        """A fixed node (each start draws which) a fixed parameter at the point."""
        fit.pin_pivot(self.point)

    def violations(self, simulation: Simulation) -> list[str]:
        linkage = simulation.linkage
        pivots = np.asarray([n.position for n in linkage.nodes if n.kind == FIXED], dtype=float).reshape(-1, 2)
        gap = self._off_by(pivots)
        if gap > self._slack():
            return [f"no fixed pivot at {list(self.point)}: the nearest is {gap:.6g} away "
                    f"(allowed: {self.tol:.6g})"]
        return []
