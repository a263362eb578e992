"""Regions: a convex polygon the pivots must stay in (:class:`BoundedRegion`) and ones no node
may enter (:class:`ForbiddenRegion`), stated once on the mechanism's variables.

A polygon's inside is the intersection of the half-planes ``n_e . p <= b_e`` of its edges
(outward unit normals ``n_e``). The big-M disjunction of :class:`ForbiddenRegion` is the
obstacle-avoidance form of Ding et al. (2011): a point is outside the polygon when it is beyond
at least one edge, ``n_e . p >= b_e - M (1 - z_e)`` with ``sum_e z_e = 1``; the edge binaries
``z`` are the MICP's to choose, and fixed at the edge of largest separation at the start values
when the topology is fixed (refinement), where the rows of the edges not chosen are dropped.
The crank circle is held through :meth:`~linkage_micp.blocks.mechanism.MechanismData.circle_support`
(exact with an exact radius, at ``CIRCLE_POINTS`` angles in the MICP).
"""

from __future__ import annotations

import functools
from typing import TYPE_CHECKING

import numpy as np
import pyomo.environ as pyo
from numpy.typing import ArrayLike

from ..blocks.mechanism import MechanismData, Start
from ..incumbent import hinge
from ..kinematics import Simulation
from .base import (AXES, CHECK_TOLERANCE, DesignConstraint, DesignConstraintBlockData, _best_edge, _finite_points,
                   _fit_points, _halfplanes, _joined, _polygon, _separations, _unit_halfplanes, chosen, reach, settle,
                   settled)

if TYPE_CHECKING:
    from ..incumbent import FitSetup, FitView

__all__ = ["BoundedRegion", "ForbiddenRegion"]


class _Region(DesignConstraint):
    """A convex polygon (user units, counter-clockwise vertices): the shared part of
    :class:`BoundedRegion` and :class:`ForbiddenRegion`."""

    regional = True

    def __init__(self, polygon: ArrayLike) -> None:
        self.polygon = _polygon(polygon, type(self).__name__)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.polygon.tolist()!r})"

    def _halfplanes(self, block: DesignConstraintBlockData, grow: float) -> MechanismData:
        """``block.normals``, ``block.offsets`` in model units, offsets moved out by ``grow``
        times the margin; ``block.edges``; returns the mechanism."""
        mech = block.mechanism
        normals, offsets = _unit_halfplanes(self.polygon, mech.scale, mech.offset)
        block.normals, block.offsets = normals, offsets + grow * block.margin / mech.scale
        block.edges = range(len(offsets))
        return mech

    def _breaches(self, simulation: Simulation, end_effector: bool, sign: int) -> list[tuple]:
        """``(name, worst point, amount, positions breaking, positions)`` of every path (and the
        crank centre) that leaves the polygon (``sign = +1``: by how far beyond an edge) or
        enters it (``-1``: how deep), beyond round-off."""
        normals, offsets = _halfplanes(self.polygon)
        slack = CHECK_TOLERANCE * max(1.0, float(np.max(np.abs(self.polygon))))
        out = []
        for name, points in _finite_points(simulation, include_end_effector=end_effector):
            amount = sign * (points @ normals.T - offsets).max(axis=1) if len(points) else np.zeros(0)
            if len(amount) and amount.max() > slack:
                worst = int(np.argmax(amount))
                out.append((name, points[worst].tolist(), float(amount[worst]), int((amount > slack).sum()),
                            len(points)))
        return out


def _inside_rule(b, i, d, e):
    """``n_e . N_i^d <= b_e + M_e (1 - U_i)`` (node i used => inside; unused => slack)."""
    mech = b.mechanism
    expr = sum(float(b.normals[e][k]) * mech.N[i, d, k] for k in AXES)
    relax = b.big_m[e] * (1 - mech.U[i]) if b.big_m[e] > 0 else 0
    return expr <= float(b.offsets[e]) + relax


def _centre_inside_rule(b, e):
    return sum(float(b.normals[e][k]) * b.mechanism.c[k] for k in AXES) <= float(b.offsets[e])


def _crank_inside_rule(b, e, j):
    """The crank circle inside edge ``e``'s half-plane (support ``j`` of the circle)."""
    return b.mechanism.circle_support(b.normals[e], +1)[j] <= float(b.offsets[e])


def _inside_penalty(normals: np.ndarray, offsets: np.ndarray, view: FitView) -> tuple[np.ndarray, np.ndarray | None]:
    """:meth:`BoundedRegion.build_fit`'s penalty."""
    parts = [hinge(*_separations(normals, offsets, p, d)) for p, d in _fit_points(view, end_effector=False)[:-1]]
    sep, d_sep = _separations(normals, offsets, view.centre[:, None], None if view.d_centre is None
                              else view.d_centre[:, None])
    radius = view.lengths[:, :1, None]
    parts.append(hinge(sep + radius, None if d_sep is None else d_sep + view.d_lengths[:, None, :1]))
    return _joined(parts)


class BoundedRegion(_Region):
    """Every node but the end effector, and the crank centre, inside a convex polygon at every
    sample (user units, counter-clockwise vertices); the motor node's whole circle too (in the
    MICP at :data:`~linkage_micp.blocks.mechanism.CIRCLE_POINTS` angles, exactly in refinement),
    since between two samples it leaves a polygon that holds the samples."""

    def build(self, block: DesignConstraintBlockData) -> None:
        """Half-planes, moved in by ``block.margin``, for every used node but the end effector at
        every sample (relaxed by ``M_e = max(0, |n_e|_1 B - b_e)`` when the node is unused: it
        sits at the origin), the centre, and the crank circle."""
        mech = self._halfplanes(block, -1.0)
        block.big_m = [max(0.0, float(np.abs(n).sum()) * reach(mech) - o)
                       for n, o in zip(block.normals, block.offsets)]
        nodes = [i for i in mech.nodes if i != mech.end_effector]
        block.inside = pyo.Constraint(nodes, mech.samples, block.edges, rule=_inside_rule)
        block.centre_inside = pyo.Constraint(block.edges, rule=_centre_inside_rule)
        supports = range(len(mech.circle_support(block.normals[0], +1)))
        block.crank_inside = pyo.Constraint(block.edges, supports, rule=_crank_inside_rule)

    def build_fit(self, fit: FitSetup) -> None:
        """Hinge penalties ``max(0, n_e . p - b_e)`` at every grid angle for every node but the
        end effector (normalized units), and ``max(0, n_e . c + r - b_e)`` for the crank circle
        (which holds the centre)."""
        fit.add_penalty(functools.partial(_inside_penalty, *_unit_halfplanes(self.polygon, fit.scale,
                                                                              fit.normalization.offset)))

    def violations(self, simulation: Simulation) -> list[str]:
        return [f"{name} leaves the region by {amount:.6g} at {point} ({count} of {total} positions outside)"
                for name, point, amount, count, total in self._breaches(simulation, False, +1)]



def _choose_rule(b, i, d):
    if settled(*(b.z[i, d, e] for e in b.edges)):
        return pyo.Constraint.Skip
    return sum(b.z[i, d, e] for e in b.edges) == 1


def _outside_rule(b, i, d, e):
    """``n_e . N_i^d >= b_e - M_e (1 - z_e) - M_e (1 - U_i)``: beyond edge e when chosen."""
    if not chosen(b.z[i, d, e]):
        return pyo.Constraint.Skip
    mech = b.mechanism
    expr = sum(float(b.normals[e][k]) * mech.N[i, d, k] for k in AXES)
    return expr >= float(b.offsets[e]) - b.big_m[e] * (1 - b.z[i, d, e]) - b.big_m[e] * (1 - mech.U[i])


def _centre_choose_rule(b):
    if settled(*b.zc.values()):
        return pyo.Constraint.Skip
    return sum(b.zc[e] for e in b.edges) == 1


def _centre_outside_rule(b, e):
    if not chosen(b.zc[e]):
        return pyo.Constraint.Skip
    expr = sum(float(b.normals[e][k]) * b.mechanism.c[k] for k in AXES)
    return expr >= float(b.offsets[e]) - b.big_m[e] * (1 - b.zc[e])


def _crank_choose_rule(b):
    if settled(*b.zr.values()):
        return pyo.Constraint.Skip
    return sum(b.zr[e] for e in b.edges) == 1


def _crank_outside_rule(b, e, j):
    """The crank circle beyond edge ``e`` (support ``j`` of the circle) when ``zr_e = 1``."""
    if not chosen(b.zr[e]):
        return pyo.Constraint.Skip
    support = b.mechanism.circle_support(b.normals[e], -1)[j]
    return support >= float(b.offsets[e]) - b.crank_big_m[e] * (1 - b.zr[e])


def _crank_edge(block: DesignConstraintBlockData) -> int:
    """The edge the crank circle is most beyond at the current values (its lowest support)."""
    mech = block.mechanism
    gaps = []
    for e in block.edges:
        values = [pyo.value(s, exception=False) for s in mech.circle_support(block.normals[e], -1)]
        if any(v is None for v in values):
            return 0
        gaps.append(min(values) - float(block.offsets[e]))
    return int(np.argmax(gaps))


def _depth(normals: np.ndarray, offsets: np.ndarray, points: np.ndarray, d_points: np.ndarray | None
           ) -> tuple[np.ndarray, np.ndarray | None]:
    """How far fit points ``(B, G, 2)`` are inside the polygon, ``-max_e (n_e . p - b_e)``
    ``(B, G)`` (negative outside), and its derivative ``(B, G, P)``."""
    sep, d_sep = _separations(normals, offsets, points, d_points)
    edge = np.argmax(sep, axis=2)[..., None]
    depth = -np.take_along_axis(sep, edge, axis=2)[..., 0]
    return depth, None if d_sep is None else -np.take_along_axis(d_sep, edge[..., None], axis=2)[:, :, 0]


def _outside_penalty(normals: np.ndarray, offsets: np.ndarray, view: FitView) -> tuple[np.ndarray, np.ndarray | None]:
    """:meth:`ForbiddenRegion.build_fit`'s penalty."""
    points = _fit_points(view, end_effector=True)
    parts = [hinge(*_depth(normals, offsets, p, d)) for p, d in points]
    centre, d_centre = points[-1]
    depth, d_depth = _depth(normals, offsets, centre, d_centre)
    parts.append(hinge(depth + view.lengths[:, :1], None if d_depth is None else d_depth + view.d_lengths[:, None, 0]))
    return _joined(parts)



class ForbiddenRegion(_Region):
    """No node (end effector included) and not the crank centre inside a convex polygon at any
    sample (user units, counter-clockwise vertices); touching the boundary is allowed. The crank
    rod sweeps its whole disk, so the disk stays beyond one edge of the polygon (conservative: a
    disk separated from the polygon only by a line through a vertex is refused)."""

    def build(self, block: DesignConstraintBlockData) -> None:
        """Big-M disjunction over the edges (grown by ``block.margin``): binaries ``z[i, d, e]``
        per node, sample and edge (one chosen), relaxed when the node is unused,
        ``M_e = b_e + |n_e|_1 B`` (at least 0); likewise ``zc`` for the centre and ``zr`` for the
        crank circle (``|c + R V^0|_inf <= 3B``). The binaries start at the edge of largest
        separation at the current values (:meth:`assign`), so a start written beforehand stays
        complete; with the topology fixed they are fixed there."""
        mech = self._halfplanes(block, +1.0)
        norms = [float(np.abs(n).sum()) for n in block.normals]
        block.big_m = [max(0.0, o + n * reach(mech)) for n, o in zip(norms, block.offsets)]
        block.crank_big_m = [max(0.0, o + 3 * n * reach(mech)) for n, o in zip(norms, block.offsets)]
        nodes, samples = list(mech.nodes), list(mech.samples)
        block.z = pyo.Var(nodes, samples, block.edges, within=pyo.Binary, initialize=0)
        block.zc = pyo.Var(block.edges, within=pyo.Binary, initialize=0)
        block.zr = pyo.Var(block.edges, within=pyo.Binary, initialize=0)
        self.assign(block, None)
        for choices in (block.z, block.zc, block.zr):
            settle(mech, choices)
        block.choose = pyo.Constraint(nodes, samples, rule=_choose_rule)
        block.outside = pyo.Constraint(nodes, samples, block.edges, rule=_outside_rule)
        block.centre_choose = pyo.Constraint(rule=_centre_choose_rule)
        block.centre_outside = pyo.Constraint(block.edges, rule=_centre_outside_rule)
        supports = range(len(mech.circle_support(block.normals[0], -1)))
        block.crank_choose = pyo.Constraint(rule=_crank_choose_rule)
        block.crank_outside = pyo.Constraint(block.edges, supports, rule=_crank_outside_rule)

    def assign(self, block: DesignConstraintBlockData, start: Start | None) -> None:
        """Every binary at the edge of largest separation at the mechanism's current values
        (``block.side[i, d]``, ``centre_side``, ``crank_side``)."""
        if settled(*block.zc.values()):
            return
        mech = block.mechanism
        block.side = {(i, d): _best_edge(block.normals, block.offsets, mech.position(i, d))
                      for i in mech.nodes for d in mech.samples}
        block.centre_side = _best_edge(block.normals, block.offsets, [mech.c[k].value for k in AXES])
        block.crank_side = _crank_edge(block)
        for (i, d, e), var in block.z.items():
            var.set_value(1 if e == block.side[i, d] else 0)
        for e in block.edges:
            block.zc[e].set_value(1 if e == block.centre_side else 0)
            block.zr[e].set_value(1 if e == block.crank_side else 0)

    def build_fit(self, fit: FitSetup) -> None:
        """Hinge penalties on the depth ``-max_e (n_e . p - b_e)`` of every node (end effector
        included) and the crank centre at every grid angle, and on ``r`` plus the centre's depth
        (the crank's disk beyond an edge)."""
        fit.add_penalty(functools.partial(_outside_penalty, *_unit_halfplanes(self.polygon, fit.scale,
                                                                               fit.normalization.offset)))

    def violations(self, simulation: Simulation) -> list[str]:
        return [f"{name} enters the forbidden region {amount:.6g} deep at {point} ({count} of {total} "
                "positions inside)" for name, point, amount, count, total in self._breaches(simulation, True, -1)]

