"""The entry point of the verified pipeline: :func:`synthesize`.

Contract: check every option once (:class:`~linkage_micp.synthesis.options.SynthesisSettings`)
and the solver's availability before any search, then run the stages on one
:class:`~linkage_micp.synthesis.run.Run`: the incumbent engine
(:mod:`~linkage_micp.synthesis.incumbents`), the class bounds of the small linkages
(:mod:`~linkage_micp.synthesis.class_stage`), the MICP with verify and cut
(:mod:`~linkage_micp.synthesis.micp_stage`) unless the answer is already exact, further incumbent
passes in the time the MICP leaves, and return what was verified, also when interrupted.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

from numpy.typing import ArrayLike

from ..errors import SolverUnavailableError, interrupting_signal
from ..runner import Runner
from ..target import check_target
from ..verify import DEFAULT_MIN_TRANSMISSION_ANGLE
from .conflicts import no_topology_conflict
from .class_stage import class_bounds
from .incumbents import incumbents, more_incumbents
from .micp_stage import micp as micp_stage
from .micp_stage import certified, skip_micp
from .options import SynthesisOptions, SynthesisSettings, target_samples
from .results import SynthesisResult
from .run import Progress, Run

if TYPE_CHECKING:
    from ..constraints import DesignConstraint

__all__ = ["synthesize"]


def synthesize(
    target: ArrayLike,
    *,
    max_nodes: int = 5,
    time_limit: float = 120.0,
    min_transmission_angle: float = DEFAULT_MIN_TRANSMISSION_ANGLE,
    seed: int = 0,
    micp: bool = True,
    constraints: Sequence[DesignConstraint] = (),
    solutions: int = 1,
    progress: Progress | None = None,
    log: bool = False,
    options: SynthesisOptions | None = None,
    **tuning: Any,
) -> SynthesisResult:
    """Design a linkage whose end effector traces ``target`` ``(T, 2)`` (user units).

    ``max_nodes`` K bounds the nodes (motor + fixed + movable); ``time_limit`` (seconds) bounds
    the whole call: a time limit returns the best verified linkage with its gap.
    ``min_transmission_angle`` (radians) is aimed at by the incumbent fits (plus
    :data:`~linkage_micp.synthesis.REFINE_MARGIN`), enforced by refinement and checked over the
    dense cycle. ``seed`` seeds the incumbent engine's starts. ``micp=False`` runs the incumbent
    engine only. ``constraints``: design constraints of :mod:`linkage_micp.constraints` (fixed
    centre, bounded or forbidden regions, rod lengths), stated on the incumbent engine's fits
    (pinned parameters, penalties), imposed on the MICP and on refinement as constraints and
    checked by verification over the dense cycle. ``solutions = k`` asks for up to ``k``
    verified linkages of distinct topologies (isomorphic ones counted once), found by the
    incumbent engine and by MICP rounds with no-good cuts on the topologies already returned
    (:attr:`SynthesisResult.solutions`). ``progress(stage, info)`` is called at every step;
    ``log=True`` prints every step.

    ``options``: the tuning knobs (:class:`~linkage_micp.synthesis.SynthesisOptions`: ``pieces``,
    ``solver``, ``weight``, ``mip_gap``, ``incumbent_time``, ``incumbent_work``, ``cut_rounds``,
    ``tolerance``, ``micp_options``, ``samples``, ``exact_rms_rel``, ``timing``, ``closed``). Each
    may also be given as a keyword of the same name (``synthesize(target, solver="scip")``), but
    not both ways.
    The time policy (``docs/architecture.md``): the incumbent stage's budget is
    ``incumbent_work`` starts fitted (so that a seed gives the same answer on a fast and a
    loaded machine while the time is not reached), within ``incumbent_time`` seconds (default:
    the whole time limit, with or without the MICP), so it does what ``micp=False`` does; an
    exact answer (``exact_rms_rel``) ends the run there; else the MICP gets the time left and
    stops once stalled, and what it leaves goes back to the incumbent engine (further passes on
    the best topologies).
    ``micp_options`` override fields of :class:`linkage_micp.model.MICPOptions` other than
    ``max_nodes``, ``pieces`` and ``weight``. ``samples``: how many of a timed target's rows the
    fits and the MICP use (every ``k``-th row, so it must divide the row count; default: all
    rows up to :data:`~linkage_micp.target.MAX_SAMPLES`, else the largest divisor of the row count
    not above it; :func:`~linkage_micp.target.timed_samples`). Verification scores every row,
    and :attr:`SynthesisResult.target` keeps them all. ``exact_rms_rel``: the error at which an
    answer is exact and the incumbent search stops (default: ten times what the target's written
    decimal precision alone causes, at least 1e-10; :func:`~linkage_micp.target.exact_tolerance`).

    ``timing="free"`` (``docs/timing.md``): the rows of ``target`` are an ordered drawing (any
    count, unevenly spaced) and the synthesis chooses the crank angle at which each is passed, in
    order during one turn of the motor; ``closed=False`` makes it an open path. The fits and the
    MICP use :func:`~linkage_micp.timing.untimed_samples` of it (``samples`` = T resamples it
    equally in arc length; by default a drawing of more than
    :data:`~linkage_micp.target.MAX_SAMPLES` points is resampled to that many); the incumbent
    engine fits the angles with the geometry, the MICP orders the crank's sectors
    (``MICPOptions(timing="free")``, started at the incumbent's matched angles), refinement
    moves the angles too, and every candidate is verified and ranked at its matched angles
    against those samples (:func:`~linkage_micp.verify.verify` with ``timing="free"``).
    :attr:`SynthesisResult.samples` holds the samples used and :attr:`SynthesisResult.target`
    the whole drawing.

    Every option is checked before any search (OptionsError naming it, also for an unknown
    keyword or a ``micp_options`` key that belongs elsewhere), and so is the solver's
    availability (SolverUnavailableError). When no topology of at most ``max_nodes`` nodes is
    admitted by the design constraints, the result is at once
    :attr:`~SynthesisResult.infeasible`, its conflict naming them. A KeyboardInterrupt (Ctrl-C in
    a notebook, or :class:`~linkage_micp.errors.Interrupted` from a signal handler) stops the
    search: the solver process is killed and its files removed, and the result holds the
    candidates verified so far, its :attr:`~SynthesisResult.interrupted` naming the signal.
    """
    points = check_target(target)
    merged = SynthesisOptions.merged(options, tuning)
    samples, stride = target_samples(points, merged)
    settings = SynthesisSettings.resolve(points, samples, stride, merged, constraints,
                                         max_nodes=max_nodes, time_limit=time_limit,
                                         min_transmission_angle=min_transmission_angle, seed=seed, micp=micp,
                                         solutions=solutions)
    if micp:
        _check_solver(settings.options.solver)
    run = Run(points, samples, settings, progress, log, constraints)
    interrupted = None
    run.conflict = no_topology_conflict(run)
    try:
        if run.conflict is None:
            options = settings.options
            with Runner(workers=options.workers, scheduler=options.scheduler, dashboard=options.dashboard) as run.runner:
                run.note("incumbent", f"searching the topologies of up to {settings.max_nodes} nodes "
                                      f"({run.runner.describe()})")
                incumbents(run, _incumbent_budget(run))
                if micp:
                    _after_incumbents(run)
    except (KeyboardInterrupt, SystemError) as exc:   # Ctrl-C, or errors.Interrupted from a signal handler
        interrupted = interrupting_signal(exc)
        if interrupted is None:
            raise
        run.note("interrupted", f"{interrupted}: stopped; keeping the candidates verified so far")
    run.note("done", "verified linkage found" if run.best() else "no verified linkage")
    return run.result(interrupted)


def _incumbent_budget(run: Run) -> float:
    """Seconds for the incumbent stage: ``incumbent_time`` when given, else the whole time limit
    (less a second for verifying its answers), with or without the MICP. Its work budget
    (``incumbent_work``) is what normally ends it, so the pipeline's incumbent stage does what
    the incumbent engine alone (``micp=False``) does, fit for fit, and the MICP gets only what is
    left: at equal time the pipeline never answers worse than the engine alone."""
    given = run.settings.options.incumbent_time
    return max(0.5, min(run.settings.time_limit if given is None else given, run.remaining() - 1.0))


def _after_incumbents(run: Run) -> None:
    """The rest of the time after the incumbent stage (``docs/architecture.md``, time policy):
    the class bounds of the small linkages (:func:`~linkage_micp.synthesis.class_stage.class_bounds`,
    at most ``proof_time`` seconds for an exact answer); then nothing when the answer is exact
    (:meth:`Run.exact`) or certified by them (the MICP is skipped and the report says why); else
    the MICP, with the class bounds as cuts, which stops once stalled
    (:data:`~linkage_micp.synthesis.micp_stage.MICP_STALL`), then, unless it certified the
    answer or proved the constraints infeasible, what is left goes back to the incumbent engine
    (:func:`~linkage_micp.synthesis.incumbents.more_incumbents`)."""
    class_bounds(run)
    proven = certified(run) and run.settings.solutions == 1
    if run.exact():
        best = run.best()
        exact = (f"the answer is exact (rms_rel {best.verification.error.rms_rel:.3g} <= exact_rms_rel "
                 f"{run.settings.options.exact_rms_rel:.3g})")
        skip_micp(run, f"{exact} and the class bounds prove it optimal" if proven else
                  f"{exact}; pass exact_rms_rel=0 (synth --exact-rms-rel 0) to have the MICP prove it")
        return
    if proven:
        skip_micp(run, f"the class bounds certify the answer (objective {run.best().objective:.6g}, proven lower "
                       f"bound {run.lower_bound():.6g})")
        return
    micp_stage(run)
    infeasible = bool(run.rounds) and run.rounds[0].status == "infeasible"
    if not (certified(run) or infeasible):   # no pass after a proof either way
        more_incumbents(run)


def _check_solver(solver: str) -> None:
    """A clear error now, not after the incumbent stage, when the solver is missing
    (:mod:`linkage_micp.solve`'s check, with the way round it)."""
    from ..micp_base import check_available

    try:
        check_available(solver)
    except SolverUnavailableError as err:
        raise SolverUnavailableError(f"{err}; or pass micp=False for the incumbent engine only") from err
