"""The class-bound stage of synthesize (issue #13): proven bounds of the small linkages certify
answers, bound the objective below, and become cuts of the MICP."""

from __future__ import annotations

import json
import math
from types import SimpleNamespace

import numpy as np
import pytest

from linkage_micp.bounds import ClassBound, ClassStatement, TopologyBound
from linkage_micp.enumeration import enumerate_topologies, topologies_up_to
from linkage_micp.kinematics import simulate
from linkage_micp.references import random_linkage
from linkage_micp.synthesis import api, synthesize
from linkage_micp.synthesis.class_stage import class_sizes
from linkage_micp.synthesis.micp_stage import skip_micp

W = 1e-4


def _statement(max_nodes=None, topologies=1):
    return ClassStatement(max_nodes, topologies, 10, 1.5, 0.1, 0.3)


def _part(rows, lower=None):
    rows = tuple(rows)
    return ClassBound(_statement(None, len(rows)), min(r.lower for r in rows) if lower is None else lower, 0.5, None,
                      sum(r.boxes for r in rows), 1.0, all(r.complete for r in rows), rows)


def _rows(n, lower):
    return [TopologyBound(t, "branch-and-bound", lower, math.inf, 10, True) for t in enumerate_topologies(n)]


def test_merged_parts_state_every_topology_up_to_their_largest_count():
    merged = ClassBound.merged([_part(_rows(3, 0.2)), _part(_rows(4, 0.01))])
    assert merged.statement.max_nodes == 4 and merged.statement.topologies == len(topologies_up_to(4))
    assert merged.lower_bound == 0.01 and merged.boxes == 10 * len(topologies_up_to(4))
    assert merged.by_size() == {3: 0.2, 4: 0.01}
    alone = ClassBound.merged([_part(_rows(4, 0.01))])        # without the 3-node class: no "at most 4"
    assert alone.statement.max_nodes is None


def test_merged_refuses_bounds_of_different_classes():
    other = _part(_rows(4, 0.01))
    other = ClassBound(ClassStatement(None, 2, 10, 2.5, 0.1, 0.3), *[getattr(other, f) for f in
                       ("lower_bound", "best_sum_sq", "best_linkage", "boxes", "seconds", "complete", "rows")])
    with pytest.raises(ValueError, match="different classes"):
        ClassBound.merged([_part(_rows(3, 0.2)), other])


def test_the_objective_bound_is_the_cheapest_node_count():
    merged = ClassBound.merged([_part(_rows(3, 0.2)), _part(_rows(4, 0.01))])
    # counts 3 and 4 bounded; 5 and 6 only by their node cost
    assert merged.objective_bound(W, 4) == pytest.approx(min(0.2 + 3 * W, 0.01 + 4 * W))
    assert merged.objective_bound(W, 6) == pytest.approx(5 * W)
    assert merged.objective_bound(1.0, 4) == pytest.approx(3.2)


def _run(objective, max_nodes, timing="timed"):
    best = SimpleNamespace(objective=objective)
    settings = SimpleNamespace(max_nodes=max_nodes, options=SimpleNamespace(weight=W, tolerance=1e-6))
    return SimpleNamespace(best=lambda: best, settings=settings, free=timing == "free")


def test_only_node_counts_that_could_beat_the_answer_are_bounded():
    assert class_sizes(_run(4 * W + 1e-12, 6)) == [3]          # an exact 4-node answer: prove 3 nodes
    assert class_sizes(_run(3 * W + 1e-12, 6)) == []           # nothing can beat an exact 3-node one
    assert class_sizes(_run(5 * W, 6)) == [3, 4]
    assert class_sizes(_run(0.3, 8)) == [3, 4]                 # never beyond CLASS_NODES
    assert class_sizes(_run(0.3, 3)) == [3]
    assert class_sizes(_run(0.3, 8, timing="free")) == [3], "free timing: only circle classes"
    nothing = _run(0.3, 4)
    nothing.best = lambda: None
    assert class_sizes(nothing) == []


@pytest.fixture(scope="module")
def four_node():
    """A target traced exactly by a random 4-node linkage (12 crank steps)."""
    return simulate(random_linkage(4, np.random.default_rng(0)), 12).end_effector_path


def test_an_exact_four_node_answer_is_proven_optimal_by_the_class_bounds(four_node):
    result = synthesize(four_node, max_nodes=4, time_limit=60)
    assert len(result.linkage.nodes) == 4 and result.verification.error.rms_rel < 1e-9
    assert result.micp_skipped.endswith("and the class bounds prove it optimal")
    assert result.class_bound.statement.max_nodes == 3 and result.class_bound.complete
    assert result.gap <= 1e-6 and result.bound <= result.best.objective
    assert "no linkage with at most 3 nodes" in result.bound_statement
    record = result.to_dict()
    assert record["class_bound"]["class"]["max_nodes"] == 3 and record["gap"] <= 1e-6


def test_class_bounds_hold_below_every_candidate_and_are_counted_in_boxes(monkeypatch):
    """An ellipse no small linkage traces: the bounds never exceed the answer (its node count's
    nor the objective's), and two runs with the same box budget give the same bounds."""
    monkeypatch.setattr(api, "micp_stage", lambda run: skip_micp(run, "test"))
    t = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
    ellipse = np.column_stack([3.0 * np.cos(t) + 10.0, 1.2 * np.sin(t) - 4.0])
    runs = [synthesize(ellipse, max_nodes=4, incumbent_work=32, time_limit=600, class_boxes=4000,
                       incumbent_passes=0) for _ in range(2)]
    bound = runs[0].class_bound
    assert bound.statement.max_nodes == 4 and len(bound.rows) == len(topologies_up_to(4))
    assert [r.lower for r in bound.rows] == [r.lower for r in runs[1].class_bound.rows]
    assert bound.by_size()[3] > 0, "an ellipse is no circle"
    best = runs[0].best      # the class is sized to hold it (box, angles)
    n = len(best.linkage.nodes)
    assert best.objective >= runs[0].bound
    assert min(r.lower for r in bound.rows if r.topology.size == n) <= best.objective - W * n + 1e-12


def test_the_micp_gets_the_class_bounds_as_cuts(four_node):
    from linkage_micp.model import MICPOptions, build_model
    from linkage_micp.synthesis.micp_stage import _add_class_cuts

    model = build_model(four_node[::2], MICPOptions(max_nodes=4, sectors=6))
    run = SimpleNamespace(class_bound=ClassBound.merged([_part(_rows(3, 0.2)), _part(_rows(4, 0.01))]))
    _add_class_cuts(run, model)
    assert sorted(model.class_cuts.count) == [3, 4]
    empty = build_model(four_node[::2], MICPOptions(max_nodes=4, sectors=6))
    _add_class_cuts(SimpleNamespace(class_bound=ClassBound.merged([_part(_rows(3, 0.0))])), empty)
    assert empty.component("class_cuts") is None, "bounds of 0 cut nothing"


def test_synth_takes_the_class_bounds_budget(four_node, tmp_path):
    """``--class-boxes 0`` leaves the class bounds out (the report says no class bound);
    ``--proof-time`` reaches the run's options."""
    from linkage_micp.cli import main
    from linkage_micp.target import save_target

    csv = save_target(tmp_path / "target.csv", four_node)
    assert main(["synth", str(csv), "--max-nodes", "4", "--time-limit", "60", "--class-boxes", "0",
                 "--out", str(tmp_path / "none"), "--quiet"]) == 0
    report = json.loads((tmp_path / "none" / "report.json").read_text())
    assert report["class_bound"] is None and report["settings"]["micp_skipped"].startswith("the answer is exact")
    assert main(["synth", str(csv), "--max-nodes", "4", "--time-limit", "60", "--proof-time", "20",
                 "--out", str(tmp_path / "proof"), "--quiet"]) == 0
    report = json.loads((tmp_path / "proof" / "report.json").read_text())
    assert report["class_bound"]["class"]["max_nodes"] == 3 and report["gap"] <= 1e-6
