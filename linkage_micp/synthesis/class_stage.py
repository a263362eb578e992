"""The class-bound stage of the pipeline: proven bounds of the exact problem over the small linkages (issue #13).

Contract: :func:`class_bounds` bounds, for every node count ``n`` from 3 to :data:`CLASS_NODES`
(and at most ``max_nodes``) that could still beat the best verified answer (its objective above
``w n`` by more than ``tolerance``; nothing without one), the error of every ``n``-node linkage of the MICP's class
(:func:`~linkage_micp.bounds.class_bound` over the topologies of ``n`` nodes, with the box and
minimum rod length the MICP is sized with,
:func:`~linkage_micp.synthesis.micp_stage.sized_class`, and the MICP's angle bound
``|sin| >= sin(2 pi / M)``), each with cutoff ``best - w n``: no more than the answer needs.
Their union is recorded on the run (:attr:`~linkage_micp.synthesis.run.Run.class_bound`); it
bounds the objective below (:meth:`~linkage_micp.bounds.ClassBound.objective_bound`) and becomes
the MICP's class-bound cuts (:mod:`linkage_micp.blocks.class_cuts`). Under free timing only the
counts whose topologies all hang from a fixed node are bounded (the circle bound holds whatever
the timing; the branch-and-bound assumes the timed crank angles).

For an exact answer the bounds only try to prove it optimal, so they do not polish linkages
for upper bounds (``class_bound(polish=False)``): polishes lower the pruning threshold only when a
linkage beats the cutoff, when no proof is possible anyway, and on a five-node answer's 4-node
bound they were most of its time (13 of 16 s profiled, for 58k boxes).

Budget: ``class_boxes`` boxes per node count (the work that ends the search), within at most
``proof_time`` seconds for an exact answer, else :data:`CLASS_SHARE` of the time left. A search
stopped early keeps a weaker bound, still valid; the stage never changes which linkage is
returned.
"""

from __future__ import annotations

import math

from ..enumeration import enumerate_topologies
from .micp_stage import sized_class
from .run import Run

__all__ = ["class_bounds", "class_sizes", "CLASS_NODES", "CLASS_SHARE"]

CLASS_NODES = 4
"""The largest node count bounded: the 5-node classes' branch-and-bound does not complete in a
synthesis's time (``benchmarks/class_bounds.py``)."""

CLASS_SHARE = 0.5
"""Share of the time left that the class bounds of an inexact answer may use; the MICP and the
incumbent passes get the rest."""


def class_sizes(run: Run) -> list[int]:
    """The node counts worth bounding: 3 to ``min(max_nodes, CLASS_NODES)`` whose node cost
    ``w n`` is below the best verified objective by more than the certificate's ``tolerance``
    (an exact n-node answer needs no bound of n nodes; none without a verified answer), and under
    free timing only those whose every topology hangs from a fixed node."""
    best, weight = run.best(), run.settings.options.weight
    if best is None:
        return []
    top = min(run.settings.max_nodes, CLASS_NODES)
    # a count whose node cost is within the certificate's tolerance of the answer cannot move it
    slack = run.settings.options.tolerance * max(1.0, abs(best.objective))
    sizes = [n for n in range(3, top + 1) if best.objective - weight * n > slack]
    if run.free:
        from ..bounds import hangs_from_fixed

        sizes = [n for n in sizes if all(hangs_from_fixed(t) for t in enumerate_topologies(n))]
    return sizes


def _seconds(run: Run) -> float:
    """The stage's time: ``proof_time`` for an exact answer, else :data:`CLASS_SHARE` of what is
    left (less a second for the stages after it)."""
    left = max(0.0, run.remaining() - 1.0)
    return min(left, run.settings.options.proof_time) if run.exact() else CLASS_SHARE * left


def class_bounds(run: Run) -> None:
    """The stage of the module docstring; logs each count's bound and stores their union in
    :attr:`Run.class_bound`. Nothing to bound (an exact three-node answer) imports nothing (the
    bounds import SciPy's optimizers)."""
    sizes, seconds, boxes = class_sizes(run), _seconds(run), run.settings.options.class_boxes
    if not sizes or seconds <= 0 or boxes == 0:
        return
    from ..bounds import ClassBound, class_bound

    options = sized_class(run)
    best, weight, exact = run.best(), run.settings.options.weight, run.exact()
    stop = run.elapsed() + seconds
    parts = []
    for n in sizes:
        cutoff = best.objective - weight * n
        part = class_bound(run.target, enumerate_topologies(n), box=options.box, min_length=options.min_length,
                           min_sin=math.sin(2 * math.pi / options.sectors), cutoff=cutoff,
                           time_limit=max(0.0, stop - run.elapsed()), max_boxes=boxes,
                           runner=run.runner, polish=not exact)
        parts.append(part)
        run.note("class bound", f"every {n}-node linkage of the class: sum_sq >= {part.lower_bound:.6g} "
                                f"(rms_rel {part.lower_bound_rms_rel:.4g}), {part.boxes} boxes, {part.seconds:.1f} s, "
                                f"{'complete' if part.complete else 'stopped early (box budget or time)'}")
    run.timed("class_bounds", sum(p.seconds for p in parts))
    run.class_bound = ClassBound.merged(parts)
