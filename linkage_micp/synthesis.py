"""The verified synthesis pipeline: target curve in, working linkage out.

:func:`synthesize` chains the three engines of the library, each checked by the next:

1. **Incumbents** (:mod:`linkage_micp.incumbent`): every canonical topology up to ``K`` nodes,
   multi-start least-squares fits, exact refinement (:mod:`linkage_micp.refine`, Eq. NLP).
2. **The MICP** (:mod:`linkage_micp.model`, Eq. MICP), started from the best verified incumbent,
   solved by branch-and-bound (:mod:`linkage_micp.solve`); its answer is extracted
   (:mod:`linkage_micp.extract`) and refined exactly. *Verify and cut* (beyond the paper): when a
   refined answer fails verification or its exact objective is far above the MICP's relaxed
   one, that topology is excluded with a no-good cut (:mod:`linkage_micp.cuts`) and the MICP is
   solved again, keeping the best verified linkage.
3. **Verification** (:mod:`linkage_micp.verify`): every candidate is re-simulated over the dense
   full cycle; only a linkage that assembles everywhere with transmission angles at least
   ``min_transmission_angle`` and a valid topology is ever returned.

Objectives are compared in the MICP's own terms: ``sum_sq`` in normalized units (the target's
bounding box centred, larger side 1) plus ``w`` times the number of nodes. The MICP's best bound
is a lower bound of that quantity over the class its relaxation contains (see
:attr:`SynthesisResult.bound_statement`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import json
import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .errors import BudgetExceeded, LinkageMicpError, OptionsError
from .kinematics import simulate, trajectory_error
from .linkage import Linkage
from .target import Normalization, check_target, exact_tolerance, normalize, timed_samples
from .verify import DEFAULT_MIN_TRANSMISSION_ANGLE, Verification, verify

if TYPE_CHECKING:
    from .constraints import DesignConstraint
    from .display import InlineAnimation

__all__ = ["synthesize", "size_micp_options", "SynthesisResult", "CandidateReport", "MICPRound", "Progress",
           "REFINE_MARGIN", "MAX_SECTORS"]

Progress = Callable[[str, Mapping[str, Any]], None]
"""Progress callback: ``progress(stage, info)`` with ``info`` holding ``elapsed``,
``best_rms_rel``, ``bound`` and ``gap`` where known."""

REFINE_MARGIN = math.radians(1.0)
"""Refinement enforces the minimum transmission angle plus this margin at the samples, so that
the dense cycle (between samples) still clears the minimum."""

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

MAX_SECTORS = 64
"""Most SO(2) sector pairs M the pipeline gives the MICP: its class then holds linkages with
transmission angles down to 2 pi / M = 5.6 deg, so that a start refined to the default 5 deg
minimum (plus :data:`REFINE_MARGIN`) maps. Against M = 32 it costs one binary more per sector
choice (log encoding) and about 1.8x the cone constraints (K = 5, T = 10: 453 binaries and
35,617 constraints against 392 and 20,193), paid only by starts whose angle needs it."""

REGION_MARGINS = (0.0, 0.01, 0.03, 0.1)
"""Margins, as fractions of the target's larger side, by which refinement tightens region
constraints, tried in turn until no node breaks a region between samples."""

INFEASIBILITY_TEST = 20.0
"""Seconds at most for each feasibility solve of the deletion filter over design constraints."""

FIT_GRID = 36
"""Fewest crank angles (10 degrees apart) on which the incumbent engine's fits hold a minimum
transmission angle above the default, and regions, when the target has fewer samples."""


@dataclass(frozen=True)
class CandidateReport:
    """One linkage the pipeline considered, in user units, with its verdict."""

    source: str
    linkage: Linkage
    verification: Verification
    objective: float

    @property
    def nodes(self) -> int:
        return len(self.linkage.nodes)

    def to_dict(self) -> dict[str, Any]:
        return {"source": self.source, "nodes": self.nodes, "objective": self.objective,
                **self.verification.to_dict()}


@dataclass(frozen=True)
class MICPRound:
    """One branch-and-bound solve of the verify-and-cut loop."""

    round: int
    status: str
    objective: float | None
    bound: float | None
    gap: float
    wall_time: float
    nodes: int | None
    start_accepted: bool | None
    excluded_topologies: int
    statistics: Mapping[str, int]
    history: tuple
    message: str
    answer: str | None = None

    def to_dict(self) -> dict[str, Any]:
        out = {k: getattr(self, k) for k in ("round", "status", "objective", "bound", "gap", "wall_time",
                                                "nodes", "start_accepted", "excluded_topologies",
                                                "message", "answer")}
        out["statistics"] = dict(self.statistics)
        out["history"] = [list(h) for h in self.history]
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in out.items()}


@dataclass
class SynthesisResult:
    """What :func:`synthesize` found: the best verified linkage and how it was certified."""

    target: np.ndarray
    normalization: Normalization
    linkage: Linkage | None
    verification: Verification | None
    candidates: list[CandidateReport]
    rounds: list[MICPRound]
    settings: dict[str, Any]
    stage_times: dict[str, float]
    log: list[str] = field(default_factory=list)
    conflict_set: tuple[tuple[DesignConstraint, ...], bool] | None = None
    interrupted: str | None = None
    """The signal that stopped the run early (``"SIGINT"`` for a KeyboardInterrupt), or None."""
    sample_stride: int = 1

    @property
    def samples(self) -> np.ndarray:
        """The target rows the fits and the MICP used: every ``sample_stride``-th row of
        :attr:`target` (all rows are kept in :attr:`target`, and verification scores them all)."""
        return self.target[:: self.sample_stride]

    @property
    def micp_skipped(self) -> str | None:
        """Why the MICP was not solved although it was asked for (no time left, a build that
        did not fit in the budget), or None."""
        return self.settings.get("micp_skipped")

    @property
    def ok(self) -> bool:
        """True when a verified linkage was found."""
        return self.linkage is not None

    @property
    def infeasible(self) -> bool:
        """True when the MICP proved that no linkage of its class meets the design constraints
        (its first round ended ``infeasible``), or when no topology of at most ``max_nodes``
        nodes is admitted by them (no MICP round then); :attr:`conflict` says which constraints."""
        if not self.rounds:
            return self.conflict_set is not None
        return self.rounds[0].status == "infeasible"

    @property
    def conflict(self) -> tuple[DesignConstraint, ...] | None:
        """For an :attr:`infeasible` result, design constraints proven infeasible together
        (a deletion filter over them; irreducible when :attr:`conflict_minimal`); else None."""
        return None if self.conflict_set is None else self.conflict_set[0]

    @property
    def conflict_minimal(self) -> bool:
        """True when dropping any one constraint of :attr:`conflict` was shown to make the MICP
        feasible (every test of the deletion filter was conclusive)."""
        return self.conflict_set is not None and self.conflict_set[1]

    @property
    def solutions(self) -> list[CandidateReport]:
        """Up to ``solutions`` (the argument of :func:`synthesize`) verified linkages of distinct
        topologies (isomorphic topologies counted once), best objective first: exact error
        (``sum_sq`` normalized) plus ``w`` per node, so the first is :attr:`linkage`."""
        return _distinct_valid(self.candidates)[: self.settings["solutions"]]

    @property
    def best(self) -> CandidateReport | None:
        return _best_valid(self.candidates)

    @property
    def bound(self) -> float | None:
        """A lower bound over the whole relaxed class: the first MICP round's best bound.

        Later rounds bound the class less the topologies cut before them; the cut topologies
        are known only to lie above the first round's bound, so no later round can raise it.
        """
        return _global_bound(self.rounds)

    @property
    def gap(self) -> float:
        """Relative gap between the best verified objective and :attr:`bound` (inf if unknown)."""
        best, bound = self.best, self.bound
        if best is None or bound is None:
            return math.inf
        return max(0.0, best.objective - bound) / max(abs(best.objective), 1e-12)

    @property
    def bound_statement(self) -> str:
        s = self.settings
        if self.bound is None:
            return "no MICP bound (the MICP was not solved or returned no bound)"
        lo, hi = s["sector_guarantee_deg"]
        return (
            f"lower bound on sum_sq (normalized units: target box centred, larger side 1) + "
            f"{s['weight']:g} * nodes over every linkage of at most {s['max_nodes']} nodes whose "
            f"nodes stay in the box |x|, |y| <= {s['box']:g} (normalized), rods >= {s['min_length']:g}, "
            f"angles between {lo:.1f} and {hi:.1f} deg at every movable node at all {len(self.samples)} samples "
            f"(for rods in any direction), with {s['length_relaxation_text']}{_anchor_text(s.get('anchor_bounds'))}; "
            f"a bound of the relaxation, so also of the exact problem over that class"
        )

    def to_dict(self) -> dict[str, Any]:
        def num(v):
            return None if v is None or (isinstance(v, float) and not math.isfinite(v)) else v

        return {
            "ok": self.ok,
            "verification": None if self.verification is None else self.verification.to_dict(),
            "best_objective": None if self.best is None else self.best.objective,
            "bound": num(self.bound),
            "gap": num(self.gap),
            "bound_statement": self.bound_statement,
            "settings": self.settings,
            "stage_times": self.stage_times,
            "micp_rounds": [r.to_dict() for r in self.rounds],
            "candidates": [c.to_dict() for c in self.candidates],
            "normalization": {"scale": self.normalization.scale, "offset": list(self.normalization.offset)},
            "target": {"rows": len(self.target), "samples": len(self.samples), "sample_stride": self.sample_stride,
                       "points": self.target.tolist()},
            "solutions": [{"rank": rank, **c.to_dict(), "topology": _topology_text(c.linkage)}
                          for rank, c in enumerate(self.solutions, 1)],
            "infeasible": self.infeasible,
            "conflict": None if self.conflict is None else [repr(c) for c in self.conflict],
            "conflict_minimal": self.conflict_minimal,
            "interrupted": self.interrupted,
            "log": self.log,
        }

    def summary(self) -> str:
        """A one-screen summary."""
        lines = [] if self.interrupted is None else \
            [f"interrupted by {self.interrupted}: the best verified linkage found before it (if any)"]
        if self.ok:
            v = self.verification
            lines.append(f"verified linkage: {len(self.linkage.nodes)} nodes, rms_rel {v.error.rms_rel:.3e}, "
                         f"sum_sq {v.error.sum_sq:.4g} (user units), "
                         f"min transmission angle {math.degrees(v.transmission_angle):.1f} deg")
        elif self.infeasible:
            named = "; ".join(repr(c) for c in self.conflict or ()) or "none"
            within = "the MICP's class" if self.rounds else f"at most {self.settings['max_nodes']} nodes (no topology)"
            lines.append(f"infeasible: no linkage of {within} meets the design constraints; "
                         f"{'irreducible' if self.conflict_minimal else 'proven'} conflicting set: {named}")
        else:
            lines.append("no verified linkage found")
        if self.settings["solutions"] > 1:
            lines.append(f"{len(self.solutions)} of {self.settings['solutions']} requested distinct topologies:")
            lines += [f"  #{rank} {c.nodes} nodes, rms_rel {c.verification.error.rms_rel:.3e}, objective "
                      f"{c.objective:.4g} ({c.source}): {_topology_text(c.linkage)}"
                      for rank, c in enumerate(self.solutions, 1)]
        if self.micp_skipped:
            lines.append(f"MICP skipped: {self.micp_skipped}")
        if self.sample_stride > 1:
            lines.append(f"target: {len(self.target)} rows, every {self.sample_stride}th used as the "
                         f"{len(self.samples)} samples of the fits and the MICP; verified against all rows")
        if self.rounds:
            r = self.rounds[-1]
            lines.append(f"MICP: {len(self.rounds)} round(s), last status {r.status}; bound {self.bound}, "
                         f"gap of the verified answer {self.gap:.3g}")
            lines.append(f"bound: {self.bound_statement}")
        lines.append("candidates (best first):")
        ranked = sorted(self.candidates, key=lambda c: (not c.verification.valid, c.objective))
        for c in ranked[:8]:
            verdict = "valid" if c.verification.valid else "REJECTED: " + "; ".join(c.verification.reasons)[:70]
            lines.append(f"  {c.source:<22} {c.nodes} nodes  rms_rel {c.verification.error.rms_rel:.3e}  {verdict}")
        lines.append("stage times (s): " + ", ".join(f"{k} {v:.1f}" for k, v in self.stage_times.items()))
        return "\n".join(lines)

    def save(self, directory: str | Path) -> dict[str, Path]:
        """Write ``report.json`` and the best linkage's ``linkage.json``, ``figure.png`` and
        ``animation.gif`` to ``directory``; with ``solutions > 1`` also each solution's files
        (and its ``verification.json``) to ``directory/1``, ``directory/2``, ... in rank order.
        Returns the paths written (solution files keyed ``"1/linkage"``, ...).

        The files are written to a temporary directory beside ``directory`` that replaces it
        only when all are written (:func:`linkage_micp.outputs.atomic_directory`): a previous
        output directory is replaced whole, and a failure leaves it as it was. A directory
        holding other files is refused (OptionsError), as is one another run is writing to
        (OutputBusyError)."""
        from .outputs import atomic_directory

        with atomic_directory(directory) as tmp:
            written = {"report": tmp / "report.json"}
            written["report"].write_text(json.dumps(self.to_dict(), indent=2) + "\n")
            if self.linkage is not None:
                written.update(_save_linkage(self.linkage, self.verification, self.target, tmp))
            if self.settings["solutions"] > 1:
                for rank, c in enumerate(self.solutions, 1):
                    files = _save_linkage(c.linkage, c.verification, self.target, tmp / str(rank))
                    files["verification"] = tmp / str(rank) / "verification.json"
                    files["verification"].write_text(json.dumps({"rank": rank, **c.to_dict()}, indent=2) + "\n")
                    written.update({f"{rank}/{key}": path for key, path in files.items()})
        return {key: Path(directory) / path.relative_to(tmp) for key, path in written.items()}

    # -- notebook display (linkage_micp.display) -------------------------------------------------
    def _repr_png_(self) -> bytes | None:
        """The best verified linkage against the target, for Jupyter."""
        from .display import result_png

        return result_png(self)

    def _repr_html_(self) -> str:
        """The figure and a summary table (error, bound, gap, times), for Jupyter."""
        from .display import result_html

        return result_html(self)

    def animate(self, frames: int = 36, fps: int = 12) -> InlineAnimation:
        """One crank cycle of the best verified linkage against the target, as an inline
        JavaScript animation (:func:`linkage_micp.display.inline_animation`)."""
        from .display import inline_animation

        if self.linkage is None:
            raise LinkageMicpError("animate: this synthesis found no verified linkage; "
                                   "raise time_limit or max_nodes and synthesize again")
        return inline_animation(self.linkage, self.target, frames=frames, fps=fps)


def _save_linkage(linkage: Linkage, verification: Verification, target: np.ndarray, folder: Path) -> dict[str, Path]:
    """``linkage.json``, ``figure.png`` and ``animation.gif`` of one verified linkage."""
    from .plotting import animate, save_figure

    folder.mkdir(parents=True, exist_ok=True)
    title = f"{len(linkage.nodes)} nodes, rms_rel {verification.error.rms_rel:.2e}"
    return {"linkage": linkage.save(folder / "linkage.json"),
            "figure": save_figure(linkage, folder / "figure.png", target=target, title=title),
            "animation": animate(linkage, folder / "animation.gif", target=target)}


def _topology_text(linkage: Linkage) -> str:
    """The canonical topology in words: node kinds and each movable node's parents."""
    t = _form(linkage)
    parts = [kind if parents is None else f"{kind}{tuple(parents)}"
             for kind, parents in zip(t.kinds, t.parents)]
    return f"[{', '.join(f'{i}:{p}' for i, p in enumerate(parts))}], end effector {t.end_effector}"


class _Run:
    """State of one :func:`synthesize` call: clock, log, candidates."""

    def __init__(self, target: np.ndarray, stride: int, settings: dict[str, Any], time_limit: float,
                 progress: Progress | None, log: bool, constraints: Sequence[DesignConstraint]) -> None:
        self.full = target
        self.target = target[::stride]
        self.constraints = tuple(constraints)
        self.unit, self.norm = normalize(self.target)
        self.settings = settings
        self.started = time.perf_counter()
        self.deadline = self.started + time_limit
        self.progress = progress
        self.echo = log
        self.candidates: list[CandidateReport] = []
        self.rounds: list[MICPRound] = []
        self.times: dict[str, float] = {}
        self.lines: list[str] = []
        self.conflict: tuple[tuple[DesignConstraint, ...], bool] | None = None

    def elapsed(self) -> float:
        return time.perf_counter() - self.started

    def remaining(self) -> float:
        return self.deadline - time.perf_counter()

    def note(self, stage: str, message: str) -> None:
        line = f"[{self.elapsed():7.1f}s] {stage}: {message}"
        self.lines.append(line)
        if self.echo:
            print(line, flush=True)
        if self.progress is not None:
            best = self.best()
            bound = _global_bound(self.rounds)
            self.progress(stage, {
                "elapsed": self.elapsed(), "message": message,
                "best_rms_rel": None if best is None else best.verification.error.rms_rel,
                "bound": bound, "gap": self.rounds[-1].gap if self.rounds else None,
            })

    def timed(self, stage: str, seconds: float) -> None:
        self.times[stage] = self.times.get(stage, 0.0) + seconds

    def best(self) -> CandidateReport | None:
        return _best_valid(self.candidates)

    def objective(self, linkage: Linkage, sum_sq: float) -> float:
        """The MICP's objective of an exact linkage: normalized sum_sq + w * nodes."""
        return sum_sq / self.norm.scale**2 + self.settings["weight"] * len(linkage.nodes)

    def consider(self, source: str, linkage: Linkage) -> CandidateReport:
        """Verify ``linkage`` (user units) and record it."""
        start = time.perf_counter()
        verdict = verify(linkage, self.full, min_transmission_angle=self.settings["min_transmission_angle"],
                         constraints=self.constraints)
        # The objective is the MICP's, over the samples it uses; verification scores every row.
        sampled = verdict.error if self.full is self.target else trajectory_error(linkage, self.target)
        self.timed("verify", time.perf_counter() - start)
        report = CandidateReport(source, linkage, verdict, self.objective(linkage, sampled.sum_sq))
        self.candidates.append(report)
        state = "valid" if verdict.valid else "rejected (" + "; ".join(verdict.reasons) + ")"
        self.note("verify", f"{source}: {len(linkage.nodes)} nodes, rms_rel {verdict.error.rms_rel:.3e}, {state}")
        return report


def _refiner(run: _Run, constraints: Sequence[DesignConstraint], margin: float = 0.0
             ) -> Callable[[Linkage, np.ndarray], Any]:
    """Exact refinement with the run's minimum angle (plus margin) and ``constraints`` (regions
    tightened by ``margin``, user units), never running Ipopt past the run's time limit."""
    from .constraints import refine_extra
    from .refine import DEFAULT_REFINE_IPOPT_OPTIONS, refine

    extra = refine_extra(constraints, margin) if constraints else None

    def within_time(linkage: Linkage, target: np.ndarray) -> Any:
        """One refinement, its Ipopt time capped by what is left of the run's time limit."""
        seconds = max(1.0, min(float(DEFAULT_REFINE_IPOPT_OPTIONS["max_cpu_time"]), run.remaining()))
        return refine(linkage, target, min_transmission_angle=run.settings["min_transmission_angle"] + REFINE_MARGIN,
                      extra=extra, ipopt_options={"max_cpu_time": seconds})

    return within_time


def _refine_in_user_units(run: _Run, refine: Callable[[Linkage, np.ndarray], Any], linkage: Linkage,
                          target_unit: np.ndarray) -> Any:
    """The incumbent engine's refine hook: ``refine`` of ``linkage`` (normalized units) against the
    run's target in user units, where the design constraints are stated, with the refined
    linkage mapped back to normalized units."""
    result = refine(run.norm.linkage_to_user(linkage), run.target)
    return dataclasses.replace(result, linkage=run.norm.linkage_to_unit(result.linkage))


def _fit_options(run: _Run) -> dict[str, Any]:
    """The incumbent engine's fit options of a run: its design constraints (stated on the fits),
    the minimum transmission angle plus :data:`REFINE_MARGIN` as the fits' ``min_sin``, and, when
    the angle is above the default or a region is given, a fitting grid of at least
    :data:`FIT_GRID` angles so that both hold between the samples too."""
    angle = run.settings["min_transmission_angle"]
    dense = angle > DEFAULT_MIN_TRANSMISSION_ANGLE or any(c.regional for c in run.constraints)
    return dict(constraints=run.constraints, normalization=run.norm, min_sin=math.sin(angle + REFINE_MARGIN),
                substeps=math.ceil(FIT_GRID / len(run.unit)) if dense else 1)


def _incumbents(run: _Run, budget: float, seed: int) -> None:
    """Stage 1: enumerated topologies (those the design constraints admit), multi-start fits
    shaped by the constraints and the minimum angle (:func:`_fit_options`), exact refinement
    within ``budget`` seconds and the run's work budget; verify the best few (``max(3, 2 k)`` for
    ``solutions = k``, each refined)."""
    from .constraints import admits
    from .incumbent import find_incumbents

    start = time.perf_counter()
    found = find_incumbents(run.unit, run.settings["max_nodes"], time_budget=budget, seed=seed,
                            refine=functools.partial(_refine_in_user_units, run, _refiner(run, run.constraints)),
                            admit=functools.partial(admits, run.constraints),
                            exact_needed=run.settings["solutions"], work=run.settings["incumbent_work"],
                            tolerance=run.settings["exact_rms_rel"],
                            required_sin=math.sin(run.settings["min_transmission_angle"]), **_fit_options(run))
    run.timed("incumbent", time.perf_counter() - start)
    run.note("incumbent", f"{len(found)} topologies fitted in {time.perf_counter() - start:.1f}s")
    alternatives = run.settings["solutions"] > 1
    for rank, cand in enumerate(found[:max(3, 2 * run.settings["solutions"])]):
        linkage = run.norm.linkage_to_user(cand.linkage)
        # Only the leader was refined: refinement imposes the constraints and the angle exactly
        # on the others (the fits already aimed at both).
        if run.constraints or (alternatives and rank > 0) or cand.rank_key[0]:
            linkage = _refine(run, linkage)
        run.consider(f"incumbent #{rank + 1}", linkage)


def size_micp_options(normalization: Normalization, start: Linkage | None, *, max_nodes: int, pieces: int = 9,
                      solver: str = "highs", weight: float | None = None, **overrides: Any):
    """:class:`~linkage_micp.model.MICPOptions` sized as :func:`synthesize` sizes them: box,
    minimum rod length and sectors (at most :data:`MAX_SECTORS`) such that ``start`` (user units,
    in the frame of ``normalization``) is a feasible point of the model; log-encoded SOS for
    HiGHS, native for the other solvers, tangent-cut squares; ``overrides`` replace any field."""
    from .model import MICPOptions

    box, min_length, sectors = 1.5, 0.1, 8
    if start is not None:
        unit = normalization.linkage_to_unit(start)
        sim = simulate(unit, 720)
        reach = float(np.nanmax(np.abs(np.concatenate([sim.positions.reshape(-1, 2), [unit.motor.center]]))))
        box = max(box, math.ceil(reach * 1.05 * 4) / 4)
        shortest = min([unit.motor.radius] + [length for n in unit.nodes if n.lengths for length in n.lengths])
        min_length = min(min_length, 0.9 * shortest)
        angle = math.asin(min(1.0, max(sim.min_sin_angle, 1e-9)))
        sectors = int(min(MAX_SECTORS, max(sectors, math.ceil(2 * math.pi / angle + 1e-9))))
    # "outer" for every solver: with the sector length relaxation SCIP proved (K, T) = (4, 8) in
    # 24 s with tangent cuts and not in 120 s with true quadratics (measured on these machines).
    values = dict(max_nodes=max_nodes, pieces=pieces, box=box, min_length=min_length, sectors=sectors,
                  weight=MICPOptions().weight if weight is None else weight,
                  sos="log" if solver == "highs" else "native", quadratic="outer")
    values.update(overrides)
    return MICPOptions(**values)


def _micp_options(run: _Run, start: Linkage | None, overrides: Mapping[str, Any]):
    """:func:`size_micp_options` with the run's settings."""
    s = run.settings
    return size_micp_options(run.norm, start, max_nodes=s["max_nodes"], pieces=s["pieces"], solver=s["solver"],
                             weight=s["weight"], **overrides)


def _started_model(run: _Run, options, constraints: Sequence[DesignConstraint],
                   start: Linkage | None) -> tuple[Any, bool]:
    """The MICP with ``constraints`` and ``start`` (user units, or None) as its MIP start;
    returns ``(model, the start is a feasible point)``."""
    from .model import build_model

    model = build_model(run.target, options, deadline=run.deadline - RESERVE)
    return model, _write_start(model, constraints, start)


def _write_start(model, constraints: Sequence[DesignConstraint], start: Linkage | None) -> bool:
    """Write ``start`` onto ``model`` and (re-)add the design ``constraints`` after it (the
    disjuncts of :class:`~linkage_micp.constraints.ForbiddenRegion` start from the positions
    already set); True when the start is a feasible point of the whole model, cuts included."""
    from .constraints import apply_to_micp
    from .extract import constraint_violations, set_start

    if model.component("design_constraints") is not None:
        model.del_component("design_constraints")
    feasible = start is not None and set_start(model, start)
    if constraints:
        apply_to_micp(model, constraints)
        feasible = feasible and not constraint_violations(model)
    return feasible


def _wider(options, other):
    """``options`` with the larger box, the shorter minimum rod and the more sectors of the two:
    its class contains both classes, so its infeasibility proves theirs."""
    return dataclasses.replace(options, box=max(options.box, other.box),
                               min_length=min(options.min_length, other.min_length),
                               sectors=max(options.sectors, other.sectors))


def _anchor_text(bounds: Mapping[str, Any] | None) -> str:
    """The anchor cuts' part of :attr:`SynthesisResult.bound_statement`."""
    if bounds is None:
        return ""
    text = f", and sum_sq >= {bounds['fixed']['lower']:.4g} (the target's proven best circle fit) when the end effector hangs from a fixed node"
    if bounds["crank_pin"] is not None:
        text += f", >= {bounds['crank_pin']['lower']:.4g} when it hangs from the motor node"
    return text


def _record_options(run: _Run, model) -> None:
    """The MICP's options, its anchor bounds and the class its bound is a bound of, in
    ``run.settings``."""
    from .blocks.rod_length import inner_error, outer_error
    from .blocks.sectors import guaranteed_angle_range

    options = model.micp_options

    lo, hi = guaranteed_angle_range(options.sectors, options.sector_epsilon)
    if options.length_relaxation == "sector":
        shorter, longer = inner_error(options.length_sector_pairs), outer_error(options.length_facets)
        lengths = (f"every rod's length constant over the samples to within -{shorter:.2%} / +{longer:.2%} "
                   f"({2 * options.length_sector_pairs} sectors, {options.length_facets}-gon)")
    else:
        lengths = f"squared rod lengths relaxed to {options.pieces}-breakpoint piecewise-linear bounds"
    run.settings.update(box=options.box, min_length=options.min_length, sectors=options.sectors,
                        sos=options.sos, quadratic=options.quadratic,
                        length_relaxation=options.length_relaxation, length_relaxation_text=lengths,
                        sector_guarantee_deg=(math.degrees(2 * math.pi / options.sectors + options.sector_epsilon),
                                              math.degrees(math.pi - 2 * math.pi / options.sectors)),
                        answer_angle_range_deg=(math.degrees(lo), math.degrees(hi)),
                        anchor_bounds=None if model.anchor_bounds is None else model.anchor_bounds.to_dict())


def _micp(run: _Run, overrides: Mapping[str, Any], cut_rounds: int, tolerance: float) -> None:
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
    from .cuts import add_topology_cut
    from .extract import extract_linkage
    from .model import model_statistics
    from .solve import solve

    s = run.settings
    wanted = s["solutions"]
    incumbent = run.best()
    if run.remaining() < RESERVE + MICP_LEAST:
        _skip_micp(run, f"{max(0.0, run.remaining()):.1f} s of the time limit left after the incumbent stage")
        return
    start = time.perf_counter()
    # Without a verified incumbent the box is still sized to hold the best assembling candidate,
    # so that candidates refined under fewer constraints can start the deletion filter's solves.
    assembling = [c for c in run.candidates if c.verification.error.assembles]
    sizing = incumbent or min(assembling, key=lambda c: c.objective, default=None)
    options = _micp_options(run, None if sizing is None else sizing.linkage, overrides)
    for alternative in _distinct_valid(run.candidates)[1:wanted]:   # their starts must fit too
        options = _wider(options, _micp_options(run, alternative.linkage, overrides))
    try:
        model, accepted_start = _started_model(run, options, run.constraints,
                                               None if incumbent is None else incumbent.linkage)
    except BudgetExceeded as err:
        run.timed("micp_build", time.perf_counter() - start)
        _skip_micp(run, str(err))
        return
    stats = model_statistics(model)
    run.timed("micp_build", time.perf_counter() - start)
    _record_options(run, model)
    run.note("micp", f"model: {stats['binaries']} binaries, {stats['continuous']} continuous, "
                     f"{stats['constraints']} constraints; start {'mapped' if accepted_start else 'not mapped'}")
    last_round = cut_rounds + 1 + 2 * (wanted - 1)
    returned: set = set()   # canonical topologies of the rounds' answers (each cut after its round)
    for number in range(1, last_round + 1):
        # solve() may overrun its limit by its watchdog's grace (5 s + 10 %) before the kill.
        budget = (run.remaining() - RESERVE - 5.0) / 1.1
        if wanted > 1:
            budget /= max(1, wanted - len(returned))
        if budget < 1.0:
            run.note("micp", f"no time left for round {number}")
            break
        if number > 1:  # start from the best verified topology not returned (so not cut) yet
            alternative = next((c.linkage for c in _distinct_valid(run.candidates)
                                if _form(c.linkage) not in returned), None)
            accepted_start = _write_start(model, run.constraints, alternative)
        result = solve(model, solver=s["solver"], time_limit=budget, mip_gap=s["mip_gap"],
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
                _explain_infeasibility(run, options)
            break
        try:
            answer = extract_linkage(model)
        except LinkageMicpError as err:
            run.rounds.append(MICPRound(**record))
            run.note("micp", f"round {number}: extraction failed: {err}")
            break
        source = f"micp round {number}"
        report = run.consider(source, _refine(run, answer))
        run.rounds.append(MICPRound(**record, answer=source))
        with contextlib.suppress(LinkageMicpError):   # an answer of a broken topology counts for none
            returned.add(_form(answer))
        enough = len(returned) >= wanted
        best, bound = run.best(), _global_bound(run.rounds)
        if enough and best is not None and bound is not None \
                and best.objective - bound <= tolerance * max(1.0, abs(best.objective)):
            run.note("micp", "verified answer within tolerance of the bound: certified")
            break
        close = report.verification.valid and report.objective - result.objective <= \
            0.1 * abs(report.objective) + tolerance
        if enough and (close or number > cut_rounds or result.status != "optimal"):
            break
        add_topology_cut(model)
        why = (f"{len(returned)} of {wanted} topologies returned" if not enough else
               "answer invalid" if not report.verification.valid else "answer far from its relaxation")
        run.note("micp", f"round {number}: {why}; topology cut, solving again")


def _skip_micp(run: _Run, why: str) -> None:
    """Record that the MICP was not solved, and why (in the log and ``settings["micp_skipped"]``)."""
    run.settings["micp_skipped"] = why
    run.note("micp", f"skipped: {why}")


def _explain_infeasibility(run: _Run, options) -> None:
    """Which design constraints conflict: a deletion filter (Chinneck, *Feasibility and
    Infeasibility in Optimization*, 2008) over the constraints of an infeasible MICP.

    Starting from all of them (proven infeasible together), each constraint is dropped in turn
    and the MICP without it is solved for feasibility (``mip_gap = 1``: the first incumbent
    ends it, within :data:`INFEASIBILITY_TEST` seconds); the best candidates, refined under the
    remaining constraints, are tried first: one that meets them and is a feasible point of the
    MICP proves feasibility without a solve.
    A constraint stays when the rest is feasible or not proven infeasible within its share of
    the time; so the set left is always proven infeasible, and minimal (an irreducible
    infeasible set) when every test was conclusive. A test's MICP is widened (:func:`_wider`)
    to hold its start: a wider class's infeasibility implies the original's, and a feasible test
    shows the subset feasible in that wider class."""
    from .constraints import check
    from .solve import solve

    kept = list(run.constraints)
    minimal = True
    candidates = [c.linkage for c in sorted(run.candidates, key=lambda c: c.objective)][:2]
    for position, constraint in enumerate(run.constraints):
        trial = [c for c in kept if c is not constraint]
        starts = [_refine(run, linkage, trial) for linkage in candidates] + candidates
        start = next((linkage for linkage in starts if not check(linkage, trial)), None)
        wide = options if start is None else _wider(options, _micp_options(run, start, {}))
        try:
            model, feasible = _started_model(run, wide, trial, start)
        except BudgetExceeded:
            model, feasible = None, False
        budget = min(INFEASIBILITY_TEST, (run.remaining() - RESERVE) / (1.1 * (len(run.constraints) - position)) - 5.0)
        status = "feasible (a refined candidate)" if feasible else "no time left" if budget < 1.0 or model is None \
            else solve(model, solver=run.settings["solver"], time_limit=budget, mip_gap=1.0).status
        run.note("micp", f"deletion filter: without {constraint!r}: {status}")
        if status == "infeasible":
            kept = trial
        minimal = minimal and (feasible or status in ("infeasible", "optimal", "time_limit"))
    run.conflict = (tuple(kept), minimal)
    named = ", ".join(repr(c) for c in kept) or "none (the MICP's own options: box, minimum rod length, sectors)"
    run.note("micp", f"infeasible; {'an irreducible' if minimal else 'a'} conflicting set of design constraints: "
                     f"{named}")


def _form(linkage: Linkage):
    """The canonical topology of ``linkage`` (equal exactly for isomorphic topologies)."""
    from .topology import Topology, canonical_form

    return canonical_form(Topology.of(linkage))


def _distinct_valid(candidates: Sequence[CandidateReport]) -> list[CandidateReport]:
    """The best verified candidate of every topology up to isomorphism
    (:func:`~linkage_micp.topology.canonical_form`), best objective first."""
    best: dict[Any, CandidateReport] = {}
    for c in candidates:
        if c.verification.valid:
            key = _form(c.linkage)
            if key not in best or c.objective < best[key].objective:
                best[key] = c
    return sorted(best.values(), key=lambda c: c.objective)


def _best_valid(candidates: list[CandidateReport]) -> CandidateReport | None:
    """The verified candidate with the least objective (None when none is valid)."""
    valid = [c for c in candidates if c.verification.valid]
    return min(valid, key=lambda c: c.objective) if valid else None


def _global_bound(rounds: list[MICPRound]) -> float | None:
    """The first round's bound (see :attr:`SynthesisResult.bound`), if it has a finite one."""
    first = rounds[0].bound if rounds else None
    return first if first is not None and math.isfinite(first) else None


def _refine(run: _Run, linkage: Linkage, constraints: Sequence[DesignConstraint] | None = None) -> Linkage:
    """Exact refinement of ``linkage`` under ``constraints`` (default: the run's). Regions hold at
    the samples only, so while a node still breaks one over the dense cycle, refinement is
    repeated with the regions tightened by the next of :data:`REGION_MARGINS`."""
    from .constraints import check

    constraints = run.constraints if constraints is None else constraints
    regions = [c for c in constraints if c.regional]
    for margin in REGION_MARGINS if regions else (0.0,):
        refined = _refine_once(run, linkage, constraints, margin * run.norm.scale)
        if not regions or not check(refined, regions):
            break
    return refined


def _refine_once(run: _Run, linkage: Linkage, constraints: Sequence[DesignConstraint], margin: float) -> Linkage:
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


def synthesize(
    target: ArrayLike,
    *,
    max_nodes: int = 5,
    pieces: int = 9,
    solver: str = "highs",
    time_limit: float = 120.0,
    min_transmission_angle: float = DEFAULT_MIN_TRANSMISSION_ANGLE,
    seed: int = 0,
    weight: float | None = None,
    mip_gap: float = 1e-4,
    micp: bool = True,
    incumbent_time: float | None = None,
    incumbent_work: int | None = None,
    cut_rounds: int = 2,
    tolerance: float = 1e-6,
    micp_options: Mapping[str, Any] | None = None,
    constraints: Sequence[DesignConstraint] = (),
    solutions: int = 1,
    samples: int | None = None,
    exact_rms_rel: float | None = None,
    progress: Progress | None = None,
    log: bool = False,
) -> SynthesisResult:
    """Design a linkage whose end effector traces ``target`` ``(T, 2)`` (user units).

    ``max_nodes`` K bounds the nodes (motor + fixed + movable); ``pieces`` is S, the breakpoints
    of the MICP's square bounds; ``solver`` "highs" (all-linear MICP) or "scip" (native SOS and
    quadratics) or "gurobi"; ``time_limit`` (seconds) bounds the whole call: a time limit returns
    the best verified linkage with its gap. ``min_transmission_angle`` (radians) is aimed at by
    the incumbent fits (plus :data:`REFINE_MARGIN`), enforced by refinement and checked over the
    dense cycle. ``micp=False`` runs the incumbent engine only.
    ``incumbent_time`` defaults to half of ``time_limit`` (it stops early on an exact fit); it
    only stops work: the incumbent engine's budget is ``incumbent_work`` starts fitted (default
    :data:`~linkage_micp.incumbent.DEFAULT_WORK`), so that a seed gives the same answer on a fast
    and a loaded machine while the time is not reached. ``weight`` (w, the cost of a node in the MICP's objective)
    defaults to that of :class:`~linkage_micp.model.MICPOptions`. ``cut_rounds``: extra MICP rounds
    of the verify-and-cut loop. ``micp_options`` override fields of
    :class:`linkage_micp.model.MICPOptions`. ``constraints``: design constraints of
    :mod:`linkage_micp.constraints` (fixed centre, bounded or forbidden regions, rod lengths),
    stated on the incumbent engine's fits (pinned parameters, penalties), imposed on the MICP and
    on refinement as constraints and checked by verification over the dense cycle. ``solutions = k`` asks for up to ``k`` verified linkages of distinct topologies
    (isomorphic ones counted once), found by the incumbent engine and by MICP rounds with no-good
    cuts on the topologies already returned (:attr:`SynthesisResult.solutions`). ``progress(stage,
    info)`` is called at every step. ``samples``: how many of a timed target's rows the fits and
    the MICP use (every ``k``-th row, so it must divide the row count; default: all rows up to
    :data:`~linkage_micp.target.MAX_SAMPLES`, else the largest divisor of the row count not above
    it; :func:`~linkage_micp.target.timed_samples`). Verification scores every row, and
    :attr:`SynthesisResult.target` keeps them all. ``exact_rms_rel``: the error at which an
    answer is exact and the incumbent search stops (default: ten times what the target's written
    decimal precision alone causes, at least 1e-10; :func:`~linkage_micp.target.exact_tolerance`).

    Every option is checked before any search (OptionsError). When no topology of at most
    ``max_nodes`` nodes is admitted by the design constraints, the result is at once
    :attr:`~SynthesisResult.infeasible`, its conflict naming them. A KeyboardInterrupt (Ctrl-C in
    a notebook, or :class:`~linkage_micp.errors.Interrupted` from a signal handler) stops the
    search: the solver process is killed and its files removed, and the result holds the
    candidates verified so far, its :attr:`~SynthesisResult.interrupted` naming the signal.
    """
    from .enumeration import MAX_ENUMERATED_NODES
    from .model import MICPOptions
    from .solve import SOLVERS

    points = check_target(target)
    stride = timed_samples(points, samples)[1]
    if exact_rms_rel is None:
        exact_rms_rel = exact_tolerance(points)
    elif not (isinstance(exact_rms_rel, (int, float)) and 0 <= exact_rms_rel < 1):
        raise OptionsError(f"exact_rms_rel must be a number in [0, 1), got {exact_rms_rel!r}")
    weight = MICPOptions().weight if weight is None else weight
    if int(max_nodes) != max_nodes or not 3 <= max_nodes <= MAX_ENUMERATED_NODES:
        raise OptionsError(f"max_nodes must be an integer from 3 (motor, fixed pivot, end effector) to "
                           f"{MAX_ENUMERATED_NODES} (the incumbent engine enumerates topologies), got {max_nodes!r}")
    if solver not in SOLVERS:
        raise OptionsError(f"solver must be one of {SOLVERS}, got {solver!r}")
    if not (isinstance(time_limit, (int, float)) and time_limit > 0):
        raise OptionsError(f"time_limit must be a positive number of seconds, got {time_limit!r}")
    if not 0 <= min_transmission_angle < math.pi / 2:
        raise OptionsError(f"min_transmission_angle must be in [0, pi/2) radians, got {min_transmission_angle!r}")
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise OptionsError(f"seed must be an integer >= 0, got {seed!r}")
    if isinstance(solutions, bool) or not isinstance(solutions, int) or solutions < 1:
        raise OptionsError(f"solutions must be a positive integer (how many distinct topologies), got {solutions!r}")
    if micp:
        _check_solver(solver)
        size_micp_options(Normalization(1.0, (0.0, 0.0)), None, max_nodes=max_nodes, pieces=pieces, solver=solver,
                          weight=weight, **dict(micp_options or {}))   # bad options fail before any search
    incumbent_work = _work_budget(incumbent_work)
    settings: dict[str, Any] = dict(max_nodes=int(max_nodes), pieces=int(pieces), solver=solver,
                                    time_limit=float(time_limit), min_transmission_angle=min_transmission_angle,
                                    min_transmission_angle_deg=math.degrees(min_transmission_angle),
                                    seed=seed, weight=weight, mip_gap=mip_gap, micp=micp, T=len(points) // stride,
                                    target_rows=len(points), sample_stride=stride, exact_rms_rel=exact_rms_rel)
    settings.update(constraints=[repr(c) for c in constraints], solutions=solutions, incumbent_work=incumbent_work)
    run = _Run(points, stride, settings, float(time_limit), progress, log, constraints)
    budget = incumbent_time if incumbent_time is not None else time_limit / (2.0 if micp else 1.0)
    interrupted = None
    run.conflict = _no_topology_conflict(run)
    try:
        if run.conflict is None:
            run.note("incumbent", f"searching the topologies of up to {max_nodes} nodes")
            _incumbents(run, max(0.5, min(budget, run.remaining() - 1.0)), seed)
            if micp:
                _micp(run, dict(micp_options or {}), cut_rounds, tolerance)
    except KeyboardInterrupt as exc:   # Ctrl-C, or errors.Interrupted from a signal handler
        interrupted = getattr(exc, "signal", "SIGINT")
        run.note("interrupted", f"{interrupted}: stopped; keeping the candidates verified so far")
    best = run.best()
    run.note("done", "verified linkage found" if best else "no verified linkage")
    return SynthesisResult(points, run.norm, None if best is None else best.linkage,
                           None if best is None else best.verification, run.candidates, run.rounds,
                           settings, run.times, run.lines, run.conflict, interrupted, stride)


def _no_topology_conflict(run: _Run) -> tuple[tuple[DesignConstraint, ...], bool] | None:
    """When no topology of at most ``max_nodes`` nodes is admitted by the design constraints
    (:meth:`~linkage_micp.constraints.DesignConstraint.admits`), an irreducible set of them that
    admits none (a deletion filter, as :func:`_explain_infeasibility`, exact here since
    ``admits`` is); else None."""
    from .constraints import admits
    from .enumeration import topologies_up_to

    topologies = topologies_up_to(run.settings["max_nodes"])
    kept = list(run.constraints)
    if any(admits(kept, t) for t in topologies):
        return None
    for constraint in run.constraints:
        trial = [c for c in kept if c is not constraint]
        if not any(admits(trial, t) for t in topologies):
            kept = trial
    named = ", ".join(repr(c) for c in kept)
    run.note("incumbent", f"no topology of at most {run.settings['max_nodes']} nodes meets {named}; "
                          "infeasible without a search")
    return tuple(kept), True


def _check_solver(solver: str) -> None:
    """A clear error now, not after the incumbent stage, when the solver is missing."""
    import importlib.util

    from .errors import SolverUnavailableError

    module = {"highs": "highspy", "scip": "pyscipopt", "gurobi": "gurobipy"}[solver]
    if importlib.util.find_spec(module) is None:
        raise SolverUnavailableError(
            f"solver {solver!r} needs the Python package {module!r}, which is not installed; "
            f"install it or pass solver='highs' (or micp=False for the incumbent engine only)"
        )


def _work_budget(work: int | None) -> int:
    """``incumbent_work`` checked (None: :data:`~linkage_micp.incumbent.DEFAULT_WORK`)."""
    from .incumbent import DEFAULT_WORK

    if work is None:
        return DEFAULT_WORK
    if isinstance(work, bool) or not isinstance(work, int) or work < 1:
        raise OptionsError(f"incumbent_work must be a positive integer (starts fitted), got {work!r}")
    return work
