"""Class bounds (linkage_micp.bounds): soundness against exact errors of random linkages of the
class, the four-bar control, sharpness of the enclosures, serial = dask, the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from linkage_micp.bounds import class_bound
from linkage_micp.bounds.search import Layout, Task, box_bounds, evaluate, run_task
from linkage_micp.cli import main
from linkage_micp.enumeration import enumerate_topologies
from linkage_micp.errors import OptionsError
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.references import compact_five_node, compact_four_bar
from linkage_micp.target import normalize, save_target

MIN_SIN = math.sin(math.radians(5))
FOUR_BAR = enumerate_topologies(4)[0]          # end effector on the coupler: parents (0, 2)
TOPOLOGIES = [FOUR_BAR, *enumerate_topologies(5)[1:4]]


def _target(linkage, samples: int = 6) -> np.ndarray:
    return normalize(simulate(linkage, samples).end_effector_path)[0]


def _task(topology, q, rng, **changes) -> Task:
    layout = Layout(topology)
    lo, hi = layout.initial_box(1.5, 0.1)
    orientations = tuple(int(v) for v in rng.choice((1, -1), len(layout.movable)))
    settings = dict(topology=topology, direction=int(rng.choice((1, -1))), orientations=orientations, lo=lo, hi=hi,
                    target=q, box=1.5, min_sin=MIN_SIN, cutoff=math.inf, rel_tol=0.5, abs_tol=1e-12,
                    max_boxes=10**6, deadline=None)
    return Task(**{**settings, **changes})


def _members(task: Task, rng, count: int) -> np.ndarray:
    """Parameters of random linkages of the class drawn uniformly in the task's box."""
    x = task.lo + rng.random((max(400 * count, 200_000), len(task.lo))) * (task.hi - task.lo)
    return x[np.isfinite(evaluate(task, x))][:count]


@pytest.mark.parametrize("topology", TOPOLOGIES, ids=lambda t: str(t.parents))
def test_box_bounds_never_exceed_the_exact_error_of_a_linkage_in_the_box(topology):
    rng = np.random.default_rng(7)
    q = _target(compact_five_node())
    checked = 0
    for _ in range(6):
        task = _task(topology, q, rng)
        x = _members(task, rng, 60)
        for fraction in (0.003, 0.03, 0.3):
            width = fraction * (task.hi - task.lo)
            lo = np.maximum(task.lo, x - rng.random(x.shape) * width)
            hi = np.minimum(task.hi, lo + width)
            bound = box_bounds(task, np.minimum(lo, x), np.maximum(hi, x))
            exact = evaluate(task, x)
            assert np.all(bound <= exact * (1 + 1e-9) + 1e-12)
            checked += len(x)
    assert checked >= (1000 if topology == FOUR_BAR else 150)     # K = 5 linkages rarely assemble at random


def test_the_search_evaluates_linkages_as_the_library_does():
    rng = np.random.default_rng(3)
    q = _target(compact_five_node())
    task = _task(FOUR_BAR, q, rng)
    for x in _members(task, rng, 20):
        linkage = Layout(FOUR_BAR).linkage(x, task.direction, task.orientations)
        exact = trajectory_error(linkage, q, dense=len(q))
        assert exact.sum_sq == pytest.approx(float(evaluate(task, x[None])[0]), rel=1e-9, abs=1e-12)
        assert np.nanmin(np.abs(simulate(linkage, len(q)).sin_angles)) >= MIN_SIN


def test_box_bounds_converge_to_the_exact_error_on_small_boxes():
    rng = np.random.default_rng(5)
    q = _target(compact_five_node(), 10)
    task = _task(FOUR_BAR, q, rng)
    x = _members(task, rng, 100)
    half = 5e-4 * (task.hi - task.lo)
    ratio = box_bounds(task, x - half, x + half) / evaluate(task, x)
    assert np.median(ratio) > 0.9


def test_a_complete_subtree_bound_holds_for_thousands_of_linkages_in_it():
    rng = np.random.default_rng(11)
    q = _target(compact_five_node())
    task = _task(FOUR_BAR, q, rng)
    centre = _members(task, rng, 1)[0]
    half = 0.01 * (task.hi - task.lo)
    cell = _task(FOUR_BAR, q, rng, direction=task.direction, orientations=task.orientations, lo=centre - half,
                 hi=centre + half)
    result = run_task(cell)
    assert result.complete and result.lower > 0
    assert result.upper == pytest.approx(float(evaluate(cell, result.best[None])[0]))
    errors = evaluate(cell, _members(cell, rng, 3000))
    assert len(errors) == 3000 and result.lower <= errors.min()
    assert result.lower >= result.upper / 1.5 * (1 - 1e-9)


def test_a_four_bar_target_is_never_bounded_above_zero():
    q = _target(compact_four_bar())
    unit = normalize(simulate(compact_four_bar(), 6).end_effector_path)[1].linkage_to_unit(compact_four_bar())
    x = np.array([*unit.motor.center, unit.motor.radius, unit.motor.phase % (2 * math.pi),
                  *unit.nodes[1].position, *unit.nodes[2].lengths, *unit.nodes[3].lengths])
    rng = np.random.default_rng(0)
    half = 0.02 * (Layout(FOUR_BAR).initial_box(1.5, 0.1)[1] - Layout(FOUR_BAR).initial_box(1.5, 0.1)[0])
    cell = _task(FOUR_BAR, q, rng, direction=unit.motor.direction, orientations=(1, -1), lo=x - half, hi=x + half)
    result = run_task(cell)
    assert result.complete and result.lower == 0.0 and result.upper < 1e-12
    whole = class_bound(simulate(compact_four_bar(), 6).end_effector_path, 4, min_sin=MIN_SIN, max_boxes=8_000)
    assert whole.lower_bound == 0.0 and not whole.complete


def test_class_bound_states_its_class_and_holds_for_random_linkages():
    points = simulate(compact_five_node(), 6).end_effector_path * 7.0 + 3.0     # user units
    result = class_bound(points, 4, min_sin=MIN_SIN, max_boxes=8_000)
    q = normalize(points)[0]
    rng = np.random.default_rng(2)
    errors = np.concatenate([evaluate(task, _members(task, rng, 300))
                             for topology in enumerate_topologies(4) for task in [_task(topology, q, rng)]])
    assert result.lower_bound <= errors.min() and result.lower_bound <= result.best_sum_sq
    assert [row.method for row in result.rows] == ["circle", "branch-and-bound", "circle"]
    assert result.rows[0].lower > 0 and result.rows[0].complete
    check = trajectory_error(result.best_linkage, points, dense=6)
    assert check.rms_rel == pytest.approx(result.best_rms_rel, rel=1e-6)
    record = result.to_dict()
    assert record["class"]["max_nodes"] == 4 and record["class"]["min_sin"] == MIN_SIN
    assert record["complete"] is False and len(record["topologies"]) == 3
    assert result.boxes == result.rows[0].boxes + result.rows[1].boxes     # the circle fit is shared, counted once


def test_bad_options_say_what_to_change():
    with pytest.raises(OptionsError, match="min_sin"):
        class_bound(_target(compact_five_node()), 4, min_sin=1.5)
    with pytest.raises(OptionsError, match="canonical topology"):
        class_bound(_target(compact_five_node()), [FOUR_BAR, "four-bar"])


def test_serial_and_local_cluster_runs_agree():
    pytest.importorskip("distributed")
    from linkage_micp.runner import Runner

    points = simulate(compact_five_node(), 6).end_effector_path
    serial = class_bound(points, FOUR_BAR, min_sin=MIN_SIN, max_boxes=8_000)
    with Runner(workers=2) as runner:
        parallel = class_bound(points, FOUR_BAR, min_sin=MIN_SIN, max_boxes=8_000, runner=runner)
    strip = lambda r: {k: v for k, v in r.to_dict().items() if k != "seconds"}  # noqa: E731
    assert strip(serial) == strip(parallel)


def test_cli_bound_writes_bound_json(tmp_path, capsys):
    target = save_target(tmp_path / "t.csv", simulate(compact_five_node(), 6).end_effector_path)
    assert main(["bound", str(target), "--max-nodes", "4", "--max-boxes", "5000", "--out", str(tmp_path / "out")]) == 0
    record = json.loads((tmp_path / "out" / "bound.json").read_text())
    for key in ("lower_bound_rms_rel", "best_rms_rel", "complete", "class", "topologies"):
        assert key in record
    assert record["class"]["min_angle_degrees"] == pytest.approx(5.0)
    # a value out of its range is a bad command line: argparse's usage, then one error line
    assert main(["bound", str(target), "--max-nodes", "4", "--min-angle", "95", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert "--min-angle" in err[-1] and "error:" in err[-1] and "Traceback" not in "".join(err)


def test_without_polishes_a_proof_attempt_is_the_same_search():
    """Below every error the class attains, the cutoff alone sets the pruning threshold, so
    ``polish=False`` (the class stage's proof of an exact answer) bounds the same boxes to the
    same bound, without the least-squares polishes' upper bounds."""
    points = simulate(compact_five_node(), 6).end_effector_path
    polished = class_bound(points, FOUR_BAR, min_sin=MIN_SIN, max_boxes=4_000, cutoff=1e-3)
    plain = class_bound(points, FOUR_BAR, min_sin=MIN_SIN, max_boxes=4_000, cutoff=1e-3, polish=False)
    assert polished.best_sum_sq > 1e-3     # the class attains nothing below the cutoff
    assert (plain.lower_bound, plain.boxes, plain.complete) == (polished.lower_bound, polished.boxes,
                                                                polished.complete)
    assert [row.lower for row in plain.rows] == [row.lower for row in polished.rows]
    assert plain.best_sum_sq >= polished.best_sum_sq


def test_no_polish_starts_after_the_deadline(monkeypatch):
    """Wall time only stops work: a subtree whose deadline has passed polishes nothing (a class
    bound's starting polishes were most of a loaded machine's overrun), and its bound stays valid."""
    from linkage_micp.bounds import search

    calls = []
    polish = search._polish
    monkeypatch.setattr(search, "_polish", lambda *args: calls.append(1) or polish(*args))
    points = simulate(compact_five_node(), 6).end_effector_path
    late = class_bound(points, FOUR_BAR, min_sin=MIN_SIN, max_boxes=4_000, time_limit=1e-9)
    assert not calls and not late.complete
    on_time = class_bound(points, FOUR_BAR, min_sin=MIN_SIN, max_boxes=4_000)
    assert calls and 0.0 <= late.lower_bound <= on_time.lower_bound
