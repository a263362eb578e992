"""Target curves: CSV reading and its error messages, arc-length resampling, normalization."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from linkage_micp.errors import LinkageMicpError, OptionsError, TargetCurveError
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage, Motor, Node
from linkage_micp.target import (
    MIN_ROWS,
    Normalization,
    check_target,
    load_target,
    normalize,
    read_target,
    resample_arc_length,
    save_target,
    timed_samples,
)

SQUARE = "x,y\n0,0\n1,0\n1,1\n0,1\n"


def test_read_target_parses_rows_in_order():
    np.testing.assert_array_equal(read_target(SQUARE), [[0, 0], [1, 0], [1, 1], [0, 1]])


def test_read_target_accepts_spaces_blank_lines_and_a_byte_order_mark():
    text = "\ufeffx, y\n0.5, -1e-3\n\n1,0\n1,1\n0,1\n\n"
    np.testing.assert_array_equal(read_target(text), [[0.5, -1e-3], [1, 0], [1, 1], [0, 1]])


@pytest.mark.parametrize(
    "text, fragments",
    [
        ("0,0\n1,0\n1,1\n0,1\n", ["header 'x,y'", "'0,0'"]),
        ("a,b\n0,0\n1,0\n1,1\n0,1\n", ["header 'x,y'"]),
        ("", ["header", "empty file"]),
        ("x,y\n0,0\n1,zero\n1,1\n0,1\n", ["line 3", "column 'y'", "'zero'", "not a number"]),
        ("x,y\n0,0\n1,0\nnan,1\n0,1\n", ["line 4", "column 'x'", "'nan'", "finite"]),
        ("x,y\n0,0\n1,0\n1,inf\n0,1\n", ["line 4", "column 'y'", "finite"]),
        ("x,y\n0,0\n1,0,2\n1,1\n0,1\n", ["line 3", "3 cells", "exactly two"]),
        ("x,y\n0,0\n1\n1,1\n0,1\n", ["line 3", "1 cells"]),
        ("x,y\n0,0\n1,0\n1,1\n", ["at least 4 rows", "got 3"]),
        ("x,y\n2,3\n2,3\n2,3\n2,3\n2,3\n", ["zero bounding box", "(2.0, 3.0)"]),
    ],
)
def test_read_target_rejects_bad_files_with_a_precise_message(text, fragments):
    with pytest.raises(TargetCurveError) as info:
        read_target(text)
    for fragment in fragments:
        assert fragment in str(info.value)
    assert isinstance(info.value, LinkageMicpError) and isinstance(info.value, ValueError)


@pytest.mark.parametrize(
    "points, fragment",
    [
        (np.array([[0, 0], [1, 0], [1, np.nan], [0, 1]]), "row 2, column 'y' is nan"),
        (np.zeros((5, 3)), "shape (T, 2), got (5, 3)"),
        ([["a", "b"]] * 4, "array of (x, y) numbers"),
    ],
)
def test_check_target_names_the_bad_value_of_an_array(points, fragment):
    with pytest.raises(TargetCurveError) as info:
        check_target(points)
    assert fragment in str(info.value)


def test_a_straight_back_and_forth_curve_is_a_valid_target():
    points = read_target("x,y\n0,0\n1,0\n2,0\n1,0\n")
    assert normalize(points)[1].scale == 2.0


def test_load_target_names_the_file(tmp_path):
    path = tmp_path / "bad.csv"
    path.write_text("x,y\n0,0\n0,0\n0,0\n0,0\n")
    with pytest.raises(TargetCurveError, match="bad.csv: all 4 points"):
        load_target(path)
    with pytest.raises(TargetCurveError, match="cannot read"):
        load_target(tmp_path / "missing.csv")


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@settings(max_examples=50, deadline=None)
@given(points=arrays(float, st.tuples(st.integers(4, 30), st.just(2)), elements=finite))
def test_save_then_load_gives_the_same_array(tmp_path_factory, points):
    assume(np.ptp(points, axis=0).max() > 1e-6 * max(1.0, np.abs(points).max()))
    path = tmp_path_factory.mktemp("t") / "target.csv"
    save_target(path, points)
    np.testing.assert_array_equal(load_target(path), points)


def test_save_target_refuses_a_degenerate_curve(tmp_path):
    with pytest.raises(TargetCurveError):
        save_target(tmp_path / "x.csv", np.ones((5, 2)))
    assert not (tmp_path / "x.csv").exists()


# -- resampling -----------------------------------------------------------------------------

def test_resampling_a_square_gives_corners_and_midpoints():
    square = read_target(SQUARE)
    expected = [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1], [0.5, 1], [0, 1], [0, 0.5]]
    np.testing.assert_allclose(resample_arc_length(square, 8), expected, atol=1e-15)
    np.testing.assert_allclose(resample_arc_length(square, 7, closed=False),
                               [[0, 0], [0.5, 0], [1, 0], [1, 0.5], [1, 1], [0.5, 1], [0, 1]], atol=1e-15)


def _point_at(polyline: np.ndarray, s: float, closed: bool) -> np.ndarray:
    """The point at arc length ``s`` along the polyline, walking its segments one by one."""
    vertices = list(polyline) + ([polyline[0]] if closed else [])
    for a, b in zip(vertices, vertices[1:]):
        length = float(np.hypot(*(b - a)))
        if s <= length:
            return a + (b - a) * (s / length) if length > 0 else a
        s -= length
    return vertices[-1]


@settings(max_examples=60, deadline=None)
@given(
    points=arrays(float, st.tuples(st.integers(2, 12), st.just(2)), elements=st.floats(-10, 10)),
    T=st.integers(2, 50),
    closed=st.booleans(),
)
def test_resampled_points_lie_on_the_curve_at_equal_arc_length_steps(points, T, closed):
    assume(np.ptp(points, axis=0).max() > 1e-3)
    steps = np.linalg.norm(np.diff(np.vstack([points, points[:1]]) if closed else points, axis=0), axis=1)
    assume(steps.min() == 0 or steps.min() > 1e-6)
    total = steps.sum()
    out = resample_arc_length(points, T, closed=closed)
    assert out.shape == (T, 2)
    np.testing.assert_array_equal(out[0], points[0])
    if not closed:
        np.testing.assert_allclose(out[-1], points[-1], atol=1e-9)
    arc = total * np.arange(T) / (T if closed else T - 1)
    expected = [_point_at(points, s, closed) for s in arc]
    np.testing.assert_allclose(out, expected, rtol=0, atol=1e-9 * max(1, total))


def test_resampling_keeps_duplicate_points_harmless():
    points = np.array([[0, 0], [0, 0], [2, 0], [2, 2], [2, 2], [0, 2]], dtype=float)
    out = resample_arc_length(points, 4)
    np.testing.assert_allclose(out, [[0, 0], [2, 0], [2, 2], [0, 2]], atol=1e-15)


def test_resampling_rejects_bad_sizes():
    with pytest.raises(OptionsError, match="T must be an integer >= 2"):
        resample_arc_length(read_target(SQUARE), 1)
    with pytest.raises(TargetCurveError, match="at least 2 rows"):
        resample_arc_length([[0.0, 0.0]], 10)


# -- normalization --------------------------------------------------------------------------

@settings(max_examples=80, deadline=None)
@given(
    points=arrays(float, st.tuples(st.integers(4, 20), st.just(2)), elements=finite),
)
def test_normalize_centres_the_box_with_larger_side_one_and_inverts(points):
    side = np.ptp(points, axis=0).max()
    assume(side > 1e-6 * max(1.0, np.abs(points).max()))
    unit, norm = normalize(points)
    low, high = unit.min(axis=0), unit.max(axis=0)
    np.testing.assert_allclose(np.max(high - low), 1.0, rtol=1e-12)
    np.testing.assert_allclose((low + high) / 2, 0.0, atol=1e-12 * (1 + np.abs(points).max() / side))
    tol = 1e-12 * (np.abs(points).max() + side)
    np.testing.assert_allclose(norm.to_user(unit), points, rtol=0, atol=tol)
    np.testing.assert_allclose(norm.to_unit(norm.to_user(unit)), unit, rtol=0, atol=tol / side)


def _four_bar() -> Linkage:
    return Linkage(
        Motor((0.0, 0.0), 1.0),
        (
            Node("crank", "motor"),
            Node("ground", "fixed", position=(4.0, 0.0)),
            Node("rocker", "movable", parents=("crank", "ground"), lengths=(3.5, 3.0), orientation=1),
            Node("point", "movable", parents=("crank", "rocker"), lengths=(2.5, 2.0), orientation=1),
        ),
        "point",
    )


@settings(max_examples=40, deadline=None)
@given(scale=st.floats(1e-3, 1e3), ox=st.floats(-1e3, 1e3), oy=st.floats(-1e3, 1e3))
def test_linkage_maps_move_paths_like_points(scale, ox, oy):
    norm = Normalization(scale, (ox, oy))
    unit = _four_bar()
    user = norm.linkage_to_user(unit)
    paths_unit = simulate(unit, 90).positions
    paths_user = simulate(user, 90).positions
    tol = 1e-12 * (scale * 10 + abs(ox) + abs(oy))
    np.testing.assert_allclose(paths_user, norm.to_user(paths_unit), rtol=0, atol=tol)
    back = norm.linkage_to_unit(user)
    np.testing.assert_allclose(simulate(back, 90).positions, paths_unit, rtol=0, atol=tol / scale)


def test_normalization_rejects_a_bad_scale():
    with pytest.raises(OptionsError, match="scale"):
        Normalization(0.0, (0.0, 0.0))
    with pytest.raises(OptionsError, match="offset"):
        Normalization(1.0, (0.0, float("nan")))


def test_timed_samples_keep_short_targets_and_every_kth_row_of_long_ones():
    curve = simulate(_four_bar(), 120).end_effector_path
    same, stride = timed_samples(curve[:12])
    assert stride == 1 and same.shape == (12, 2)
    reduced, stride = timed_samples(curve)          # 120 rows: largest divisor <= MAX_SAMPLES is 24
    assert stride == 5 and len(reduced) == 24
    np.testing.assert_array_equal(reduced, curve[::5])
    # each kept row is where the 24-sample crank reaches it: row 5j of 120 is at 2*pi*j/24
    np.testing.assert_allclose(reduced, simulate(_four_bar(), 24).end_effector_path, atol=1e-12)
    assert timed_samples(curve, 10)[1] == 12


@pytest.mark.parametrize("rows, samples, words", [
    (120, 7, "possible values: [4, 5, 6, 8, 10, 12"),
    (101, None, "no T from 4 to 24 divides 101"),
    (120, 3, "possible values"),
    (120, 240, "possible values"),
])
def test_timed_samples_name_the_possible_sample_counts(rows, samples, words):
    curve = np.column_stack([np.cos(np.arange(rows)), np.sin(np.arange(rows) * 0.7)])
    with pytest.raises(OptionsError) as err:
        timed_samples(curve, samples)
    assert words in str(err.value)


@pytest.mark.parametrize("value, quantum", [(123.4567, 1e-4), (2.5e-07, 1e-8), (12345678.9, 0.1), (1200.0, None),
                                            (0.0, None), (-0.125, 1e-3)])
def test_decimal_quantum_reads_the_last_written_digit(value, quantum):
    from linkage_micp.target import _decimal_quantum

    assert _decimal_quantum(value) == (None if quantum is None else pytest.approx(quantum))


def test_exact_tolerance_follows_the_written_precision_of_the_target():
    from linkage_micp.kinematics import trajectory_error
    from linkage_micp.target import EXACT_FLOOR, exact_tolerance, written_precision

    linkage = _four_bar().transformed(250.0, (1e4, -3e3))
    curve = simulate(linkage, 12).end_effector_path
    assert exact_tolerance(curve) == EXACT_FLOOR                 # full doubles: the floor
    written = read_target("x,y\n" + "".join(f"{x:.9g},{y:.9g}\n" for x, y in curve))
    assert written_precision(written) == pytest.approx(1e-4)     # 9 digits of values near 1e4
    tolerance = exact_tolerance(written)
    # the true linkage is exact for the written curve, and the tolerance is not far above it
    assert trajectory_error(linkage, written).rms_rel < tolerance < 1e-5
    assert exact_tolerance(SQUARE_POINTS) == EXACT_FLOOR         # whole numbers say nothing


SQUARE_POINTS = read_target(SQUARE)


def _entry_points():
    """Every entry point that takes a target, each called on its own."""
    from linkage_micp.anchor_bounds import crank_pin_bound, fixed_anchor_bound
    from linkage_micp.incumbent import find_incumbents, fit_topology
    from linkage_micp.model import build_model
    from linkage_micp.references import four_bar
    from linkage_micp.topology import Topology, canonical_form

    topology = canonical_form(Topology.of(four_bar()))
    return {
        "check_target": check_target,
        "fit_topology": lambda t: fit_topology(topology, t),
        "find_incumbents": lambda t: find_incumbents(t, 4),
        "build_model": build_model,
        "fixed_anchor_bound": fixed_anchor_bound,
        "crank_pin_bound": crank_pin_bound,
    }


BAD_TARGETS = {
    "a NaN": np.array([[0.0, 0.0], [1.0, 0.0], [1.0, np.nan], [0.0, 1.0], [0.5, 0.5]]),
    "too few rows": np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]]),
    "too few distinct rows": np.ones((6, 2)),
    "three columns": np.zeros((5, 3)),
    "one dimension": np.arange(6.0),
}


@pytest.mark.parametrize("entry", sorted(_entry_points()))
@pytest.mark.parametrize("bad", sorted(BAD_TARGETS))
def test_every_entry_point_rejects_the_same_bad_targets_alike(entry, bad):
    """One check (check_target): the same bad targets, the same exception class, the same message."""
    with pytest.raises(TargetCurveError) as expected:
        check_target(BAD_TARGETS[bad])
    with pytest.raises(TargetCurveError) as raised:
        _entry_points()[entry](BAD_TARGETS[bad])
    assert str(raised.value) == str(expected.value)


def test_every_entry_point_accepts_the_fewest_rows():
    """T = MIN_ROWS passes the check everywhere (one minimum, not one per engine)."""
    from linkage_micp.anchor_bounds import crank_pin_bound, fixed_anchor_bound
    from linkage_micp.incumbent import fit_topology
    from linkage_micp.model import MICPOptions, build_model
    from linkage_micp.references import four_bar
    from linkage_micp.topology import Topology, canonical_form

    square = np.array([[-0.5, -0.5], [0.5, -0.5], [0.5, 0.5], [-0.5, 0.5]])
    assert len(square) == MIN_ROWS
    np.testing.assert_array_equal(check_target(square), square)
    assert fixed_anchor_bound(square).lower >= 0 and crank_pin_bound(square).lower >= 0
    fit_topology(canonical_form(Topology.of(four_bar())), square, n_starts=1, race=1, screen=1, max_iterations=2)
    assert build_model(square, MICPOptions(max_nodes=4)).target_unit.shape == (MIN_ROWS, 2)
