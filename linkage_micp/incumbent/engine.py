"""The incumbent engine's entry point: :func:`find_incumbents` fits every enumerated topology in
rounds of successive halving (:mod:`~linkage_micp.incumbent.halving`) under a work budget and
ranks their best linkages, exactly re-simulated, as :class:`Candidate` s. Under free timing
(``docs/timing.md``) a candidate's error is the ordered matched error that verification reports
(:func:`~linkage_micp.timing.match_timing`), so the engine and verification rank alike.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..enumeration import topologies_up_to
from ..errors import LinkageMicpError, OptionsError
from ..kinematics import TrajectoryError, trajectory_error
from ..linkage import Linkage
from ..target import check_target
from ..timing import MatchedTiming, check_timing, match_timing
from ..topology import Topology
from .fit import Fit, fit_topology
from .halving import successive_halving

__all__ = ["DEFAULT_WORK", "Candidate", "find_incumbents"]

DEFAULT_WORK = 1200
"""Default work budget of :func:`find_incumbents`: starts fitted to convergence, summed over its
fits (a fit of ``n`` starts per crank direction costs ``2 n``): for K = 6 one full round over
its 65 topologies and a little of the next. On the 2 cores of the development machine, shared
(load average 4-5.5), the 20-sample heart curve spends it in 17 s at K = 4, 31 s at K = 5 and
43 s at K = 6 (a minimum angle of 20 degrees, which doubles the fitting grid, cost 1.5-2.3x as
much at the same work); an exact fit stops the search far sooner."""


@dataclass(frozen=True)
class Candidate:
    """A topology's best linkage, exactly re-simulated against the target.

    ``sum_sq``, ``rms_rel``, ``assembles`` and ``min_sin_angle`` are those of
    :func:`~linkage_micp.kinematics.trajectory_error` (dense full cycle), or under free timing of
    :func:`~linkage_micp.timing.match_timing` (at the matched angles ``angles`` ``(T,)``, None
    under timed timing); ``time`` is the wall
    time in seconds from the start of :func:`find_incumbents` to when this linkage was found;
    ``refined`` says whether it came out of the ``refine`` hook; ``error`` is the full
    :class:`~linkage_micp.kinematics.TrajectoryError` (or :class:`~linkage_micp.timing.MatchedTiming`);
    ``required_sin`` the ``|sin|`` the search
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
    error: TrajectoryError | MatchedTiming | None = field(default=None, compare=False, repr=False)
    required_sin: float = field(default=0.0, compare=False, repr=False)
    angles: np.ndarray | None = field(default=None, compare=False, repr=False)

    @property
    def rank_key(self) -> tuple[bool, float, int]:
        """Sort key: assembling with ``min_sin_angle >= required_sin`` first, then smaller error,
        then fewer nodes."""
        return (not (self.assembles and self.min_sin_angle >= self.required_sin), self.sum_sq, self.topology.size)


@dataclass(frozen=True)
class _Scoring:
    """How candidates are scored: ``target``, ``timing`` and ``closed`` (free timing), the start
    time of the search and the ``required_sin`` of :func:`find_incumbents`."""

    target: np.ndarray
    timing: str
    closed: bool
    started: float
    required_sin: float

    def candidate(self, linkage: Linkage, topology: Topology, refined: bool,
                  matched: MatchedTiming | None = None) -> Candidate:
        """``linkage`` exactly re-simulated against the target (dense full cycle): at the timed
        angles, or at its matched angles under free timing (``matched`` when already known)."""
        if self.timing == "timed":
            error: TrajectoryError | MatchedTiming = trajectory_error(linkage, self.target)
            angles = None
        else:
            error = matched or match_timing(linkage, self.target, closed=self.closed)
            angles = error.angles
        return Candidate(linkage, topology, error.sum_sq, error.rms_rel, error.assembles, error.min_sin_angle,
                         time.perf_counter() - self.started, refined, error, self.required_sin, angles)


def _best_candidate(
    fits: list[Fit],
    scoring: _Scoring,
    evaluate: int,
    refine: Callable[[Linkage, np.ndarray], object] | None,
    refine_top: int,
    leader: Candidate | None,
) -> Candidate | None:
    """The best of the ``evaluate`` best fits re-simulated exactly and of the ``refine`` hook's
    results on the ``refine_top`` best of those, which are refined only when the best of them
    beats ``leader`` (the best candidate so far over all topologies, or None): refinement costs
    more than a fit, and spent on every topology it would starve the search. A refinement that
    fails or raises a library error is skipped."""
    ranked = sorted((scoring.candidate(f.linkage, f.topology, False, f.matched) for f in fits[:evaluate]),
                    key=lambda c: c.rank_key)
    out = list(ranked)
    if refine is not None and ranked and (leader is None or ranked[0].rank_key < leader.rank_key):
        for c in ranked[:refine_top]:
            try:
                result = refine(c.linkage, scoring.target)
            except LinkageMicpError:
                continue
            if getattr(result, "success", True):
                out.append(scoring.candidate(result.linkage, c.topology, True))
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
    timing: str = "timed",
    closed: bool = True,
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
    ``timing="free"`` (``docs/timing.md``): the rows are ordered points, the fits choose their
    crank angles (:func:`fit_topology`, ``timing`` and ``closed`` passed on), and candidates are
    scored at their matched angles (:func:`~linkage_micp.timing.match_timing`), as verification
    scores them; the ``refine`` hook should then refine under free timing too. A free-timing
    refinement costs several solves (settling the angles, check poses), as much as many fits,
    so under free timing it waits until every topology has been fitted once (the end of round 0)
    and a topology's fits are refined when they beat every *other* topology's candidate.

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
    check_timing(timing)
    target = check_target(target_unit)
    if not time_budget > 0 or (rounds is not None and rounds < 1) \
            or min(n_starts, keep, max_starts, evaluate, exact_needed, work) < 1 or refine_top < 0:
        raise OptionsError(
            "find_incumbents: time_budget must be > 0, rounds (or None), n_starts, keep, max_starts, evaluate, "
            f"exact_needed and work >= 1 and refine_top >= 0, got {time_budget!r}, {rounds!r}, {n_starts!r}, "
            f"{keep!r}, {max_starts!r}, {evaluate!r}, {exact_needed!r}, {work!r}, {refine_top!r}"
        )
    scoring = _Scoring(target, timing, closed, time.perf_counter(), required_sin)
    topologies = [t for t in topologies_up_to(max_nodes) if admit is None or admit(t)]
    directions = len(fit_options.get("directions", (1, -1)))
    best: dict[int, Candidate] = {}
    spent = 0

    def fit(index: int, round_: int, starts: int) -> bool:
        nonlocal spent
        if spent >= work or time.perf_counter() - scoring.started > time_budget:
            return False
        rng = np.random.default_rng([seed, round_, index])
        fits = fit_topology(topologies[index], target, n_starts=starts, rng=rng, timing=timing, closed=closed,
                            **fit_options)
        spent += starts * directions
        if timing == "free":        # refinement waits for round 0 and races the other topologies
            hook = refine if round_ > 0 or len(best.keys() - {index}) + 1 >= len(topologies) else None
            leader = min((c for i, c in best.items() if i != index), key=lambda c: c.rank_key, default=None)
        else:
            hook, leader = refine, min(best.values(), key=lambda c: c.rank_key, default=None)
        found = _best_candidate(fits, scoring, evaluate, hook, refine_top, leader)
        if found is not None and (index not in best or found.rank_key < best[index].rank_key):
            best[index] = found
        return sum(not c.rank_key[0] and c.rms_rel <= tolerance for c in best.values()) < exact_needed

    successive_halving(len(topologies), fit, lambda i: best[i].rank_key if i in best else (True, math.inf, 0),
                       n_starts=n_starts, max_starts=max_starts, keep=keep, rounds=rounds)
    return sorted(best.values(), key=lambda c: c.rank_key)
