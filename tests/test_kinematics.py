"""Forward kinematics: dyads, locking, singularity distance, trajectory error."""

import math

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from linkage_micp.errors import OptionsError
from linkage_micp.kinematics import (crank_angles, crank_pin, cross, dyad, dyad_derivative, orientation, rod, simulate,
                                    trajectory_error, transmission_sine, transmission_sine_derivative)
from linkage_micp.linkage import Linkage


def four_bar(rocker=(3.0, 0.0), lengths=(3.2, 2.1), radius=1.0):
    doc = {
        "format": "linkage-micp/1",
        "motor": {"center": [0.0, 0.0], "radius": radius, "phase": 0.0, "direction": 1},
        "nodes": [
            {"id": "a", "kind": "motor"},
            {"id": "b", "kind": "fixed", "position": list(rocker)},
            {"id": "c", "kind": "movable", "parents": ["a", "b"], "lengths": list(lengths), "orientation": 1},
        ],
        "end_effector": "c",
    }
    return Linkage.from_dict(doc)


@given(
    st.floats(-5, 5), st.floats(-5, 5), st.floats(0.1, 5), st.floats(0.1, 5),
    st.sampled_from([1, -1]),
)
@settings(max_examples=200, deadline=None)
def test_dyad_meets_both_circles_with_its_orientation(x, y, r1, r2, o):
    d = math.hypot(x, y)
    assume(d == 0 or d > 1e-6)
    p1, p2 = np.array([0.0, 0.0]), np.array([x, y])
    pos, h2, sin = dyad(p1, p2, r1, r2, o)
    assert (h2 >= 0) == (d > 0 and abs(r1 - r2) <= d <= r1 + r2)
    if h2 >= 0:
        np.testing.assert_allclose([np.linalg.norm(pos - p1), np.linalg.norm(pos - p2)], [r1, r2], atol=1e-9)
        a, b = p1 - pos, p2 - pos
        cross = a[0] * b[1] - a[1] * b[0]
        assert cross * o >= -1e-9
        assert sin == pytest.approx(cross / (r1 * r2), abs=1e-9)


def test_locking_is_reported_at_the_right_angle():
    # |M(t) - B|^2 = 1 + 9 - 6 cos t exceeds (2.0 + 1.5)^2 once cos t < -0.375.
    linkage = four_bar(lengths=(2.0, 1.5))
    sim = simulate(linkage, 3600)
    assert not sim.assembles
    expected = math.acos(-0.375)
    step = 2 * math.pi / 3600
    assert sim.failure.node == "c"
    assert expected <= sim.failure.angle < expected + step
    assert np.isnan(sim.positions[sim.failure.angle_index, 2]).all()
    assert np.isfinite(sim.positions[: sim.failure.angle_index]).all()
    assert sim.min_sin_per_node["c"] == 0.0


def test_min_sin_angle_matches_the_closed_form():
    linkage = four_bar()
    sim = simulate(linkage, 20000)
    # |sin| at c is h d / (r1 r2), with h the distance of c from line a-b; smallest at the extremes of d.
    r1, r2 = 3.2, 2.1
    sins = []
    for d in (2.0, 4.0):  # |a - b| ranges over [3 - 1, 3 + 1]
        cos_c = (r1**2 + r2**2 - d**2) / (2 * r1 * r2)
        sins.append(math.sqrt(1 - cos_c**2))
    assert sim.min_sin_angle == pytest.approx(min(sins), rel=1e-6)


def test_trajectory_error_definitions():
    linkage = four_bar()
    exact = simulate(linkage, 12).end_effector_path
    shifted = exact + [0.1, 0.0]
    report = trajectory_error(linkage, shifted)
    side = np.max(shifted.max(axis=0) - shifted.min(axis=0))
    assert report.sum_sq == pytest.approx(12 * 0.01)
    assert report.rms == pytest.approx(0.1)
    assert report.rms_rel == pytest.approx(0.1 / side)
    assert report.assembles and report.failure is None
    locked = trajectory_error(four_bar(lengths=(2.0, 1.5)), shifted)
    assert not locked.assembles and math.isinf(locked.sum_sq) and locked.min_sin_angle == 0.0
    assert locked.to_dict()["sum_sq"] is None


def test_a_linkage_that_locks_between_samples_is_caught_by_the_dense_check():
    # |M(t) - B| > 2.2 + 1.79 only on |t - pi| < 0.1635; eleven samples all miss that arc.
    linkage = four_bar(lengths=(2.2, 1.79))
    samples = simulate(linkage, 11)
    dense = simulate(linkage, 3600)
    assert samples.assembles and not dense.assembles
    assert not trajectory_error(linkage, samples.end_effector_path).assembles


def test_crank_angles():
    np.testing.assert_allclose(crank_angles(4), [0, np.pi / 2, np.pi, 3 * np.pi / 2])
    with pytest.raises(OptionsError, match="positive integer"):
        crank_angles(0)


# ----------------------------------------------------------------- the core: signs and derivatives

coordinate = st.floats(-3, 3, allow_nan=False)


@settings(max_examples=60, deadline=None)
@given(st.lists(coordinate, min_size=6, max_size=6), st.sampled_from([1, -1]))
def test_the_dyad_has_the_orientation_and_transmission_sine_it_was_built_with(xs, o):
    """``orientation`` of the dyad's node is the ``o`` it was built with, and ``transmission_sine``
    of the node (from the rods) equals the dyad's closed-form sine."""
    p1, p2, n = np.reshape(xs, (3, 2))
    r1, r2 = np.hypot(*(n - p1)), np.hypot(*(n - p2))
    assume(min(r1, r2) > 0.1 and abs(cross(p1 - n, p2 - n)) > 1e-3 * r1 * r2)
    node, h2, sin = dyad(p1, p2, r1, r2, o)
    assert h2 >= 0
    assert orientation(p1, p2, node) == o
    assert transmission_sine(node, p1, p2, r1, r2) == pytest.approx(sin, rel=1e-6, abs=1e-9)
    assert orientation(p1, p2, p1) == 1.0                      # flat: +1, as the format says


def _forward_of(params: np.ndarray, o: float) -> tuple[np.ndarray, np.ndarray]:
    """A dyad whose parents and rods are functions of ``params`` ``(8,)``; its node and sine."""
    p1, p2, r = params[0:2], params[2:4], params[4:6]
    node, _, sin = dyad(p1, p2, r[0], r[1], o)
    return node, sin


@settings(max_examples=40, deadline=None)
@given(st.lists(coordinate, min_size=6, max_size=6), st.sampled_from([1, -1]))
def test_dyad_and_sine_derivatives_match_finite_differences(xs, o):
    p1, p2, n = np.reshape(xs, (3, 2))
    r1, r2 = float(np.hypot(*(n - p1))), float(np.hypot(*(n - p2)))
    assume(min(r1, r2) > 0.2 and abs(cross(p1 - n, p2 - n)) > 0.05 * r1 * r2)
    params = np.array([*p1, *p2, r1, r2])
    eye = np.eye(6)
    node, sin = _forward_of(params, o)
    d_node = dyad_derivative(node, p1, p2, np.float64(r1), np.float64(r2), eye[0:2], eye[2:4], eye[4], eye[5])
    d_sin = transmission_sine_derivative(node, p1, p2, np.float64(r1), np.float64(r2), sin, d_node,
                                         eye[0:2], eye[2:4], eye[4], eye[5])
    step = 1e-7
    for j in range(6):
        moved_node, moved_sin = _forward_of(params + step * eye[j], o)
        np.testing.assert_allclose(d_node[:, j], (moved_node - node) / step, atol=2e-4 * (1 + np.abs(d_node[:, j]).max()))
        assert d_sin[j] == pytest.approx((moved_sin - sin) / step, abs=2e-4 * (1 + abs(d_sin[j])))


def test_the_core_is_vectorized_over_samples_and_starts():
    """The same dyads, one at a time or in a (starts, samples) block, give the same numbers."""
    rng = np.random.default_rng(0)
    p1, p2 = rng.normal(size=(2, 3, 5, 2))
    r1, r2 = rng.uniform(1.0, 2.0, size=(2, 3, 5))
    o = np.where(rng.random((3, 5)) < 0.5, 1.0, -1.0)
    node, h2, sin = dyad(p1, p2, r1, r2, o)
    for b in range(3):
        for d in range(5):
            one = dyad(p1[b, d], p2[b, d], r1[b, d], r2[b, d], o[b, d])
            np.testing.assert_array_equal(one[0], node[b, d])
            assert one[1] == h2[b, d] and (np.isnan(sin[b, d]) or one[2] == sin[b, d])
    meets = h2 >= 0
    np.testing.assert_array_equal(orientation(p1, p2, node)[meets], o[meets])


def test_the_crank_pin_turns_about_the_centre():
    centre, arm = np.array([1.0, 2.0]), np.array([0.5, 0.0])
    theta = crank_angles(4)
    pin, rotation = crank_pin(centre, arm, theta)
    np.testing.assert_allclose(pin, [[1.5, 2.0], [1.0, 2.5], [0.5, 2.0], [1.0, 1.5]], atol=1e-15)
    np.testing.assert_allclose(rotation[0][0], np.cos(theta))
    length, unit = rod(pin, centre)
    np.testing.assert_allclose(length, 0.5)
    np.testing.assert_allclose(np.hypot(unit[:, 0], unit[:, 1]), 1.0)
