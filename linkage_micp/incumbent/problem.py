"""The least-squares problem of one topology's geometry: parameters, forward kinematics with
exact derivatives, and the residual vector (the objective of Eq. NLP and its softened
constraints).

Parameters ``x`` ``(B, P)``, ``P = 2 + 2K``: the crank centre ``c``, then every node's position at
crank angle 0 (the motor node's fixes the crank radius and phase, the rod lengths follow from
the pose). The crank angles at which the linkage is evaluated are an explicit argument of
:func:`forward` and :func:`residuals` (the problem's fitting grid by default), so that a caller
may give each start its own angles. Under free timing (``Problem.timing == "free"``) ``x`` has
``T`` more columns, the gap logits of the sample angles (:mod:`~linkage_micp.incumbent.angles`):
the grid angles follow from them, and their derivatives propagate through the crank pin and the
dyads like any other parameter's. The kinematics (crank pin, dyad, transmission sine, their
derivatives) is computed by the compiled kernel :mod:`~linkage_micp.incumbent.kernel`, the
compiled form of :mod:`linkage_micp.kinematics.core`'s formulas.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from ..linkage import FIXED
from ..topology import Topology
from .angles import grid_angles
from .kernel import Kinematics, kinematics

__all__ = ["Penalty", "FitView", "Problem", "forward", "view", "residuals"]

Penalty = Callable[["FitView"], tuple[np.ndarray, "np.ndarray | None"]]
"""A design constraint's penalty on a fit: ``penalty(view)`` returns residuals ``(B, m)``, zero
where the constraint holds, and (when ``view.jacobian``) their derivatives ``(B, m, P)`` with
respect to the fit's parameters (normalized units; :func:`~linkage_micp.incumbent.hinge` builds
both)."""


@dataclass(frozen=True)
class FitView:
    """What a design constraint's :data:`Penalty` sees of ``B`` linkages of one topology in a fit
    (normalized units, ``P = 2 + 2K`` parameters: the crank centre, then the pose at angle 0).

    ``centre`` ``(B, 2)``; ``paths[i]`` node ``i``'s positions ``(B, G, 2)`` on the fitting grid of
    ``G`` crank angles (``(B, 1, 2)`` for a fixed node); ``lengths`` ``(B, 1 + 2M)`` the crank
    radius, then both rods of every movable node in node order. With ``jacobian`` the ``d_``
    fields hold their derivatives (one more axis of length ``P``), else they are None.
    """

    topology: Topology
    centre: np.ndarray
    paths: list[np.ndarray]
    lengths: np.ndarray
    jacobian: bool
    d_centre: np.ndarray | None
    d_paths: list[np.ndarray] | None
    d_lengths: np.ndarray | None

    def nodes(self, end_effector: bool) -> list[int]:
        """Indices of the nodes (the end effector's only when ``end_effector``)."""
        return [i for i in range(self.topology.size) if end_effector or i != self.topology.end_effector]


@dataclass(frozen=True)
class Problem:
    """A topology and target prepared for the vectorized residual: the samples are every
    ``substeps``-th angle of the fitting grid ``angles``."""

    topology: Topology
    target: np.ndarray          # (T, 2)
    angles: np.ndarray          # (T * substeps,) fitting grid; every substeps-th is a sample
    substeps: int
    min_sin: float
    sin_weight: float
    box: float
    penalties: tuple[Penalty, ...] = ()
    penalty_weight: float = 0.0
    timing: str = "timed"       # "free": the sample angles are the gap logits after the geometry
    checks: np.ndarray = field(default_factory=lambda: np.empty(0))   # free: fixed angles after the grid
    deadline: float = math.inf  # time.time() after which no Levenberg-Marquardt iteration starts

    @property
    def geometry(self) -> int:
        """Number of geometry parameters ``2 + 2K`` (the crank centre and the pose at angle 0),
        the first columns of ``x``; the gap logits follow under free timing."""
        return 2 + 2 * self.topology.size

    def grid(self, x: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        """The fitting grid's crank angles of the parameters ``x``: ``angles`` (timed), else
        ``(B, G)`` from the gap logits (:func:`~linkage_micp.incumbent.angles.grid_angles`), then
        the fixed ``checks`` (free timing: angles spread over the whole turn whatever the sample
        angles, where assembly and the penalties hold too, :data:`~linkage_micp.timing.CHECKS`)
        and, with ``jacobian``, their derivatives ``(B, G, P)`` (None under timed timing; 0 at the
        checks)."""
        if self.timing == "timed":
            return self.angles, None
        angles, d_logits = grid_angles(x[:, self.geometry:], self.substeps, jacobian)
        angles = np.concatenate([angles, np.broadcast_to(self.checks, (len(x), len(self.checks)))], axis=1)
        if d_logits is None:
            return angles, None
        d = np.zeros((*angles.shape, x.shape[1]))
        d[:, :d_logits.shape[1], self.geometry:] = d_logits
        return angles, d


def forward(problem: Problem, x: np.ndarray, direction: np.ndarray, orientation: np.ndarray,
            angles: np.ndarray, jacobian: bool, d_angles: np.ndarray | None = None
            ) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Forward kinematics and (with ``jacobian``) its derivatives, for ``B`` parameter vectors.

    ``x`` ``(B, 2 + 2K)`` is the crank centre, then the pose at angle 0; ``direction`` ``(B,)``
    the crank directions; ``orientation`` ``(B, K)`` the movable nodes' orientations; ``angles``
    the ``G`` crank angles ``(G,)`` (or ``(B, G)``, one row per start) at which to evaluate, and
    ``d_angles`` ``(B, G, P)`` their derivatives when they depend on ``x`` (free timing).
    Returns the node paths ``(B, G, 2)``, the dyad sines ``(B, G)``, and their derivatives
    ``(B, G, 2, P)`` (``(B, 1, 2, P)`` for a fixed node) and ``(B, G, P)`` with respect to ``x``
    (empty lists without ``jacobian``; the sines' only when ``problem.sin_weight``), views of
    :func:`_kinematics`'s stacked arrays. The motor node turns about the centre,
    ``c + R(direction t) (N_m(0) - c)`` (the crank of the format); each movable node is the dyad
    of its parents with the pose's rod lengths (NaN where the circles do not meet).
    """
    return _lists(problem.topology, _kinematics(problem, x, direction, orientation, angles, jacobian, d_angles))


def _kinematics(problem: Problem, x: np.ndarray, direction: np.ndarray, orientation: np.ndarray,
                angles: np.ndarray, jacobian: bool, d_angles: np.ndarray | None) -> Kinematics:
    """The compiled kernel's stacked paths, sines and derivatives
    (:func:`~linkage_micp.incumbent.kernel.kinematics`, the core's formulas; the sines'
    derivatives only when ``problem.sin_weight``)."""
    return kinematics(problem.topology, x, direction, orientation, angles, jacobian, bool(problem.sin_weight),
                      d_angles)


def _lists(topology: Topology, k: Kinematics) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray],
                                                       list[np.ndarray]]:
    """:func:`forward`'s per-node lists of views of ``k``'s stacked arrays."""
    d_paths = [] if k.d_paths is None else [d[:, :1] if kind == FIXED else d
                                             for d, kind in zip(k.d_paths, topology.kinds)]
    return list(k.paths), list(k.sines), d_paths, [] if k.d_sines is None else list(k.d_sines)


def view(topology: Topology, x: np.ndarray, k: Kinematics) -> FitView:
    """The :class:`FitView` of the poses ``x`` and their kinematics ``k`` (:func:`_kinematics`;
    with the Jacobian when ``k`` has its derivatives)."""
    jacobian = k.d_paths is not None
    paths, _, d_paths, _ = _lists(topology, k)
    paths = [p[:, :1] if kind == FIXED else p for p, kind in zip(paths, topology.kinds)]
    d_centre = None
    if jacobian:
        d_centre = np.zeros((len(x), 2, x.shape[1]))
        d_centre[:, 0, 0] = d_centre[:, 1, 1] = 1.0
    return FitView(topology, x[:, :2], paths, k.lengths, jacobian, d_centre, d_paths if jacobian else None,
                   k.d_lengths)


@np.errstate(all="ignore")
def residuals(problem: Problem, x: np.ndarray, direction: np.ndarray, orientation: np.ndarray,
              jacobian: bool = False, angles: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray | None]:
    """Residual vectors ``(B, m)`` — end-effector errors at the samples, then the design
    constraints' penalties (times ``penalty_weight``), then (when
    ``sin_weight`` is not 0) the singularity penalties on the fitting grid, then the box
    penalties ``max(0, |x_j| - box)`` of the geometry parameters — and, with
    ``jacobian``, their derivatives ``(B, m, P)``. ``angles``: the fitting grid's crank angles
    (``(G,)`` or ``(B, G)``, every ``substeps``-th a sample; default :meth:`Problem.grid`: the
    problem's grid, or under free timing the angles of ``x``'s gap logits, differentiated). NaN
    rows do not assemble (floating-point warnings are silenced: NaN marks them)."""
    angles, d_angles = problem.grid(x, jacobian) if angles is None else (angles, None)
    k = _kinematics(problem, x, direction, orientation, angles, jacobian, d_angles)
    count, ee, step = len(x), problem.topology.end_effector, problem.substeps
    grid = slice(0, len(problem.target) * step, step)       # the samples (the checks follow the grid)
    parts = [(k.paths[ee][:, grid] - problem.target).reshape(count, -1)]
    d_parts = [k.d_paths[ee][:, grid].reshape(count, -1, x.shape[1])] if jacobian else []
    if problem.penalties:
        seen = view(problem.topology, x, k)
        for penalty in problem.penalties:
            value, d_value = penalty(seen)
            parts.append(problem.penalty_weight * value)
            if jacobian:
                d_parts.append(problem.penalty_weight * d_value)
    sines = k.sines.transpose(1, 0, 2).reshape(count, -1)     # (B, M G), dyad by dyad
    if problem.sin_weight:
        parts.append(problem.sin_weight * np.maximum(0.0, problem.min_sin - np.abs(sines)))
    geometry = x[:, :problem.geometry]
    parts.append(np.maximum(0.0, np.abs(geometry) - problem.box))
    r = np.concatenate(parts, axis=1)
    if not jacobian:
        return r, None
    if problem.sin_weight:
        d_sines = k.d_sines.transpose(1, 0, 2, 3).reshape(count, sines.shape[1], -1)
        d_parts.append(np.where((np.abs(sines) < problem.min_sin)[..., None],
                                -problem.sin_weight * np.sign(sines)[..., None] * d_sines, 0.0))
    d_parts.append(np.where(np.abs(geometry) > problem.box, np.sign(geometry), 0.0)[:, :, None]
                   * np.eye(problem.geometry, x.shape[1]))
    return r, np.concatenate(d_parts, axis=1)
