"""Class bounds: a proven lower bound on the trajectory error of every linkage of a class (issue #13).

The class is the one the MICP states (:class:`~linkage_micp.model.MICPOptions`): linkages of the
given canonical topologies (all of at most ``K`` nodes), either crank direction, every node in
``[-box, box]^2`` at the samples, crank and rods at least ``min_length``, the angle at every
movable node with ``|sin| >= min_sin`` at the samples (:class:`~.record.ClassStatement`).

* A topology whose end effector hangs from a fixed node is bounded by the target's best circle
  fit (:func:`~linkage_micp.anchor_bounds.fixed_anchor_bound`; the 3-node class is such a case).
* Every other topology is searched by spatial branch-and-bound over its continuous parameters
  (:mod:`.search`), with the end effector's enclosures propagated dyad by dyad
  (:mod:`.enclosure`): a box is pruned when the sum over the samples of the squared distance
  from each sample to its enclosure reaches the cutoff. On narrow boxes the centred
  (mean-value) bound of :mod:`.centred` (an affine end effector with a remainder that shrinks
  with the square of the box's width) raises it where it is tighter.

The search splits into independent subtrees (:class:`~.search.Task`: topology x crank direction
x orientations x crank-phase cell). They run in waves of :data:`WAVE` tasks, serially or on a
Dask cluster through :class:`~linkage_micp.runner.Runner`, each wave with the cutoff the earlier waves
reached; a wave's tasks do not see each other, so the numbers are the same however many workers
run them. Budgets are counted in boxes; wall time only stops the search (``complete`` False,
the bound still valid: the minimum over the open boxes).
"""

from __future__ import annotations

import itertools
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike

from ..anchor_bounds import ABS_TOL, FIXED_REL_TOL, fixed_anchor_bound
from ..errors import OptionsError
from ..runner import Runner
from ..linkage import FIXED
from ..enumeration import topologies_up_to
from ..target import normalize
from ..topology import Topology, validate_topology
from .record import ClassBound, ClassStatement, TopologyBound, rms_rel
from .search import Layout, Task, TaskResult, orientation_choices, run_task

__all__ = ["class_bound", "class_tasks", "hangs_from_fixed", "ClassBound", "ClassStatement", "TopologyBound",
           "rms_rel", "REL_TOL", "CELLS", "WAVE"]

REL_TOL = 1.0
"""Default relative precision: a box is pruned once its bound reaches half the best error met,
so a complete bound is at least half the best sum of squares (``1/sqrt(2)`` in ``rms_rel``)."""
CELLS = 4
"""Crank-phase cells per subtree of a topology, crank direction and orientations."""
WAVE = 8
"""Tasks per wave: the cutoff is shared between waves."""


def _topologies(topology_or_max_nodes: Topology | Sequence[Topology] | int) -> tuple[int | None, list[Topology]]:
    if isinstance(topology_or_max_nodes, Topology):
        topologies = [topology_or_max_nodes]
    elif isinstance(topology_or_max_nodes, (int, np.integer)) and not isinstance(topology_or_max_nodes, bool):
        return int(topology_or_max_nodes), topologies_up_to(int(topology_or_max_nodes))
    else:
        topologies = list(topology_or_max_nodes)
    for t in topologies:
        if not isinstance(t, Topology) or validate_topology(t) or t.end_effector != t.size - 1:
            raise OptionsError(f"class_bound: {t!r} is not a valid canonical topology (motor first, end effector last); "
                               "take one from linkage_micp.enumeration.enumerate_topologies or pass max_nodes")
    return None, topologies


def _check(box: float, min_length: float, min_sin: float, rel_tol: float) -> None:
    if not (math.isfinite(box) and box > 0 and 0 < min_length <= 2 * box):
        raise OptionsError(f"class_bound: need box > 0 and 0 < min_length <= 2 box, got box={box!r}, "
                           f"min_length={min_length!r}")
    if not (0 <= min_sin < 1 and rel_tol >= 0):
        raise OptionsError(f"class_bound: need 0 <= min_sin < 1 and rel_tol >= 0, got min_sin={min_sin!r}, "
                           f"rel_tol={rel_tol!r}")


def hangs_from_fixed(t: Topology) -> bool:
    """``t``'s end effector hangs from a fixed node, so it moves on a circle: the circle bound
    holds for it, whatever the timing."""
    return any(t.kinds[p] == FIXED for p in t.parents[t.end_effector])


def class_tasks(target_unit: np.ndarray, topology: Topology, *, box: float, min_length: float, min_sin: float,
                rel_tol: float, abs_tol: float, max_boxes: int, deadline: float | None,
                cells: int = CELLS) -> list[Task]:
    """The subtrees of one topology: crank direction x orientations x ``cells`` phase cells,
    ``max_boxes`` each (cutoff inf; the driver sets it per wave)."""
    layout = Layout(topology)
    lo, hi = layout.initial_box(box, min_length)
    tasks = []
    for seed, (direction, orientations, cell) in enumerate(itertools.product((1, -1), orientation_choices(topology),
                                                                             range(cells))):
        cell_lo, cell_hi = lo.copy(), hi.copy()
        cell_lo[3], cell_hi[3] = 2 * math.pi * cell / cells, 2 * math.pi * (cell + 1) / cells
        tasks.append(Task(topology, direction, orientations, cell_lo, cell_hi, target_unit, box, min_sin, math.inf,
                          rel_tol, abs_tol, max_boxes, deadline, seed, coupler=True))
    return tasks


def _run_waves(tasks: list[Task], cutoff: float, runner: Runner | None) -> list[TaskResult]:
    """Run ``tasks`` in waves of :data:`WAVE`, each with the cutoff of the waves before: the
    given one, lowered to ``best / (1 + rel_tol) - abs_tol`` by the best error they met."""
    results: list[TaskResult] = []
    for start in range(0, len(tasks), WAVE):
        wave = [replace(task, cutoff=cutoff) for task in tasks[start:start + WAVE]]
        done = [result for _, result in runner.map_ordered(run_task, dict(enumerate(wave)))] \
            if runner is not None else list(map(run_task, wave))
        results += done
        cutoff = min([cutoff] + [r.upper / (1 + task.rel_tol) - task.abs_tol for r, task in zip(done, wave)])
    return results


def class_bound(target: ArrayLike, topology_or_max_nodes: Topology | Sequence[Topology] | int, *,
                box: float = 1.5, min_length: float = 0.1, min_sin: float = 0.0, cutoff: float | None = None,
                time_limit: float | None = None, max_boxes: int | None = None, runner: Runner | None = None,
                rel_tol: float = REL_TOL, abs_tol: float = ABS_TOL, polish: bool = True) -> ClassBound:
    """A proven lower bound on ``sum_d |E(t_d) - q_d|^2`` (normalized units) over the class of
    the module docstring, for ``target`` ``(T, 2)`` in user units.

    ``topology_or_max_nodes``: a topology, a sequence of them, or ``K`` (every topology of 3 to
    ``K`` nodes). ``cutoff``: an error already attained in the class (e.g. the incumbent's
    sum of squares) or the value to prove (the search stops refining a box at it; a complete
    bound then says the class's error is at least ``min(cutoff, ...)``). ``max_boxes``: the
    budget, split equally over the subtrees; ``time_limit`` (seconds) only stops the search.
    ``runner``: an entered :class:`~linkage_micp.runner.Runner` to run the subtrees on (a local
    or running Dask cluster; None: serially in this process, the same numbers). ``rel_tol``, ``abs_tol``: boxes whose bound reaches ``best / (1 + rel_tol) -
    abs_tol`` are pruned. ``polish=False``: no local least squares for upper bounds
    (:attr:`~.search.Task.polish`): the same bound whenever it reaches ``cutoff`` (a proof), at a
    fraction of the time when the cutoff is small, and no best linkage met but box centres."""
    started = time.time()
    q, norm = normalize(target)
    max_nodes, topologies = _topologies(topology_or_max_nodes)
    _check(box, min_length, min_sin, rel_tol)
    deadline = None if time_limit is None else started + time_limit
    circle = [t for t in topologies if hangs_from_fixed(t)]
    searched = [t for t in topologies if not hangs_from_fixed(t)]
    rows: dict[Topology, TopologyBound] = {}
    limit = math.inf if cutoff is None else float(cutoff)
    circle_boxes = 0
    if circle:
        fit = fixed_anchor_bound(q, box=box, min_length=min_length, rel_tol=FIXED_REL_TOL, abs_tol=abs_tol,
                                 time_limit=time_limit, cutoff=limit)
        for t in circle:
            rows[t] = TopologyBound(t, "circle", fit.lower, math.inf, fit.boxes, fit.converged)
        # the class's bound is at most the circle's: no subtree needs to prove more
        limit, circle_boxes = min(limit, fit.lower), fit.boxes
    per_topology = [class_tasks(q, t, box=box, min_length=min_length, min_sin=min_sin, rel_tol=rel_tol,
                                abs_tol=abs_tol, max_boxes=sys.maxsize, deadline=deadline) for t in searched]
    tasks = [task for group in per_topology for task in group]
    if tasks and max_boxes is not None:
        tasks = [replace(task, max_boxes=max(1, int(max_boxes) // len(tasks))) for task in tasks]
    tasks = tasks if polish else [replace(task, polish=False) for task in tasks]
    results = _run_waves(tasks, limit, runner)
    best, best_upper = None, math.inf
    for task, result in zip(tasks, results):
        row = rows.get(task.topology)
        rows[task.topology] = TopologyBound(
            task.topology, "branch-and-bound", min(result.lower, row.lower if row else math.inf),
            min(result.upper, row.upper if row else math.inf), result.boxes + (row.boxes if row else 0),
            result.complete and (row.complete if row else True))
        if result.upper < best_upper:
            best_upper = result.upper
            best = norm.linkage_to_user(Layout(task.topology).linkage(result.best, task.direction, result.orientations))
    ordered = tuple(rows[t] for t in topologies)
    statement = ClassStatement(max_nodes, len(topologies), len(q), float(box), float(min_length), float(min_sin))
    return ClassBound(statement, min(row.lower for row in ordered), best_upper, best,
                      circle_boxes + sum(row.boxes for row in ordered if row.method != "circle"), time.time() - started,
                      all(row.complete for row in ordered), ordered)
