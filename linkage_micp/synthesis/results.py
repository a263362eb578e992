"""What :func:`~linkage_micp.synthesis.synthesize` returns, and how it is saved.

Contract: plain records of a finished run, no search. :class:`CandidateReport` (one verified
linkage), :class:`MICPRound` (one branch-and-bound solve), :class:`MICPClass` (the class the
MICP's bound holds over, recorded by the MICP stage), :class:`Certificate` (that class with the
bound, the first round's status and the gap; it renders
:attr:`SynthesisResult.bound_statement`), and :class:`SynthesisResult` with its report JSON
(:meth:`~SynthesisResult.to_dict`), summary, files (:meth:`~SynthesisResult.save`) and notebook
display. Objectives are the MICP's (Eq. MICP): ``sum_sq`` normalized plus ``w`` per node.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from ..errors import LinkageMicpError
from ..linkage import Linkage
from ..target import Normalization
from ..verify import Verification
from .options import SynthesisSettings
from .ranking import best_valid, distinct_valid, global_bound, topology_form

if TYPE_CHECKING:
    from ..bounds import ClassBound
    from ..constraints import DesignConstraint
    from ..display import InlineAnimation

__all__ = ["CandidateReport", "MICPRound", "MICPClass", "Certificate", "SynthesisResult"]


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


@dataclass(frozen=True)
class MICPClass:
    """The class the MICP's bound holds over, as the MICP stage built it (normalized units: the
    target's box centred, larger side 1): at most ``max_nodes`` nodes in the box ``|x|, |y| <=
    box``, rods at least ``min_length``, the angle at every movable node at every one of
    ``samples`` samples in ``angle_range_deg`` whatever the rods' directions (Eq. sectorFinal with
    ``sectors`` pairs), rod lengths as ``relaxation`` says, and the anchor cuts' bounds
    (:meth:`~linkage_micp.anchor_bounds.AnchorBounds.to_dict`, or None). ``timing``: ``"timed"``
    (sample ``d`` at crank angle ``2 pi d / T``, Eq. rotation) or ``"free"`` (the untimed
    problem: the crank pin on its circle by sectors at every sample, the sectors of successive
    samples in the turning sense with one wrap, :mod:`linkage_micp.blocks.crank_order`)."""

    max_nodes: int
    weight: float
    samples: int
    box: float
    min_length: float
    sectors: int
    sos: str
    quadratic: str
    length_relaxation: str
    relaxation: str
    angle_range_deg: tuple[float, float]
    answer_angle_range_deg: tuple[float, float]
    anchor_bounds: Mapping[str, Any] | None
    timing: str = "timed"

    def to_dict(self) -> dict[str, Any]:
        """The report's ``settings`` entries of the MICP's class (keys as other tools read them)."""
        return {"box": self.box, "min_length": self.min_length, "sectors": self.sectors, "sos": self.sos,
                "quadratic": self.quadratic, "length_relaxation": self.length_relaxation,
                "length_relaxation_text": self.relaxation, "sector_guarantee_deg": self.angle_range_deg,
                "answer_angle_range_deg": self.answer_angle_range_deg, "anchor_bounds": self.anchor_bounds}

    def text(self) -> str:
        """The class in words, as :attr:`SynthesisResult.bound_statement` states it."""
        lo, hi = self.angle_range_deg
        return (f"{self.weight:g} * nodes over every linkage of at most {self.max_nodes} nodes whose "
                f"nodes stay in the box |x|, |y| <= {self.box:g} (normalized), rods >= {self.min_length:g}, "
                f"angles between {lo:.1f} and {hi:.1f} deg at every movable node at all {self.samples} samples "
                f"(for rods in any direction), with {self.relaxation}{_anchor_text(self.anchor_bounds)}"
                f"{_timing_text(self.timing)}")


def _timing_text(timing: str) -> str:
    """The timing part of the class in words: nothing when timed, the ordered crank sectors when free."""
    if timing == "timed":
        return ""
    return ("; the samples' crank angles are free (the untimed problem, docs/timing.md): the crank pin on its "
            "circle by sectors at every sample, the sectors of successive samples advancing in the turning sense "
            "with one wrap (ordered crank sectors)")


def _anchor_text(bounds: Mapping[str, Any] | None) -> str:
    """The anchor cuts' part of the class in words."""
    if bounds is None:
        return ""
    text = (f", and sum_sq >= {bounds['fixed']['lower']:.4g} (the target's proven best circle fit) "
            "when the end effector hangs from a fixed node")
    if bounds["crank_pin"] is not None:
        text += f", >= {bounds['crank_pin']['lower']:.4g} when it hangs from the motor node"
    return text


@dataclass(frozen=True)
class Certificate:
    """What the MICP stage proves: a lower ``bound`` (or None) on ``sum_sq`` normalized plus
    ``w`` per node over ``micp_class``, the first round's ``status``, and the ``gap`` of the best
    verified answer to it (inf when unknown)."""

    micp_class: MICPClass | None
    bound: float | None
    status: str | None
    gap: float
    class_bound: ClassBound | None = None
    """A proven bound of the exact problem over a class of small linkages
    (:func:`~linkage_micp.bounds.class_bound`), when one was computed."""

    @property
    def statement(self) -> str:
        """The certificate in words (:attr:`SynthesisResult.bound_statement`)."""
        if self.bound is None or self.micp_class is None:
            text = "no MICP bound (the MICP was not solved or returned no bound)"
        else:
            exact = "exact untimed problem" if self.micp_class.timing == "free" else "exact problem"
            text = ("lower bound on sum_sq (normalized units: target box centred, larger side 1) + "
                    f"{self.micp_class.text()}; a bound of the relaxation, so also of the {exact} over that class")
        return text if self.class_bound is None else f"{text}; {self.class_statement}"

    @property
    def class_statement(self) -> str | None:
        """The class bound in words and numbers: "no linkage with at most k nodes in this class
        traces the target with error below X" (None without a class bound)."""
        c = self.class_bound
        if c is None:
            return None
        s = c.statement
        who = f"at most {s.max_nodes} nodes" if s.max_nodes is not None else f"one of {s.topologies} topologies"
        done = "search complete" if c.complete else "search stopped early: the bound is the open boxes' minimum"
        met = f"best met: rms_rel {c.best_rms_rel:.4g}; " if math.isfinite(c.best_sum_sq) else ""
        return (f"no linkage with {who} (either crank sense, every node within [-{s.box:g}, {s.box:g}]^2 at the "
                f"{s.samples} samples, crank and rods >= {s.min_length:g}, transmission angles with |sin| >= "
                f"{s.min_sin:.4g}; normalized units) traces the target with sum_sq below {c.lower_bound:.6g} "
                f"(rms_rel {c.lower_bound_rms_rel:.4g}); {met}{c.boxes} boxes, "
                f"{c.seconds:.1f} s, {done}")


@dataclass
class SynthesisResult:
    """What :func:`synthesize` found: the best verified linkage and how it was certified."""

    target: np.ndarray
    normalization: Normalization
    linkage: Linkage | None
    verification: Verification | None
    candidates: list[CandidateReport]
    rounds: list[MICPRound]
    settings: SynthesisSettings
    """The run's checked settings (the report's ``settings`` is :meth:`settings_record`)."""
    stage_times: dict[str, float]
    log: list[str] = field(default_factory=list)
    conflict_set: tuple[tuple[DesignConstraint, ...], bool] | None = None
    interrupted: str | None = None
    """The signal that stopped the run early (``"SIGINT"`` for a KeyboardInterrupt), or None."""
    sample_stride: int = 1
    micp_class: MICPClass | None = None
    """The class the MICP's bound holds over, when the MICP was built."""
    micp_skipped: str | None = None
    """Why the MICP was not solved although it was asked for (no time left, a build that did
    not fit in the budget), or None."""
    sampled: np.ndarray | None = None
    """The samples the fits, the MICP and (under free timing) verification used; None: every
    ``sample_stride``-th row of :attr:`target`."""
    class_bound: ClassBound | None = None
    """The class bound computed for the run (:func:`~linkage_micp.bounds.class_bound`), or None."""

    @property
    def timing(self) -> str:
        """``"timed"`` or ``"free"`` (``docs/timing.md``)."""
        return self.settings.options.timing

    @property
    def samples(self) -> np.ndarray:
        """The samples the fits and the MICP used. Timed: every ``sample_stride``-th row of
        :attr:`target` (all rows are kept in :attr:`target`, and verification scores them all).
        Free timing: the ordered samples of the drawing :attr:`target`
        (:func:`~linkage_micp.timing.untimed_samples`), against which every candidate was verified
        at its matched angles."""
        return self.target[:: self.sample_stride] if self.sampled is None else self.sampled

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
        return distinct_valid(self.candidates)[: self.settings.solutions]

    @property
    def best(self) -> CandidateReport | None:
        return best_valid(self.candidates)

    @property
    def bound(self) -> float | None:
        """A proven lower bound on the objective over the MICP's class: the larger of the first
        MICP round's best bound and the class bounds' (:attr:`class_bound`,
        :func:`~linkage_micp.synthesis.ranking.global_bound`).

        Later MICP rounds bound the class less the topologies cut before them; the cut
        topologies are known only to lie above the first round's bound, so no later round can
        raise it.
        """
        return global_bound(self.rounds, self.class_bound, weight=self.settings.options.weight,
                            max_nodes=self.settings.max_nodes)

    @property
    def gap(self) -> float:
        """Relative gap between the best verified objective and :attr:`bound` (inf if unknown)."""
        best, bound = self.best, self.bound
        if best is None or bound is None:
            return math.inf
        return max(0.0, best.objective - bound) / max(abs(best.objective), 1e-12)

    @property
    def certificate(self) -> Certificate:
        """What the MICP proved: its class, :attr:`bound`, the first round's status, :attr:`gap`."""
        return Certificate(self.micp_class, self.bound, self.rounds[0].status if self.rounds else None, self.gap,
                           self.class_bound)

    @property
    def bound_statement(self) -> str:
        """:attr:`certificate` in words: the bound and the class it holds over."""
        return self.certificate.statement

    def settings_record(self) -> dict[str, Any]:
        """The report's ``settings``: the run's settings, the MICP's class, why it was skipped."""
        record = self.settings.to_dict()
        if self.micp_class is not None:
            record.update(self.micp_class.to_dict())
        if self.micp_skipped is not None:
            record["micp_skipped"] = self.micp_skipped
        return record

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
            "class_bound": None if self.class_bound is None else self.class_bound.to_dict(),
            "settings": self.settings_record(),
            "stage_times": self.stage_times,
            "micp_rounds": [r.to_dict() for r in self.rounds],
            "candidates": [c.to_dict() for c in self.candidates],
            "normalization": {"scale": self.normalization.scale, "offset": list(self.normalization.offset)},
            "target": self._target_record(),
            "solutions": [{"rank": rank, **c.to_dict(), "topology": _topology_text(c.linkage)}
                          for rank, c in enumerate(self.solutions, 1)],
            "infeasible": self.infeasible,
            "conflict": None if self.conflict is None else [repr(c) for c in self.conflict],
            "conflict_minimal": self.conflict_minimal,
            "interrupted": self.interrupted,
            "log": self.log,
        }

    def _target_record(self) -> dict[str, Any]:
        """The report's ``target``: its rows, and under free timing the samples used besides."""
        record = {"rows": len(self.target), "samples": len(self.samples), "sample_stride": self.sample_stride,
                  "points": self.target.tolist()}
        if self.timing == "free":
            record.update(timing="free", closed=self.settings.options.closed, sample_points=self.samples.tolist())
        return record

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
            within = "the MICP's class" if self.rounds else f"at most {self.settings.max_nodes} nodes (no topology)"
            lines.append(f"infeasible: no linkage of {within} meets the design constraints; "
                         f"{'irreducible' if self.conflict_minimal else 'proven'} conflicting set: {named}")
        else:
            lines.append("no verified linkage found")
        if self.settings.solutions > 1:
            lines.append(f"{len(self.solutions)} of {self.settings.solutions} requested distinct topologies:")
            lines += [f"  #{rank} {c.nodes} nodes, rms_rel {c.verification.error.rms_rel:.3e}, objective "
                      f"{c.objective:.4g} ({c.source}): {_topology_text(c.linkage)}"
                      for rank, c in enumerate(self.solutions, 1)]
        if self.micp_skipped:
            lines.append(f"MICP skipped: {self.micp_skipped}")
        if self.sample_stride > 1:
            lines.append(f"target: {len(self.target)} rows, every {self.sample_stride}th used as the "
                         f"{len(self.samples)} samples of the fits and the MICP; verified against all rows")
        if self.timing == "free":
            lines.append(_free_timing_text(self))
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
        Returns the paths written (solution files keyed ``"1/linkage"``, ...). An interrupted
        result leaves out ``animation.gif`` (rendering it is most of the writing time; a stopped
        run should end at once): :meth:`animate` still makes it.

        The files are written to a temporary directory beside ``directory`` that replaces it
        only when all are written (:func:`linkage_micp.outputs.atomic_directory`): a previous
        output directory is replaced whole, and a failure leaves it as it was. A directory
        holding other files is refused (OptionsError), as is one another run is writing to
        (OutputBusyError)."""
        from ..display import target_view
        from ..outputs import atomic_directory

        view, animation = target_view(self), self.interrupted is None
        with atomic_directory(directory) as tmp:
            written = {"report": tmp / "report.json"}
            written["report"].write_text(json.dumps(self.to_dict(), indent=2) + "\n")
            if self.linkage is not None:
                written.update(_save_linkage(self.linkage, self.verification, view, tmp, animation))
            if self.settings.solutions > 1:
                for rank, c in enumerate(self.solutions, 1):
                    files = _save_linkage(c.linkage, c.verification, view, tmp / str(rank), animation)
                    files["verification"] = tmp / str(rank) / "verification.json"
                    files["verification"].write_text(json.dumps({"rank": rank, **c.to_dict()}, indent=2) + "\n")
                    written.update({f"{rank}/{key}": path for key, path in files.items()})
        return {key: Path(directory) / path.relative_to(tmp) for key, path in written.items()}

    # -- notebook display (linkage_micp.display) -------------------------------------------------
    def _repr_png_(self) -> bytes | None:
        """The best verified linkage against the target, for Jupyter."""
        from ..display import result_png

        return result_png(self)

    def _repr_html_(self) -> str:
        """The figure and a summary table (error, bound, gap, times), for Jupyter."""
        from ..display import result_html

        return result_html(self)

    def animate(self, frames: int = 36, fps: int = 12) -> InlineAnimation:
        """One crank cycle of the best verified linkage against the target, as an inline
        JavaScript animation (:func:`linkage_micp.display.inline_animation`)."""
        from ..display import inline_animation, target_view

        if self.linkage is None:
            raise LinkageMicpError("animate: this synthesis found no verified linkage; "
                                   "raise time_limit or max_nodes and synthesize again")
        return inline_animation(self.linkage, frames=frames, fps=fps, **target_view(self))


def _free_timing_text(result: SynthesisResult) -> str:
    """The summary's line on a target without timing: its samples and the shape distances."""
    shape = "" if result.verification is None else \
        f"; chamfer {result.verification.chamfer:.3e}, hausdorff {result.verification.hausdorff:.3e}"
    path = "closed" if result.settings.options.closed else "open"
    return (f"target without timing ({path}): {len(result.target)} rows, {len(result.samples)} ordered samples "
            f"used and verified at their matched crank angles{shape}")


def _save_linkage(linkage: Linkage, verification: Verification, view: Mapping[str, Any], folder: Path,
                  animation: bool) -> dict[str, Path]:
    """``linkage.json``, ``figure.png`` and (if ``animation``) ``animation.gif`` of one verified
    linkage, its target drawn as ``view`` says (:func:`linkage_micp.display.target_view`: free
    timing's samples at their matched angles); the figure and the GIF are drawn at once
    (:func:`linkage_micp.outputs.write_concurrently`)."""
    from ..outputs import _PREFORKED, write_concurrently
    from ..plotting import animate, save_figure

    if not _PREFORKED:   # imported once, before the writers fork (a Preforked process has them)
        import matplotlib.backends.backend_agg  # noqa: F401
    folder.mkdir(parents=True, exist_ok=True)
    title = f"{len(linkage.nodes)} nodes, rms_rel {verification.error.rms_rel:.2e}"
    writers = {"figure": functools.partial(save_figure, linkage, folder / "figure.png", title=title, **view)}
    if animation:
        writers["animation"] = functools.partial(animate, linkage, folder / "animation.gif", **view)
    return {"linkage": linkage.save(folder / "linkage.json"), **write_concurrently(writers)}


def _topology_text(linkage: Linkage) -> str:
    """The canonical topology in words: node kinds and each movable node's parents."""
    t = topology_form(linkage)
    parts = [kind if parents is None else f"{kind}{tuple(parents)}"
             for kind, parents in zip(t.kinds, t.parents)]
    return f"[{', '.join(f'{i}:{p}' for i, p in enumerate(parts))}], end effector {t.end_effector}"

