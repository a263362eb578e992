"""The simulated-annealing baseline (valid moves only, determinism, convergence, options) and the
gallery of target curves it is benchmarked on."""

from __future__ import annotations

import importlib.util
import json
import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from linkage_micp.baselines import simulated_annealing
from linkage_micp.errors import OptionsError, TargetCurveError
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.references import four_bar, jansen
from linkage_micp.target import load_target
from linkage_micp.timing import ordered_sum_sq
from linkage_micp.topology import validate_topology
from linkage_micp.verify import verify

CHECK_STEPS = 360


@pytest.fixture(scope="module")
def jansen_target() -> np.ndarray:
    return simulate(jansen(), 16).end_effector_path


@pytest.fixture(scope="module")
def four_bar_target() -> np.ndarray:
    return simulate(four_bar(), 12).end_effector_path


@pytest.fixture(scope="module")
def random_walk(jansen_target):
    """A hot run (every valid candidate accepted with probability ~1) with frequent topology moves,
    recording every accepted mechanism."""
    accepted = []
    result = simulated_annealing(
        jansen_target, max_nodes=6, samples=1500, seed=3, t_start=1.0, t_end=1.0, p_add=0.25, p_remove=0.25,
        on_accept=lambda samples, linkage, rms_rel: accepted.append((samples, linkage, rms_rel)),
    )
    return result, accepted


def test_every_accepted_move_is_a_valid_assembling_linkage(random_walk, jansen_target):
    result, accepted = random_walk
    assert len(accepted) == result.accepted > 100
    for samples, linkage, rms_rel in accepted:
        assert validate_topology(linkage) == []
        check = verify(linkage, jansen_target, dense=CHECK_STEPS)
        assert check.valid, (samples, check.reasons)
        assert rms_rel == pytest.approx(check.error.rms_rel, rel=1e-9)


def test_node_addition_and_removal_keep_the_node_count_in_range(random_walk):
    result, accepted = random_walk
    counts = [len(linkage.nodes) for _, linkage, _ in accepted]
    assert min(counts) >= 4 and max(counts) <= 6
    assert {4, 5, 6} <= set(counts)  # both additions and removals were accepted
    steps = np.diff(counts)
    assert (steps < 0).any() and (steps > 0).any()
    assert set(np.abs(steps)) <= {0, 1, 2}  # one node, or a node with its new / orphaned pivot


def test_same_seed_same_run_and_different_seed_different_run(four_bar_target):
    kwargs = dict(max_nodes=5, samples=1500)
    a = simulated_annealing(four_bar_target, seed=7, **kwargs)
    b = simulated_annealing(four_bar_target, seed=7, **kwargs)
    c = simulated_annealing(four_bar_target, seed=8, **kwargs)
    assert a.linkage.to_dict() == b.linkage.to_dict()
    np.testing.assert_array_equal(a.history, b.history)
    assert (a.samples, a.proposals, a.accepted) == (b.samples, b.proposals, b.accepted)
    assert a.linkage.to_dict() != c.linkage.to_dict()


def test_best_so_far_is_monotone_and_matches_the_exact_error(four_bar_target):
    # an arbitrary user frame: the search runs normalized, the answer comes back in these units
    target = 250.0 * four_bar_target + np.array([-1200.0, 40.0])
    result = simulated_annealing(target, max_nodes=5, samples=4000, seed=1)
    samples, best = result.history[:, 0], result.history[:, 1]
    assert (np.diff(samples) >= 0).all() and (np.diff(best) <= 0).all()
    assert samples[-1] == result.samples == 4000
    assert best[-1] < best[0]
    exact = trajectory_error(result.linkage, target)
    assert result.error.rms_rel == pytest.approx(exact.rms_rel) == pytest.approx(best[-1], rel=1e-9)
    assert verify(result.linkage, target, dense=CHECK_STEPS).valid
    assert 0.0 < result.acceptance_rate < 1.0 and 0.0 < result.valid_rate <= 1.0
    assert result.stopped_by == "samples" and result.samples_per_second > 0


def test_a_modest_budget_fits_the_easy_four_bar_target(four_bar_target):
    errors = [simulated_annealing(four_bar_target, max_nodes=4, samples=10_000, seed=s).error.rms_rel
              for s in range(3)]
    assert min(errors) < 0.05


def test_refining_a_perturbed_answer_reduces_the_error(four_bar_target):
    known = four_bar()
    nodes = tuple(replace(n, lengths=(1.1 * n.lengths[0], 0.92 * n.lengths[1])) if n.lengths else n
                  for n in known.nodes)
    start = replace(known, nodes=nodes)
    before = trajectory_error(start, four_bar_target).rms_rel
    result = simulated_annealing(four_bar_target, max_nodes=4, samples=3000, seed=0, initial=start,
                                 t_start=1e-5, step_start=0.02)
    assert before > 0.03
    assert result.error.rms_rel < before / 3


def test_time_limit_stops_the_search(jansen_target):
    result = simulated_annealing(jansen_target, samples=10**9, time_limit=0.5, seed=0)
    assert result.stopped_by == "time_limit" and result.samples < 10**9
    assert verify(result.linkage, jansen_target, dense=CHECK_STEPS).valid


@pytest.mark.parametrize("options", [
    {"max_nodes": 3}, {"max_nodes": 5.0}, {"samples": 0}, {"time_limit": 0.0}, {"time_limit": math.inf},
    {"min_transmission_angle": math.pi / 2}, {"min_transmission_angle": -0.1},
    {"t_start": 1e-4, "t_end": 1e-3}, {"t_end": 0.0}, {"step_start": 0.0}, {"step_end": 1.0},
    {"p_add": 0.6, "p_remove": 0.5}, {"p_new_pivot": 1.5}, {"check_steps": 2},
])
def test_bad_options_raise_options_error(four_bar_target, options):
    with pytest.raises(OptionsError):
        simulated_annealing(four_bar_target, samples=options.pop("samples", 10), **options)


def test_bad_initial_linkages_raise_options_error(four_bar_target):
    with pytest.raises(OptionsError, match="max_nodes"):
        simulated_annealing(four_bar_target, max_nodes=5, samples=10, initial=jansen())
    known = four_bar()
    locked = replace(known, nodes=tuple(replace(n, lengths=(0.1, 0.1)) if n.id == "rocker" else n for n in known.nodes))
    with pytest.raises(OptionsError, match="locks"):
        simulated_annealing(four_bar_target, samples=10, initial=locked)


def test_a_bad_target_raises_target_curve_error():
    with pytest.raises(TargetCurveError):
        simulated_annealing(np.zeros((10, 2)), samples=10)


GALLERY = Path(__file__).resolve().parent.parent / "benchmarks" / "targets"


def test_the_gallery_is_what_make_gallery_generates(tmp_path):
    spec = importlib.util.spec_from_file_location("make_gallery", GALLERY.parent / "make_gallery.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    manifest = module.write_gallery(tmp_path)
    assert json.loads((GALLERY / "gallery.json").read_text()) == manifest
    for entry in manifest:
        assert (GALLERY / entry["file"]).read_text() == (tmp_path / entry["file"]).read_text(), entry["name"]


def test_gallery_targets_match_the_manifest_and_random_ones_are_traced_exactly():
    manifest = json.loads((GALLERY / "gallery.json").read_text())
    assert len([e for e in manifest if not e["name"].startswith("random")]) >= 10
    for entry in manifest:
        target = load_target(GALLERY / entry["file"])
        assert len(target) == entry["T"] and 10 <= entry["T"] <= 20 and 5 <= entry["K"] <= 7 and entry["S"] == 9
        if "linkage" in entry:
            check = verify(Linkage.load(GALLERY / entry["linkage"]), target)
            assert check.valid and check.error.rms_rel < 1e-12, entry["name"]


def test_the_timed_run_of_a_seed_is_the_one_before_the_shared_kinematics(four_bar_target):
    # measured with the baseline's own copy of the dyad (before it used linkage_micp.kinematics.dyad)
    result = simulated_annealing(four_bar_target, max_nodes=5, samples=4000, seed=1)
    assert (result.samples, result.proposals, result.accepted) == (4000, 3842, 1114)
    assert result.error.rms_rel == pytest.approx(0.09237137548799926, rel=1e-9)
    assert result.timing == "timed" and "timing" not in result.to_dict()
    assert result.verification.timing == "timed" and result.verification.error.rms_rel == result.error.rms_rel


@pytest.fixture(scope="module")
def uneven_four_bar_target() -> np.ndarray:
    """The four-bar sampled at uneven crank angles, in user units: exact only with free timing."""
    angles = 0.4 + np.sort(np.random.default_rng(11).uniform(0.0, 2 * math.pi, 14))
    return 20.0 * simulate(four_bar(), angles).end_effector_path + np.array([300.0, 75.0])


def test_free_timing_scores_the_ordered_error_over_the_check_steps(uneven_four_bar_target):
    target = uneven_four_bar_target
    accepted = []
    result = simulated_annealing(target, max_nodes=5, samples=400, seed=2, timing="free",
                                 on_accept=lambda samples, linkage, rms_rel: accepted.append((linkage, rms_rel)))
    assert len(accepted) > 20
    side = float(np.max(target.max(axis=0) - target.min(axis=0)))
    for linkage, rms_rel in accepted[::5]:
        path = simulate(linkage, CHECK_STEPS).end_effector_path
        assert rms_rel == pytest.approx(math.sqrt(ordered_sum_sq(path, target) / len(target)) / side, rel=1e-6)
    assert result.timing == "free" and result.verification.timing == "free"
    assert result.verification.valid and result.error.rms_rel == result.verification.error.rms_rel
    assert result.error.rms_rel <= result.history[-1, 1] * (1 + 1e-9)   # the dense grid holds the check steps
    doc = result.to_dict()
    assert doc["timing"] == "free" and doc["verification"]["chamfer"] == result.verification.chamfer


def test_free_timing_scores_the_true_linkage_near_zero_where_timed_scoring_does_not(uneven_four_bar_target):
    exact = four_bar().transformed(20.0, (300.0, 75.0))
    free = simulated_annealing(uneven_four_bar_target, max_nodes=4, samples=200, seed=0, initial=exact,
                               timing="free", t_start=1e-9, t_end=1e-9)
    timed = simulated_annealing(uneven_four_bar_target, max_nodes=4, samples=200, seed=0, initial=exact,
                                t_start=1e-9, t_end=1e-9)
    assert free.history[0, 1] < 2e-3 < 0.05 < timed.history[0, 1]    # the start's energy, at 1 degree steps
    assert free.error.rms_rel <= free.history[0, 1] and free.verification.matched.order_holds
    assert timed.error.rms_rel > 0.05


def test_free_timing_rejects_a_target_without_four_distinct_points():
    with pytest.raises(TargetCurveError, match="4 distinct points"):
        simulated_annealing([[0, 0], [1, 0], [1, 0], [0, 1], [0, 0]], samples=10, timing="free")
    with pytest.raises(OptionsError, match="timing must be one of"):
        simulated_annealing(simulate(four_bar(), 12).end_effector_path, samples=10, timing="loose")
