"""Design constraints a user imposes on the mechanism (beyond the paper): a pinned crank centre,
a region the pivots must stay in, regions no node may enter, and rod-length limits.

Each constraint is one object, in user units, that knows how to

* add itself to the MICP of :func:`linkage_micp.model.build_model` as linear (big-M) constraints
  on a block (``build_micp(block)``; :func:`apply_to_micp` makes one block per constraint under
  ``model.design_constraints``);
* add itself to the exact refinement of :func:`linkage_micp.refine.refine` as linear constraints
  (``build_refine(block)``; :func:`refine_extra` gives the ``extra`` callable);
* state itself on the incumbent engine's least-squares fits (``build_fit(fit)``, a
  :class:`linkage_micp.incumbent.FitSetup`): pinned points become fixed parameters of every
  start and fit, the others hinge penalties on the fitting grid (between the samples too), so
  that the fits already meet what refinement then imposes exactly;
* check a returned linkage over the dense cycle (``violations(simulation)``; :func:`check`).

Polygons are convex, counter-clockwise vertex lists ``[(x, y), ...]``; a polygon's inside is the
intersection of the half-planes ``n_e . p <= b_e`` of its edges (outward unit normals ``n_e``).
The big-M disjunction of :class:`ForbiddenRegion` is the obstacle-avoidance form of Ding et al.
(2011): a point is outside the polygon when it is beyond at least one edge,
``n_e . p >= b_e - M (1 - z_e)`` with ``sum_e z_e = 1``.

Everything is stated on the nodes (and the crank centre) at the samples: the MICP and the
refinement see the ``T`` target samples, :func:`check` the dense cycle. Deliberately not added:
rods crossing a forbidden region between two nodes outside it, and samples between the ``T``
samples in the solvers (a node may cut a corner of a forbidden polygon between two samples;
:func:`check` reports it).
"""

from __future__ import annotations

import functools
import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, ClassVar

import numpy as np
import pyomo.environ as pyo
from numpy.typing import ArrayLike

from .errors import OptionsError
from .incumbent import hinge
from .kinematics import Simulation, simulate
from .linkage import FIXED, MOVABLE, Linkage
from .topology import Topology

if TYPE_CHECKING:
    from .incumbent import FitSetup, FitView

__all__ = ["DesignConstraint", "FixedCentre", "FixedPivot", "BoundedRegion", "ForbiddenRegion", "RodLengthLimits",
           "SizeLimits", "apply_to_micp", "refine_extra", "check", "simulation_violations", "admits", "CHECK_TOLERANCE"]

CIRCLE_POINTS = 32
"""Angles at which the MICP holds the crank circle to a region (the motor node between samples);
the 32-gon through them leaves at most ``r (1 - cos(pi / 32))``, 0.5 % of the radius, unchecked,
which the refinement then closes exactly."""

CHECK_TOLERANCE = 1e-7
"""Relative slack (times the polygon's or length's scale) the dense checks allow for round-off."""

AXES = (0, 1)


class DesignConstraint(ABC):
    """Interface of a design constraint (user units); see the module docstring."""

    regional: ClassVar[bool] = False
    """True for region constraints, which nodes can break between samples (refinement then
    retries with the regions tightened by a margin)."""

    @abstractmethod
    def build_micp(self, block: pyo.Block) -> None:
        """Add linear constraints to ``block`` of an MICP model (``block.model()``)."""

    @abstractmethod
    def build_refine(self, block: pyo.Block) -> None:
        """Add exact constraints to ``block`` of a refinement model (``block.model()``);
        ``block.margin`` (user units, see :func:`refine_extra`) tightens regions by that much."""

    @abstractmethod
    def violations(self, simulation: Simulation) -> list[str]:
        """Messages for every way the simulated linkage breaks the constraint (empty if none)."""

    def admits(self, topology: Topology) -> bool:
        """False when no linkage of ``topology`` can satisfy the constraint (the incumbent
        engine then skips the topology); geometric constraints admit every topology."""
        return True

    def build_fit(self, fit: FitSetup) -> None:
        """State the constraint on the incumbent engine's fits of one topology: pin points
        (``fit.pin_centre``, ``fit.pin_pivot``) or add a penalty (``fit.add_penalty``; see
        :class:`linkage_micp.incumbent.FitSetup`). This default states nothing, so a user's
        constraint without it is imposed by refinement and checked by verification only."""


def _halfplanes(vertices: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Outward unit normals ``(E, 2)`` and offsets ``(E,)`` of a counter-clockwise polygon."""
    edges = np.roll(vertices, -1, axis=0) - vertices
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    return normals, np.einsum("ek,ek->e", normals, vertices)


def _polygon(vertices: ArrayLike, who: str) -> np.ndarray:
    """``vertices`` checked: at least 3 finite points, strictly convex, counter-clockwise."""
    array = np.asarray(vertices, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2 or len(array) < 3 or not np.all(np.isfinite(array)):
        raise OptionsError(f"{who}: the polygon must be at least 3 finite (x, y) vertices, got "
                           f"shape {array.shape}")
    a, b, c = array, np.roll(array, -1, axis=0), np.roll(array, -2, axis=0)
    cross = (b[:, 0] - a[:, 0]) * (c[:, 1] - b[:, 1]) - (b[:, 1] - a[:, 1]) * (c[:, 0] - b[:, 0])
    if np.any(np.linalg.norm(b - a, axis=1) == 0):
        raise OptionsError(f"{who}: the polygon repeats a vertex; list each vertex once")
    if np.all(cross < 0):
        raise OptionsError(f"{who}: the polygon's vertices are clockwise; list them counter-clockwise "
                           "(reverse the list)")
    angles = np.arctan2(b[:, 1] - a[:, 1], b[:, 0] - a[:, 0])
    turning = np.mod(np.diff(np.append(angles, angles[0])), 2 * math.pi)
    if np.any(cross <= 0) or not math.isclose(turning.sum(), 2 * math.pi, rel_tol=1e-9):
        bad = int(np.argmax(cross <= 0)) if np.any(cross <= 0) else 0
        raise OptionsError(f"{who}: the polygon is not strictly convex (at vertex {bad + 1} of "
                           f"{len(array)}: {array[(bad + 1) % len(array)].tolist()}); give the vertices "
                           "of a convex polygon in counter-clockwise order, without collinear ones")
    return array


def _unit_halfplanes(vertices: np.ndarray, scale: float, offset) -> tuple[np.ndarray, np.ndarray]:
    """Half-planes of the polygon mapped to normalized units ``(p - offset) / scale``."""
    return _halfplanes((vertices - np.asarray(offset, dtype=float)) / scale)


def _micp_frame(block: pyo.Block) -> tuple[float, tuple[float, float]]:
    norm = block.model().normalization
    return norm.scale, norm.offset


def _refine_frame(block: pyo.Block) -> tuple[float, tuple[float, float]]:
    m = block.model()
    return pyo.value(m.scale), (pyo.value(m.offset[0]), pyo.value(m.offset[1]))


def _finite_points(simulation: Simulation, include_end_effector: bool) -> list[tuple[str, np.ndarray]]:
    """Each node's assembled path points (user units), plus the crank centre as ``"crank centre"``."""
    linkage = simulation.linkage
    out = [("crank centre", np.asarray([linkage.motor.center], dtype=float))]
    for i, node in enumerate(linkage.nodes):
        if i == linkage.end_effector_index and not include_end_effector:
            continue
        path = simulation.positions[:, i]
        out.append((node.id, path[np.isfinite(path[:, 0])]))
    return out


def _separations(normals: np.ndarray, offsets: np.ndarray, points: np.ndarray, d_points: np.ndarray | None
                 ) -> tuple[np.ndarray, np.ndarray | None]:
    """``n_e . p - b_e`` ``(B, G, E)`` of fit points ``(B, G, 2)`` and its derivative
    ``(B, G, E, P)`` from theirs ``(B, G, 2, P)`` (None without)."""
    value = points @ normals.T - offsets
    return value, None if d_points is None else np.einsum("bgkp,ek->bgep", d_points, normals)


def _fit_points(view: FitView, end_effector: bool) -> list[tuple[np.ndarray, np.ndarray | None]]:
    """The nodes' grid positions and the crank centre ``(B, G, 2)`` of a fit, with derivatives."""
    out = [(view.paths[i], None if view.d_paths is None else view.d_paths[i]) for i in view.nodes(end_effector)]
    return out + [(view.centre[:, None], None if view.d_centre is None else view.d_centre[:, None])]


def _joined(parts: list[tuple[np.ndarray, np.ndarray | None]]) -> tuple[np.ndarray, np.ndarray | None]:
    """Penalty residuals ``(B, m_j)`` (and derivatives) concatenated."""
    value = np.concatenate([v for v, _ in parts], axis=1)
    return value, None if parts[0][1] is None else np.concatenate([d for _, d in parts], axis=1)


# ---------------------------------------------------------------------------------- FixedCentre


def _centre_low_rule(b, k):
    return b.centre[k] >= b.low[k]


def _centre_high_rule(b, k):
    return b.centre[k] <= b.high[k]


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

    def _pin(self, block: pyo.Block, centre, scale: float, offset) -> None:
        unit = (np.asarray(self.point) - np.asarray(offset)) / scale
        block.centre = pyo.Reference(centre)
        block.low = {k: float(unit[k] - self.tol / scale) for k in AXES}
        block.high = {k: float(unit[k] + self.tol / scale) for k in AXES}
        block.lower = pyo.Constraint(AXES, rule=_centre_low_rule)
        block.upper = pyo.Constraint(AXES, rule=_centre_high_rule)

    def _unit_in_box(self, block: pyo.Block) -> np.ndarray:
        """The point in the MICP's normalized units; an error when it is outside the box."""
        m = block.model()
        scale, offset = _micp_frame(block)
        unit = (np.asarray(self.point) - np.asarray(offset)) / scale
        box = float(m.state.config.box)
        if np.max(np.abs(unit)) - self.tol / scale > box:
            raise OptionsError(f"{self!r}: the point is {np.max(np.abs(unit)):.4g} normalized units from "
                               f"the target's centre, outside the MICP box of half-side {box}; raise "
                               "MICPOptions.box or move the point")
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

    def build_micp(self, block: pyo.Block) -> None:
        """``low_k <= c_k <= high_k`` on the MICP's crank centre ``crank.c``."""
        m = block.model()
        self._unit_in_box(block)
        self._pin(block, m.crank.c, *_micp_frame(block))

    def build_fit(self, fit: FitSetup) -> None:
        """The crank centre a fixed parameter at the point (also with ``tol > 0``: the point is
        inside its box); each start turns and scales about it."""
        fit.pin_centre(self.point)

    def build_refine(self, block: pyo.Block) -> None:
        """With ``tol = 0`` the centre ``m.c`` is fixed there (exactly); else box constraints."""
        m = block.model()
        scale, offset = _refine_frame(block)
        if self.tol == 0.0:
            for k in AXES:
                m.c[k].fix((self.point[k] - offset[k]) / scale)
            return
        self._pin(block, m.c, scale, offset)

    def violations(self, simulation: Simulation) -> list[str]:
        centre = np.asarray(simulation.linkage.motor.center)
        gap = self._off_by(centre[None, :])
        if gap > self._slack():
            return [f"crank centre {centre.tolist()} is {gap:.6g} from {list(self.point)} "
                    f"(allowed: {self.tol:.6g})"]
        return []


# ---------------------------------------------------------------------------------- FixedPivot


def _pick_rule(b):
    return sum(b.a[i] for i in b.candidates) == 1


def _pick_fixed_rule(b, i):
    return b.a[i] <= b.model().state.F[i]


def _pivot_high_rule(b, i, k):
    """``N_i^0 - p_k <= tol + M (1 - a_i)``: the chosen fixed node at the point."""
    return b.model().state.N[i, 0, k] - b.unit[k] <= b.tol_unit + b.big_m[k] * (1 - b.a[i])


def _pivot_low_rule(b, i, k):
    return b.unit[k] - b.model().state.N[i, 0, k] <= b.tol_unit + b.big_m[k] * (1 - b.a[i])


class FixedPivot(_PinnedPoint):
    """One of the fixed pivots at ``(x, y)``, or within the box of half-side ``tol`` around it
    (user units): a mounting point the designer gives. Which fixed node sits there is the
    MICP's choice (a binary per node, Eq. state's ``F_i``); refinement pins the fixed node
    nearest to the point; the incumbent engine fits topologies with a fixed pivot only."""

    def admits(self, topology: Topology) -> bool:
        return FIXED in topology.kinds

    def build_micp(self, block: pyo.Block) -> None:
        """Binaries ``a_i <= F_i`` with ``sum_i a_i = 1`` choose the node; for the chosen one
        ``|N_i^0 - p|_inf <= tol`` (big-M ``B + |p_k| + tol``; a fixed node stays at ``N_i^0``,
        Eq. equidistant). The binaries start at the fixed node nearest to the current positions,
        so a start written by :func:`linkage_micp.extract.set_start` beforehand stays complete."""
        m = block.model()
        scale = _micp_frame(block)[0]
        unit = self._unit_in_box(block)
        box = float(m.state.config.box)
        block.unit, block.tol_unit = {k: float(unit[k]) for k in AXES}, self.tol / scale
        block.big_m = {k: box + abs(float(unit[k])) + block.tol_unit for k in AXES}
        block.candidates = [i for i in m.state.nodes if i not in (0, m.state.config.nodes - 1)]
        block.a = pyo.Var(block.candidates, within=pyo.Binary, initialize=0)
        block.a[self._nearest(block.candidates, lambda i: (m.state.N[i, 0, 0].value, m.state.N[i, 0, 1].value),
                              unit, lambda i: (m.state.F[i].value or 0) > 0.5)].set_value(1)
        block.pick = pyo.Constraint(rule=_pick_rule)
        block.pick_fixed = pyo.Constraint(block.candidates, rule=_pick_fixed_rule)
        block.high = pyo.Constraint(block.candidates, AXES, rule=_pivot_high_rule)
        block.low = pyo.Constraint(block.candidates, AXES, rule=_pivot_low_rule)

    @staticmethod
    def _nearest(nodes, position, unit: np.ndarray, eligible) -> int:
        """The eligible node whose (set) position is nearest ``unit``; the first node otherwise."""
        best, best_gap = nodes[0], math.inf
        for i in nodes:
            xy = position(i)
            if eligible(i) and None not in xy:
                gap = float(np.max(np.abs(np.asarray(xy, dtype=float) - unit)))
                best, best_gap = (i, gap) if gap < best_gap else (best, best_gap)
        return best

    def build_fit(self, fit: FitSetup) -> None:
        """A fixed node (each start draws which) a fixed parameter at the point."""
        fit.pin_pivot(self.point)

    def build_refine(self, block: pyo.Block) -> None:
        """The fixed node nearest the point at the start values pinned there (exactly with
        ``tol = 0``, else a box); nothing to pin without a fixed node (verification rejects it)."""
        m = block.model()
        scale, offset = _refine_frame(block)
        fixed = list(m.FIXED)
        if not fixed:
            return
        unit = (np.asarray(self.point) - np.asarray(offset)) / scale
        node = self._nearest(fixed, lambda i: (m.N[i, 0, 0].value, m.N[i, 0, 1].value), unit, lambda i: True)
        if self.tol == 0.0:
            for k in AXES:
                m.N[node, 0, k].fix(float(unit[k]))
            return
        self._pin(block, m.N[node, 0, :], scale, offset)

    def violations(self, simulation: Simulation) -> list[str]:
        linkage = simulation.linkage
        pivots = np.asarray([n.position for n in linkage.nodes if n.kind == FIXED], dtype=float).reshape(-1, 2)
        gap = self._off_by(pivots)
        if gap > self._slack():
            return [f"no fixed pivot at {list(self.point)}: the nearest is {gap:.6g} away "
                    f"(allowed: {self.tol:.6g})"]
        return []


# -------------------------------------------------------------------------------- BoundedRegion


class _Region(DesignConstraint):
    """A convex polygon (user units, counter-clockwise vertices): the shared part of
    :class:`BoundedRegion` and :class:`ForbiddenRegion`."""

    regional = True

    def __init__(self, polygon: ArrayLike) -> None:
        self.polygon = _polygon(polygon, type(self).__name__)

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.polygon.tolist()!r})"


def _inside_micp_rule(b, i, d, e):
    """``n_e . N_i^d <= b_e + M_e (1 - U_i)`` (node i used => inside; unused => slack)."""
    m = b.model()
    expr = sum(float(b.normals[e][k]) * m.state.N[i, d, k] for k in AXES)
    relax = b.big_m[e] * (1 - m.state.U[i]) if b.big_m[e] > 0 else 0
    return expr <= float(b.offsets[e]) + relax


def _centre_inside_rule(b, e):
    return sum(float(b.normals[e][k]) * b.centre[k] for k in AXES) <= float(b.offsets[e])


def _inside_refine_rule(b, i, d, e):
    m = b.model()
    return sum(float(b.normals[e][k]) * m.N[i, d, k] for k in AXES) <= float(b.offsets[e])


def _crank_point(m, j: int, a: int):
    """Axis ``a`` of the motor node at crank angle ``2 pi j / CIRCLE_POINTS`` past sample 0:
    ``c + R(phi_j) V^0``, linear in the MICP's crank centre and arm (Eq. rotation)."""
    phi = 2 * math.pi * j / CIRCLE_POINTS
    cos, sin = math.cos(phi), math.sin(phi)
    vx, vy = m.crank.V[0, 0], m.crank.V[0, 1]
    return m.crank.c[a] + (cos * vx - sin * vy if a == 0 else sin * vx + cos * vy)


def _crank_inside_micp_rule(b, j, e):
    """The crank circle inside edge ``e``'s half-plane at every one of CIRCLE_POINTS angles."""
    m = b.model()
    return sum(float(b.normals[e][k]) * _crank_point(m, j, k) for k in AXES) <= float(b.offsets[e])


def _crank_inside_refine_rule(b, e):
    """``n_e . c + r <= b_e``: the whole crank circle inside (exact; unit normals)."""
    m = b.model()
    return sum(float(b.normals[e][k]) * m.c[k] for k in AXES) + m.r <= float(b.offsets[e])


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
    MICP at :data:`CIRCLE_POINTS` angles, exactly in refinement), since between two samples it
    leaves a polygon that holds the samples."""

    def build_micp(self, block: pyo.Block) -> None:
        """Half-planes for every used node but the end effector, relaxed by
        ``M_e = max(0, |n_e|_1 B - b_e)`` when the node is unused (it sits at the origin)."""
        m = block.model()
        normals, offsets = _unit_halfplanes(self.polygon, *_micp_frame(block))
        box = float(m.state.config.box)
        block.normals, block.offsets = normals, offsets
        block.big_m = [max(0.0, float(np.abs(n).sum()) * box - o) for n, o in zip(normals, offsets)]
        nodes = [i for i in m.state.nodes if i != m.state.config.nodes - 1]
        block.inside = pyo.Constraint(nodes, m.state.samples, range(len(offsets)), rule=_inside_micp_rule)
        block.centre = pyo.Reference(m.crank.c)
        block.centre_inside = pyo.Constraint(range(len(offsets)), rule=_centre_inside_rule)
        block.crank_inside = pyo.Constraint(range(CIRCLE_POINTS), range(len(offsets)), rule=_crank_inside_micp_rule)

    def build_fit(self, fit: FitSetup) -> None:
        """Hinge penalties ``max(0, n_e . p - b_e)`` at every grid angle for every node but the
        end effector (normalized units), and ``max(0, n_e . c + r - b_e)`` for the crank circle
        (which holds the centre)."""
        fit.add_penalty(functools.partial(_inside_penalty, *_unit_halfplanes(self.polygon, fit.scale,
                                                                              fit.normalization.offset)))

    def build_refine(self, block: pyo.Block) -> None:
        """Exact half-planes, moved in by ``block.margin``, for every node but the end effector at
        every sample, the centre, and the whole crank circle (``n_e . c + r <= b_e``)."""
        m = block.model()
        scale, offset = _refine_frame(block)
        normals, offsets = _unit_halfplanes(self.polygon, scale, offset)
        block.normals, block.offsets = normals, offsets - block.margin / scale
        nodes = [i for i in m.NODE if i != pyo.value(m.end_effector)]
        block.inside = pyo.Constraint(nodes, m.D, range(len(offsets)), rule=_inside_refine_rule)
        block.centre = pyo.Reference(m.c)
        block.centre_inside = pyo.Constraint(range(len(offsets)), rule=_centre_inside_rule)
        block.crank_inside = pyo.Constraint(range(len(offsets)), rule=_crank_inside_refine_rule)

    def violations(self, simulation: Simulation) -> list[str]:
        normals, offsets = _halfplanes(self.polygon)
        slack = CHECK_TOLERANCE * max(1.0, float(np.max(np.abs(self.polygon))))
        out = []
        for name, points in _finite_points(simulation, include_end_effector=False):
            excess = (points @ normals.T - offsets).max(axis=1) if len(points) else np.zeros(0)
            if len(excess) and excess.max() > slack:
                worst = int(np.argmax(excess))
                out.append(f"{name} leaves the region by {excess[worst]:.6g} at {points[worst].tolist()} "
                           f"({int((excess > slack).sum())} of {len(points)} positions outside)")
        return out


# ------------------------------------------------------------------------------ ForbiddenRegion


def _choose_rule(b, i, d):
    return sum(b.z[i, d, e] for e in b.edges) == 1


def _outside_micp_rule(b, i, d, e):
    """``n_e . N_i^d >= b_e - M_e (1 - z_e) - M_e (1 - U_i)``: beyond edge e when chosen."""
    m = b.model()
    expr = sum(float(b.normals[e][k]) * m.state.N[i, d, k] for k in AXES)
    return expr >= float(b.offsets[e]) - b.big_m[e] * (1 - b.z[i, d, e]) - b.big_m[e] * (1 - m.state.U[i])


def _centre_choose_rule(b):
    return sum(b.zc[e] for e in b.edges) == 1


def _centre_outside_micp_rule(b, e):
    m = b.model()
    expr = sum(float(b.normals[e][k]) * m.crank.c[k] for k in AXES)
    return expr >= float(b.offsets[e]) - b.big_m[e] * (1 - b.zc[e])


def _crank_choose_rule(b):
    return sum(b.zr[e] for e in b.edges) == 1


def _crank_outside_micp_rule(b, j, e):
    """The crank circle beyond edge ``e`` at every one of CIRCLE_POINTS angles when ``zr_e = 1``."""
    m = b.model()
    expr = sum(float(b.normals[e][k]) * _crank_point(m, j, k) for k in AXES)
    return expr >= float(b.offsets[e]) - b.crank_big_m[e] * (1 - b.zr[e])


def _crank_outside_refine_rule(b):
    """``n_e . c - r >= b_e`` for the chosen edge: the crank's disk beyond it (exact)."""
    m = b.model()
    e = b.crank_side
    return sum(float(b.normals[e][k]) * m.c[k] for k in AXES) - m.r >= float(b.offsets[e])


def _outside_refine_rule(b, i, d):
    m = b.model()
    e = b.side[i, d]
    return sum(float(b.normals[e][k]) * m.N[i, d, k] for k in AXES) >= float(b.offsets[e])


def _centre_outside_refine_rule(b):
    m = b.model()
    e = b.centre_side
    return sum(float(b.normals[e][k]) * m.c[k] for k in AXES) >= float(b.offsets[e])


def _crank_edge(block: pyo.Block) -> int:
    """The edge the MICP's current crank circle (at CIRCLE_POINTS angles) is most beyond."""
    m = block.model()
    points = [[pyo.value(_crank_point(m, j, k), exception=False) for k in AXES] for j in range(CIRCLE_POINTS)]
    if any(v is None for p in points for v in p):
        return 0
    return int(np.argmax((np.asarray(points) @ block.normals.T - block.offsets).min(axis=0)))


def _best_edge(normals: np.ndarray, offsets: np.ndarray, point: Sequence[float | None]) -> int:
    """The edge with the largest separation ``n_e . p - b_e`` (0 when ``p`` is unset)."""
    if any(v is None for v in point):
        return 0
    return int(np.argmax(normals @ np.asarray(point, dtype=float) - offsets))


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

    def build_micp(self, block: pyo.Block) -> None:
        """Big-M disjunction over the edges: binaries ``z[i, d, e]`` per node, sample and edge
        (one chosen), relaxed when the node is unused; ``M_e = b_e + |n_e|_1 B`` (at least 0).
        The binaries start at the edge of largest separation of the current positions, so a
        start written by :func:`linkage_micp.extract.set_start` beforehand stays complete."""
        m = block.model()
        normals, offsets = _unit_halfplanes(self.polygon, *_micp_frame(block))
        box = float(m.state.config.box)
        block.normals, block.offsets, block.edges = normals, offsets, range(len(offsets))
        block.big_m = [max(0.0, o + float(np.abs(n).sum()) * box) for n, o in zip(normals, offsets)]
        nodes, samples = list(m.state.nodes), list(m.state.samples)
        block.z = pyo.Var(nodes, samples, block.edges, within=pyo.Binary, initialize=0)
        block.zc = pyo.Var(block.edges, within=pyo.Binary, initialize=0)
        for i in nodes:
            for d in samples:
                e = _best_edge(normals, offsets, [m.state.N[i, d, k].value for k in AXES])
                block.z[i, d, e].set_value(1)
        block.zc[_best_edge(normals, offsets, [m.crank.c[k].value for k in AXES])].set_value(1)
        block.choose = pyo.Constraint(nodes, samples, rule=_choose_rule)
        block.outside = pyo.Constraint(nodes, samples, block.edges, rule=_outside_micp_rule)
        block.centre_choose = pyo.Constraint(rule=_centre_choose_rule)
        block.centre_outside = pyo.Constraint(block.edges, rule=_centre_outside_micp_rule)
        # the crank's circle: |c + R V^0|_inf <= 3B, as |c|_inf <= B and |V^0|_inf <= 2B
        block.crank_big_m = [max(0.0, o + 3 * float(np.abs(n).sum()) * box) for n, o in zip(normals, offsets)]
        block.zr = pyo.Var(block.edges, within=pyo.Binary, initialize=0)
        block.zr[_crank_edge(block)].set_value(1)
        block.crank_choose = pyo.Constraint(rule=_crank_choose_rule)
        block.crank_outside = pyo.Constraint(range(CIRCLE_POINTS), block.edges, rule=_crank_outside_micp_rule)

    def build_fit(self, fit: FitSetup) -> None:
        """Hinge penalties on the depth ``-max_e (n_e . p - b_e)`` of every node (end effector
        included) and the crank centre at every grid angle, and on ``r`` plus the centre's depth
        (the crank's disk beyond an edge)."""
        fit.add_penalty(functools.partial(_outside_penalty, *_unit_halfplanes(self.polygon, fit.scale,
                                                                               fit.normalization.offset)))

    def build_refine(self, block: pyo.Block) -> None:
        """At every node and sample, the edge of largest separation at the start values becomes
        the linear constraint ``n_e . N_i^d >= b_e`` (the disjunct the start is in); likewise for
        the centre."""
        m = block.model()
        scale, offset = _refine_frame(block)
        normals, offsets = _unit_halfplanes(self.polygon, scale, offset)
        offsets = offsets + block.margin / scale
        block.normals, block.offsets = normals, offsets
        block.side = {(i, d): _best_edge(normals, offsets, [m.N[i, d, k].value for k in AXES])
                      for i in m.NODE for d in m.D}
        block.centre_side = _best_edge(normals, offsets, [m.c[k].value for k in AXES])
        block.outside = pyo.Constraint(list(m.NODE), list(m.D), rule=_outside_refine_rule)
        block.centre_outside = pyo.Constraint(rule=_centre_outside_refine_rule)
        radius = m.r.value or 0.0
        block.crank_side = _best_edge(normals, offsets + radius, [m.c[k].value for k in AXES])
        block.crank_outside = pyo.Constraint(rule=_crank_outside_refine_rule)

    def violations(self, simulation: Simulation) -> list[str]:
        normals, offsets = _halfplanes(self.polygon)
        slack = CHECK_TOLERANCE * max(1.0, float(np.max(np.abs(self.polygon))))
        out = []
        for name, points in _finite_points(simulation, include_end_effector=True):
            depth = -(points @ normals.T - offsets).max(axis=1) if len(points) else np.zeros(0)
            if len(depth) and depth.max() > slack:
                worst = int(np.argmax(depth))
                out.append(f"{name} enters the forbidden region {depth[worst]:.6g} deep at "
                           f"{points[worst].tolist()} ({int((depth > slack).sum())} of {len(points)} "
                           "positions inside)")
        return out


# ------------------------------------------------------------------------------ RodLengthLimits


def _length_low_rule(b, r):
    if b.low == 0:
        return pyo.Constraint.Skip
    return b.length[r] >= b.low * b.switches[r]


def _length_high_rule(b, r):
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

    def _limits(self, block: pyo.Block, scale: float) -> None:
        block.low = 0.0 if self.min_length is None else self.min_length / scale
        block.high = None if self.max_length is None else self.max_length / scale
        block.lower = pyo.Constraint(range(len(block.length)), rule=_length_low_rule)
        block.upper = pyo.Constraint(range(len(block.length)), rule=_length_high_rule)

    def build_micp(self, block: pyo.Block) -> None:
        """On the lengths ``L`` of the default "sector" relaxation (``lengths[i, s].rod.L``, the
        crank's ``crank_length.L``): ``L <= max`` and ``L >= min * movable_i`` (0 when unused).
        The relaxation keeps each rod within 0.48 % of its ``L`` (module
        :mod:`linkage_micp.blocks.rod_length`), so the limits hold to that tolerance in the MICP
        and exactly after refinement."""
        m = block.model()
        if m.micp_options.length_relaxation != "sector":
            raise OptionsError("RodLengthLimits: the MICP needs length_relaxation='sector' (one length "
                               f"variable per rod), got {m.micp_options.length_relaxation!r}")
        rods = list(m.lengths)
        block.length = [m.crank_length.L] + [m.lengths[i, s].rod.L for i, s in rods]
        block.switches = [1] + [m.state.movable[i] for i, _ in rods]
        self._limits(block, _micp_frame(block)[0])

    def build_fit(self, fit: FitSetup) -> None:
        """Hinge penalties ``max(0, min - L)`` and ``max(0, L - max)`` on the crank radius and every
        rod length of the fit (normalized units)."""
        low = None if self.min_length is None else self.min_length / fit.scale
        high = None if self.max_length is None else self.max_length / fit.scale
        fit.add_penalty(functools.partial(_length_penalty, low, high))

    def build_refine(self, block: pyo.Block) -> None:
        """The same bounds, exact, on the rod lengths ``m.L`` and the crank radius ``m.r``."""
        m = block.model()
        block.length = [m.r] + [m.L[rod] for rod in m.ROD]
        block.switches = [1] * len(block.length)
        self._limits(block, _refine_frame(block)[0])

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
    """``low <= count <= high`` on the MICP's count expression (Eq. state's ``U_i``)."""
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

    def build_micp(self, block: pyo.Block) -> None:
        """``low <= sum_i U_i <= high`` and ``low <= 1 + 2 sum_i (U_i - F_i) <= high``."""
        m = block.model()
        nodes = list(m.state.nodes)
        block.count = {"nodes": sum(m.state.U[i] for i in nodes),
                       "rods": 1 + 2 * sum(m.state.movable[i] for i in nodes)}
        block.limits = self.limits
        block.size = pyo.Constraint(list(self.limits), rule=_size_rule)

    def build_refine(self, block: pyo.Block) -> None:
        """Nothing: the refinement's topology is fixed (a linkage outside the limits is rejected
        by :meth:`violations`)."""

    def build_fit(self, fit: FitSetup) -> None:
        """Nothing: a fit's topology is fixed, and :meth:`admits` selects the topologies."""

    def violations(self, simulation: Simulation) -> list[str]:
        linkage = simulation.linkage
        movable = sum(node.kind == MOVABLE for node in linkage.nodes)
        return self._within(self._counts(len(linkage.nodes), movable))


# ------------------------------------------------------------------------------------- helpers


def admits(constraints: Sequence[DesignConstraint], topology: Topology) -> bool:
    """True when every constraint admits ``topology`` (:meth:`DesignConstraint.admits`)."""
    return all(c.admits(topology) for c in constraints)



def _attach(model: pyo.ConcreteModel, constraints: Sequence[DesignConstraint], method: str,
            margin: float = 0.0) -> pyo.Block:
    if model.component("design_constraints") is not None:
        raise OptionsError(f"model {model.name!r} already has design_constraints; apply all design "
                           "constraints in one call")
    model.design_constraints = pyo.Block(range(len(constraints)))
    for k, constraint in enumerate(constraints):
        model.design_constraints[k].margin = margin
        getattr(constraint, method)(model.design_constraints[k])
    return model.design_constraints


def apply_to_micp(model: pyo.ConcreteModel, constraints: Sequence[DesignConstraint]) -> pyo.Block:
    """Add every constraint to an MICP model of :func:`linkage_micp.model.build_model` as
    ``model.design_constraints[k]`` (in the order given); returns that indexed block."""
    return _attach(model, list(constraints), "build_micp")


class _RefineExtra:
    """Picklable ``extra`` callable for :func:`linkage_micp.refine.refine`."""

    def __init__(self, constraints: tuple[DesignConstraint, ...], margin: float) -> None:
        self.constraints, self.margin = constraints, margin

    def __call__(self, model: pyo.ConcreteModel) -> None:
        _attach(model, self.constraints, "build_refine", self.margin)


def refine_extra(constraints: Sequence[DesignConstraint], margin: float = 0.0) -> Callable[[pyo.ConcreteModel], None]:
    """The ``extra`` callable of :func:`linkage_micp.refine.refine` that adds every constraint to
    the refinement model as ``model.design_constraints[k]``, regions tightened by ``margin``
    (user units: bounded regions shrink, forbidden ones grow), so that a node that meets them at
    the samples also clears them between samples."""
    if not (isinstance(margin, (int, float)) and math.isfinite(margin) and margin >= 0):
        raise OptionsError(f"refine_extra: margin must be a finite number >= 0 (user units), got {margin!r}")
    return _RefineExtra(tuple(constraints), float(margin))


def check(linkage: Linkage, constraints: Sequence[DesignConstraint], steps: int = 3600) -> list[str]:
    """Violation messages of ``linkage`` against every constraint over ``steps`` equal crank
    steps (empty when it satisfies them all); a cycle that does not assemble is reported too."""
    simulation = simulate(linkage, steps)
    out = []
    if not simulation.assembles:
        out.append(f"the linkage locks at crank angle {math.degrees(simulation.failure.angle):.2f} deg "
                   f"(node {simulation.failure.node!r}); only assembled positions were checked")
    return out + simulation_violations(simulation, constraints)


def simulation_violations(simulation: Simulation, constraints: Sequence[DesignConstraint]) -> list[str]:
    """Violation messages of a simulated linkage against every constraint, each prefixed by the
    constraint's class name (assembled positions only; locking is the caller's to report)."""
    return [f"{type(c).__name__}: {message}" for c in constraints for message in c.violations(simulation)]
