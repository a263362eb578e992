"""Sizes: rod-length limits (:class:`RodLengthLimits`) and node and rod counts
(:class:`SizeLimits`), stated once on the mechanism's variables."""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np
import pyomo.environ as pyo

from ..errors import OptionsError
from ..incumbent import hinge
from ..kinematics import Simulation
from ..linkage import MOVABLE
from ..topology import Topology
from .base import CHECK_TOLERANCE, DesignConstraint, DesignConstraintBlockData, _joined

if TYPE_CHECKING:
    from ..incumbent import FitView, FitSetup

__all__ = ["RodLengthLimits", "SizeLimits"]


def _length_low_rule(b, r):
    """``L_r >= low * switch_r`` (the crank radius always; a rod when its node is movable)."""
    if b.low == 0:
        return pyo.Constraint.Skip
    return b.length[r] >= b.low * b.switches[r]


def _length_high_rule(b, r):
    """``L_r <= high``."""
    if b.high is None:
        return pyo.Constraint.Skip
    return b.length[r] <= b.high


def _length_penalty(low: float | None, high: float | None, view: FitView) -> tuple[np.ndarray, np.ndarray | None]:
    """:meth:`RodLengthLimits.build_fit`'s penalty."""
    d = view.d_lengths
    parts = [] if low is None else [hinge(low - view.lengths, None if d is None else -d)]
    return _joined(parts + ([] if high is None else [hinge(view.lengths - high, d)]))


class RodLengthLimits(DesignConstraint):
    """Every rod and the crank radius between ``min_length`` and ``max_length`` (user units;
    None: no limit that way)."""

    def __init__(self, min_length: float | None = None, max_length: float | None = None) -> None:
        for name, v in (("min_length", min_length), ("max_length", max_length)):
            if v is not None and not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise OptionsError(f"RodLengthLimits: {name} must be a positive number or None, got {v!r}")
        if min_length is None and max_length is None:
            raise OptionsError("RodLengthLimits: give min_length, max_length or both")
        if min_length is not None and max_length is not None and min_length > max_length:
            raise OptionsError(f"RodLengthLimits: min_length={min_length} exceeds max_length={max_length}")
        self.min_length, self.max_length = min_length, max_length

    def __repr__(self) -> str:
        return f"RodLengthLimits(min_length={self.min_length!r}, max_length={self.max_length!r})"

    def build(self, block: DesignConstraintBlockData) -> None:
        """On the mechanism's crank radius ``r`` and rod lengths ``L`` (model units):
        ``L <= max`` and ``L >= min * movable_i`` (0 when the node is unused). In the MICP these
        are the lengths of the default "sector" relaxation, which keeps each rod within 0.48 %
        of its ``L`` (:mod:`linkage_micp.blocks.rod_length`), so the limits hold to that
        tolerance there and exactly after refinement."""
        mech = block.mechanism
        if not mech.has_lengths():
            raise OptionsError("RodLengthLimits: the model names no rod lengths (the MICP has them with "
                               "length_relaxation='sector', not 'pwl'); use length_relaxation='sector'")
        rods = list(mech.L)
        block.length = [mech.r] + [mech.L[rod] for rod in rods]
        block.switches = [1] + [mech.movable[mech.rod_node[rod]] for rod in rods]
        block.low = 0.0 if self.min_length is None else self.min_length / mech.scale
        block.high = None if self.max_length is None else self.max_length / mech.scale
        block.lower = pyo.Constraint(range(len(block.length)), rule=_length_low_rule)
        block.upper = pyo.Constraint(range(len(block.length)), rule=_length_high_rule)

    def build_fit(self, fit: FitSetup) -> None:
        """Hinge penalties ``max(0, min - L)`` and ``max(0, L - max)`` on the crank radius and every
        rod length of the fit (normalized units)."""
        low = None if self.min_length is None else self.min_length / fit.scale
        high = None if self.max_length is None else self.max_length / fit.scale
        fit.add_penalty(functools.partial(_length_penalty, low, high))


    def violations(self, simulation: Simulation) -> list[str]:
        linkage = simulation.linkage
        rods = [("crank radius", linkage.motor.radius)]
        for node in linkage.nodes:
            if node.lengths is not None:
                rods += [(f"rod {p}-{node.id}", length) for p, length in zip(node.parents, node.lengths)]
        low = -math.inf if self.min_length is None else self.min_length * (1 - CHECK_TOLERANCE)
        high = math.inf if self.max_length is None else self.max_length * (1 + CHECK_TOLERANCE)
        return [f"{name} has length {length:.6g}, outside [{self.min_length}, {self.max_length}]"
                for name, length in rods if not low <= length <= high]


# ----------------------------------------------------------------------------------- SizeLimits


def _count_range(value: int | tuple[int | None, int | None] | None, name: str, least: int) -> tuple[int, int | None]:
    """``value`` (an exact count, a ``(low, high)`` pair with None for no limit, or None) as
    ``(low, high)``; counts must be integers of at least ``least``."""
    if value is None:
        return least, None
    pair = (value, value) if isinstance(value, int) else value
    if not isinstance(pair, Sequence) or len(pair) != 2:
        raise OptionsError(f"SizeLimits: {name} must be a count or a (low, high) pair, got {value!r}")
    low, high = pair
    for v in (low, high):
        if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v < least):
            raise OptionsError(f"SizeLimits: {name} counts must be integers >= {least} or None, got {value!r}")
    low = least if low is None else low
    if high is not None and low > high:
        raise OptionsError(f"SizeLimits: {name}={value!r} asks for at least {low} and at most {high}")
    return low, high


def _size_rule(b, which):
    """``low <= count <= high`` on the count expression (Eq. state's ``U_i``); dropped when the
    topology is fixed."""
    if b.mechanism.topology_fixed:
        return pyo.Constraint.Skip
    low, high = b.limits[which]
    return pyo.inequality(low, b.count[which], high)


class SizeLimits(DesignConstraint):
    """How many nodes and rods: ``nodes`` and ``rods`` each an exact count, a ``(low, high)`` pair
    (either None for no limit that way) or None.

    Nodes are the motor, fixed and movable nodes (the K of the MICP); rods are the crank and the
    two rods of every movable node, ``1 + 2 * movable`` (a dyad linkage has no others). In the
    MICP the counts are ``sum_i U_i`` and ``1 + 2 sum_i (U_i - F_i)`` (Eq. state); the refinement
    keeps the topology, so it adds nothing; the incumbent engine skips topologies outside the
    limits (:meth:`admits`)."""

    def __init__(self, nodes: int | tuple[int | None, int | None] | None = None,
                 rods: int | tuple[int | None, int | None] | None = None) -> None:
        if nodes is None and rods is None:
            raise OptionsError("SizeLimits: give nodes, rods or both (an exact count or a (low, high) pair)")
        self.nodes, self.rods = nodes, rods
        self.limits = {"nodes": _count_range(nodes, "nodes", 3), "rods": _count_range(rods, "rods", 3)}

    def __repr__(self) -> str:
        return f"SizeLimits(nodes={self.nodes!r}, rods={self.rods!r})"

    def _counts(self, nodes: int, movable: int) -> dict[str, int]:
        return {"nodes": nodes, "rods": 1 + 2 * movable}

    def _within(self, counts: dict[str, int]) -> list[str]:
        out = []
        for which, (low, high) in self.limits.items():
            if counts[which] < low or (high is not None and counts[which] > high):
                out.append(f"{counts[which]} {which}, outside [{low}, {'inf' if high is None else high}]")
        return out

    def admits(self, topology: Topology) -> bool:
        return not self._within(self._counts(topology.size, topology.kinds.count(MOVABLE)))

    def build(self, block: DesignConstraintBlockData) -> None:
        """``low <= sum_i U_i <= high`` and ``low <= 1 + 2 sum_i (U_i - F_i) <= high`` (Eq. state);
        nothing where the topology is fixed (refinement: the counts are constants, and a linkage
        outside the limits is rejected by :meth:`violations`)."""
        mech = block.mechanism
        block.count = {"nodes": sum(mech.U[i] for i in mech.nodes),
                       "rods": 1 + 2 * sum(mech.movable[i] for i in mech.nodes)}
        block.limits = self.limits
        block.size = pyo.Constraint(list(self.limits), rule=_size_rule)

    def build_fit(self, fit: FitSetup) -> None:
        """Nothing: a fit's topology is fixed, and :meth:`admits` selects the topologies."""

    def violations(self, simulation: Simulation) -> list[str]:
        linkage = simulation.linkage
        movable = sum(node.kind == MOVABLE for node in linkage.nodes)
        return self._within(self._counts(len(linkage.nodes), movable))

