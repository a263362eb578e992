"""Stage 2 of the pipeline: the MICP (Eq. MICP) from the best verified incumbent, with verify and cut.

Contract: :func:`micp` builds the MICP sized so that the best verified incumbent (and the
alternatives asked for) are feasible points (:func:`~linkage_micp.synthesis.options.size_micp_options`),
records the class its bound holds over (:func:`record_class`, a
:class:`~linkage_micp.synthesis.results.MICPClass` on the run), solves it in rounds, extracts,
refines and verifies every answer, and cuts answered topologies with no-good cuts
(:mod:`linkage_micp.cuts`) until the answer is certified, close to its relaxation, or the rounds
or the time run out. Without time for it the MICP is skipped, and the run records why
(:func:`skip_micp`). A first round proven infeasible is explained by
:func:`~linkage_micp.synthesis.conflicts.explain_infeasibility`. :func:`started_model` and
:func:`write_start` are the one way a start (user units) is put on a built MICP.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import time
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from ..errors import BudgetExceeded, LinkageMicpError
from ..linkage import Linkage
from .incumbents import refine_candidate
from .options import SIZED, MICPSize, micp_size, size_micp_options, sized_micp_options
from .ranking import distinct_valid, topology_form
from .results import MICPClass, MICPRound
from .run import Run

if TYPE_CHECKING:
    from ..constraints import DesignConstraint
    from ..model import MICPOptions

__all__ = ["micp", "skip_micp", "certified", "micp_options", "started_model", "write_start", "wider", "record_class",
           "sized_options", "sized_class", "RESERVE", "MICP_STALL", "MICP_LEAST"]

RESERVE = 4.0
"""Seconds kept back from the MICP for extracting, refining and verifying its answer."""

MICP_STALL = (15.0, 0.25)
"""A MICP round stops once neither its incumbent nor its bound has improved for
``max(15 s, 0.25 * its budget)`` (:func:`~linkage_micp.solve.solve`'s ``stall``): measured on
the five-node target of ``benchmarks/micp_scaling.py --diagnose``, a bound that has stalled at
``4 w`` does not move in the next 240-300 s, and an exact answer found by the incumbent engine
should not wait out the whole time limit for a proof that does not come."""

MICP_LEAST = 3.0
"""Fewest seconds of branch-and-bound worth building the MICP for; with less left after the
incumbent stage the MICP is skipped and the report says so."""


def micp_options(run: Run, start: Linkage | None, *, overrides: bool = True) -> MICPOptions:
    """:func:`size_micp_options` with the run's settings (:attr:`SynthesisSettings.micp_overrides`;
    ``overrides=False``: without the user's ``micp_options``, sized for ``start`` alone)."""
    fields = dict(run.settings.micp_overrides)
    if not overrides:
        fields = {key: fields[key] for key in SIZED}
    return size_micp_options(run.norm, start, solver=run.settings.options.solver, **fields)


def started_model(run: Run, options: MICPOptions, constraints: Sequence[DesignConstraint],
                  start: Linkage | None) -> tuple[Any, bool]:
    """The MICP with ``constraints`` and ``start`` (user units, or None) as its MIP start (at its
    matched angles under free timing, :meth:`~linkage_micp.synthesis.run.Run.start_angles`);
    returns ``(model, the start is a feasible point)``."""
    from ..model import build_model

    model = build_model(run.target, options, deadline=run.deadline - RESERVE)
    return model, write_start(model, constraints, start, run.start_angles(start))


def write_start(model: Any, constraints: Sequence[DesignConstraint], start: Linkage | None,
                angles: Any = None) -> bool:
    """Write ``start`` onto ``model`` at crank ``angles`` (one per sample; None: ``2 pi d / T``)
    and (re-)add the design ``constraints`` after it (the disjuncts of
    :class:`~linkage_micp.constraints.ForbiddenRegion` start from the positions already set);
    True when the start is a feasible point of the whole model, cuts included."""
    from ..constraints import apply_to_micp
    from ..extract import constraint_violations, set_start

    if model.component("design_constraints") is not None:
        model.del_component("design_constraints")
    feasible = start is not None and set_start(model, start, angles=angles)
    if constraints:
        apply_to_micp(model, constraints)
        feasible = feasible and not constraint_violations(model)
    return feasible


def wider(options: MICPOptions, other: MICPOptions) -> MICPOptions:
    """``options`` with the larger box, the shorter minimum rod and the more sectors of the two
    (:meth:`~linkage_micp.synthesis.options.MICPSize.wider`): its class contains both classes, so
    its infeasibility proves theirs."""
    size = _size_of(options).wider(_size_of(other))
    return dataclasses.replace(options, box=size.box, min_length=size.min_length, sectors=size.sectors)


def _size_of(options: MICPOptions) -> MICPSize:
    return MICPSize(options.box, options.min_length, options.sectors)


def sized_class(run: Run) -> MICPSize:
    """The size of the MICP's class for this run (Pyomo-free): :func:`micp_size` of the best
    verified incumbent, or the best assembling candidate without one, widened for every
    alternative asked for, then the user's ``micp_options`` of box, minimum rod length and
    sectors: the class the MICP (:func:`sized_options`) and the class bounds
    (:mod:`.class_stage`) state."""
    assembling = [c for c in run.candidates if c.verification.error.assembles]
    sizing = run.best() or min(assembling, key=lambda c: c.objective, default=None)
    size = micp_size(run.norm, None if sizing is None else sizing.linkage)
    for alternative in distinct_valid(run.candidates)[1:run.settings.solutions]:   # their starts must fit too
        size = size.wider(micp_size(run.norm, alternative.linkage))
    given = run.settings.options.micp_options or {}
    return dataclasses.replace(size, **{f.name: given[f.name] for f in dataclasses.fields(size) if f.name in given})


def sized_options(run: Run) -> MICPOptions:
    """The MICP's options for this run: those of :func:`sized_class`, with the run's settings
    (:attr:`SynthesisSettings.micp_overrides`)."""
    return sized_micp_options(sized_class(run), solver=run.settings.options.solver, **run.settings.micp_overrides)


def record_class(model: Any, samples: int) -> MICPClass:
    """The class the bound of the built MICP ``model`` holds over: its options' box, minimum rod
    length, sector guarantee (Eq. sectorFinal: ``[2 pi/M + eps, pi - 2 pi/M]`` whatever the
    rods' directions), length relaxation, anchor bounds and timing (free: the samples' crank
    angles chosen in order, :mod:`linkage_micp.blocks.crank_order`)."""
    from ..blocks.rod_length import inner_error, outer_error
    from ..blocks.sectors import guaranteed_angle_range

    options = model.micp_options
    lo, hi = guaranteed_angle_range(options.sectors, options.sector_epsilon)
    if options.length_relaxation == "sector":
        shorter, longer = inner_error(options.length_sector_pairs), outer_error(options.length_facets)
        lengths = (f"every rod's length constant over the samples to within -{shorter:.2%} / +{longer:.2%} "
                   f"({2 * options.length_sector_pairs} sectors, {options.length_facets}-gon)")
    else:
        lengths = f"squared rod lengths relaxed to {options.pieces}-breakpoint piecewise-linear bounds"
    return MICPClass(max_nodes=options.max_nodes, weight=options.weight, samples=samples, box=options.box,
                     min_length=options.min_length, sectors=options.sectors, sos=options.sos,
                     quadratic=options.quadratic, length_relaxation=options.length_relaxation, relaxation=lengths,
                     angle_range_deg=(math.degrees(2 * math.pi / options.sectors + options.sector_epsilon),
                                      math.degrees(math.pi - 2 * math.pi / options.sectors)),
                     answer_angle_range_deg=(math.degrees(lo), math.degrees(hi)),
                     anchor_bounds=None if model.anchor_bounds is None else model.anchor_bounds.to_dict(),
                     timing=options.timing)


def skip_micp(run: Run, why: str) -> None:
    """Record that the MICP was not solved, and why (in the log and :attr:`Run.micp_skipped`)."""
    run.micp_skipped = why
    run.note("micp", f"skipped: {why}")


def _build(run: Run) -> tuple[Any, MICPOptions, bool, dict[str, int]] | None:
    """The MICP, sized for the best verified incumbent (and the alternatives asked for), with it
    as the start: ``(model, options, the start is a feasible point, its statistics)``; None
    (skipped) when no time is left, when the run's own clock (no ``incumbent_time`` given)
    stopped the incumbent stage with its work budget not spent (its search still had fits to
    make: what is left is the share it keeps for
    refining its leaders, and the engine's own passes use it better than a MICP build, which at
    K = 8 takes longer than that), or when the build does not fit in the budget."""
    from ..model import model_statistics

    incumbent = run.best()
    if run.remaining() < RESERVE + MICP_LEAST:
        skip_micp(run, f"{max(0.0, run.remaining()):.1f} s of the time limit left after the incumbent stage")
        return None
    if run.incumbent_stopped == "time" and run.settings.options.incumbent_time is None:
        skip_micp(run, f"the time limit stopped the incumbent stage before its work budget was spent "
                       f"({max(0.0, run.remaining()):.1f} s left); give more time to have the MICP run")
        return None
    start = time.perf_counter()
    # Without a verified incumbent the box is still sized to hold the best assembling candidate,
    # so that candidates refined under fewer constraints can start the deletion filter's solves.
    options = sized_options(run)
    try:
        model, accepted_start = started_model(run, options, run.constraints,
                                              None if incumbent is None else incumbent.linkage)
    except BudgetExceeded as err:
        run.timed("micp_build", time.perf_counter() - start)
        skip_micp(run, str(err))
        return None
    _add_class_cuts(run, model)
    stats = model_statistics(model)
    run.timed("micp_build", time.perf_counter() - start)
    return model, options, accepted_start, stats


def _add_class_cuts(run: Run, model: Any) -> None:
    """The class-bound stage's bounds (:mod:`.class_stage`, proven over this MICP's class: its
    box, minimum rod length and angle bound) as cuts on the objective's fit
    (:class:`~linkage_micp.blocks.class_cuts.ClassBoundCuts`)."""
    from ..blocks.class_cuts import ClassBoundCuts

    bound = run.class_bound
    by_size = {} if bound is None or bound.statement.max_nodes is None else bound.by_size()
    if any(value > 0 for value in by_size.values()):
        model.class_cuts = ClassBoundCuts(fit=model.objective.fit, used=model.state.U, bounds=by_size)


def micp(run: Run) -> None:
    """Stage 2: the MICP from the best verified incumbent, with the verify-and-cut loop.

    Each round's answer is extracted, refined and verified. The loop cuts the answer's topology
    (:func:`~linkage_micp.cuts.add_topology_cut`) and solves again while the answer is invalid
    or far above its relaxed objective (at most ``cut_rounds`` such rounds), and, for
    ``solutions = k``, until its answers span ``k`` distinct topologies: round ``r`` then gives
    the relaxation's best topology other than those of rounds ``1 .. r-1`` (at most ``2 (k - 1)``
    more rounds: an isomorphic relabelling of a returned topology costs a round).
    Every round after the first starts from the best verified candidate of a topology not cut
    yet (without a start HiGHS rarely finds an incumbent at all). With ``k > 1`` each round gets
    its share of the remaining time, so that alternatives are searched at all."""
    from ..cuts import add_topology_cut
    from ..extract import extract_linkage
    from ..solve import solve

    built = _build(run)
    if built is None:
        return
    model, options, accepted_start, stats = built
    o, wanted = run.settings.options, run.settings.solutions
    run.micp_class = record_class(model, len(run.target))
    run.note("micp", f"model: {stats['binaries']} binaries, {stats['continuous']} continuous, "
                     f"{stats['constraints']} constraints; start {'mapped' if accepted_start else 'not mapped'}")
    last_round = o.cut_rounds + 1 + 2 * (wanted - 1)
    returned: set = set()   # canonical topologies of the rounds' answers (each cut after its round)
    for number in range(1, last_round + 1):
        budget = _round_budget(run, len(returned))
        if budget < 1.0:
            if number == 1:
                skip_micp(run, "no time left for its first round after building the MICP")
            else:
                run.note("micp", f"no time left for round {number}")
            break
        if number > 1:  # start from the best verified topology not returned (so not cut) yet
            following = _next_start(run, returned)
            accepted_start = write_start(model, run.constraints, following, run.start_angles(following))
        result = solve(model, solver=o.solver, time_limit=budget, mip_gap=o.mip_gap,
                       warmstart=bool(accepted_start), stall=max(MICP_STALL[0], MICP_STALL[1] * budget))
        run.timed("micp_solve", result.wall_time)
        record = dict(round=number, status=result.status, objective=result.objective, bound=result.bound,
                      gap=result.gap, wall_time=result.wall_time, nodes=result.nodes,
                      start_accepted=result.start_accepted, excluded_topologies=number - 1,
                      statistics=stats, history=tuple(result.history), message=result.message)
        run.note("micp", f"round {number}: {result.status}, objective {result.objective}, bound {result.bound}, "
                         f"gap {result.gap:.3g}, {result.wall_time:.1f}s")
        if not result.ok:
            run.rounds.append(MICPRound(**record))
            if result.status == "infeasible" and number == 1:
                from .conflicts import explain_infeasibility   # it builds MICPs with this module

                explain_infeasibility(run, options)
            break
        try:
            answer = extract_linkage(model)
        except LinkageMicpError as err:
            run.rounds.append(MICPRound(**record))
            run.note("micp", f"round {number}: extraction failed: {err}")
            break
        source = f"micp round {number}"
        report = run.consider(source, refine_candidate(run, answer))
        run.rounds.append(MICPRound(**record, answer=source))
        with contextlib.suppress(LinkageMicpError):   # an answer of a broken topology counts for none
            returned.add(topology_form(answer))
        enough = len(returned) >= wanted
        if enough and certified(run):
            run.note("micp", "verified answer within tolerance of the bound: certified")
            break
        close = report.verification.valid and report.objective - result.objective <= \
            0.1 * abs(report.objective) + o.tolerance
        if enough and (close or number > o.cut_rounds or result.status != "optimal"):
            break
        add_topology_cut(model)
        why = (f"{len(returned)} of {wanted} topologies returned" if not enough else
               "answer invalid" if not report.verification.valid else "answer far from its relaxation")
        run.note("micp", f"round {number}: {why}; topology cut, solving again")


def _round_budget(run: Run, returned: int) -> float:
    """Seconds for the next round: what is left but :data:`RESERVE` and the solver watchdog's
    grace (:func:`~linkage_micp.solve.solve` may overrun its limit by 5 s + 10 % before the
    kill), shared by the topologies still wanted when ``solutions > 1``."""
    budget = (run.remaining() - RESERVE - 5.0) / 1.1
    wanted = run.settings.solutions
    return budget / max(1, wanted - returned) if wanted > 1 else budget


def _next_start(run: Run, returned: set) -> Linkage | None:
    """The best verified linkage of a topology no round has returned (so not cut) yet."""
    return next((c.linkage for c in distinct_valid(run.candidates) if topology_form(c.linkage) not in returned),
                None)


def certified(run: Run) -> bool:
    """The best verified objective within ``tolerance`` (relative, at least absolute) of the bound."""
    best, bound = run.best(), run.lower_bound()
    return best is not None and bound is not None and \
        best.objective - bound <= run.settings.options.tolerance * max(1.0, abs(best.objective))
