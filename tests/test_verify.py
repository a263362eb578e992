"""Full-cycle verification rejects locking and near-singular linkages; under free timing it scores the
rows at the matched angles, in order."""

import math

import numpy as np
import pytest

from linkage_micp.errors import OptionsError, TargetCurveError
from linkage_micp.kinematics import crank_angles, simulate
from linkage_micp.linkage import Linkage
from linkage_micp.references import four_bar
from linkage_micp.timing import match_timing
from linkage_micp.verify import verify


def rocker(lengths):
    return Linkage.from_dict({
        "format": "linkage-micp/1",
        "motor": {"center": [0.0, 0.0], "radius": 1.0},
        "nodes": [
            {"id": "a", "kind": "motor"},
            {"id": "b", "kind": "fixed", "position": [3.0, 0.0]},
            {"id": "c", "kind": "movable", "parents": ["a", "b"], "lengths": list(lengths), "orientation": 1},
        ],
        "end_effector": "c",
    })


def test_a_good_linkage_is_valid():
    linkage = four_bar()
    report = verify(linkage, simulate(linkage, 12).end_effector_path)
    assert report.valid and report.reasons == ()
    assert report.error.rms_rel == pytest.approx(0.0, abs=1e-12)
    assert report.to_dict()["valid"] is True


def test_a_candidate_that_locks_between_samples_is_rejected():
    # Eleven samples all assemble; the crank passes a locking arc |t - pi| < 0.1635 between two of them.
    linkage = rocker((2.2, 1.79))
    samples = simulate(linkage, 11)
    assert samples.assembles
    report = verify(linkage, samples.end_effector_path)
    assert not report.valid
    assert "locks" in report.reasons[0] and "'c'" in report.reasons[0]
    # with a design constraint the lock is still reported once, and the constraint on its own line
    from linkage_micp.constraints import FixedCentre

    far = FixedCentre(50.0, 50.0)
    reasons = verify(linkage, samples.end_effector_path, constraints=[far]).reasons
    assert sum("locks" in r for r in reasons) == 1
    assert [r for r in reasons if "FixedCentre" in r][0].startswith("design constraint: FixedCentre: crank centre")


def test_a_near_singular_candidate_is_rejected():
    # r1 + r2 = 4.0 equals the largest crank-to-pivot distance: the dyad goes flat at t = pi.
    linkage = rocker((2.2, 1.8000001))
    target = simulate(linkage, 12).end_effector_path
    report = verify(linkage, target, min_transmission_angle=math.radians(5))
    assert not report.valid and "transmission angle" in report.reasons[0]
    assert verify(linkage, target, min_transmission_angle=0.0).valid


def test_impossible_minimum_angle_is_an_options_error():
    with pytest.raises(OptionsError, match="min_transmission_angle"):
        verify(four_bar(), simulate(four_bar(), 8).end_effector_path, min_transmission_angle=2.0)


# -- free timing (docs/timing.md) ----------------------------------------------------------------
TIMED_KEYS = ["valid", "reasons", "min_transmission_angle_deg", "transmission_angle_deg", "violations", "assembles",
              "rms_rel", "rms", "sum_sq", "min_sin_angle", "T", "failure"]


def uneven(T, seed):
    return 0.7 + np.sort(np.random.default_rng(seed).uniform(0.0, 2 * math.pi, T))


def test_timed_record_is_unchanged_and_has_no_free_timing_keys():
    linkage = four_bar()
    report = verify(linkage, simulate(linkage, 12).end_effector_path)
    assert report.timing == "timed" and report.matched is None
    assert report.chamfer is None and report.hausdorff is None
    assert list(report.to_dict()) == TIMED_KEYS
    np.testing.assert_allclose(report.angles, crank_angles(12))


@pytest.mark.parametrize("T, seed", [(12, 0), (20, 5)])
def test_a_linkage_sampled_at_random_uneven_angles_verifies_exact_under_free_timing(T, seed):
    linkage = four_bar()
    truth = uneven(T, seed)
    target = 30.0 * simulate(linkage, truth).end_effector_path + np.array([500.0, -80.0])   # user units
    linkage = linkage.transformed(30.0, (500.0, -80.0))
    timed = verify(linkage, target)
    report = verify(linkage, target, timing="free")
    assert timed.error.rms_rel > 0.05                    # the rows are not at 2 pi d / T
    assert report.valid and report.timing == "free" and report.reasons == ()
    assert report.error.rms_rel < 1e-9 and report.matched.order_holds and report.matched.proven
    gap = (report.angles - truth + math.pi) % (2 * math.pi) - math.pi
    assert np.max(np.abs(gap)) < 1e-6
    doc = report.to_dict()
    assert doc["timing"] == "free" and doc["closed"] is True and doc["rms_rel"] == report.error.rms_rel
    assert doc["angles"] == [float(t) for t in report.angles]
    assert {"chamfer", "hausdorff", "order_holds", "proven", "nearest_rms_rel"} <= set(doc)
    assert set(TIMED_KEYS) <= set(doc)


def test_free_verification_reports_the_matched_record_it_computed():
    linkage = four_bar()
    target = simulate(linkage, uneven(14, 2)).end_effector_path
    report = verify(linkage, target, timing="free", closed=False)
    matched = match_timing(linkage, target, closed=False)
    np.testing.assert_allclose(report.angles, matched.angles)
    assert report.chamfer == pytest.approx(matched.chamfer) and report.hausdorff == pytest.approx(matched.hausdorff)
    assert report.error.sum_sq == pytest.approx(matched.sum_sq, abs=1e-20)
    assert report.to_dict()["closed"] is False
    # a closed comparison takes the whole cycle: further from the target polygon than the arc
    assert verify(linkage, target, timing="free").hausdorff > report.hausdorff


def test_samples_visited_in_the_wrong_order_are_scored_not_reordered():
    linkage = four_bar()
    target = simulate(linkage, 12).end_effector_path
    swapped = target[[0, 1, 2, 4, 3, 5, 6, 7, 8, 9, 10, 11]]
    report = verify(linkage, swapped, timing="free")
    assert report.valid                                   # it still assembles: a bad score, not a rejection
    assert report.error.rms_rel > 0.01 and not report.matched.order_holds
    assert report.matched.nearest_rms_rel < 1e-12         # each row is on the path, the order is not
    assert np.all(np.diff(report.angles) >= 0.0) and report.angles[-1] <= report.angles[0] + 2 * math.pi
    np.testing.assert_allclose(report.error.errors, np.linalg.norm(
        simulate(linkage, report.angles).end_effector_path - swapped, axis=1), atol=1e-12)


def test_a_linkage_that_locks_is_rejected_under_free_timing():
    linkage = rocker((2.2, 1.79))
    report = verify(linkage, simulate(linkage, 11).end_effector_path, timing="free")
    assert not report.valid and "locks" in report.reasons[0]
    assert report.to_dict()["assembles"] is False


@pytest.mark.parametrize("points, fragment", [
    ([[0, 0], [1, 0], [1, 0], [0, 1], [0, 0]], "at least 4 distinct points"),
    ([[2, 3]] * 6, "zero bounding box"),
    ([[0, 0], [1, 0], [1, 1], [float("nan"), 1], [0, 0.5]], "finite"),
])
def test_bad_ordered_targets_are_target_curve_errors(points, fragment):
    with pytest.raises(TargetCurveError, match=fragment):
        verify(four_bar(), points, timing="free")


def test_bad_timing_is_an_options_error():
    with pytest.raises(OptionsError, match="timing must be one of"):
        verify(four_bar(), simulate(four_bar(), 8).end_effector_path, timing="loose")
