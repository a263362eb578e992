"""Which design constraints conflict, when no linkage meets them all.

Contract: a deletion filter (Chinneck, *Feasibility and Infeasibility in Optimization*, 2008)
over the run's design constraints (:func:`deletion_filter`), with two tests:
:func:`no_topology_conflict` before any search (no topology of at most ``max_nodes`` nodes is
admitted, :meth:`~linkage_micp.constraints.DesignConstraint.admits`, exact) and
:func:`explain_infeasibility` after a first MICP round proven infeasible (feasibility solves of
the MICP without each constraint). Either sets ``run.conflict`` to ``(constraints, minimal)``.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, TypeVar

from ..errors import BudgetExceeded
from .incumbents import refine_candidate
from .micp_stage import RESERVE, micp_options, started_model, wider
from .run import Run

if TYPE_CHECKING:
    from ..constraints import DesignConstraint
    from ..model import MICPOptions

__all__ = ["deletion_filter", "explain_infeasibility", "no_topology_conflict", "INFEASIBILITY_TEST"]

INFEASIBILITY_TEST = 20.0
"""Seconds at most for each feasibility solve of the deletion filter over design constraints."""

Item = TypeVar("Item")


def deletion_filter(items: Sequence[Item], test: Callable[[int, Item, list[Item]], tuple[bool, bool]]
                    ) -> tuple[tuple[Item, ...], bool]:
    """Starting from all ``items`` (infeasible together), drop each in turn for good when
    ``test(position, item, the kept items without it)`` returns ``(proven infeasible, conclusive)``
    with the first True. Returns the items kept, always infeasible together, and whether every test
    was conclusive (then the set is irreducible: dropping any one makes the rest feasible)."""
    kept, minimal = list(items), True
    for position, item in enumerate(items):
        trial = [other for other in kept if other is not item]
        infeasible, conclusive = test(position, item, trial)
        if infeasible:
            kept = trial
        minimal = minimal and conclusive
    return tuple(kept), minimal


def explain_infeasibility(run: Run, options: MICPOptions) -> None:
    """Which design constraints conflict: a :func:`deletion_filter` over the constraints of an
    infeasible MICP.

    Each constraint is dropped in turn and the MICP without it is solved for feasibility
    (``mip_gap = 1``: the first incumbent ends it, within :data:`INFEASIBILITY_TEST` seconds);
    the best candidates, refined under the remaining constraints, are tried first: one that
    meets them and is a feasible point of the MICP proves feasibility without a solve.
    A constraint stays when the rest is feasible or not proven infeasible within its share of
    the time; so the set left is always proven infeasible, and minimal (an irreducible
    infeasible set) when every test was conclusive. A test's MICP is widened
    (:func:`~linkage_micp.synthesis.micp_stage.wider`) to hold its start: a wider class's
    infeasibility implies the original's, and a feasible test shows the subset feasible in that
    wider class."""
    from ..constraints import check
    from ..solve import solve

    candidates = [c.linkage for c in sorted(run.candidates, key=lambda c: c.objective)][:2]

    def test(position: int, constraint: DesignConstraint, trial: list[DesignConstraint]) -> tuple[bool, bool]:
        starts = [refine_candidate(run, linkage, trial) for linkage in candidates] + candidates
        start = next((linkage for linkage in starts if not check(linkage, trial)), None)
        wide = options if start is None else wider(options, micp_options(run, start, overrides=False))
        try:
            model, feasible = started_model(run, wide, trial, start)
        except BudgetExceeded:
            model, feasible = None, False
        budget = min(INFEASIBILITY_TEST,
                     (run.remaining() - RESERVE) / (1.1 * (len(run.constraints) - position)) - 5.0)
        status = "feasible (a refined candidate)" if feasible else "no time left" if budget < 1.0 or model is None \
            else solve(model, solver=run.settings.options.solver, time_limit=budget, mip_gap=1.0).status
        run.note("micp", f"deletion filter: without {constraint!r}: {status}")
        return status == "infeasible", feasible or status in ("infeasible", "optimal", "time_limit")

    run.conflict = deletion_filter(run.constraints, test)
    kept, minimal = run.conflict
    named = ", ".join(repr(c) for c in kept) or "none (the MICP's own options: box, minimum rod length, sectors)"
    run.note("micp", f"infeasible; {'an irreducible' if minimal else 'a'} conflicting set of design constraints: "
                     f"{named}")


def no_topology_conflict(run: Run) -> tuple[tuple[DesignConstraint, ...], bool] | None:
    """When no topology of at most ``max_nodes`` nodes is admitted by the design constraints
    (:meth:`~linkage_micp.constraints.DesignConstraint.admits`), an irreducible set of them that
    admits none (a :func:`deletion_filter`, exact here since ``admits`` is); else None (at once
    without constraints: every topology is admitted)."""
    if not run.constraints:
        return None
    from ..constraints import admits
    from ..enumeration import topologies_up_to

    topologies = topologies_up_to(run.settings.max_nodes)
    if any(admits(list(run.constraints), t) for t in topologies):
        return None
    kept, _ = deletion_filter(run.constraints,
                              lambda _, __, trial: (not any(admits(trial, t) for t in topologies), True))
    named = ", ".join(repr(c) for c in kept)
    run.note("incumbent", f"no topology of at most {run.settings.max_nodes} nodes meets {named}; "
                          "infeasible without a search")
    return kept, True
