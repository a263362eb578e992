"""What a class bound states and what it found: :class:`ClassStatement`, :class:`TopologyBound`,
:class:`ClassBound` (JSON through ``to_dict``, ``DIR/bound.json`` through ``save``)."""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

from ..enumeration import topologies_up_to
from ..linkage import Linkage
from ..topology import Topology

__all__ = ["ClassStatement", "TopologyBound", "ClassBound", "rms_rel"]


def rms_rel(sum_sq: float, samples: int) -> float:
    """The shared format's relative error of a normalized sum of squares (the target's larger
    side is 1 in normalized units)."""
    return math.sqrt(max(sum_sq, 0.0) / samples) if math.isfinite(sum_sq) else math.inf


def _num(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


@dataclass(frozen=True)
class ClassStatement:
    """The class a bound holds for, in normalized units (the target's bounding box centred at
    the origin, larger side 1): every linkage of one of ``topologies`` (all of 3 to ``max_nodes``
    nodes when ``max_nodes`` is set), either crank direction, crank centre, fixed nodes and every
    node at every sample in ``[-box, box]^2``, crank radius and rods at least ``min_length``, and
    ``|sin|`` of the angle at every movable node at least ``min_sin`` at every sample."""

    max_nodes: int | None
    topologies: int
    samples: int
    box: float
    min_length: float
    min_sin: float

    def to_dict(self) -> dict[str, Any]:
        return {**asdict(self), "directions": [1, -1], "units": "normalized",
                "min_angle_degrees": math.degrees(math.asin(min(self.min_sin, 1.0)))}


@dataclass(frozen=True)
class TopologyBound:
    """One topology's row: ``lower`` (sum of squares, normalized), by ``method`` ("circle": the
    end effector hangs from a fixed node, so the best circle fit bounds it,
    :func:`~linkage_micp.anchor_bounds.fixed_anchor_bound`; "branch-and-bound"), the best
    attained error ``upper`` of a linkage of the topology (inf: none met), boxes, completeness."""

    topology: Topology
    method: str
    lower: float
    upper: float
    boxes: int
    complete: bool

    def to_dict(self, samples: int) -> dict[str, Any]:
        return {"kinds": list(self.topology.kinds), "parents": [list(p) if p else None for p in self.topology.parents],
                "method": self.method, "lower_bound": _num(self.lower),
                "lower_bound_rms_rel": _num(rms_rel(self.lower, samples)), "best_sum_sq": _num(self.upper),
                "best_rms_rel": _num(rms_rel(self.upper, samples)), "boxes": self.boxes, "complete": self.complete}


@dataclass(frozen=True)
class ClassBound:
    """A proven lower bound on the trajectory error of every linkage of ``statement``.

    ``lower_bound``: sum of squares in normalized units (the MICP's objective units);
    ``best_sum_sq``/``best_linkage``: the best linkage of the class the search met (user units;
    None when only circle rows ran); ``complete``: every subtree finished (otherwise the bound
    is the smaller, still valid, minimum over the open boxes)."""

    statement: ClassStatement
    lower_bound: float
    best_sum_sq: float
    best_linkage: Linkage | None
    boxes: int
    seconds: float
    complete: bool
    rows: tuple[TopologyBound, ...]

    @property
    def lower_bound_rms_rel(self) -> float:
        return rms_rel(self.lower_bound, self.statement.samples)

    @property
    def best_rms_rel(self) -> float:
        return rms_rel(self.best_sum_sq, self.statement.samples)

    def by_size(self) -> dict[int, float]:
        """``{k: bound}`` for every node count ``k`` of the rows: the smallest row bound of at
        most ``k`` nodes, the proven bound of every linkage of at most ``k`` nodes of the class
        (the ``bounds`` of :class:`~linkage_micp.blocks.class_cuts.ClassBoundCuts`). Sizes hold
        only when all their topologies are rows: pass ``max_nodes`` to :func:`class_bound`."""
        sizes = sorted({row.topology.size for row in self.rows})
        return {k: min(row.lower for row in self.rows if row.topology.size <= k) for k in sizes}

    def objective_bound(self, weight: float, max_nodes: int) -> float:
        """A proven lower bound on the objective ``sum_sq + weight * nodes`` of every linkage of
        at most ``max_nodes`` nodes of the class: ``min_n (bound_n + weight * n)`` over the node
        counts ``n``, ``bound_n`` the smallest row of exactly ``n`` nodes (0 for a count with no
        row: the node cost alone bounds it). Rows must hold every topology of their counts."""
        def exact_size(n: int) -> float:
            return min((row.lower for row in self.rows if row.topology.size == n), default=0.0)

        return min(exact_size(n) + weight * n for n in range(3, max_nodes + 1))

    @classmethod
    def merged(cls, parts: Sequence[ClassBound]) -> ClassBound:
        """One bound of the union of ``parts``' classes (the same box, minimum length, angle
        bound and samples; e.g. one call of :func:`~linkage_micp.bounds.class_bound` per node
        count, each with its own cutoff): their rows, the smallest bound, the best linkage met;
        its ``max_nodes`` is set when the rows are every topology of 3 to that many nodes."""
        if not parts:
            raise ValueError("ClassBound.merged needs at least one bound")
        first = parts[0].statement
        if any(replace(p.statement, max_nodes=None, topologies=0) != replace(first, max_nodes=None, topologies=0)
               for p in parts):
            raise ValueError("ClassBound.merged: the parts state different classes (box, min_length, min_sin, "
                             "samples); merge only bounds of the same class")
        rows = tuple(row for p in parts for row in p.rows)
        top = max(row.topology.size for row in rows)
        every = {row.topology for row in rows} == set(topologies_up_to(top))
        best = min(parts, key=lambda p: p.best_sum_sq)
        statement = replace(first, max_nodes=top if every else None, topologies=len(rows))
        return cls(statement, min(p.lower_bound for p in parts), best.best_sum_sq, best.best_linkage,
                   sum(p.boxes for p in parts), sum(p.seconds for p in parts), all(p.complete for p in parts), rows)

    def to_dict(self) -> dict[str, Any]:
        samples = self.statement.samples
        return {"format": "linkage-micp-bound/1", "class": self.statement.to_dict(),
                "lower_bound": _num(self.lower_bound), "lower_bound_rms_rel": _num(self.lower_bound_rms_rel),
                "best_sum_sq": _num(self.best_sum_sq), "best_rms_rel": _num(self.best_rms_rel),
                "best_linkage": None if self.best_linkage is None else self.best_linkage.to_dict(),
                "complete": self.complete, "boxes": self.boxes, "seconds": self.seconds,
                "topologies": [row.to_dict(samples) for row in self.rows]}

    def save(self, directory: str | Path) -> Path:
        """Write ``directory/bound.json``; returns its path."""
        path = Path(directory)
        path.mkdir(parents=True, exist_ok=True)
        out = path / "bound.json"
        out.write_text(json.dumps(self.to_dict(), indent=2) + "\n")
        return out
