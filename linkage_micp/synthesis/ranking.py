"""Ranking the candidates of a synthesis and the bound they are compared with.

Contract: pure functions of the candidates and rounds a run recorded; the best verified
candidate, the best of every topology up to isomorphism, and the global lower bound (the first
MICP round's and the class bounds', see :attr:`~linkage_micp.synthesis.SynthesisResult.bound`). Objectives are the
MICP's (Eq. MICP): ``sum_sq`` normalized plus ``w`` per node.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from ..bounds import ClassBound
    from ..linkage import Linkage
    from .results import CandidateReport, MICPRound

__all__ = ["topology_form", "distinct_valid", "best_valid", "global_bound"]


def topology_form(linkage: Linkage) -> Any:
    """The canonical topology of ``linkage`` (equal exactly for isomorphic topologies)."""
    from ..topology import Topology, canonical_form

    return canonical_form(Topology.of(linkage))


def distinct_valid(candidates: Sequence[CandidateReport]) -> list[CandidateReport]:
    """The best verified candidate of every topology up to isomorphism
    (:func:`~linkage_micp.topology.canonical_form`), best objective first."""
    best: dict[Any, CandidateReport] = {}
    for c in candidates:
        if c.verification.valid:
            key = topology_form(c.linkage)
            if key not in best or c.objective < best[key].objective:
                best[key] = c
    return sorted(best.values(), key=lambda c: c.objective)


def best_valid(candidates: Sequence[CandidateReport]) -> CandidateReport | None:
    """The verified candidate with the least objective (None when none is valid)."""
    valid = [c for c in candidates if c.verification.valid]
    return min(valid, key=lambda c: c.objective) if valid else None


def global_bound(rounds: Sequence[MICPRound], class_bound: ClassBound | None = None, *, weight: float = 0.0,
                 max_nodes: int = 3) -> float | None:
    """The best proven lower bound on the objective of every linkage of at most ``max_nodes``
    nodes: the larger of the first MICP round's bound (see
    :attr:`~linkage_micp.synthesis.SynthesisResult.bound`), if finite, and the class bound's
    (:meth:`~linkage_micp.bounds.ClassBound.objective_bound` at node cost ``weight``); None
    without either. Both hold over the MICP's class."""
    first = rounds[0].bound if rounds else None
    bounds = [first] if first is not None and math.isfinite(first) else []
    if class_bound is not None:
        bounds.append(class_bound.objective_bound(weight, max_nodes))
    return max(bounds) if bounds else None
