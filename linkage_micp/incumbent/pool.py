"""The incumbent engine's topology search as a pool of tasks on a :class:`~linkage_micp.runner.Runner`.

A round of successive halving (:mod:`~linkage_micp.incumbent.halving`) is a list of fits
(:class:`FitJob`: a topology, the round, the starts per crank direction). The fits are grouped
into tasks (:class:`FitTask`) of about :data:`TASK_COST` node-starts each, several seconds of
work (``docs/scaling.md``: the scheduling overhead of a few milliseconds stays far below 1 %),
and each task fits its topologies (:func:`~linkage_micp.incumbent.fit.fit_topology`, a generator
seeded with ``(seed, round, topology position)``) and re-simulates the best fits exactly: a pure
function of picklable inputs (:func:`run_task`). :func:`consume_in_order` hands the results to
the engine in job order (:meth:`~linkage_micp.runner.Runner.map_in_order`), whatever order
the workers finish them in, and stops the pool as soon
as the engine has enough: the engine sees the same sequence of fits on 1, 2 or 500 workers, so
the search gives the same candidates (unless its wall-clock budget cuts it short).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from contextlib import closing
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np

from ..topology import Topology
from .fit import Fit, fit_topology

if TYPE_CHECKING:
    from ..runner import Runner

__all__ = ["TASK_COST", "FitJob", "FitTask", "Scorer", "job_cost", "tasks_of", "run_task", "consume_in_order"]

TASK_COST = 512
"""Node-starts (starts, times crank directions, times the topology's nodes) per task of the pool
(:func:`tasks_of`): at K = 8 that is 2 fits of 16 starts, about 1 s on a quiet core and 3-6 s
on a core of the development machine shared with ten other processes; at K = 4 about 8 fits of
as many starts. Coarser tasks overshoot the engine's wall-clock budget by more (it is checked
after each task), finer ones cost more scheduling (``docs/scaling.md``)."""


class Scorer(Protocol):
    """What scores a task's fits: ``candidates(fits, evaluate)``, the ``evaluate`` best fits
    re-simulated exactly and ranked (the engine's scoring; picklable)."""

    def candidates(self, fits: list[Fit], evaluate: int) -> list[Any]: ...


@dataclass(frozen=True)
class FitJob:
    """One fit of the search: topology ``index`` (its position in the engine's list), in round
    ``round_``, with ``starts`` starts per crank direction."""

    index: int
    round_: int
    starts: int


@dataclass(frozen=True)
class FitTask:
    """Fits of a few topologies (``jobs`` and their ``topologies``) against ``target``, seeded by
    ``seed``; the best ``evaluate`` of each fit scored by ``scorer``; ``fit_options`` passed on
    to ``fit`` (:func:`~linkage_micp.incumbent.fit.fit_topology`, or a module-level function
    with its signature). Picklable."""

    jobs: tuple[FitJob, ...]
    topologies: tuple[Topology, ...]
    target: np.ndarray
    seed: int
    scorer: Scorer
    evaluate: int
    fit_options: Mapping[str, Any] = field(default_factory=dict)
    fit: Callable[..., list[Fit]] = fit_topology


def job_cost(job: FitJob, topology: Topology, directions: int) -> int:
    """Node-starts of one fit: ``starts * directions * K``."""
    return job.starts * directions * topology.size


def tasks_of(jobs: Sequence[FitJob], topologies: Sequence[Topology], directions: int,
             make: Callable[[tuple[FitJob, ...]], FitTask], cost: int | None = None) -> list[FitTask]:
    """``jobs`` in order, cut into consecutive tasks (``make(jobs)``) of at least ``cost``
    node-starts (:func:`job_cost`; None: :data:`TASK_COST`), the last one possibly less."""
    cost = TASK_COST if cost is None else cost
    tasks: list[FitTask] = []
    group: list[FitJob] = []
    spent = 0
    for job in jobs:
        group.append(job)
        spent += job_cost(job, topologies[job.index], directions)
        if spent >= cost:
            tasks.append(make(tuple(group)))
            group, spent = [], 0
    if group:
        tasks.append(make(tuple(group)))
    return tasks


def run_task(task: FitTask) -> list[list[Any]]:
    """The task's fits, one list of scored candidates per job, best first: each fit draws from
    ``np.random.default_rng([seed, round, index])``, so a job gives the same fits in any task,
    on any worker."""
    out = []
    for job, topology in zip(task.jobs, task.topologies):
        rng = np.random.default_rng([task.seed, job.round_, job.index])
        fits = task.fit(topology, task.target, n_starts=job.starts, rng=rng, **task.fit_options)
        out.append(task.scorer.candidates(fits, task.evaluate))
    return out


def consume_in_order(runner: Runner, tasks: Sequence[FitTask],
                     consume: Callable[[FitJob, list[Any]], bool], go_on: Callable[[], bool]) -> bool:
    """Runs ``tasks`` on ``runner`` and calls ``consume(job, candidates)`` for every job, in the
    order of the tasks and of their jobs. Stops (the tasks still queued are cancelled) as soon as
    ``consume`` returns False or, after a task's results are consumed, ``go_on()`` does (a wall
    clock: on the serial runner no later task starts); returns False then, True when every job
    was consumed."""
    with closing(runner.map_in_order(run_task, dict(enumerate(tasks)))) as results:
        for task, (_, result) in zip(tasks, results):
            for job, candidates in zip(task.jobs, result):
                if not consume(job, candidates):
                    return False
            if not go_on():
                return False
    return True
