"""Stage 1 of the pipeline: the incumbent engine's fits, and exact refinement of any candidate.

Contract: :func:`incumbents` fits every topology of at most ``max_nodes`` nodes that the design
constraints admit (:func:`~linkage_micp.incumbent.find_incumbents`, shaped by the constraints and
the minimum transmission angle, under the run's timing), refines and verifies the best few through
:meth:`~linkage_micp.synthesis.run.Run.consider`; :func:`more_incumbents` gives the time the MICP
left to further passes of the engine on the best topologies (fresh starts, seeded by
:func:`pass_seed`). :func:`refine_candidate` is the one exact
refinement (Eq. NLP, :func:`~linkage_micp.refine.refine`) every stage uses: the run's minimum
angle plus :data:`REFINE_MARGIN`, the design constraints, regions tightened while a node still
breaks one between samples, Ipopt never past the run's time limit, and under free timing the
crank angles moved with the geometry (Eq. NLP with angle variables).
"""

from __future__ import annotations

import dataclasses
import functools
import math
import time
from collections.abc import Callable, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import LinkageMicpError
from ..linkage import Linkage
from ..verify import DEFAULT_MIN_TRANSMISSION_ANGLE
from .run import Run

if TYPE_CHECKING:
    from ..constraints import DesignConstraint
    from ..incumbent import Candidate, Incumbents
    from ..topology import Topology

__all__ = ["incumbents", "more_incumbents", "pass_seed", "refine_candidate", "REFINE_MARGIN", "REGION_MARGINS",
           "FIT_GRID", "FREE_SIN_WEIGHT", "LEADERS", "MORE_STARTS", "MORE_LEAST"]

REFINE_MARGIN = math.radians(1.0)
"""Refinement enforces the minimum transmission angle plus this margin at the samples, so that
the dense cycle (between samples) still clears the minimum."""

REGION_MARGINS = (0.0, 0.01, 0.03, 0.1)
"""Margins, as fractions of the target's larger side, by which refinement tightens region
constraints, tried in turn until no node breaks a region between samples."""

LEADERS = 4
"""Topologies of the incumbent stage's best that :func:`more_incumbents` fits again (the engine's
``keep``: the fewest its successive halving keeps in a round)."""

MORE_STARTS = 16
"""Starts per crank direction of the first round of a :func:`more_incumbents` pass (twice the
engine's first round), doubled each round as the engine's halving does: at the default work
(1200 starts) a pass over 4 topologies is 3 rounds of 16, 32 and 64 starts and part of a fourth."""

MORE_LEAST = 3.0
"""Fewest seconds worth starting another incumbent pass for (:func:`more_incumbents`)."""

FIT_GRID = 36
"""Fewest crank angles (10 degrees apart) on which the incumbent engine's fits hold a minimum
transmission angle above the default, and regions, when the target has fewer samples."""


FREE_SIN_WEIGHT = 10.0
"""Weight of the fits' singularity penalty under free timing (1 when timed). The penalty is soft:
on a drawing no small linkage traces exactly the fit trades it against the error, and under
free timing refinement cannot mend that cheaply (its samples cluster; it needs check poses over
the turn, :mod:`linkage_micp.refine_free`). On the 450-point trefoil (24 samples, K = 4, work
200) weight 1 left the best fit at 4.0 degrees over the dense cycle (rejected), 10 held all
three topologies' best fits at 5.0 degrees or more, the best at rms_rel 0.033."""


def _refiner(run: Run, constraints: Sequence[DesignConstraint], margin: float = 0.0, deadline: float = math.inf
             ) -> Callable[[Linkage, np.ndarray], Any]:
    """Exact refinement with the run's minimum angle (plus margin) and ``constraints`` (regions
    tightened by ``margin``, user units), never running Ipopt past the run's time limit nor
    ``deadline`` (``time.perf_counter()``: the incumbent stage's end for its own hook).
    Refinement (Pyomo, Ipopt) is imported at the first refinement: a run whose answer is exact
    at once never refines and never imports Pyomo."""
    extra = None
    if constraints:
        from ..constraints import refine_extra

        extra = refine_extra(constraints, margin)

    def within_time(linkage: Linkage, target: np.ndarray) -> Any:
        """One refinement, its Ipopt time capped by what is left of the run's time limit."""
        from ..refine import DEFAULT_REFINE_IPOPT_OPTIONS, refine

        seconds = max(1.0, min(float(DEFAULT_REFINE_IPOPT_OPTIONS["max_cpu_time"]), run.remaining(),
                               deadline - time.perf_counter()))
        return refine(linkage, target, min_transmission_angle=run.settings.min_transmission_angle + REFINE_MARGIN,
                      extra=extra, ipopt_options={"max_cpu_time": seconds}, **_box(run), **run.timing_keywords())

    return within_time


def _refine_in_user_units(run: Run, refine: Callable[[Linkage, np.ndarray], Any], linkage: Linkage,
                          target_unit: np.ndarray) -> Any:
    """The incumbent engine's refine hook: ``refine`` of ``linkage`` (normalized units) against the
    run's target in user units, where the design constraints are stated, with the refined
    linkage mapped back to normalized units."""
    result = refine(run.norm.linkage_to_user(linkage), run.target)
    return dataclasses.replace(result, linkage=run.norm.linkage_to_unit(result.linkage))


def _box(run: Run) -> dict[str, float]:
    """The ``box`` keyword (normalized units) of the engine's fits and of refinement: their
    defaults up to K = 6, :data:`~linkage_micp.incumbent.schedule.DEEP_BOX` in the deep search
    (longer chains reach further), or :data:`~linkage_micp.incumbent.fit.ANGLE_BOX` when the
    minimum angle is above the default (far pivots keep the angle large)."""
    from ..incumbent.schedule import DEEP_BOX, deep_search
    from ..incumbent.fit import ANGLE_BOX

    if run.settings.min_transmission_angle > DEFAULT_MIN_TRANSMISSION_ANGLE:
        return {"box": ANGLE_BOX}
    return {"box": DEEP_BOX} if deep_search(run.settings.max_nodes) else {}


def _fit_options(run: Run) -> dict[str, Any]:
    """The incumbent engine's fit options of a run: its design constraints (stated on the fits),
    the minimum transmission angle plus :data:`REFINE_MARGIN` as the fits' ``min_sin``, the box
    (:func:`_box`), and, when the angle is above the default or a region is given, a fitting grid
    of at least :data:`FIT_GRID` angles so that both hold between the samples too; under free
    timing the singularity penalty weighs :data:`FREE_SIN_WEIGHT`."""
    angle = run.settings.min_transmission_angle
    dense = angle > DEFAULT_MIN_TRANSMISSION_ANGLE or any(c.regional for c in run.constraints)
    return dict(constraints=run.constraints, normalization=run.norm, min_sin=math.sin(angle + REFINE_MARGIN),
                substeps=math.ceil(FIT_GRID / len(run.unit)) if dense else 1,
                sin_weight=FREE_SIN_WEIGHT if run.free else 1.0, **_box(run))


def incumbents(run: Run, budget: float) -> None:
    """Stage 1: enumerated topologies (those the design constraints admit), multi-start fits
    shaped by the constraints and the minimum angle (:func:`_fit_options`), exact refinement
    within ``budget`` seconds and the run's work budget; verify the best few (``max(3, 2 k)`` for
    ``solutions = k``, each refined). The best :data:`LEADERS` topologies are kept on the run
    (:attr:`Run.leaders`) for :func:`more_incumbents`, and what stopped its search
    (:attr:`Run.incumbent_stopped`, :class:`~linkage_micp.incumbent.Incumbents`)."""
    found = _search(run, budget, run.settings.seed, "incumbent")
    run.leaders, run.incumbent_stopped = [c.topology for c in found[:LEADERS]], found.stopped
    _verify_found(run, found, "incumbent")


def more_incumbents(run: Run) -> None:
    """The time the MICP left (it stalled, or was skipped) back to the incumbent engine: passes
    ``p = 1, 2, ...`` of :func:`~linkage_micp.incumbent.find_incumbents` on the stage's
    :attr:`Run.leaders` alone, :data:`MORE_STARTS` starts per crank direction doubled each
    round, the run's work budget each, seeded by :func:`pass_seed` (deterministic: a pass gives
    the same fits on any machine unless the time limit cuts it), each pass's best verified as
    ``incumbent pass p #r``; at most ``incumbent_passes`` passes (a work count: the answer does
    not depend on the machine's speed), stopped early when the time is spent (less than
    :data:`MORE_LEAST` s left after the :data:`~linkage_micp.synthesis.micp_stage.RESERVE`) or
    the answer is exact."""
    from .micp_stage import RESERVE

    number = 0
    while number < run.settings.options.incumbent_passes and run.leaders and not run.exact() \
            and run.remaining() - RESERVE >= MORE_LEAST:
        number += 1
        label = f"incumbent pass {number + 1}"
        run.note("incumbent", f"{label}: {run.remaining():.1f} s left; fitting the {len(run.leaders)} best "
                              f"topologies again with fresh starts")
        found = _search(run, run.remaining() - RESERVE, pass_seed(run.settings.seed, number), label,
                        leaders=run.leaders, n_starts=MORE_STARTS)
        _verify_found(run, found, label)


def pass_seed(seed: int, number: int) -> int:
    """The seed of the incumbent engine's pass ``number + 1`` (:func:`more_incumbents`) of a run
    seeded ``seed``: drawn from ``SeedSequence([seed, number])``, so that no pass repeats the
    first pass's starts or another's."""
    return int(np.random.SeedSequence([seed, number]).generate_state(1)[0])


def _search(run: Run, budget: float, seed: int, label: str, *, leaders: Sequence[Topology] | None = None,
            n_starts: int | None = None) -> Incumbents:
    """One run of :func:`~linkage_micp.incumbent.find_incumbents` within ``budget`` seconds and
    the run's work budget, from ``seed``, on the topologies the design constraints admit (and,
    when given, only ``leaders``), with ``n_starts`` starts per crank direction in its first
    round (None: the engine's default); its time goes to the ``"incumbent"`` stage."""
    from ..incumbent import find_incumbents

    start = time.perf_counter()
    admit = _admission(run)
    chosen = admit if leaders is None else functools.partial(_among, tuple(leaders), admit)
    extra = {} if n_starts is None else {"n_starts": n_starts}
    options = run.settings.options
    found = find_incumbents(run.unit, run.settings.max_nodes, time_budget=max(0.5, budget), seed=seed,
                            refine=functools.partial(_refine_in_user_units, run,
                                                     _refiner(run, run.constraints, deadline=start + budget)),
                            admit=chosen, exact_needed=run.settings.solutions, work=options.incumbent_work,
                            tolerance=options.exact_rms_rel,
                            required_sin=math.sin(run.settings.min_transmission_angle), runner=run.runner,
                            **extra, **run.timing_keywords(), **_fit_options(run))
    run.timed("incumbent", time.perf_counter() - start)
    run.note("incumbent", f"{label}: {len(found)} topologies fitted in {time.perf_counter() - start:.1f}s")
    return found


def _admission(run: Run) -> Callable[[Topology], bool] | None:
    """The topologies the run's design constraints admit
    (:func:`~linkage_micp.constraints.admits`), or None (all) without constraints: then the
    constraints package, which imports Pyomo, is not needed."""
    if not run.constraints:
        return None
    from ..constraints import admits

    return functools.partial(admits, run.constraints)


def _among(leaders: tuple[Topology, ...], admit: Callable[[Topology], bool] | None, topology: Topology) -> bool:
    """``topology`` is one of ``leaders`` and ``admit`` (None: every topology) admits it."""
    return topology in leaders and (admit is None or admit(topology))


def _verify_found(run: Run, found: Sequence[Candidate], label: str) -> None:
    """Verify the best few of ``found`` (``max(3, 2 k)`` for ``solutions = k``) as
    ``<label> #<rank>``; the leader was refined by the engine (unless exact), the others are
    refined when the design constraints, alternatives or an unmet angle ask for it and the
    answer is not exact yet."""
    alternatives = run.settings.solutions > 1
    for rank, cand in enumerate(found[:max(3, 2 * run.settings.solutions)]):
        linkage = run.norm.linkage_to_user(cand.linkage)
        # Only the leader was refined: refinement imposes the constraints and the angle exactly
        # on the others (the fits already aimed at both), unless the answer is exact already.
        if (run.constraints or (alternatives and rank > 0) or cand.rank_key[0]) and not run.exact():
            linkage = refine_candidate(run, linkage)
        run.consider(f"{label} #{rank + 1}", linkage)


def refine_candidate(run: Run, linkage: Linkage, constraints: Sequence[DesignConstraint] | None = None) -> Linkage:
    """Exact refinement of ``linkage`` under ``constraints`` (default: the run's). Regions hold at
    the samples only, so while a node still breaks one over the dense cycle, refinement is
    repeated with the regions tightened by the next of :data:`REGION_MARGINS`."""
    from ..constraints import check

    constraints = run.constraints if constraints is None else constraints
    regions = [c for c in constraints if c.regional]
    for margin in REGION_MARGINS if regions else (0.0,):
        refined = _refine_once(run, linkage, constraints, margin * run.norm.scale)
        if not regions or not check(refined, regions):
            break
    return refined


def _refine_once(run: Run, linkage: Linkage, constraints: Sequence[DesignConstraint], margin: float) -> Linkage:
    """One exact refinement; the linkage itself when refinement fails."""
    start = time.perf_counter()
    try:
        refined = _refiner(run, constraints, margin)(linkage, run.target)
    except LinkageMicpError as err:
        run.note("refine", f"refinement failed ({err}); verifying the unrefined answer")
        return linkage
    finally:
        run.timed("refine", time.perf_counter() - start)
    if not refined.success:
        run.note("refine", f"Ipopt: {refined.nlp.message}; keeping the better of refined and unrefined")
        return refined.linkage if refined.error_after <= refined.error_before else linkage
    return refined.linkage

