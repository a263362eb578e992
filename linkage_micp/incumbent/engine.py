"""The incumbent engine's entry point: :func:`find_incumbents` fits every enumerated topology in
rounds of successive halving (:mod:`~linkage_micp.incumbent.halving`) under a work budget and
ranks their best linkages, exactly re-simulated, as :class:`Candidate` s. Each round's fits run
as a pool of tasks (:mod:`~linkage_micp.incumbent.pool`) on a
:class:`~linkage_micp.runner.Runner`, serially by default; their results are taken in the
order of the topologies, so any number of workers gives the same candidates. Under free timing
(``docs/timing.md``) a candidate's error is the ordered matched error that verification reports
(:func:`~linkage_micp.timing.match_timing`), so the engine and verification rank alike.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike

from ..errors import LinkageMicpError, OptionsError
from ..kinematics import TrajectoryError, trajectory_error
from ..linkage import Linkage
from ..target import check_target
from ..runner import Runner
from ..timing import MatchedTiming, check_timing, match_timing
from ..topology import Topology
from .fit import Fit, fit_topology
from .halving import successive_halving
from .pool import FitJob, FitTask, consume_in_order, tasks_of
from .schedule import (DEEP_FINISH_SHARE, DEEP_REFINED, DEFAULT_WORK, KEEP, MAX_STARTS, deep_search, default_starts,
                       searched_topologies)

__all__ = ["Incumbents", "REFINE_BELOW", "Candidate", "default_refine_below", "find_incumbents"]

REFINE_BELOW = 1e-3
"""rms_rel within which :func:`find_incumbents` refines a new leader during a search beyond
K = 6 (where exact refinement may finish a fit the least squares left close); the final leader
is refined in any case. Refining every new leader cost most of the engine's time on hidden
7-node targets (each Ipopt run takes seconds, while the workers wait for the results to be taken
in order). Up to K = 6 every new leader is refined (:func:`default_refine_below`): there the
refinement under the design constraints and the minimum angle is what ranks shape targets'
candidates, and the search is short."""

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

    def candidates(self, fits: list[Fit], evaluate: int) -> list[Candidate]:
        """The ``evaluate`` best ``fits`` re-simulated exactly (:meth:`candidate`), best first
        (:attr:`Candidate.rank_key`); run inside the pool's tasks."""
        return sorted((self.candidate(f.linkage, f.topology, False, f.matched) for f in fits[:evaluate]),
                      key=lambda c: c.rank_key)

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


def _refined(candidates: list[Candidate], scoring: _Scoring,
             refine: Callable[[Linkage, np.ndarray], object]) -> list[Candidate]:
    """The ``refine`` hook's results on ``candidates``, re-simulated exactly; a refinement that
    fails or raises a library error is skipped."""
    out = []
    for c in candidates:
        try:
            result = refine(c.linkage, scoring.target)
        except LinkageMicpError:
            continue
        if getattr(result, "success", True):
            out.append(scoring.candidate(result.linkage, c.topology, True))
    return out


def _best_candidate(
    ranked: list[Candidate],
    scoring: _Scoring,
    refine: Callable[[Linkage, np.ndarray], object] | None,
    refine_top: int,
    leader: Candidate | None,
    refine_below: float,
    tolerance: float = 0.0,
) -> tuple[Candidate | None, bool]:
    """The best of one fit's ``ranked`` candidates (:meth:`_Scoring.candidates`, best first) and
    of the ``refine`` hook's results on the ``refine_top`` best of those, and whether they were
    refined: only when the best of them beats ``leader`` (the best candidate so far over all
    topologies, or None) and is within ``refine_below`` (rms_rel) of the target, where an exact
    refinement may end the search. Refinement costs more than a fit (seconds of Ipopt, in the
    process that takes the pool's results in order), and spent on every new leader far from
    the target it would starve the search; :meth:`_Search.finish` refines the final leader. An
    exact best (:func:`_exact`: within ``tolerance``, the angle met) is not refined: it ends the
    search as it is, and its refinement would cost the Pyomo and Ipopt start-up alone."""
    out = [dataclasses.replace(c, time=time.perf_counter() - scoring.started) for c in ranked]
    ranked = list(out)
    tried = _refines(ranked, refine, leader, refine_below, tolerance)
    if tried:
        out += _refined(ranked[:refine_top], scoring, refine)
    return min(out, key=lambda c: c.rank_key, default=None), tried


def _refines(ranked: list[Candidate], refine: Callable[[Linkage, np.ndarray], object] | None,
             leader: Candidate | None, refine_below: float, tolerance: float) -> bool:
    """Whether :func:`_best_candidate` refines the best of ``ranked``: a hook, a best within
    ``refine_below`` of the target, not exact, and better than ``leader``."""
    return refine is not None and bool(ranked) and ranked[0].rms_rel <= refine_below \
        and not _exact(ranked[0], tolerance) and (leader is None or ranked[0].rank_key < leader.rank_key)


def _exact(candidate: Candidate, tolerance: float) -> bool:
    """``candidate`` meets the required angle and is within ``tolerance`` (rms_rel) of the target."""
    return not candidate.rank_key[0] and candidate.rms_rel <= tolerance


def default_refine_below(max_nodes: int) -> float:
    """The default ``refine_below`` of :func:`find_incumbents`: every new leader is refined up
    to K = 6 (``inf``), only those within :data:`REFINE_BELOW` beyond, as :func:`~linkage_micp.incumbent.schedule.default_work`
    switches to its deep search."""
    return REFINE_BELOW if deep_search(max_nodes) else math.inf


def find_incumbents(
    target_unit: ArrayLike,
    max_nodes: int,
    *,
    time_budget: float = 30.0,
    seed: int = 0,
    refine: Callable[[Linkage, np.ndarray], object] | None = None,
    n_starts: int | None = None,
    rounds: int | None = None,
    work: int = DEFAULT_WORK,
    keep: int = KEEP,
    max_starts: int = MAX_STARTS,
    evaluate: int = 4,
    refine_top: int = 1,
    tolerance: float = 1e-10,
    admit: Callable[[Topology], bool] | None = None,
    exact_needed: int = 1,
    required_sin: float = 0.0,
    refine_below: float | None = None,
    timing: str = "timed",
    closed: bool = True,
    runner: Runner | None = None,
    **fit_options: object,
) -> list[Candidate]:
    """Good linkages for ``target_unit`` over every topology of 3 to ``max_nodes`` nodes.

    ``target_unit`` ``(T, 2)``: the target in normalized units (row ``d`` at crank angle
    ``2*pi*d/T``). Successive halving: round 0 fits every topology of
    :func:`~linkage_micp.incumbent.schedule.searched_topologies` (smallest first; from K = 7 the irredundant ones) with
    ``n_starts`` (None: :func:`~linkage_micp.incumbent.schedule.default_starts`, 8, or :data:`~linkage_micp.incumbent.schedule.DEEP_STARTS` from K = 8) starts
    per crank direction (:func:`fit_topology`, extra ``fit_options`` passed on: design
    ``constraints`` and their ``normalization``, ``min_sin``, ``substeps``, ...); each later round
    fits the better half (at least ``keep``) of the previous round's topologies with twice the
    starts (at most ``max_starts``), with fresh random starts. After each fit the ``evaluate`` best fits are re-simulated
    exactly (:func:`~linkage_micp.kinematics.trajectory_error`: error at the samples, assembly
    and ``|sin|`` over the dense full cycle), and ``refine(linkage, target_unit)`` — e.g.
    ``functools.partial(linkage_micp.refine.refine, min_transmission_angle=...)``, any callable
    returning an object with ``linkage`` and ``success`` — is applied to the ``refine_top`` best
    when the best of them beats every candidate found so far and is within ``refine_below``
    (rms_rel; None: :func:`default_refine_below`) of the target, and once more to the final leader when it was not refined (from K = 7 to
    the best of the :data:`~linkage_micp.incumbent.schedule.DEEP_REFINED` best topologies, while the time lasts)
    (unsuccessful results and library errors, e.g. a failed solver, are skipped). ``admit(topology)``, when given, selects the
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
    checked before each round and after each task of the pool, and by the fits themselves, which
    stop iterating at the fitting rounds' end: ``fit_topology``'s ``deadline``) are spent: the clock only stops work, so the result depends only on
    ``seed`` and the options (each fit draws from a generator seeded with ``seed``, the round and
    the topology's position) unless the time budget cuts the search short. Returns :class:`Incumbents`, one
    :class:`Candidate` per topology fitted — its best linkage over all rounds — assembling ones
    first, then by ``sum_sq``, then by size (none at once when no topology is admitted), and what stopped the search.

    ``runner``: an entered :class:`~linkage_micp.runner.Runner` on which each round's fits run as
    a pool of tasks (:mod:`~linkage_micp.incumbent.pool`; None: serially in this process). Each
    fit's generator is seeded as above and the results are taken in the order of the topologies,
    so every number of workers gives the same candidates; only the clock, checked after each
    task, may stop a parallel search a little later or earlier than a serial one.
    """
    check_timing(timing)
    target = check_target(target_unit)
    n_starts = default_starts(max_nodes) if n_starts is None else n_starts
    if not time_budget > 0 or (rounds is not None and rounds < 1) \
            or min(n_starts, keep, max_starts, evaluate, exact_needed, work) < 1 or refine_top < 0:
        raise OptionsError(
            "find_incumbents: time_budget must be > 0, rounds (or None), n_starts, keep, max_starts, evaluate, "
            f"exact_needed and work >= 1 and refine_top >= 0, got {time_budget!r}, {rounds!r}, {n_starts!r}, "
            f"{keep!r}, {max_starts!r}, {evaluate!r}, {exact_needed!r}, {work!r}, {refine_top!r}"
        )
    refine_below = default_refine_below(max_nodes) if refine_below is None else refine_below
    scoring = _Scoring(target, timing, closed, time.perf_counter(), required_sin)
    topologies = [t for t in searched_topologies(max_nodes) if admit is None or admit(t)]
    fitting_time = time_budget * (1.0 - DEEP_FINISH_SHARE) if deep_search(max_nodes) else time_budget
    search = _Search(topologies, scoring, seed, evaluate,
                     dict(fit_options, timing=timing, closed=closed, deadline=time.time() + fitting_time),
                     _Stopping(work, time_budget, tolerance, exact_needed, refine_below, fitting_time),
                     refine, refine_top)
    successive_halving(len(topologies), lambda arms, round_, starts: search.round(runner, arms, round_, starts),
                       search.rank, n_starts=n_starts, max_starts=max_starts, keep=keep, rounds=rounds)
    search.finish(DEEP_REFINED if deep_search(max_nodes) else 1)
    return Incumbents(sorted(search.best.values(), key=lambda c: c.rank_key), search.stopped)


class Incumbents(list):
    """What :func:`find_incumbents` returns: its :class:`Candidate` s, best first (a list), and
    ``stopped``, what ended the search: ``"time"`` (the clock, work left undone), ``"work"`` (the
    work budget spent), ``"exact"`` (enough exact candidates) or ``"end"`` (successive halving
    ran to its last round, or to ``rounds``)."""

    def __init__(self, candidates: list[Candidate], stopped: str) -> None:
        super().__init__(candidates)
        self.stopped = stopped


@dataclass(frozen=True)
class _Stopping:
    """When :func:`find_incumbents` stops: ``work`` starts fitted, ``time_budget`` seconds (the
    fitting rounds after ``fitting_time``, the rest for refining the leaders), or
    ``exact_needed`` topologies within ``tolerance``."""

    work: int
    time_budget: float
    tolerance: float
    exact_needed: int
    refine_below: float
    fitting_time: float


class _Search:
    """The state of one :func:`find_incumbents` search: the best candidate per topology and the
    work spent; :meth:`round` runs one round of successive halving as a pool of tasks."""

    def __init__(self, topologies: list[Topology], scoring: _Scoring, seed: int, evaluate: int,
                 fit_options: dict[str, object], stopping: _Stopping,
                 refine: Callable[[Linkage, np.ndarray], object] | None, refine_top: int) -> None:
        self.topologies, self.scoring, self.seed, self.evaluate = topologies, scoring, seed, evaluate
        self.fit_options, self.stopping, self.refine, self.refine_top = fit_options, stopping, refine, refine_top
        self.directions = len(fit_options.get("directions", (1, -1)))  # type: ignore[arg-type]
        self.best: dict[int, Candidate] = {}
        self.spent = 0
        self.tried: set[int] = set()       # topologies whose best candidate went through refinement
        self.stopped = "end"               # what stopped the search (Incumbents.stopped)
        self.pending: tuple | None = None  # a far new leader waiting for the next fit (_consume)

    def rank(self, index: int) -> tuple[bool, float, int]:
        """Successive halving's rank of topology ``index``: its best candidate's rank key."""
        return self.best[index].rank_key if index in self.best else (True, math.inf, 0)

    def _task(self, jobs: tuple[FitJob, ...]) -> FitTask:
        return FitTask(jobs, tuple(self.topologies[j.index] for j in jobs), self.scoring.target, self.seed,
                       self.scoring, self.evaluate, self.fit_options, fit_topology)

    def _in_time(self) -> bool:
        """Whether the fitting rounds may go on (their share of the time budget is not spent)."""
        return time.perf_counter() - self.scoring.started <= self.stopping.fitting_time

    def _in_budget(self) -> bool:
        return time.perf_counter() - self.scoring.started <= self.stopping.time_budget

    def round(self, runner: Runner | None, arms: list[int], round_: int, starts: int) -> bool:
        """Fits of ``arms`` (in order) with ``starts`` starts per direction, as long as fewer
        than ``work`` starts were fitted before each (decided before any runs: the work is
        known in advance), as tasks of the pool on ``runner`` (None: serially). False when the
        search is to stop: the work or time spent, or enough exact candidates."""
        jobs = []
        for index in arms:
            if self.spent >= self.stopping.work:
                break
            jobs.append(FitJob(index, round_, starts))
            self.spent += starts * self.directions
        if not jobs or not self._in_time():
            self.stopped = "time" if jobs else "work"
            return False
        tasks = tasks_of(jobs, self.topologies, self.directions, self._task)
        done = consume_in_order(runner or Runner(workers=1), tasks, self._consume, self._in_time)
        if self.pending is not None:   # the round's last fit led: refined now, as it would have been
            done = self._flush() and done
        if not done:
            self.stopped = "exact" if self._exact_count() >= self.stopping.exact_needed else "time"
        elif len(jobs) < len(arms):
            self.stopped = "work"
        return done and len(jobs) == len(arms)

    def _exact_count(self) -> int:
        return sum(_exact(c, self.stopping.tolerance) for c in self.best.values())

    def _consume(self, job: FitJob, ranked: list[Candidate]) -> bool:
        """One fit's candidates, in the order of the search: the topology's best kept (refined
        when it leads, :func:`_best_candidate`). False when enough topologies are exact.

        The refinement of a new leader far from the target (rms_rel above :data:`REFINE_BELOW`)
        waits for the next fit (:meth:`_flush`): when that fit is exact and ends the search, the
        far leader is kept unrefined (an exact target's first, smaller topologies lead at rms_rel
        0.02-0.1 and their refinement cost the Pyomo and Ipopt start-up alone, 1.5-2.5 s of a
        run that ends at the next fit); otherwise it is refined first, as it would have been."""
        if self.pending is not None and not self._flush(ends=self._ends_search(job, ranked)):
            return False
        hook, leader = self._hook(job)
        if _refines(ranked, hook, leader, self.stopping.refine_below, self.stopping.tolerance) \
                and ranked[0].rms_rel > REFINE_BELOW:
            self.pending = (job, ranked, hook, leader)
            return True
        self._settle(job, ranked, hook, leader)
        return self._exact_count() < self.stopping.exact_needed

    def _hook(self, job: FitJob) -> tuple[Callable[[Linkage, np.ndarray], object] | None, Candidate | None]:
        """The refine hook for ``job``'s fit and the leader it must beat to be refined."""
        if self.fit_options.get("timing") == "free":   # refinement waits for round 0 and races the others
            others = [c for i, c in self.best.items() if i != job.index]
            hook = self.refine if job.round_ > 0 or len(others) + 1 >= len(self.topologies) else None
            return hook, min(others, key=lambda c: c.rank_key, default=None)
        return self.refine, min(self.best.values(), key=lambda c: c.rank_key, default=None)

    def _settle(self, job: FitJob, ranked: list[Candidate], hook: Callable[[Linkage, np.ndarray], object] | None,
                leader: Candidate | None) -> None:
        """Keep the best of ``job``'s fit (refined by ``hook`` when it beats ``leader``)."""
        index = job.index
        found, tried = _best_candidate(ranked, self.scoring, hook, self.refine_top, leader,
                                       self.stopping.refine_below, self.stopping.tolerance)
        if found is not None and (index not in self.best or found.rank_key < self.best[index].rank_key):
            self.best[index] = found
            self.tried.discard(index)
            if tried:
                self.tried.add(index)

    def _ends_search(self, job: FitJob, ranked: list[Candidate]) -> bool:
        """Whether ``job``'s fit, exact at once, brings the exact topologies to ``exact_needed``."""
        others = sum(_exact(c, self.stopping.tolerance) for i, c in self.best.items() if i != job.index)
        return bool(ranked) and _exact(ranked[0], self.stopping.tolerance) and others + 1 >= self.stopping.exact_needed

    def _flush(self, ends: bool = False) -> bool:
        """Settle the pending far leader, unrefined when the next fit ``ends`` the search; False
        when its refinement made enough topologies exact."""
        job, ranked, hook, leader = self.pending
        self.pending = None
        self._settle(job, ranked, None if ends else hook, leader)
        return self._exact_count() < self.stopping.exact_needed

    def finish(self, leaders: int) -> None:
        """The best candidates of the ``leaders`` best topologies refined when they have not been
        (the ``refine_top`` best of a topology's last fit are not kept, so its best candidate
        alone), the better of each kept: the final leader always (unless exact), the others while
        the time budget lasts."""
        if self.refine is None:
            return
        for rank, index in enumerate(sorted(self.best, key=lambda i: self.best[i].rank_key)[:leaders]):
            if rank > 0 and not self._in_budget():
                return
            if index not in self.tried and not _exact(self.best[index], self.stopping.tolerance):
                refined = _refined([self.best[index]], self.scoring, self.refine)
                self.best[index] = min([self.best[index], *refined], key=lambda c: c.rank_key)
