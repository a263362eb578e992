"""Fits of one topology's geometry: how design constraints state themselves on them
(:class:`FitSetup`), the multi-start schedule of screening, racing and fitting to convergence,
and :func:`fit_topology`, which returns the fits as linkages (module docstring of
:mod:`linkage_micp.incumbent`).

Under free timing (``docs/timing.md``) the sample angles are variables of the fit
(:mod:`~linkage_micp.incumbent.angles`), started uniform in the target's arc length, and the
best fits are then settled by alternation, as refinement's first stage does: their angles
re-matched by :func:`~linkage_micp.timing.match_timing` (dense, ordered), refitted from there,
the better kept, for at most ``settle_rounds`` rounds (:func:`_settle`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import LinkageFormatError, OptionsError
from ..kinematics import crank_angles
from ..linkage import FIXED, Linkage
from ..target import Normalization, check_target
from ..timing import MatchedTiming, check_timing, match_timing
from ..topology import Topology
from .angles import check_angles, logits, start_timings
from .least_squares import levenberg_marquardt
from .problem import Penalty, Problem, forward, residuals
from .starts import aligned_starts, orientations

if TYPE_CHECKING:
    from ..constraints import DesignConstraint

__all__ = ["Fit", "FitSetup", "fit_topology", "SETTLE", "SETTLE_ROUNDS", "ANGLE_BOX"]

SETTLE = 2
"""Fits settled under free timing (:func:`fit_topology`'s ``settle``): the best by their own
residual. Matching dominates the cost of a free-timing fit (about 65% of the engine's time with
4): on hidden 5-node linkages at uneven angles (T = 12, 16) 1, 2 and 4 reached the same errors
at equal work (600), 2 in less time than 4 (16 s against 33 s, 24 s against 26 s)."""

SETTLE_ROUNDS = 2
"""Rounds of re-matching and refitting per settled fit (``settle_rounds``): each costs one
:func:`~linkage_micp.timing.match_timing` and one fit to convergence per fit that improved."""

ANGLE_BOX = 1000.0
"""The soft ``box`` (:func:`fit_topology`, normalized units) of fits that hold a minimum
transmission angle above the default (the pipeline's choice, ``synthesis.incumbents``). Far
pivots are how a linkage keeps large transmission angles on a shape no small linkage traces: a
rod 400 target sizes long moves its node almost on a line (a slider in the limit; the sagitta of
a unit travel on a radius of 1000 is 1.3e-4). On the kidney curve at 30 degrees the plain
multi-start fit of ``benchmarks/min_angle.py`` (no box) found a 5-node linkage (pivots 422 target
sizes away, angle 72.9 degrees, rms_rel 1.35e-3) that the default box of 5 excludes: in 6 fits
of 8 starts of its topology the best error meeting the angle was 0.0215 at box 5, 0.0056 at box
50, 0.0015-0.0019 at box 1000."""

_FIT_ELEMENTS = 2**20
"""Jacobian entries per node (starts times grid angles times parameters) evaluated at once
(:func:`_fit` fits the starts in chunks of that size): bounds the memory, linear in ``T``."""


@dataclass(frozen=True)
class Fit:
    """One least-squares fit of a topology's geometry (in the target's units).

    ``sum_sq``: the end effector's squared error summed over the ``T`` samples, as fitted
    (timed), or at the matched angles (free timing: ``matched.sum_sq``, the error verification
    reports); ``penalty``: the squared singularity, design-constraint and box penalties left at
    the fit; ``cost = sum_sq + penalty``. Under free timing ``angles`` ``(T,)`` are the matched
    crank angles and ``matched`` the :func:`~linkage_micp.timing.match_timing` record (None
    under timed timing).
    """

    linkage: Linkage
    topology: Topology
    direction: int
    sum_sq: float
    penalty: float
    angles: np.ndarray | None = field(default=None, compare=False)
    matched: MatchedTiming | None = field(default=None, compare=False, repr=False)

    @property
    def cost(self) -> float:
        return self.sum_sq + self.penalty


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


def _fit(problem: Problem, starts: _Starts, max_iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Levenberg-Marquardt on ``starts``, in chunks of at most :data:`_FIT_ELEMENTS` Jacobian
    entries per node (the starts are independent: chunking changes no result)."""

    def residual(points: np.ndarray, rows: np.ndarray, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
        return residuals(problem, points, part.direction[rows], part.orientation[rows], jacobian)

    chunk = max(1, _FIT_ELEMENTS // (2 * len(problem.angles) * starts.x.shape[1]))
    out = []
    for first in range(0, len(starts), chunk):
        part = starts.take(np.arange(first, min(first + chunk, len(starts))))
        out.append(levenberg_marquardt(residual, part.x, max_iterations, part.frozen, problem.deadline))
    return np.concatenate([x for x, _ in out]), np.concatenate([r for _, r in out])


def _evaluate(problem: Problem, starts: _Starts) -> np.ndarray:
    """The residuals of ``starts`` (no Jacobian), in chunks of at most :data:`_FIT_ELEMENTS`
    grid coordinates per node."""
    chunk = max(1, _FIT_ELEMENTS // (2 * len(problem.angles)))
    return np.concatenate([residuals(problem, part.x, part.direction, part.orientation)[0]
                           for part in (starts.take(np.arange(first, min(first + chunk, len(starts))))
                                        for first in range(0, len(starts), chunk))])


def _penalized(problem: Problem, starts: _Starts, max_iterations: int) -> tuple[np.ndarray, np.ndarray]:
    """Second phase: re-fit with the singularity penalty of ``problem`` the starts where a
    penalty is active. (Penalizing singularity from the start makes the fit stall far from exact
    solutions: the path to them often crosses near-singular poses.) Returns all points and their
    residuals."""
    r = _evaluate(problem, starts)
    rows = np.flatnonzero(np.any(r[:, 2 * len(problem.target):-problem.geometry] > 0.0, axis=1))
    x = starts.x
    if rows.size:
        x, r = x.copy(), r.copy()
        x[rows], r[rows] = _fit(problem, starts.take(rows), max_iterations)
    return x, r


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
    timing: str = "timed",
    closed: bool = True,
    settle: int = SETTLE,
    settle_rounds: int = SETTLE_ROUNDS,
    deadline: float = math.inf,
) -> list[Fit]:
    """Multi-start least-squares fits of ``topology``'s geometry to ``target`` (module docstring).

    ``target`` ``(T, 2)`` should be normalized (bounding box centred, larger side 1: the soft
    ``box`` is in those units). ``screen * race * n_starts * len(directions)`` random linkages are
    drawn (each dyad with ``|sin| >= min_sin`` at the samples) and aligned onto the target with
    their best crank phase and direction among ``directions``
    (:func:`~linkage_micp.incumbent.starts.aligned_starts`), and the
    ``race * n_starts * len(directions)`` with the smallest residual among those that assemble
    on the fitting grid are kept; all of them get ``race_iterations`` Levenberg-Marquardt steps, and
    the ``n_starts * len(directions)`` best go on for up to ``max_iterations`` steps, then a
    second phase of ``max_iterations // 4`` steps with the singularity penalty where a penalty
    is active.
    ``substeps``: fitting-grid angles per target sample (assembly, singularity and the design
    constraints' penalties are checked there). ``min_sin``, ``sin_weight``: the penalty
    ``sin_weight * max(0, min_sin - |sin|)`` (``sin_weight=0`` turns it off). ``box``:
    every coordinate is softly held in ``[-box, box]`` (``max(0, |x| - box)`` residuals): without
    it, fits to curves no linkage traces exactly drift towards ever longer rods (a slider in the
    limit) and lose precision; the pipeline widens it to :data:`ANGLE_BOX` under a minimum angle
    above the default, where far pivots are what keeps the angle large.
    ``constraints``: design constraints (:mod:`linkage_micp.constraints`, user units mapped to
    the target's by ``normalization``, default the identity), each stated on the fits by its
    ``build_fit`` (:class:`FitSetup`): pinned points are fixed parameters of every start and
    fit, penalties join the least squares from the start, times ``penalty_weight``.
    ``deadline`` (``time.time()``): no Levenberg-Marquardt iteration starts after it, so that a
    search the clock stops has no fit still running on a worker (the fits return the points
    they reached; the clock only stops work).

    ``timing="free"`` (``docs/timing.md``): the rows of ``target`` are ordered points and the
    sample angles are variables of the fit, monotone by construction
    (:mod:`~linkage_micp.incumbent.angles`). Half of the starts are the timed fit's (aligned
    onto the target, the angles ``2*pi*d/T``), half are aligned onto the target resampled
    uniformly in arc length, with the angles uniform in arc length
    (:func:`~linkage_micp.incumbent.angles.start_timings`). The ``settle`` best fits (by
    their own residual) are matched (:func:`~linkage_micp.timing.match_timing`, ``closed``),
    then settled by up to ``settle_rounds`` rounds of refitting from the matched angles
    (:func:`_settle`), and only they are returned, ranked by their matched error.

    Returns the fits that assemble on the grid with a non-zero crank radius and rod lengths,
    best (smallest ``cost``) first; the linkages are in the target's units with the topology's
    node order (ids ``n1``, ``n2``, ...); none when the pins cannot be met (more pinned pivots
    than fixed nodes).
    """
    check_timing(timing)
    target = check_target(target)
    if min(n_starts, race, screen, substeps, settle) < 1 or min(max_iterations, race_iterations, settle_rounds) < 0:
        raise OptionsError(
            "fit_topology: n_starts, race, screen, substeps, settle must be >= 1 and max_iterations, "
            f"race_iterations, settle_rounds >= 0, got {n_starts}, {race}, {screen}, {substeps}, {settle}, "
            f"{max_iterations}, {race_iterations}, {settle_rounds}"
        )
    if not directions or any(d not in (1, -1) for d in directions):
        raise OptionsError(f"fit_topology: directions must be a non-empty list of 1 and -1, got {directions!r}")
    rng = np.random.default_rng() if rng is None else rng
    setup = _setup(topology, constraints, normalization)
    if len(setup.pivots) > topology.kinds.count(FIXED):
        return []
    problem = Problem(topology, target, crank_angles(len(target) * substeps), substeps, min_sin, 0.0, box,
                       tuple(setup.penalties), penalty_weight, timing, check_angles(timing), deadline)
    starts = _initial(problem, screen * race * n_starts * len(directions), directions, rng, setup)
    cost = np.sum(_evaluate(problem, starts) ** 2, axis=1)
    best = np.argsort(np.where(np.isfinite(cost), cost, np.inf))[: race * n_starts * len(directions)]
    starts = starts.take(best[np.isfinite(cost[best])])
    if len(starts) == 0:
        return []
    x, r = _fit(problem, starts, race_iterations)
    keep = np.argsort(np.sum(r * r, axis=1))[: n_starts * len(directions)]
    starts = starts.take(keep, x[keep])
    x, r = _converge(problem, starts, max_iterations, sin_weight)
    count = 2 * len(target)
    total = np.sum(r[:, :count] ** 2, axis=1) + np.sum(r[:, count:] ** 2, axis=1)
    order = [s for s in np.argsort(total) if np.isfinite(total[s])]
    if timing == "free":
        rows = np.asarray(order[:settle], dtype=int)
        return _settle(problem, starts.take(rows, x[rows]), r[rows], closed, settle_rounds, max_iterations,
                       sin_weight)
    return [f for f in (_fit_of(problem, starts, x, r, s) for s in order) if f is not None]


def _initial(problem: Problem, count: int, directions: Sequence[int], rng: np.random.Generator,
             setup: FitSetup) -> _Starts:
    """``count`` aligned starts (:func:`~linkage_micp.incumbent.starts.aligned_starts`). Under
    free timing each of :func:`~linkage_micp.incumbent.angles.start_timings` gets its share: the
    starts are aligned onto its reference curve and their gap logits are those of its angles
    (the last logit frozen, :mod:`~linkage_micp.incumbent.angles`)."""
    topology, target = problem.topology, problem.target
    if problem.timing == "timed":
        x, direction, frozen = aligned_starts(topology, target, count, directions, rng, setup, problem.min_sin)
        return _Starts(x, direction, orientations(topology, x), frozen)
    parts = []
    for (reference, angles), share in start_timings(target, count):
        x, direction, frozen = aligned_starts(topology, reference, share, directions, rng, setup, problem.min_sin)
        z = np.broadcast_to(logits(angles[None]), (len(x), len(target)))
        last = np.arange(len(target))[None, :].repeat(len(x), 0) == len(target) - 1
        parts.append((np.concatenate([x, z], axis=1), direction, np.concatenate([frozen, last], axis=1)))
    x, direction, frozen = (np.concatenate(p) for p in zip(*parts))
    return _Starts(x, direction, orientations(topology, x[:, :problem.geometry]), frozen)


def _converge(problem: Problem, starts: _Starts, max_iterations: int, sin_weight: float
              ) -> tuple[np.ndarray, np.ndarray]:
    """``starts`` fitted to convergence, then the second phase with the singularity penalty
    (:func:`_penalized`, ``max_iterations // 4`` steps) when ``sin_weight > 0``."""
    x, r = _fit(problem, starts, max_iterations)
    if sin_weight > 0:
        x, r = _penalized(replace(problem, sin_weight=sin_weight), starts.take(np.arange(len(x)), x),
                          max_iterations // 4)
    return x, r


def _fit_of(problem: Problem, starts: _Starts, x: np.ndarray, r: np.ndarray, s: int) -> Fit | None:
    """Start ``s`` at the point ``x[s]`` with residuals ``r[s]`` as a :class:`Fit` (error as
    fitted), None when it does not assemble on the grid or a crank or rod collapsed."""
    count = 2 * len(problem.target)
    sum_sq, penalty = float(np.sum(r[s, :count] ** 2)), float(np.sum(r[s, count:] ** 2))
    if not np.isfinite(sum_sq + penalty):
        return None
    direction = starts.direction[s : s + 1]
    paths, *_ = forward(problem, x[s : s + 1], direction, starts.orientation[s : s + 1], np.zeros(1), False)
    pose = np.stack([p[0, 0] for p in paths])
    try:
        linkage = Linkage.from_pose(x[s, :2], int(direction[0]), pose, problem.topology.kinds,
                                    problem.topology.parents, end_effector=problem.topology.end_effector)
    except LinkageFormatError:   # a collapsed crank or rod (length 0) is no linkage
        return None
    return Fit(linkage, problem.topology, int(direction[0]), sum_sq, penalty)


def _matched(fit: Fit | None, target: np.ndarray, closed: bool) -> Fit | None:
    """``fit`` with its error at the matched angles (:func:`~linkage_micp.timing.match_timing`),
    None when there is no fit or no ordered assignment assembles."""
    if fit is None:
        return None
    matched = match_timing(fit.linkage, target, closed=closed)
    if not np.isfinite(matched.sum_sq):
        return None
    return replace(fit, sum_sq=matched.sum_sq, angles=matched.angles, matched=matched)


def _reposed(problem: Problem, starts: _Starts, angles: np.ndarray) -> _Starts:
    """``starts`` moved to new sample angles ``angles`` ``(B, T)`` (ordered, within one turn):
    the pose becomes the one at ``angles[:, 0]`` (the new crank angle 0), the gap logits those of
    ``angles - angles[:, :1]`` (:func:`~linkage_micp.incumbent.angles.logits`)."""
    x = starts.x
    paths, *_ = forward(problem, x, starts.direction, starts.orientation, angles[:, :1], False)
    pose = np.concatenate([p[:, 0] for p in paths], axis=1)
    return _Starts(np.concatenate([x[:, :2], pose, logits(angles)], axis=1), starts.direction,
                   starts.orientation, starts.frozen)


def _settle(problem: Problem, starts: _Starts, r: np.ndarray, closed: bool, rounds: int, max_iterations: int,
            sin_weight: float) -> list[Fit]:
    """Free timing's alternation on fitted ``starts`` (at their points, residuals ``r``): each is
    matched (:func:`_matched`); then, for up to ``rounds`` rounds, the fits that improved in the
    last round (all, in the first) are refitted from their matched angles (:func:`_reposed`,
    :func:`_converge`), and a refit replaces its fit when its matched error plus penalty is
    smaller. A block-coordinate descent, as refinement's ``_settle_angles``: the matched angles
    are the best for the geometry, the fit the best geometry (and angles) from them. Returns the
    fits, smallest ``cost`` first."""
    fits = [_matched(_fit_of(problem, starts, starts.x, r, s), problem.target, closed) for s in range(len(starts))]
    rows = np.asarray([s for s, f in enumerate(fits) if f is not None], dtype=int)
    points = starts.x.copy()
    for _ in range(rounds):
        if rows.size == 0:
            break
        moved = _reposed(problem, starts.take(rows, points[rows]), np.stack([fits[s].angles for s in rows]))
        x, r = _converge(problem, moved, max_iterations, sin_weight)
        improved = []
        for j, s in enumerate(rows):
            refit = _matched(_fit_of(problem, moved, x, r, j), problem.target, closed)
            if refit is not None and refit.cost < fits[s].cost:
                fits[s] = refit
                points[s] = x[j]
                improved.append(s)
        rows = np.asarray(improved, dtype=int)
    return sorted((f for f in fits if f is not None), key=lambda f: f.cost)
