"""Targets without timing: matched-angle scoring, order, open and closed paths, input checks."""

from __future__ import annotations

import json
import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from linkage_micp.errors import OptionsError, TargetCurveError
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.linkage import Linkage, Motor, Node
from linkage_micp.timing import check_timing, match_timing, ordered_sum_sq, ordered_target, untimed_samples


def four_bar(direction: int = 1, rocker=(3.6, 3.0)) -> Linkage:
    """A crank-rocker four-bar with a coupler point (K = 4)."""
    return Linkage(
        Motor((0.0, 0.0), 1.0, 0.3, direction),
        (
            Node("crank", "motor"),
            Node("ground", "fixed", position=(3.5, 0.4)),
            Node("rocker", "movable", parents=("crank", "ground"), lengths=rocker, orientation=1),
            Node("coupler", "movable", parents=("crank", "rocker"), lengths=(2.2, 2.0), orientation=-1),
        ),
        end_effector="coupler",
    )


def uneven_angles(T: int, seed: int, start: float = 1.0, span: float = 2 * math.pi) -> np.ndarray:
    """``T`` sorted random crank angles in ``[start, start + span)``."""
    return start + np.sort(np.random.default_rng(seed).uniform(0.0, span, T))


def cyclic_gap(a: np.ndarray, b: np.ndarray) -> float:
    """Largest difference of two angle arrays modulo 2 pi."""
    return float(np.max(np.abs((a - b + math.pi) % (2 * math.pi) - math.pi)))


def assert_ordered_within_one_turn(angles: np.ndarray) -> None:
    assert np.all(np.diff(angles) >= 0.0)
    assert 0.0 <= angles[0] < 2 * math.pi and angles[-1] <= angles[0] + 2 * math.pi


@pytest.mark.parametrize("direction", [1, -1])
@pytest.mark.parametrize("T, seed", [(12, 0), (200, 1)])
def test_recovers_the_angles_of_a_linkage_sampled_at_uneven_angles(direction, T, seed):
    linkage = four_bar(direction)
    truth = uneven_angles(T, seed)
    result = match_timing(linkage, simulate(linkage, truth).end_effector_path)
    assert result.rms_rel < 1e-9 and result.order_holds and result.proven and result.assembles
    assert cyclic_gap(result.angles, truth) < 1e-6
    assert_ordered_within_one_turn(result.angles)


@settings(max_examples=8, deadline=None)
@given(st.lists(st.floats(0.0, 2 * math.pi, exclude_max=True), min_size=4, max_size=30, unique=True),
       st.integers(0, 29))
def test_any_ordered_angles_from_any_first_row_are_fitted_exactly(angles, first):
    linkage = four_bar()
    truth = np.roll(np.sort(angles), -(first % len(angles)))   # the samples start at any row
    result = match_timing(linkage, simulate(linkage, truth).end_effector_path)
    assert result.rms_rel < 1e-8
    assert_ordered_within_one_turn(result.angles)


def test_samples_visited_in_the_wrong_order_are_scored_not_reordered():
    linkage = four_bar()
    target = simulate(linkage, 12).end_effector_path
    swapped = target[[0, 1, 2, 4, 3, 5, 6, 7, 8, 9, 10, 11]]
    result = match_timing(linkage, swapped)
    assert result.rms_rel > 0.01 and not result.order_holds
    assert result.nearest_rms_rel < 1e-12          # each row is on the path, the order is not
    assert_ordered_within_one_turn(result.angles)
    np.testing.assert_allclose(result.errors, np.linalg.norm(
        simulate(linkage, result.angles).end_effector_path - swapped, axis=1))


def brute_force_sum_sq(linkage: Linkage, target: np.ndarray, dense: int) -> float:
    """The best ordered assignment on the dense grid, every first step tried (independent oracle)."""
    path = simulate(linkage, dense).end_effector_path
    cost = np.sum((target[:, None, :] - path[None, :, :]) ** 2, axis=2)
    best = math.inf
    for first in range(dense):
        rolled = np.roll(cost, -first, axis=1)
        row = np.full(dense, np.inf)
        row[0] = rolled[0, 0]                     # sample 0 exactly at step `first`
        for d in range(1, len(target)):
            row = rolled[d] + np.minimum.accumulate(row)
        best = min(best, float(row.min()))
    return best


@pytest.mark.parametrize("seed", range(4))
def test_a_shuffled_target_gets_the_best_ordered_score(seed):
    linkage = four_bar()
    rng = np.random.default_rng(seed)
    target = simulate(linkage, uneven_angles(8, seed)).end_effector_path[rng.permutation(8)]
    result = match_timing(linkage, target, dense=360)
    assert result.sum_sq <= brute_force_sum_sq(linkage, target, 360) + 1e-12
    assert not result.order_holds and result.proven
    assert_ordered_within_one_turn(result.angles)


def test_the_turning_sense_is_the_motors():
    linkage = four_bar()
    backwards = simulate(linkage, uneven_angles(16, 3)).end_effector_path[::-1]
    assert match_timing(linkage, backwards).rms_rel > 0.01
    flipped = replace(linkage, motor=replace(linkage.motor, direction=-1, phase=linkage.motor.phase))
    mirrored = simulate(flipped, uneven_angles(16, 3)).end_effector_path
    assert match_timing(flipped, mirrored).rms_rel < 1e-9


def test_free_timing_is_never_worse_than_the_timed_error():
    start = four_bar(rocker=(3.7, 2.9))
    target = simulate(four_bar(), 10).end_effector_path
    timed = trajectory_error(start, target)
    free = match_timing(start, target)
    assert free.sum_sq <= timed.sum_sq and free.rms_rel < timed.rms_rel


def test_an_open_path_is_compared_with_the_arc_that_traces_it():
    linkage = four_bar()
    arc = simulate(linkage, uneven_angles(40, 4, start=0.5, span=2.5)).end_effector_path
    open_path = match_timing(linkage, arc, closed=False)
    closed = match_timing(linkage, arc, closed=True)
    assert open_path.rms_rel < 1e-9 and closed.rms_rel < 1e-9
    assert open_path.hausdorff < 0.01 and open_path.chamfer < 0.002
    assert closed.hausdorff > 0.1           # the rest of the turn is far from the open arc
    assert not open_path.closed and closed.closed


def test_shape_distances_of_a_closed_target_measure_the_gap_between_the_curves():
    linkage = four_bar()
    target = simulate(linkage, uneven_angles(60, 5)).end_effector_path
    exact = match_timing(linkage, target)
    assert exact.chamfer < 0.002 and exact.hausdorff < 0.01
    side = float(np.max(np.ptp(target, axis=0)))
    shifted = match_timing(linkage, target + [0.05 * side, 0.0])
    assert 0.005 < shifted.chamfer <= shifted.hausdorff <= 0.05 + exact.hausdorff


def test_record_is_json_ready():
    linkage = four_bar()
    record = match_timing(linkage, simulate(linkage, 8).end_effector_path).to_dict()
    text = json.dumps(record)
    assert record["timing"] == "free" and record["T"] == 8 and len(record["angles"]) == 8
    assert json.loads(text)["order_holds"] is True


def test_a_locked_linkage_is_reported():
    locked = four_bar(rocker=(1.0, 1.0))
    result = match_timing(locked, simulate(four_bar(), 8).end_effector_path)
    assert not result.assembles and result.failure is not None and result.min_sin_angle == 0.0


def test_untimed_samples_resample_a_dense_uneven_drawing_by_arc_length():
    s = np.sort(np.random.default_rng(6).uniform(0, 2 * math.pi, 400))
    drawing = np.stack([2 * np.cos(s), np.sin(s)], axis=1)
    drawing = np.vstack([drawing, drawing[:1]])        # closed, first point repeated
    samples = untimed_samples(drawing, closed=True)
    assert samples.shape == (24, 2)
    steps = np.linalg.norm(np.diff(np.vstack([samples, samples[:1]]), axis=0), axis=1)
    assert np.ptp(steps) < 0.05 * steps.mean()
    path = untimed_samples(drawing[:200], 10, closed=False)
    np.testing.assert_allclose(path[[0, -1]], drawing[[0, 199]])
    assert untimed_samples(drawing[:20], closed=False).shape == (20, 2)


@pytest.mark.parametrize("points, fragments", [
    ([[0, 0], [1, 0], [1, 0], [0, 1], [0, 0]], ["3 distinct points", "at least 4"]),
    ([[0, 0], [1, 0], [1, 1], [float("nan"), 1], [0, 0.5]], ["row 3", "finite"]),
    ([[2, 3]] * 6, ["zero bounding box"]),
    ([[0, 0], [1, 0], [0, 1]], ["at least 4 rows"]),
])
def test_bad_ordered_targets_say_what_is_wrong(points, fragments):
    with pytest.raises(TargetCurveError) as info:
        untimed_samples(points)
    for fragment in fragments:
        assert fragment in str(info.value)


def test_bad_options_say_what_to_change():
    assert ordered_target([[0, 0], [1, 0], [1, 1], [0, 1], [0, 0]]).shape == (4, 2)
    with pytest.raises(OptionsError, match="timing must be one of"):
        check_timing("loose")
    with pytest.raises(OptionsError, match="samples must be an integer"):
        untimed_samples([[0, 0], [1, 0], [1, 1], [0, 1]], 2)
    with pytest.raises(OptionsError, match="dense must be an integer"):
        match_timing(four_bar(), simulate(four_bar(), 8).end_effector_path, dense=10)


def _brute_ordered_sum_sq(path: np.ndarray, target: np.ndarray) -> float:
    """Every non-decreasing assignment within one turn, from every start: the definition."""
    from itertools import combinations_with_replacement

    n, best = len(path), math.inf
    for first in range(n):
        for rest in combinations_with_replacement(range(first, first + n), len(target) - 1):
            steps = np.array((first, *rest)) % n
            best = min(best, float(np.sum((path[steps] - target) ** 2)))
    return best


@pytest.mark.parametrize("seed", range(3))
def test_ordered_sum_sq_is_the_best_ordered_assignment_on_the_grid(seed):
    rng = np.random.default_rng(seed)
    path = simulate(four_bar(), 24).end_effector_path
    target = path[rng.choice(24, 5, replace=False)] + rng.normal(0.0, 0.05, (5, 2))   # any order
    assert ordered_sum_sq(path, target) == pytest.approx(_brute_ordered_sum_sq(path, target), rel=1e-12)
    in_order = path[np.sort(rng.choice(24, 5, replace=False))]
    assert ordered_sum_sq(path, np.roll(in_order, 2, axis=0)) == pytest.approx(0.0, abs=1e-24)
    broken = path.copy()
    broken[3] = np.nan                                   # a pose that does not assemble is never matched
    assert ordered_sum_sq(broken, path[[3, 8, 12, 20]]) == pytest.approx(
        _brute_ordered_sum_sq(np.delete(path, 3, axis=0), path[[3, 8, 12, 20]]), rel=1e-12)
    assert ordered_sum_sq(np.full_like(path, np.nan), path[:4]) == math.inf
