"""Stage 1 of the pipeline: the incumbent engine's fits, and exact refinement of any candidate.

Contract: :func:`incumbents` fits every topology of at most ``max_nodes`` nodes that the design
constraints admit (:func:`~linkage_micp.incumbent.find_incumbents`, shaped by the constraints and
the minimum transmission angle, under the run's timing), refines and verifies the best few through
:meth:`~linkage_micp.synthesis.run.Run.consider`. :func:`refine_candidate` is the one exact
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

__all__ = ["incumbents", "refine_candidate", "REFINE_MARGIN", "REGION_MARGINS", "FIT_GRID"]

REFINE_MARGIN = math.radians(1.0)
"""Refinement enforces the minimum transmission angle plus this margin at the samples, so that
the dense cycle (between samples) still clears the minimum."""

REGION_MARGINS = (0.0, 0.01, 0.03, 0.1)
"""Margins, as fractions of the target's larger side, by which refinement tightens region
constraints, tried in turn until no node breaks a region between samples."""

FIT_GRID = 36
"""Fewest crank angles (10 degrees apart) on which the incumbent engine's fits hold a minimum
transmission angle above the default, and regions, when the target has fewer samples."""


def _refiner(run: Run, constraints: Sequence[DesignConstraint], margin: float = 0.0
             ) -> Callable[[Linkage, np.ndarray], Any]:
    """Exact refinement with the run's minimum angle (plus margin) and ``constraints`` (regions
    tightened by ``margin``, user units), never running Ipopt past the run's time limit."""
    from ..constraints import refine_extra
    from ..refine import DEFAULT_REFINE_IPOPT_OPTIONS, refine

    extra = refine_extra(constraints, margin) if constraints else None

    def within_time(linkage: Linkage, target: np.ndarray) -> Any:
        """One refinement, its Ipopt time capped by what is left of the run's time limit."""
        seconds = max(1.0, min(float(DEFAULT_REFINE_IPOPT_OPTIONS["max_cpu_time"]), run.remaining()))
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
    defaults, or :data:`~linkage_micp.incumbent.fit.ANGLE_BOX` when the minimum angle is above
    the default (far pivots keep the angle large)."""
    from ..incumbent.fit import ANGLE_BOX

    return {"box": ANGLE_BOX} if run.settings.min_transmission_angle > DEFAULT_MIN_TRANSMISSION_ANGLE else {}


def _fit_options(run: Run) -> dict[str, Any]:
    """The incumbent engine's fit options of a run: its design constraints (stated on the fits),
    the minimum transmission angle plus :data:`REFINE_MARGIN` as the fits' ``min_sin``, the box
    (:func:`_box`), and, when the angle is above the default or a region is given, a fitting grid
    of at least :data:`FIT_GRID` angles so that both hold between the samples too."""
    angle = run.settings.min_transmission_angle
    dense = angle > DEFAULT_MIN_TRANSMISSION_ANGLE or any(c.regional for c in run.constraints)
    return dict(constraints=run.constraints, normalization=run.norm, min_sin=math.sin(angle + REFINE_MARGIN),
                substeps=math.ceil(FIT_GRID / len(run.unit)) if dense else 1, **_box(run))


def incumbents(run: Run, budget: float) -> None:
    """Stage 1: enumerated topologies (those the design constraints admit), multi-start fits
    shaped by the constraints and the minimum angle (:func:`_fit_options`), exact refinement
    within ``budget`` seconds and the run's work budget; verify the best few (``max(3, 2 k)`` for
    ``solutions = k``, each refined)."""
    from ..constraints import admits
    from ..incumbent import find_incumbents

    start = time.perf_counter()
    found = find_incumbents(run.unit, run.settings.max_nodes, time_budget=budget, seed=run.settings.seed,
                            refine=functools.partial(_refine_in_user_units, run, _refiner(run, run.constraints)),
                            admit=functools.partial(admits, run.constraints),
                            exact_needed=run.settings.solutions, work=run.settings.options.incumbent_work,
                            tolerance=run.settings.options.exact_rms_rel,
                            required_sin=math.sin(run.settings.min_transmission_angle),
                            **run.timing_keywords(), **_fit_options(run))
    run.timed("incumbent", time.perf_counter() - start)
    run.note("incumbent", f"{len(found)} topologies fitted in {time.perf_counter() - start:.1f}s")
    alternatives = run.settings.solutions > 1
    for rank, cand in enumerate(found[:max(3, 2 * run.settings.solutions)]):
        linkage = run.norm.linkage_to_user(cand.linkage)
        # Only the leader was refined: refinement imposes the constraints and the angle exactly
        # on the others (the fits already aimed at both).
        if run.constraints or (alternatives and rank > 0) or cand.rank_key[0]:
            linkage = refine_candidate(run, linkage)
        run.consider(f"incumbent #{rank + 1}", linkage)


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

