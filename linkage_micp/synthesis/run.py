"""The state of one :func:`~linkage_micp.synthesis.synthesize` call, shared by its stages.

Contract: :class:`Run` owns the clock (time limit, deadline), the log and progress callback, the
candidates verified so far (:meth:`Run.consider`, the only place a linkage is verified), the MICP
rounds and what the MICP stage recorded (its class, or why it was skipped); the stages read the
settings from :attr:`Run.settings` (:class:`~linkage_micp.synthesis.options.SynthesisSettings`)
and never change them. :meth:`Run.result` turns the state into a
:class:`~linkage_micp.synthesis.results.SynthesisResult`.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np

from ..kinematics import trajectory_error
from ..linkage import Linkage
from ..target import normalize
from ..verify import verify
from .options import SynthesisSettings
from .ranking import best_valid, distinct_valid, global_bound
from .results import CandidateReport, MICPClass, MICPRound, SynthesisResult

if TYPE_CHECKING:
    from ..bounds import ClassBound
    from ..constraints import DesignConstraint
    from ..runner import Runner
    from ..topology import Topology

__all__ = ["Run", "Progress"]

Progress = Callable[[str, Mapping[str, Any]], None]
"""Progress callback: ``progress(stage, info)`` with ``info`` holding ``elapsed``,
``best_rms_rel``, ``bound`` and ``gap`` where known."""


class Run:
    """State of one :func:`synthesize` call: clock, log, candidates."""

    def __init__(self, target: np.ndarray, samples: np.ndarray, settings: SynthesisSettings,
                 progress: Progress | None, log: bool, constraints: Sequence[DesignConstraint]) -> None:
        self.full = target
        self.target = samples
        self.constraints = tuple(constraints)
        self.unit, self.norm = normalize(self.target)
        self.settings = settings
        self.started = time.perf_counter()
        self.deadline = self.started + settings.time_limit
        self.progress = progress
        self.echo = log
        self.candidates: list[CandidateReport] = []
        self.rounds: list[MICPRound] = []
        self.times: dict[str, float] = {}
        self.lines: list[str] = []
        self.conflict: tuple[tuple[DesignConstraint, ...], bool] | None = None
        self.micp_class: MICPClass | None = None
        self.micp_skipped: str | None = None
        self.leaders: list[Topology] = []   # the incumbent stage's best topologies, fitted again by later passes
        self.incumbent_stopped = "end"      # what ended the incumbent stage's search (Incumbents.stopped)
        self.runner: Runner | None = None   # where the incumbent engine's fits run (synthesize enters it once)
        self.class_bound: ClassBound | None = None   # the class-bound stage's (synthesis.class_stage)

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
            bound = self.lower_bound()
            self.progress(stage, {
                "elapsed": self.elapsed(), "message": message,
                "best_rms_rel": None if best is None else best.verification.error.rms_rel,
                "bound": bound, "gap": self.rounds[-1].gap if self.rounds else None,
            })

    def lower_bound(self) -> float | None:
        """The run's proven lower bound on the objective so far (MICP and class bounds,
        :func:`~linkage_micp.synthesis.ranking.global_bound`), or None."""
        return global_bound(self.rounds, self.class_bound, weight=self.settings.options.weight,
                            max_nodes=self.settings.max_nodes)

    def exact(self) -> bool:
        """True once the answers the run would return (its best ``solutions`` verified linkages
        of distinct topologies, by objective) are as many as it asks for and each exact: rms_rel
        at most ``exact_rms_rel`` (by default tied to the target's written precision,
        :func:`~linkage_micp.target.exact_tolerance`), and the run stops. An exact linkage that
        ranks below an inexact one with fewer nodes (the objective's ``w`` per node) does not
        count: the search may still find a better small one."""
        answers = distinct_valid(self.candidates)[:self.settings.solutions]
        tolerance = self.settings.options.exact_rms_rel
        return len(answers) >= self.settings.solutions and \
            all(c.verification.error.rms_rel <= tolerance for c in answers)

    def timed(self, stage: str, seconds: float) -> None:
        self.times[stage] = self.times.get(stage, 0.0) + seconds

    def best(self) -> CandidateReport | None:
        return best_valid(self.candidates)

    def objective(self, linkage: Linkage, sum_sq: float) -> float:
        """The MICP's objective of an exact linkage: normalized sum_sq + w * nodes."""
        return sum_sq / self.norm.scale**2 + self.settings.options.weight * len(linkage.nodes)

    @property
    def free(self) -> bool:
        """True under free timing (``docs/timing.md``): the samples are ordered points."""
        return self.settings.options.timing == "free"

    def timing_keywords(self) -> dict[str, Any]:
        """The ``timing`` and ``closed`` keywords of the engines (refinement, verification,
        the incumbent engine) for this run."""
        return dict(timing=self.settings.options.timing, closed=self.settings.options.closed)

    def start_angles(self, linkage: Linkage | None) -> np.ndarray | None:
        """The crank angles at which ``linkage`` (user units) meets the samples, for a MIP start:
        None when timed (``2 pi d / T``), its matched angles under free timing (those of its
        verification when it was considered, else :func:`~linkage_micp.timing.match_timing`)."""
        from ..timing import match_timing

        if not self.free or linkage is None:
            return None
        known = next((c.verification.angles for c in self.candidates if c.linkage is linkage), None)
        return known if known is not None else \
            match_timing(linkage, self.target, closed=self.settings.options.closed).angles

    def consider(self, source: str, linkage: Linkage) -> CandidateReport:
        """Verify ``linkage`` (user units) and record it: against every row when timed, against
        the samples at their matched angles under free timing."""
        start = time.perf_counter()
        verdict = verify(linkage, self.target if self.free else self.full,
                         min_transmission_angle=self.settings.min_transmission_angle, constraints=self.constraints,
                         **self.timing_keywords())
        # The objective is the MICP's, over the samples it uses; a timed verification scores every row.
        sampled = verdict.error if self.free or self.full is self.target else trajectory_error(linkage, self.target)
        self.timed("verify", time.perf_counter() - start)
        report = CandidateReport(source, linkage, verdict, self.objective(linkage, sampled.sum_sq))
        self.candidates.append(report)
        state = "valid" if verdict.valid else "rejected (" + "; ".join(verdict.reasons) + ")"
        self.note("verify", f"{source}: {len(linkage.nodes)} nodes, rms_rel {verdict.error.rms_rel:.3e}, {state}")
        return report

    def result(self, interrupted: str | None) -> SynthesisResult:
        """What the run found, best verified linkage first (``interrupted``: the signal that
        stopped it, or None)."""
        best = self.best()
        return SynthesisResult(self.full, self.norm, None if best is None else best.linkage,
                               None if best is None else best.verification, self.candidates, self.rounds,
                               self.settings, self.times, self.lines, self.conflict, interrupted,
                               self.settings.sample_stride, self.micp_class, self.micp_skipped, self.target,
                               self.class_bound)
