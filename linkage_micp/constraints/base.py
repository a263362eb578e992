"""The interface of design constraints and what they share: the blocks they state themselves
on, polygon geometry, and their entry points (:func:`apply_to_micp`, :func:`refine_extra`,
:func:`check`). See :mod:`linkage_micp.constraints`."""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any, ClassVar

import numpy as np
import pyomo.environ as pyo
from numpy.typing import ArrayLike
from pyomo.core.base.block import declare_custom_block

from ..blocks.base import LibraryBlockData
from ..blocks.mechanism import MechanismData, Start
from ..errors import OptionsError
from ..kinematics import Simulation, simulate
from ..linkage import Linkage
from ..topology import Topology

if TYPE_CHECKING:
    from ..incumbent import FitSetup, FitView

__all__ = ["DesignConstraint", "DesignConstraintBlock", "apply_to_micp", "refine_extra", "check",
           "simulation_violations", "admits", "CHECK_TOLERANCE"]

CHECK_TOLERANCE = 1e-7
"""Relative slack (times the polygon's or length's scale) the dense checks allow for round-off."""

AXES = (0, 1)


class DesignConstraint(ABC):
    """Interface of a design constraint (user units); see :mod:`linkage_micp.constraints`.

    :meth:`build` states the constraint once, on the mechanism's variables
    ``block.model().mechanism`` (:class:`~linkage_micp.blocks.mechanism.Mechanism`), and so
    holds in the MICP and in the refinement alike; :meth:`violations` checks a simulation.
    """

    regional: ClassVar[bool] = False
    """True for region constraints, which nodes can break between samples (refinement then
    retries with the regions tightened by a margin)."""

    @abstractmethod
    def build(self, block: DesignConstraintBlockData) -> None:
        """Add constraints to ``block`` on ``block.model().mechanism`` (model units; a point
        ``p`` in user units is ``mechanism.to_unit(p)`` there). ``block.margin`` (user units)
        tightens regions by that much (see :func:`refine_extra`)."""

    @abstractmethod
    def violations(self, simulation: Simulation) -> list[str]:
        """Messages for every way the simulated linkage breaks the constraint (empty if none)."""

    def assign(self, block: DesignConstraintBlockData, start: Start) -> None:
        """Write a MIP start onto the block's own variables (its choices), the mechanism's being
        set already; this default writes nothing (the solver completes the start)."""

    def admits(self, topology: Topology) -> bool:
        """False when no linkage of ``topology`` can satisfy the constraint (the incumbent
        engine then skips the topology); geometric constraints admit every topology."""
        return True

    def build_fit(self, fit: FitSetup) -> None:
        """State the constraint on the incumbent engine's fits of one topology: pin points
        (``fit.pin_centre``, ``fit.pin_pivot``) or add a penalty (``fit.add_penalty``; see
        :class:`linkage_micp.incumbent.FitSetup`). This default states nothing, so a user's
        constraint without it is imposed by refinement and checked by verification only."""


@declare_custom_block(name="DesignConstraintBlock", rule="build")
class DesignConstraintBlockData(LibraryBlockData):
    """The block of design constraint ``constraints[k]`` at index ``k`` of
    ``model.design_constraints`` (:func:`apply_to_micp`, :func:`refine_extra`).

    Components: ``constraint`` (the :class:`DesignConstraint`), ``margin`` (user units), what
    the constraint builds (its data as plain floats, e.g. ``low``/``high``, and its Pyomo
    constraints), ``record``; ``assign(start)`` writes its share of a MIP start.
    """

    def build(self, *index: Any, constraints: Sequence[DesignConstraint], margin: float = 0.0) -> None:
        self.constraint = constraints[index[0]] if index else constraints[0]
        self.margin = float(margin)
        self.constraint.build(self)

    @property
    def mechanism(self) -> MechanismData:
        """The model's :class:`~linkage_micp.blocks.mechanism.Mechanism`."""
        return self.model().mechanism

    def assign(self, start: Start) -> None:
        """The constraint's share of a MIP start (:meth:`DesignConstraint.assign`)."""
        self.constraint.assign(self, start)


def settled(*variables) -> bool:
    """True when every variable is fixed: a choice the refinement's fixed topology has made, so
    that a rule of both models drops what the choice rules out (:mod:`linkage_micp.constraints`)."""
    return all(v.fixed for v in variables)


def chosen(var) -> bool:
    """False for a choice fixed at 0 (its constraints are not stated); True otherwise."""
    return not (var.fixed and (var.value or 0.0) < 0.5)


def settle(mechanism: MechanismData, choices) -> None:
    """Fix ``choices`` (binaries at their current values) when the mechanism's topology is fixed."""
    if mechanism.topology_fixed:
        for var in choices.values():
            var.fix(round(var.value or 0.0))


def reach(mechanism: MechanismData) -> float:
    """The box's half-side for big-M terms; 0 without a box (then every choice is settled, so
    no big-M term is stated)."""
    return 0.0 if mechanism.box is None else float(mechanism.box)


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



def _best_edge(normals: np.ndarray, offsets: np.ndarray, point: Sequence[float | None]) -> int:
    """The edge with the largest separation ``n_e . p - b_e`` (0 when ``p`` is unset)."""
    if any(v is None for v in point):
        return 0
    return int(np.argmax(normals @ np.asarray(point, dtype=float) - offsets))


def admits(constraints: Sequence[DesignConstraint], topology: Topology) -> bool:
    """True when every constraint admits ``topology`` (:meth:`DesignConstraint.admits`)."""
    return all(c.admits(topology) for c in constraints)



def _attach(model: pyo.ConcreteModel, constraints: Sequence[DesignConstraint], margin: float = 0.0) -> pyo.Block:
    if model.component("design_constraints") is not None:
        raise OptionsError(f"model {model.name!r} already has design_constraints; apply all design "
                           "constraints in one call")
    if model.component("mechanism") is None:
        raise OptionsError(f"model {model.name!r} has no mechanism block; build it with "
                           "linkage_micp.model.build_model or linkage_micp.refine.build_refine_model")
    model.design_constraints = DesignConstraintBlock(range(len(constraints)), constraints=list(constraints),
                                                     margin=margin)
    return model.design_constraints


def apply_to_micp(model: pyo.ConcreteModel, constraints: Sequence[DesignConstraint]) -> pyo.Block:
    """Add every constraint to an MICP model of :func:`linkage_micp.model.build_model` as
    ``model.design_constraints[k]`` (in the order given); returns that indexed block."""
    return _attach(model, list(constraints))


class _RefineExtra:
    """Picklable ``extra`` callable for :func:`linkage_micp.refine.refine`."""

    def __init__(self, constraints: tuple[DesignConstraint, ...], margin: float) -> None:
        self.constraints, self.margin = constraints, margin

    def __call__(self, model: pyo.ConcreteModel) -> None:
        _attach(model, self.constraints, self.margin)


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
