"""Fast incumbents: multi-start least-squares fits of the geometry of enumerated topologies.

The MICP (Eq. MICP) proves global optimality, but a branch-and-bound solver without a good
incumbent wastes most of its time; this module finds excellent incumbents in seconds, which the
pipeline hands to the solver as a MIP start. For a fixed topology the geometry is the continuous
part of the paper's exact problem (Eq. NLP); here it is fitted by least squares:

- parameters: the crank centre ``c`` and the positions at crank angle 0 of every node (the motor
  node's position fixes the crank radius and phase; the rod lengths follow from the pose, as in
  :meth:`Linkage.from_pose`); each movable node keeps the orientation of its starting pose;
  parameters a design constraint pins (a fixed crank centre or pivot, :class:`FitSetup`) are
  fixed: their Levenberg-Marquardt step is zero;
- residuals: the end-effector error ``E(t_d) - target_d`` at the ``T`` crank steps
  ``t_d = 2*pi*d/T`` (the objective of Eq. NLP); the design constraints' penalties on the
  fitting grid (:data:`Penalty`: regions, rod limits; from the start); a soft box
  ``max(0, |x_j| - box)`` on every coordinate (the bounds of Eq. NLP); and, in a second phase,
  the soft singularity penalty ``weight * max(0, min_sin - |sin|)`` of every dyad at
  ``substeps * T`` equally spaced crank angles (the transmission-angle constraint of Eq. NLP,
  softened; ``min_sin`` is the user's minimum angle plus a margin in the pipeline). The penalty
  is added only once the fit has converged: the path to an exact fit often crosses near-singular
  poses, and penalizing them from the start stalls the fit far from it;
- assembly: a step after which some dyad's circles fail to meet (``h2 < 0`` in
  :func:`~linkage_micp.kinematics.dyad`) at one of those angles is rejected, so every iterate
  assembles on the fitting grid (an infinite barrier);
- solver: Levenberg-Marquardt with Marquardt's diagonal scaling, run on all starts of a topology
  at once (in chunks that bound the memory), with the exact Jacobian (forward-mode through the
  dyads: implicit differentiation of the circle equations).

Starts are random linkages of the topology, drawn as
:func:`~linkage_micp.references.random_linkage` draws them (each dyad assembling over the
cycle with at least the wanted ``|sin|``), each moved onto the target by the similarity, crank
phase and direction that best map its end-effector curve onto the target (Procrustes, by FFT
over all ``2T`` restarts; about the pinned point when one is pinned): the fits then start from
the target's shape rather than from random placements, which raises the share of starts that
reach an exact fit tenfold on the hard 5- and 6-node targets of
``benchmarks/incumbent_recovery.py``. They are screened by their initial residual, raced for a
few iterations, and the best are fitted to convergence. :func:`find_incumbents` runs this over
:func:`~linkage_micp.enumeration.topologies_up_to` in rounds of successive halving under a work
budget (starts fitted; the wall-clock budget only stops work), re-simulates the best fits
exactly (:func:`~linkage_micp.kinematics.trajectory_error`, dense full cycle), hands a fit to the
optional exact refinement only when it beats every candidate so far, and ranks the topologies
by their best exact error.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .enumeration import topologies_up_to
from .errors import LinkageFormatError, LinkageMicpError, OptionsError, TargetCurveError
from .kinematics import TrajectoryError, crank_angles, dyad, trajectory_error
from .linkage import FIXED, MOTOR, MOVABLE, Linkage
from .target import Normalization
from .topology import Topology

if TYPE_CHECKING:
    from .constraints import DesignConstraint

__all__ = ["Fit", "Candidate", "FitSetup", "FitView", "Penalty", "hinge", "fit_topology", "find_incumbents",
           "DEFAULT_WORK"]

DEFAULT_WORK = 1200
"""Default work budget of :func:`find_incumbents`: starts fitted to convergence, summed over its
fits (a fit of ``n`` starts per crank direction costs ``2 n``): for K = 6 one full round over
its 65 topologies and a little of the next. On the 2 cores of the development machine, shared
(load average 4-5.5), the 20-sample heart curve spends it in 17 s at K = 4, 31 s at K = 5 and
43 s at K = 6 (a minimum angle of 20 degrees, which doubles the fitting grid, cost 1.5-2.3x as
much at the same work); an exact fit stops the search far sooner."""

_PLACEMENT_TRIES = 8
"""Random poses tried per movable node when drawing a random linkage (:func:`_random_linkages`)."""

_ALIGN_ELEMENTS = 2**18
"""Curve samples (linkages times ``T``) drawn and aligned at once, at most 2048 linkages
(:func:`_aligned_starts`): bounds the memory, linear in ``T``."""

_FIT_ELEMENTS = 2**20
"""Jacobian entries per node (starts times grid angles times parameters) evaluated at once
(:func:`_fit` fits the starts in chunks of that size): bounds the memory, linear in ``T``."""


@dataclass(frozen=True)
class Fit:
    """One least-squares fit of a topology's geometry (in the target's units).

    ``sum_sq``: the end effector's squared error summed over the ``T`` samples, as fitted;
    ``penalty``: the squared singularity and box penalties left at the fit;
    ``cost = sum_sq + penalty``.
    """

    linkage: Linkage
    topology: Topology
    direction: int
    sum_sq: float
    penalty: float

    @property
    def cost(self) -> float:
        return self.sum_sq + self.penalty


@dataclass(frozen=True)
class Candidate:
    """A topology's best linkage, exactly re-simulated against the target.

    ``sum_sq``, ``rms_rel``, ``assembles`` and ``min_sin_angle`` are those of
    :func:`~linkage_micp.kinematics.trajectory_error` (dense full cycle); ``time`` is the wall
    time in seconds from the start of :func:`find_incumbents` to when this linkage was found;
    ``refined`` says whether it came out of the ``refine`` hook; ``error`` is the full
    :class:`~linkage_micp.kinematics.TrajectoryError`; ``required_sin`` the ``|sin|`` the search
    asked for (:func:`find_incumbents`).
    """

    linkage: Linkage
    topology: Topology
    sum_sq: float
    rms_rel: float
    assembles: bool
    min_sin_angle: float
    time: float
    refined: bool = False
    error: TrajectoryError | None = field(default=None, compare=False, repr=False)
    required_sin: float = field(default=0.0, compare=False, repr=False)

    @property
    def rank_key(self) -> tuple[bool, float, int]:
        """Sort key: assembling with ``min_sin_angle >= required_sin`` first, then smaller error,
        then fewer nodes."""
        return (not (self.assembles and self.min_sin_angle >= self.required_sin), self.sum_sq, self.topology.size)


Penalty = Callable[["FitView"], tuple[np.ndarray, "np.ndarray | None"]]
"""A design constraint's penalty on a fit: ``penalty(view)`` returns residuals ``(B, m)``, zero
where the constraint holds, and (when ``view.jacobian``) their derivatives ``(B, m, P)`` with
respect to the fit's parameters (normalized units; :func:`hinge` builds both)."""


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


def hinge(value: np.ndarray, d_value: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """``max(0, value)`` over ``(B, ...)`` flattened to ``(B, m)``, and its derivative: ``d_value``
    ``(B, ..., P)`` where ``value > 0``, else 0 (None when ``d_value`` is None)."""
    count = len(value)
    r = np.maximum(0.0, value).reshape(count, -1)
    if d_value is None:
        return r, None
    d = np.where((value > 0.0)[..., None], d_value, 0.0)
    return r, d.reshape(count, r.shape[1], -1)


class FitSetup:
    """How design constraints state themselves on the incumbent engine's fits of one topology.

    A constraint's :meth:`~linkage_micp.constraints.DesignConstraint.build_fit` receives one and
    calls :meth:`pin_centre` or :meth:`pin_pivot` (fixed parameters: zero Levenberg-Marquardt step,
    and every start is aligned onto the target about the pinned point) or :meth:`add_penalty` (a
    residual added to the least squares). Points are in user units; ``normalization`` maps them to
    the fit's normalized units (:meth:`unit`, ``scale``).
    """

    def __init__(self, topology: Topology, normalization: Normalization | None = None) -> None:
        self.topology = topology
        self.normalization = normalization or Normalization(1.0, (0.0, 0.0))
        self.scale = self.normalization.scale
        self.centre: np.ndarray | None = None
        self.pivots: list[np.ndarray] = []
        self.penalties: list[Penalty] = []

    def unit(self, point: ArrayLike) -> np.ndarray:
        """``point`` (user units) in the fit's normalized units."""
        return self.normalization.to_unit(point)

    def pin_centre(self, point: ArrayLike) -> None:
        """The crank centre fixed at ``point`` (user units)."""
        if self.centre is not None:
            raise OptionsError(f"the crank centre is pinned twice ({self.normalization.to_user(self.centre)} "
                               f"and {list(point)}); give one FixedCentre")
        self.centre = self.unit(point)

    def pin_pivot(self, point: ArrayLike) -> None:
        """One fixed node at ``point`` (user units), a different one per pivot; each start picks
        which fixed nodes at random."""
        self.pivots.append(self.unit(point))

    def add_penalty(self, penalty: Penalty) -> None:
        """A residual the least squares drives to zero (see :data:`Penalty`)."""
        self.penalties.append(penalty)


def _setup(topology: Topology, constraints: Sequence[DesignConstraint],
           normalization: Normalization | None) -> FitSetup:
    """The :class:`FitSetup` of ``topology`` with every constraint stated on it."""
    setup = FitSetup(topology, normalization)
    for constraint in constraints:
        constraint.build_fit(setup)
    return setup


@dataclass(frozen=True)
class _Problem:
    """A topology and target prepared for the vectorized residual."""

    topology: Topology
    target: np.ndarray          # (T, 2)
    angles: np.ndarray          # (T * substeps,) fitting grid; every substeps-th is a sample
    substeps: int
    min_sin: float
    sin_weight: float
    box: float
    penalties: tuple[Penalty, ...] = ()
    penalty_weight: float = 0.0


def _cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z-component of ``a x b`` over the 2-vectors on axis 2 (axis 2 is ``x, y``)."""
    return a[:, :, 0] * b[:, :, 1] - a[:, :, 1] * b[:, :, 0]


def _rod_length(x: np.ndarray, i: int, j: int, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """Distance ``(B,)`` between nodes ``i`` and ``j`` in the poses ``x`` (``j = -1``: the crank
    centre) and, with ``jacobian``, its derivative ``(B, P)``: ``+-(N_i - N_j) / |N_i - N_j|``."""
    a, b = 2 + 2 * i, 2 + 2 * j
    rod = x[:, a:a + 2] - x[:, b:b + 2]
    length = np.hypot(rod[:, 0], rod[:, 1])
    if not jacobian:
        return length, None
    d = np.zeros_like(x)
    d[:, a:a + 2] += rod / length[:, None]
    d[:, b:b + 2] -= rod / length[:, None]
    return length, d


def _forward(problem: _Problem, x: np.ndarray, direction: np.ndarray, orientation: np.ndarray,
             jacobian: bool) -> tuple[list[np.ndarray], list[np.ndarray], list[np.ndarray], list[np.ndarray]]:
    """Forward kinematics and (with ``jacobian``) its derivatives, for ``B`` parameter vectors.

    ``x`` ``(B, 2 + 2K)`` is the crank centre, then the pose at angle 0; ``direction`` ``(B,)``
    the crank directions; ``orientation`` ``(B, K)`` the movable nodes' orientations. Returns
    the node paths ``(B, n, 2)`` on the fitting grid, the dyad sines ``(B, n)``, and their
    derivatives ``(B, n, 2, P)`` and ``(B, n, P)`` with respect to ``x`` (empty lists without
    ``jacobian``). The motor node turns about the centre, ``c + R(direction t) (N_m(0) - c)``
    (the crank of the format); each movable node is the dyad of its parents with the pose's rod
    lengths (NaN where the circles do not meet). Derivatives of a dyad node ``N`` follow from
    differentiating its circle equations ``|N - P_j|^2 = r_j^2``:
    ``(N - P_j) . dN = (N - P_j) . dP_j + r_j dr_j`` for ``j = 1, 2``, a 2x2 system whose
    determinant is ``cross(N - P1, N - P2)``, non-zero away from singular poses.
    """
    topology = problem.topology
    count, n_params = x.shape
    pose = x[:, 2:].reshape(count, topology.size, 2)
    theta = direction[:, None] * problem.angles
    cos, sin_t = np.cos(theta), np.sin(theta)
    paths: list[np.ndarray] = []
    sines: list[np.ndarray] = []
    d_paths: list[np.ndarray] = []
    d_sines: list[np.ndarray] = []
    for i, kind in enumerate(topology.kinds):
        col = 2 + 2 * i
        if kind == MOTOR:
            arm = (pose[:, i] - x[:, 0:2])[:, None, :]
            paths.append(x[:, None, 0:2] + np.stack([cos * arm[..., 0] - sin_t * arm[..., 1],
                                                     sin_t * arm[..., 0] + cos * arm[..., 1]], axis=-1))
            if jacobian:
                d = np.zeros((count, len(problem.angles), 2, n_params))
                rotation = ((cos, -sin_t), (sin_t, cos))
                for k in range(2):
                    for j in range(2):
                        d[:, :, k, col + j] = rotation[k][j]
                        d[:, :, k, j] = (k == j) - rotation[k][j]
                d_paths.append(d)
        elif kind == FIXED:
            paths.append(np.broadcast_to(pose[:, None, i], paths[0].shape))
            if jacobian:
                d = np.zeros((count, 1, 2, n_params))
                d[:, :, 0, col] = d[:, :, 1, col + 1] = 1.0
                d_paths.append(d)
        else:
            p1, p2 = topology.parents[i]
            (r1, dr1), (r2, dr2) = (_rod_length(x, i, p, jacobian) for p in (p1, p2))
            r1, r2 = r1[:, None], r2[:, None]
            position, _, sin = dyad(paths[p1], paths[p2], r1, r2, orientation[:, i, None])
            paths.append(position)
            sines.append(sin)
            if jacobian:
                v1, v2 = position - paths[p1], position - paths[p2]
                d_r = [dr1, dr2]
                rhs = [np.sum(v[..., None] * d_paths[p], axis=2) + r[..., None] * dr[:, None, :]
                       for v, p, r, dr in ((v1, p1, r1, dr1), (v2, p2, r2, dr2))]
                det = _cross(v1, v2)[..., None]
                d = np.stack([(v2[..., 1:] * rhs[0] - v1[..., 1:] * rhs[1]) / det,
                              (v1[..., :1] * rhs[1] - v2[..., :1] * rhs[0]) / det], axis=2)
                d_paths.append(d)
                if problem.sin_weight:
                    dv1, dv2 = d - d_paths[p1], d - d_paths[p2]
                    d_det = (dv1[:, :, 0] * v2[..., 1:] - dv1[:, :, 1] * v2[..., :1]
                             + v1[..., :1] * dv2[:, :, 1] - v1[..., 1:] * dv2[:, :, 0])
                    d_log_r = (d_r[0] / r1 + d_r[1] / r2)[:, None, :]
                    d_sines.append(d_det / (r1 * r2)[..., None] - sin[..., None] * d_log_r)
    return paths, sines, d_paths, d_sines


def _view(topology: Topology, x: np.ndarray, paths: list[np.ndarray], d_paths: list[np.ndarray],
          jacobian: bool) -> FitView:
    """The :class:`FitView` of the poses ``x`` and their paths from :func:`_forward`."""
    lengths = [_rod_length(x, topology.kinds.index(MOTOR), -1, jacobian)]
    lengths += [_rod_length(x, i, p, jacobian) for i in range(topology.size) if topology.kinds[i] == MOVABLE
                for p in topology.parents[i]]
    paths = [p[:, :1] if kind == FIXED else p for p, kind in zip(paths, topology.kinds)]
    d_centre = None
    if jacobian:
        d_centre = np.zeros((len(x), 2, x.shape[1]))
        d_centre[:, 0, 0] = d_centre[:, 1, 1] = 1.0
    return FitView(topology, x[:, :2], paths, np.stack([v for v, _ in lengths], axis=1), jacobian, d_centre,
                   d_paths if jacobian else None,
                   np.stack([d for _, d in lengths], axis=1) if jacobian else None)


@np.errstate(all="ignore")
def _residuals(problem: _Problem, x: np.ndarray, direction: np.ndarray, orientation: np.ndarray,
               jacobian: bool = False) -> tuple[np.ndarray, np.ndarray | None]:
    """Residual vectors ``(B, m)`` — end-effector errors at the samples, then the design
    constraints' penalties (times ``penalty_weight``), then (when
    ``sin_weight`` is not 0) the singularity penalties on the fitting grid, then the box
    penalties ``max(0, |x_j| - box)`` of the parameters — and, with
    ``jacobian``, their derivatives ``(B, m, P)``. NaN rows do not assemble (floating-point
    warnings are silenced: NaN marks them)."""
    paths, sines, d_paths, d_sines = _forward(problem, x, direction, orientation, jacobian)
    ee, step = problem.topology.end_effector, problem.substeps
    parts = [(paths[ee][:, ::step] - problem.target).reshape(len(x), -1)]
    d_parts = [d_paths[ee][:, ::step].reshape(len(x), -1, x.shape[1])] if jacobian else []
    if problem.penalties:
        view = _view(problem.topology, x, paths, d_paths, jacobian)
        for penalty in problem.penalties:
            value, d_value = penalty(view)
            parts.append(problem.penalty_weight * value)
            if jacobian:
                d_parts.append(problem.penalty_weight * d_value)
    if problem.sin_weight:
        parts += [problem.sin_weight * np.maximum(0.0, problem.min_sin - np.abs(s)) for s in sines]
    parts.append(np.maximum(0.0, np.abs(x) - problem.box))
    r = np.concatenate(parts, axis=1)
    if not jacobian:
        return r, None
    if problem.sin_weight:
        d_parts += [np.where((np.abs(s) < problem.min_sin)[..., None], -problem.sin_weight * np.sign(s)[..., None] * ds,
                             0.0) for s, ds in zip(sines, d_sines)]
    d_parts.append(np.where(np.abs(x) > problem.box, np.sign(x), 0.0)[:, :, None] * np.eye(x.shape[1]))
    return r, np.concatenate(d_parts, axis=1)


def _orientations(topology: Topology, x: np.ndarray) -> np.ndarray:
    """Orientation ``(B, K)`` of each movable node in the poses ``x`` (sign of
    ``cross(P1 - N, P2 - N)``, +1 when flat, as in :meth:`Linkage.from_pose`; 0 elsewhere)."""
    pose = x[:, 2:].reshape(len(x), topology.size, 2)
    out = np.zeros((len(x), topology.size))
    for i in range(topology.size):
        if topology.kinds[i] == MOVABLE:
            a = pose[:, topology.parents[i][0]] - pose[:, i]
            b = pose[:, topology.parents[i][1]] - pose[:, i]
            out[:, i] = np.where(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0] >= 0.0, 1.0, -1.0)
    return out


def _random_linkages(topology: Topology, samples: int, count: int, rng: np.random.Generator,
                     min_sin: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """``count`` random linkages of ``topology`` and their node paths ``(count, K, samples, 2)``
    at the ``samples`` crank steps, turning in direction +1.

    Drawn as :func:`linkage_micp.references.random_linkage` draws them, in a box of half-side 1
    (the alignment of :func:`_aligned_starts` supplies scale and placement): crank centre and
    fixed pivots uniform in ``[-1, 1]^2``, crank radius 0.1 to 0.6, random crank phase, and each
    movable node, in order, the first of :data:`_PLACEMENT_TRIES` poses drawn within 1 of its
    parents at angle 0 whose dyad assembles at every step with ``|sin| >= max(0.05, min_sin)``
    (its path is NaN when none does). Returns the crank centres ``(count, 2)`` and the paths.
    """
    angles = crank_angles(samples)
    centre = rng.uniform(-1.0, 1.0, size=(count, 2))
    radius = rng.uniform(0.1, 0.6, size=(count, 1, 1))
    theta = rng.uniform(0.0, 2.0 * np.pi, size=(count, 1)) + angles
    rows = np.arange(count)
    paths = np.empty((count, topology.size, samples, 2))
    for i, kind in enumerate(topology.kinds):
        if kind == MOTOR:
            paths[:, i] = centre[:, None] + radius * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        elif kind == FIXED:
            paths[:, i] = rng.uniform(-1.0, 1.0, size=(count, 1, 2))
        else:
            p1, p2 = paths[:, topology.parents[i][0]], paths[:, topology.parents[i][1]]
            low = np.minimum(p1[:, 0], p2[:, 0]) - 1.0
            pose = low[:, None] + (np.maximum(p1[:, 0], p2[:, 0]) + 1.0 - low)[:, None] * rng.random(
                (count, _PLACEMENT_TRIES, 2))
            a, b = p1[:, None, 0] - pose, p2[:, None, 0] - pose
            orientation = np.where(a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0] >= 0.0, 1.0, -1.0)
            with np.errstate(all="ignore"):
                path, h2, sin = dyad(p1[:, None], p2[:, None], np.hypot(a[..., 0], a[..., 1])[..., None],
                                     np.hypot(b[..., 0], b[..., 1])[..., None], orientation[..., None])
            ok = np.all(h2 >= 0.0, axis=2) & np.all(np.abs(sin) >= max(0.05, min_sin), axis=2)
            pick = np.argmax(ok, axis=1)
            paths[:, i] = np.where(ok[rows, pick, None, None], path[rows, pick], np.nan)
    return centre, paths


def _alignment_scores(u: np.ndarray, v: np.ndarray, directions: Sequence[int],
                      fixed: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Residuals and similarities ``(B, len(directions) * T)`` of every crank restart.

    ``u`` ``(B, T)``: each linkage's curve (complex) about its anchor; ``v`` ``(T,)`` the target
    about its anchor. Restart ``(o, s)`` reads the curve as ``u_{(s + o d) mod T}``; the best
    ``A`` in ``min_A sum_d |A u_{(s + o d)} - v_d|^2`` is ``A = n_s / |u|^2`` with
    ``n_s = sum_d conj(u_{(s + o d)}) v_d``, leaving ``|v|^2 - |n_s|^2 / |u|^2`` (Procrustes);
    with ``A`` given (``fixed`` ``(B,)``) the residual is ``|A|^2 |u|^2 + |v|^2 - 2 Re(conj(A) n_s)``.
    ``n_s`` is a circular correlation (``o = 1``) or convolution (``o = -1``), computed by FFT:
    memory ``O(B T)``, never ``B T^2``."""
    fu, fv = np.fft.fft(u, axis=1), np.fft.fft(v)
    num = np.concatenate([np.conj(np.fft.ifft(fu * np.conj(fv), axis=1)) if o == 1 else
                          np.fft.ifft(np.fft.fft(np.conj(u), axis=1) * fv, axis=1) for o in directions], axis=1)
    den, energy = np.sum(np.abs(u) ** 2, axis=1)[:, None], float(np.sum(np.abs(v) ** 2))
    if fixed is None:
        return energy - np.abs(num) ** 2 / den, num / den
    a = fixed[:, None]
    return np.abs(a) ** 2 * den + energy - 2.0 * np.real(np.conj(a) * num), np.broadcast_to(a, num.shape)


def _pinned_nodes(topology: Topology, pivots: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """For each of ``count`` starts, the fixed nodes ``(count, pivots)`` pinned to the pivots:
    distinct, drawn at random (every assignment equally likely)."""
    fixed = np.flatnonzero(np.asarray(topology.kinds) == FIXED)
    order = np.argsort(rng.random((count, len(fixed))), axis=1)[:, :pivots]
    return fixed[order]


def _aligned_starts(topology: Topology, target: np.ndarray, count: int, directions: Sequence[int],
                    rng: np.random.Generator, setup: FitSetup | None = None, min_sin: float = 0.05
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` starts: random linkages (:func:`_random_linkages`, ``min_sin``) moved onto ``target``.

    Each linkage traces some curve ``z_d`` at the ``T`` samples. Restarting the crank at sample
    ``s`` and turning it in direction ``o`` (one of ``directions``) gives the curve
    ``z_{(s + o d) mod T}``; for each of these ``2T`` (or ``T``) curves the similarity
    ``w = A (z - a) + b`` (``A`` complex: rotation and scale) closest to the target in least squares
    (:func:`_alignment_scores`) is found and the one with the smallest residual kept: the
    linkage's pose at sample ``s``, mapped by that similarity, with crank direction ``o``. The
    anchors ``a -> b`` are the centroids of curve and target; with pins in ``setup`` (a pinned
    crank centre, else the first pinned pivot, on a fixed node :func:`_pinned_nodes` picks) the
    linkage's point and the pin, so the similarity turns and scales about the pin; with two pins
    it is the one mapping both onto theirs, and only crank phase and direction are chosen. Pinned
    parameters are then set to their pins exactly (further pins move their nodes there). A
    similarity maps a linkage to a linkage (same orientations) whose curve is the mapped curve,
    so every start already has the target's shape as far as its random geometry allows.

    Returns the parameter vectors ``(count, 2 + 2K)`` (NaN for linkages that do not assemble),
    their directions ``(count,)`` and which parameters are pinned ``(count, 2 + 2K)``.
    """
    samples, n_params = len(target), 2 + 2 * topology.size
    pins = [] if setup is None else ([setup.centre] if setup.centre is not None else []) + list(setup.pivots)
    pins = [complex(p[0], p[1]) for p in pins]
    signs = np.repeat(np.asarray(directions, dtype=float), samples)
    w = target[:, 0] + 1j * target[:, 1]
    chunk = max(1, min(2048, _ALIGN_ELEMENTS // samples))
    x, direction, frozen = [], [], []
    for size in np.diff(np.append(np.arange(0, count, chunk), count)):
        centre, paths = _random_linkages(topology, samples, int(size), rng, min_sin)
        z = paths[..., 0] + 1j * paths[..., 1]                               # (B, K, T)
        rows = np.arange(len(z))
        nodes = _pinned_nodes(topology, len(setup.pivots), len(z), rng) if setup and setup.pivots else None
        points = [centre[:, 0] + 1j * centre[:, 1]] if setup is not None and setup.centre is not None else []
        points += [] if nodes is None else [z[rows, nodes[:, j], 0] for j in range(nodes.shape[1])]
        curve = z[:, topology.end_effector]
        anchor, goal = (points[0], pins[0]) if pins else (curve.mean(axis=1), w.mean())
        with np.errstate(all="ignore"):
            fixed = (pins[1] - pins[0]) / (points[1] - points[0]) if len(pins) > 1 else None
            residual, scales = _alignment_scores(curve - anchor[:, None], w - goal, directions, fixed)
            best = np.argmin(np.where(np.isfinite(residual), residual, np.inf), axis=1)
            scale, shift = scales[rows, best], best % samples
            pose = scale[:, None] * (z[rows, :, shift] - anchor[:, None]) + goal
            crank = scale * (centre[:, 0] + 1j * centre[:, 1] - anchor) + goal
        start = np.concatenate([np.stack([crank.real, crank.imag], axis=-1),
                                np.stack([pose.real, pose.imag], axis=-1).reshape(len(z), -1)], axis=1)
        pinned = np.zeros(start.shape, dtype=bool)
        columns = [np.zeros(len(z), dtype=int)] if setup is not None and setup.centre is not None else []
        columns += [] if nodes is None else [2 + 2 * nodes[:, j] for j in range(nodes.shape[1])]
        for column, pin in zip(columns, pins):
            for k, value in enumerate((pin.real, pin.imag)):
                start[rows, column + k] = value
                pinned[rows, column + k] = True
        x.append(start)
        direction.append(signs[best])
        frozen.append(pinned)
    return np.concatenate(x), np.concatenate(direction), np.concatenate(frozen).reshape(-1, n_params)


def _levenberg_marquardt(
    residual: Callable[[np.ndarray, np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
    x: np.ndarray,
    max_iterations: int,
    frozen: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimize ``|residual(x_s)|^2`` from every start ``x_s`` (rows of ``x``) at once.

    ``residual(points, rows, jacobian)`` evaluates the points ``(m, n)`` with the settings of
    starts ``rows`` ``(m,)``, returning residuals and (with ``jacobian``) their Jacobian.
    ``frozen`` ``(count, n)`` marks fixed parameters: their rows and columns of the normal
    equations are replaced by the identity and their gradient by 0, so their step is exactly 0.
    Each iteration solves ``(J'J + lam diag(J'J)) dx = -J'r`` per start, accepts ``dx`` when the
    cost drops (``lam /= 3``) and otherwise raises ``lam`` fourfold; a non-assembling trial (NaN
    residual) is a failed step. A start stops when its cost falls below 1e-26, its relative
    decrease below 1e-12, ``lam`` reaches 1e10, or its Jacobian is not finite (a rod of length
    0). Returns the final points and residuals.
    """
    count, n = x.shape
    x = x.copy()
    r, _ = residual(x, np.arange(count), False)
    cost = np.sum(r * r, axis=1)
    lam = np.full(count, 1e-3)
    active = np.isfinite(cost)
    eye = np.eye(n)
    for _ in range(max_iterations):
        rows = np.flatnonzero(active)
        if rows.size == 0:
            break
        ra, jac = residual(x[rows], rows, True)
        broken = ~np.isfinite(jac).all(axis=(1, 2))
        active[rows[broken]] = False
        rows, ra, jac = rows[~broken], ra[~broken], jac[~broken]
        if rows.size == 0:
            break
        xa, free = x[rows], ~frozen[rows]
        jac = jac * free[:, None, :]
        normal = jac.transpose(0, 2, 1) @ jac
        gradient = jac.transpose(0, 2, 1) @ ra[..., None]
        diagonal = np.diagonal(normal, axis1=1, axis2=2) + 1e-12
        damped = normal + (lam[rows, None, None] * diagonal[:, :, None] + ~free[:, :, None]) * eye
        with np.errstate(all="ignore"):
            trial = xa - np.linalg.solve(damped, gradient)[..., 0]
            rt, _ = residual(trial, rows, False)
        ct = np.sum(rt * rt, axis=1)
        better = ct < cost[rows]
        gain = np.where(better, (cost[rows] - ct) / np.maximum(cost[rows], 1e-300), 1.0)
        x[rows[better]], r[rows[better]], cost[rows[better]] = trial[better], rt[better], ct[better]
        lam[rows] = np.where(better, np.maximum(lam[rows] / 3.0, 1e-12), lam[rows] * 4.0)
        done = (cost[rows] < 1e-26) | (gain < 1e-12) | (lam[rows] >= 1e10)
        active[rows[done]] = False
    return x, r


@dataclass(frozen=True)
class _Starts:
    """Starts of one topology: parameters ``x`` ``(B, P)``, crank directions ``(B,)``, the movable
    nodes' orientations ``(B, K)`` and the pinned parameters ``frozen`` ``(B, P)``."""

    x: np.ndarray
    direction: np.ndarray
    orientation: np.ndarray
    frozen: np.ndarray

    def __len__(self) -> int:
        return len(self.x)

    def take(self, rows: np.ndarray, x: np.ndarray | None = None) -> _Starts:
        """The starts ``rows``, at the points ``x`` when given."""
        return _Starts(self.x[rows] if x is None else x, self.direction[rows], self.orientation[rows],
                       self.frozen[rows])


def _fit(problem: _Problem, starts: _Starts, max_iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on ``starts``, in chunks of at most :data:`_FIT_ELEMENTS` Jacobian
    entries per node (the starts are independent: chunking changes no result)."""

    def residual(points: np.ndarray, rows: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        return _residuals(problem, points, part.direction[rows], part.orientation[rows], jacobian)

    chunk = max(1, _FIT_ELEMENTS // (2 * len(problem.angles) * starts.x.shape[1]))
    out = []
    for first in range(0, len(starts), chunk):
        part = starts.take(np.arange(first, min(first + chunk, len(starts))))
        out.append(_levenberg_marquardt(residual, part.x, max_iterations, part.frozen))
    return np.concatenate([x for x, _ in out]), np.concatenate([r for _, r in out])


def _evaluate(problem: _Problem, starts: _Starts) -> np.ndarray:
    """The residuals of ``starts`` (no Jacobian), in chunks of at most :data:`_FIT_ELEMENTS`
    grid coordinates per node."""
    chunk = max(1, _FIT_ELEMENTS // (2 * len(problem.angles)))
    return np.concatenate([_residuals(problem, part.x, part.direction, part.orientation)[0]
                           for part in (starts.take(np.arange(first, min(first + chunk, len(starts))))
                                        for first in range(0, len(starts), chunk))])


def _penalized(problem: _Problem, starts: _Starts, max_iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Second phase: re-fit with the singularity penalty of ``problem`` the starts where a
    penalty is active. (Penalizing singularity from the start makes the fit stall far from exact
    solutions: the path to them often crosses near-singular poses.) Returns all points and their
    residuals."""
    r = _evaluate(problem, starts)
    rows = np.flatnonzero(np.any(r[:, 2 * len(problem.target):-starts.x.shape[1]] > 0.0, axis=1))
    x = starts.x
    if rows.size:
        x, r = x.copy(), r.copy()
        x[rows], r[rows] = _fit(problem, starts.take(rows), max_iterations)
    return x, r


def _check_target(target: ArrayLike) -> np.ndarray:
    """``target`` as a finite ``(T, 2)`` array with ``T >= 2`` and a bounding box of non-zero size."""
    array = np.asarray(target, dtype=float)
    if array.ndim != 2 or array.shape[1] != 2 or len(array) < 2 or not np.all(np.isfinite(array)):
        raise TargetCurveError(
            f"target must be a finite array of shape (T, 2) with T >= 2, got shape {array.shape}; "
            "normalize it first (linkage_micp.target.normalize)"
        )
    if not np.ptp(array, axis=0).max() > 0:
        raise TargetCurveError(f"target: all {len(array)} points are equal; a curve needs points that differ")
    return array


def fit_topology(
    topology: Topology,
    target: ArrayLike,
    *,
    n_starts: int = 16,
    rng: np.random.Generator | None = None,
    directions: Sequence[int] = (1, -1),
    race: int = 4,
    race_iterations: int = 10,
    screen: int = 10,
    max_iterations: int = 100,
    substeps: int = 1,
    min_sin: float = 0.1,
    sin_weight: float = 1.0,
    box: float = 5.0,
    constraints: Sequence[DesignConstraint] = (),
    normalization: Normalization | None = None,
    penalty_weight: float = 10.0,
) -> list[Fit]:
    """Multi-start least-squares fits of ``topology``'s geometry to ``target`` (module docstring).

    ``target`` ``(T, 2)`` should be normalized (bounding box centred, larger side 1: the soft
    ``box`` is in those units). ``screen * race * n_starts * len(directions)`` random linkages are
    drawn (each dyad with ``|sin| >= min_sin`` at the samples) and aligned onto the target with
    their best crank phase and direction among ``directions`` (:func:`_aligned_starts`), and the
    ``race * n_starts * len(directions)`` with the smallest residual among those that assemble on
    the fitting grid are kept; all of them get ``race_iterations`` Levenberg-Marquardt steps, and
    the ``n_starts * len(directions)`` best go on for up to ``max_iterations`` steps, then a
    second phase of ``max_iterations // 4`` steps with the singularity penalty where a penalty
    is active.
    ``substeps``: fitting-grid angles per target sample (assembly, singularity and the design
    constraints' penalties are checked there). ``min_sin``, ``sin_weight``: the penalty
    ``sin_weight * max(0, min_sin - |sin|)`` (``sin_weight=0`` turns it off). ``box``:
    every coordinate is softly held in ``[-box, box]`` (``max(0, |x| - box)`` residuals): without
    it, fits to curves no linkage traces exactly drift towards ever longer rods (a slider in the
    limit) and lose precision.
    ``constraints``: design constraints (:mod:`linkage_micp.constraints`, user units mapped to
    the target's by ``normalization``, default the identity), each stated on the fits by its
    ``build_fit`` (:class:`FitSetup`): pinned points are fixed parameters of every start and
    fit, penalties join the least squares from the start, times ``penalty_weight``.

    Returns the fits that assemble on the grid with a non-zero crank radius and rod lengths,
    best (smallest ``cost``) first; the linkages are in the target's units with the topology's
    node order (ids ``n1``, ``n2``, ...); none when the pins cannot be met (more pinned pivots
    than fixed nodes).
    """
    target = _check_target(target)
    if min(n_starts, race, screen, substeps) < 1 or min(max_iterations, race_iterations) < 0:
        raise OptionsError(
            "fit_topology: n_starts, race, screen, substeps must be >= 1 and max_iterations, race_iterations "
            f">= 0, got {n_starts}, {race}, {screen}, {substeps}, {max_iterations}, {race_iterations}"
        )
    if not directions or any(d not in (1, -1) for d in directions):
        raise OptionsError(f"fit_topology: directions must be a non-empty list of 1 and -1, got {directions!r}")
    rng = np.random.default_rng() if rng is None else rng
    setup = _setup(topology, constraints, normalization)
    if len(setup.pivots) > topology.kinds.count(FIXED):
        return []
    problem = _Problem(topology, target, crank_angles(len(target) * substeps), substeps, min_sin, 0.0, box,
                       tuple(setup.penalties), penalty_weight)
    x, direction, frozen = _aligned_starts(topology, target, screen * race * n_starts * len(directions),
                                           directions, rng, setup, min_sin)
    starts = _Starts(x, direction, _orientations(topology, x), frozen)
    cost = np.sum(_evaluate(problem, starts) ** 2, axis=1)
    best = np.argsort(np.where(np.isfinite(cost), cost, np.inf))[: race * n_starts * len(directions)]
    starts = starts.take(best[np.isfinite(cost[best])])
    if len(starts) == 0:
        return []
    x, r = _fit(problem, starts, race_iterations)
    keep = np.argsort(np.sum(r * r, axis=1))[: n_starts * len(directions)]
    starts = starts.take(keep, x[keep])
    x, r = _fit(problem, starts, max_iterations)
    if sin_weight > 0:
        x, r = _penalized(replace(problem, sin_weight=sin_weight), starts.take(np.arange(len(x)), x),
                          max_iterations // 4)
    sum_sq = np.sum(r[:, : 2 * len(target)] ** 2, axis=1)
    penalty = np.sum(r[:, 2 * len(target):] ** 2, axis=1)
    fits = []
    for s in np.argsort(sum_sq + penalty):
        if not np.isfinite(sum_sq[s] + penalty[s]):
            continue
        direction = starts.direction[s : s + 1]
        paths, *_ = _forward(problem, x[s : s + 1], direction, starts.orientation[s : s + 1], False)
        pose = np.stack([p[0, 0] for p in paths])
        try:
            linkage = Linkage.from_pose(x[s, :2], int(direction[0]), pose, topology.kinds, topology.parents,
                                        end_effector=topology.end_effector)
        except LinkageFormatError:   # a collapsed crank or rod (length 0) is no linkage
            continue
        fits.append(Fit(linkage, topology, int(direction[0]), float(sum_sq[s]), float(penalty[s])))
    return fits


def _candidate(linkage: Linkage, topology: Topology, target: np.ndarray, started: float, refined: bool,
               required_sin: float) -> Candidate:
    """``linkage`` exactly re-simulated against ``target`` (dense full cycle)."""
    error = trajectory_error(linkage, target)
    return Candidate(linkage, topology, error.sum_sq, error.rms_rel, error.assembles, error.min_sin_angle,
                     time.perf_counter() - started, refined, error, required_sin)


def _best_candidate(
    fits: list[Fit],
    target: np.ndarray,
    started: float,
    evaluate: int,
    refine: Callable[[Linkage, np.ndarray], object] | None,
    refine_top: int,
    leader: Candidate | None,
    required_sin: float,
) -> Candidate | None:
    """The best of the ``evaluate`` best fits re-simulated exactly and of the ``refine`` hook's
    results on the ``refine_top`` best of those, which are refined only when the best of them
    beats ``leader`` (the best candidate so far over all topologies, or None): refinement costs
    more than a fit, and spent on every topology it would starve the search. A refinement that
    fails or raises a library error is skipped."""
    ranked = sorted((_candidate(f.linkage, f.topology, target, started, False, required_sin) for f in fits[:evaluate]),
                    key=lambda c: c.rank_key)
    out = list(ranked)
    if refine is not None and ranked and (leader is None or ranked[0].rank_key < leader.rank_key):
        for c in ranked[:refine_top]:
            try:
                result = refine(c.linkage, target)
            except LinkageMicpError:
                continue
            if getattr(result, "success", True):
                out.append(_candidate(result.linkage, c.topology, target, started, True, required_sin))
    return min(out, key=lambda c: c.rank_key, default=None)


def find_incumbents(
    target_unit: ArrayLike,
    max_nodes: int,
    *,
    time_budget: float = 30.0,
    seed: int = 0,
    refine: Callable[[Linkage, np.ndarray], object] | None = None,
    n_starts: int = 8,
    rounds: int | None = None,
    work: int = DEFAULT_WORK,
    keep: int = 4,
    max_starts: int = 256,
    evaluate: int = 4,
    refine_top: int = 1,
    tolerance: float = 1e-10,
    admit: Callable[[Topology], bool] | None = None,
    exact_needed: int = 1,
    required_sin: float = 0.0,
    **fit_options: object,
) -> list[Candidate]:
    """Good linkages for ``target_unit`` over every topology of 3 to ``max_nodes`` nodes.

    ``target_unit`` ``(T, 2)``: the target in normalized units (row ``d`` at crank angle
    ``2*pi*d/T``). Successive halving: round 0 fits every topology of
    :func:`~linkage_micp.enumeration.topologies_up_to` (smallest first) with ``n_starts`` starts
    per crank direction (:func:`fit_topology`, extra ``fit_options`` passed on: design
    ``constraints`` and their ``normalization``, ``min_sin``, ``substeps``, ...); each later round
    fits the better half (at least ``keep``) of the previous round's topologies with twice the
    starts (at most ``max_starts``), with fresh random starts. After each fit the ``evaluate`` best fits are re-simulated
    exactly (:func:`~linkage_micp.kinematics.trajectory_error`: error at the samples, assembly
    and ``|sin|`` over the dense full cycle), and ``refine(linkage, target_unit)`` — e.g.
    ``functools.partial(linkage_micp.refine.refine, min_transmission_angle=...)``, any callable
    returning an object with ``linkage`` and ``success`` — is applied to the ``refine_top`` best
    when the best of them beats every candidate found so far (unsuccessful results and library
    errors, e.g. a failed solver, are skipped). ``admit(topology)``, when given, selects the
    topologies to fit (e.g. :func:`linkage_micp.constraints.admits` of design constraints).
    ``required_sin``: candidates whose dense-cycle ``|sin|`` falls below it (the minimum
    transmission angle verification will ask) rank after those that meet it.

    The budget is counted in work: a fit starts only while fewer than ``work`` starts
    (``n_starts`` times the crank directions, summed over the fits so far) have been fitted, and
    only within ``rounds`` rounds (None: no limit but ``work``). The search also stops as soon as
    ``exact_needed`` topologies have a candidate that assembles, meets ``required_sin`` and has
    ``rms_rel <= tolerance`` (several, when alternatives are wanted), and when ``time_budget`` seconds (wall clock,
    checked before each fit) are spent: the clock only stops work, so the result depends only on
    ``seed`` and the options (each fit draws from a generator seeded with ``seed``, the round and
    the topology's position) unless the time budget cuts the search short. Returns one
    :class:`Candidate` per topology fitted — its best linkage over all rounds — assembling ones
    first, then by ``sum_sq``, then by size; none at once when no topology is admitted.
    """
    target = _check_target(target_unit)
    if not time_budget > 0 or (rounds is not None and rounds < 1) \
            or min(n_starts, keep, max_starts, evaluate, exact_needed, work) < 1 or refine_top < 0:
        raise OptionsError(
            "find_incumbents: time_budget must be > 0, rounds (or None), n_starts, keep, max_starts, evaluate, "
            f"exact_needed and work >= 1 and refine_top >= 0, got {time_budget!r}, {rounds!r}, {n_starts!r}, "
            f"{keep!r}, {max_starts!r}, {evaluate!r}, {exact_needed!r}, {work!r}, {refine_top!r}"
        )
    started = time.perf_counter()
    topologies = [t for t in topologies_up_to(max_nodes) if admit is None or admit(t)]
    directions = len(fit_options.get("directions", (1, -1)))
    best: dict[int, Candidate] = {}
    alive = list(range(len(topologies)))
    spent, round_ = 0, 0
    while alive and (rounds is None or round_ < rounds):
        starts = min(n_starts * 2**round_, max_starts)
        for index in alive:
            if spent >= work or time.perf_counter() - started > time_budget:
                return sorted(best.values(), key=lambda c: c.rank_key)
            rng = np.random.default_rng([seed, round_, index])
            fits = fit_topology(topologies[index], target, n_starts=starts, rng=rng, **fit_options)
            spent += starts * directions
            leader = min(best.values(), key=lambda c: c.rank_key, default=None)
            found = _best_candidate(fits, target, started, evaluate, refine, refine_top, leader, required_sin)
            if found is not None and (index not in best or found.rank_key < best[index].rank_key):
                best[index] = found
            if sum(not c.rank_key[0] and c.rms_rel <= tolerance for c in best.values()) >= exact_needed:
                return sorted(best.values(), key=lambda c: c.rank_key)
        ranked = sorted(alive, key=lambda i: best[i].rank_key if i in best else (True, math.inf, 0))
        alive = ranked[: max(min(keep, len(ranked)), math.ceil(len(ranked) / 2))]
        round_ += 1
    return sorted(best.values(), key=lambda c: c.rank_key)
