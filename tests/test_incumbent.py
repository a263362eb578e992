"""Multi-start least-squares incumbents: exact recovery, ranking, determinism, the refine hook."""

import math
from functools import partial
from types import SimpleNamespace

import numpy as np
import pytest

from linkage_micp.constraints import FixedCentre
from linkage_micp.enumeration import topologies_up_to
from linkage_micp.errors import OptionsError, SolverError
from linkage_micp.incumbent import find_incumbents, fit_topology
from linkage_micp.incumbent.angles import arc_length_angles, grid_angles, logits
from linkage_micp.incumbent.problem import Problem, residuals
from linkage_micp.incumbent.starts import aligned_starts, orientations
from linkage_micp.kinematics import crank_angles, simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.references import four_bar, random_linkage
from linkage_micp.target import normalize
from linkage_micp.timing import match_timing
from linkage_micp.topology import Topology, canonical_form

T = 12


def unit_target(linkage: Linkage) -> tuple[np.ndarray, Linkage]:
    """The normalized ``T``-sample end-effector curve of ``linkage`` and the linkage moved to
    normalized units."""
    unit, norm = normalize(simulate(linkage, T).end_effector_path)
    return unit, norm.linkage_to_unit(linkage)


def five_node() -> Linkage:
    """A four-bar whose rocker joint drives a dyad hung from a second fixed pivot."""
    return Linkage.from_pose(
        center=(-0.2175, 0.0335),
        direction=-1,
        pose=[[-0.475, -0.123], [0.476, 0.913], [-0.636, 0.846], [0.392, -0.415], [-0.732, -0.391]],
        kinds=("motor", "fixed", "movable", "fixed", "movable"),
        parents=(None, None, (1, 0), None, (3, 2)),
    )


def test_five_node_reference_assembles():
    check = simulate(five_node(), 720)
    assert check.assembles and check.min_sin_angle > 0.1


def test_fit_recovers_a_four_bar_exactly():
    target, _ = unit_target(four_bar())
    topology = canonical_form(Topology.of(four_bar()))
    fits = fit_topology(topology, target, rng=np.random.default_rng(0))
    assert fits and [f.cost for f in fits] == sorted(f.cost for f in fits)
    best = trajectory_error(fits[0].linkage, target)
    assert best.assembles and best.rms_rel < 1e-6


def test_fit_errors_match_exact_resimulation():
    """The vectorized fitting kinematics agree with kinematics.simulate."""
    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    fits = fit_topology(topology, target, n_starts=4, rng=np.random.default_rng(1))
    assert fits
    for f in fits:
        assert f.topology == topology and f.linkage.motor.direction == f.direction
        assert trajectory_error(f.linkage, target).sum_sq == pytest.approx(f.sum_sq, rel=1e-6, abs=1e-20)


def test_singularity_penalty_keeps_dyads_away_from_flat_poses():
    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    fits = fit_topology(topology, target, n_starts=4, rng=np.random.default_rng(2), min_sin=0.3, sin_weight=10.0)
    assert all(simulate(f.linkage, T).min_sin_angle > 0.25 for f in fits)


@pytest.mark.parametrize("directions", [(1, -1), (-1,)])
def test_aligned_starts_trace_the_target_shape(directions):
    """Each start, rebuilt as a linkage and simulated, traces its Procrustes-aligned curve: closer
    to the target than the target's centroid (the best a degenerate alignment can do)."""
    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    x, direction, _ = aligned_starts(topology, target, 64, directions, np.random.default_rng(4))
    assert x.shape == (64, 2 + 2 * topology.size) and set(direction) <= set(directions)
    centroid = np.sum((target - target.mean(axis=0)) ** 2)
    checked = 0
    for row, d in zip(x, direction):
        if not np.all(np.isfinite(row)):
            continue
        linkage = Linkage.from_pose(row[:2], int(d), row[2:].reshape(-1, 2), topology.kinds, topology.parents,
                                    end_effector=topology.end_effector)
        error = trajectory_error(linkage, target)
        if error.assembles:
            checked += 1
            assert error.sum_sq < centroid
    assert checked >= 16


def test_find_incumbents_on_a_five_node_target():
    target, _ = unit_target(five_node())
    found = find_incumbents(target, 5, time_budget=60.0, seed=0, rounds=1)
    best = found[0]
    assert best.assembles and best.rms_rel < 1e-3
    assert best.topology.size <= 5
    assert trajectory_error(best.linkage, target).sum_sq == pytest.approx(best.sum_sq)
    keys = [c.rank_key for c in found]
    assert keys == sorted(keys)
    assert len({c.topology for c in found}) == len(found)


def test_find_incumbents_is_deterministic_for_a_seed():
    target, _ = unit_target(five_node())
    runs = [find_incumbents(target, 4, seed=3, rounds=2) for _ in range(2)]
    assert [c.sum_sq for c in runs[0]] == [c.sum_sq for c in runs[1]]
    assert [c.linkage.to_dict() for c in runs[0]] == [c.linkage.to_dict() for c in runs[1]]


def test_refine_hook_result_is_used_when_better():
    """A hook that returns the true mechanism wins; its candidate is marked refined."""
    target, truth = unit_target(five_node())
    calls = []

    def oracle(linkage, points):
        calls.append(linkage)
        assert points is not None and points.shape == (T, 2)
        return SimpleNamespace(linkage=truth, success=True)

    found = find_incumbents(target, 4, rounds=1, refine=oracle, refine_top=1)
    assert calls
    assert found[0].refined and found[0].rms_rel < 1e-12


def test_failed_refinement_is_ignored():
    target, truth = unit_target(five_node())
    found = find_incumbents(target, 3, rounds=1, refine=lambda l, p: SimpleNamespace(linkage=truth, success=False))
    assert not any(c.refined for c in found)


def test_exact_fit_stops_the_search():
    target, _ = unit_target(four_bar())
    found = find_incumbents(target, 6, seed=0, rounds=3)
    assert found[0].rms_rel <= 1e-10 and found.stopped == "exact"
    assert len(found) < 50   # did not go on through every 5- and 6-node topology


def test_bad_options_raise():
    target, _ = unit_target(four_bar())
    topology = canonical_form(Topology.of(four_bar()))
    with pytest.raises(OptionsError, match="directions"):
        fit_topology(topology, target, directions=(2,))
    with pytest.raises(OptionsError, match="time_budget"):
        find_incumbents(target, 4, time_budget=0)
    with pytest.raises(OptionsError, match="n_nodes"):
        find_incumbents(target, 12)


def test_refine_errors_are_skipped():
    target, _ = unit_target(five_node())

    def broken(linkage, points):
        raise SolverError("ipopt crashed")

    found = find_incumbents(target, 4, rounds=1, refine=broken)
    assert found and not any(c.refined for c in found)


@pytest.mark.slow
def test_exact_refinement_never_makes_the_best_worse():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    target, _ = unit_target(five_node())
    plain = find_incumbents(target, 5, rounds=1, seed=1)
    hooked = find_incumbents(target, 5, rounds=1, seed=1,
                             refine=partial(refine, min_transmission_angle=math.radians(5.0)))
    assert hooked[0].assembles
    assert hooked[0].sum_sq <= plain[0].sum_sq


# ------------------------------------------------------------------- design constraints in the fits


def test_alignment_scores_match_the_direct_sums():
    """The FFT correlations equal the sums over every crank restart they replace."""
    from linkage_micp.incumbent.starts import alignment_scores

    rng = np.random.default_rng(5)
    u = rng.normal(size=(3, 7)) + 1j * rng.normal(size=(3, 7))
    v = rng.normal(size=7) + 1j * rng.normal(size=7)
    fixed = rng.normal(size=3) + 1j * rng.normal(size=3)
    free, scales = alignment_scores(u, v, (1, -1), None)
    given, _ = alignment_scores(u, v, (1, -1), fixed)
    d = np.arange(7)
    for b in range(3):
        for k, (o, s) in enumerate((o, s) for o in (1, -1) for s in range(7)):
            curve = u[b, (s + o * d) % 7]
            scale = np.vdot(curve, v) / np.vdot(curve, curve).real
            assert scales[b, k] == pytest.approx(scale, rel=1e-12)
            assert free[b, k] == pytest.approx(np.sum(np.abs(scale * curve - v) ** 2), rel=1e-9, abs=1e-12)
            assert given[b, k] == pytest.approx(np.sum(np.abs(fixed[b] * curve - v) ** 2), rel=1e-9, abs=1e-12)


def test_pinned_centre_recovers_a_hidden_four_bar_exactly():
    from linkage_micp.constraints import FixedCentre

    target, truth = unit_target(four_bar())
    topology = canonical_form(Topology.of(four_bar()))
    fits = fit_topology(topology, target, n_starts=8, rng=np.random.default_rng(0),
                        constraints=[FixedCentre(*truth.motor.center)])
    assert fits and all(f.linkage.motor.center == truth.motor.center for f in fits)   # a fixed parameter
    assert trajectory_error(fits[0].linkage, target).rms_rel < 1e-9


def test_pinned_pivot_recovers_a_hidden_four_bar_exactly():
    from linkage_micp.constraints import FixedPivot

    target, truth = unit_target(four_bar())
    ground = truth.node("ground").position
    topology = canonical_form(Topology.of(four_bar()))
    fits = fit_topology(topology, target, n_starts=8, rng=np.random.default_rng(0), constraints=[FixedPivot(*ground)])
    assert fits and all(any(n.position == ground for n in f.linkage.nodes if n.kind == "fixed") for f in fits)
    assert trajectory_error(fits[0].linkage, target).rms_rel < 1e-9
    assert fit_topology(topology, target, constraints=[FixedPivot(*ground), FixedPivot(0.0, 0.0)]) == []


def test_pins_are_far_from_the_truth_and_still_hold():
    """A centre and a pivot both pinned away from the true ones: every fit keeps both exactly."""
    from linkage_micp.constraints import FixedCentre, FixedPivot

    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    fits = fit_topology(topology, target, n_starts=4, rng=np.random.default_rng(1),
                        constraints=[FixedCentre(0.1, -0.6), FixedPivot(0.5, 0.5)])
    assert fits
    for f in fits:
        assert f.linkage.motor.center == (0.1, -0.6)
        assert any(n.position == (0.5, 0.5) for n in f.linkage.nodes if n.kind == "fixed")


def test_minimum_angle_fits_hold_it_over_the_dense_cycle():
    """Fits asked for 25 degrees (plus the 1 degree margin) on a grid of 3 angles per sample to a
    four-bar's curve whose own angle drops to 10.5 degrees: the best fits hold at least 25 degrees over the dense cycle (the soft penalty leaves them within
    the margin; the unconstrained best dips below)."""
    from linkage_micp.references import random_linkage

    hidden = random_linkage(4, np.random.default_rng(5), min_sin=0.1)
    target, _ = unit_target(hidden)
    topology = canonical_form(Topology.of(hidden))
    wanted = math.radians(25.0)
    plain = fit_topology(topology, target, n_starts=4, rng=np.random.default_rng(2))
    assert trajectory_error(plain[0].linkage, target).min_sin_angle < math.sin(wanted)
    fits = fit_topology(topology, target, n_starts=4, rng=np.random.default_rng(2), substeps=3,
                        min_sin=math.sin(wanted + math.radians(1.0)))
    assert len(fits) >= 4
    assert all(trajectory_error(f.linkage, target).min_sin_angle >= math.sin(wanted) for f in fits[:4])


def test_penalty_jacobians_match_finite_differences():
    """The design constraints' penalty residuals and their exact derivatives (regions, rods)."""
    from linkage_micp.constraints import BoundedRegion, ForbiddenRegion, RodLengthLimits
    from linkage_micp.incumbent.fit import _setup
    from linkage_micp.incumbent.problem import Problem, residuals
    from linkage_micp.incumbent.starts import orientations

    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    constraints = [BoundedRegion([(-0.6, -0.7), (0.6, -0.7), (0.6, 0.5), (-0.6, 0.5)]),
                   ForbiddenRegion([(-0.1, -0.1), (0.1, -0.1), (0.0, 0.15)]), RodLengthLimits(0.3, 0.6)]
    setup = _setup(topology, constraints, None)
    problem = Problem(topology, target, np.linspace(0, 2 * np.pi, 2 * T, endpoint=False), 2, 0.1, 0.0, 5.0,
                       tuple(setup.penalties), 1.0)
    x, _ = _aligned(topology, target)
    direction, orientation = np.ones(len(x)), orientations(topology, x)
    r, jac = residuals(problem, x, direction, orientation, jacobian=True)
    penalties = slice(2 * T, r.shape[1] - x.shape[1])
    assert np.all(np.isfinite(r)) and np.any(r[:, penalties] > 0)
    step = 1e-7
    for j in range(x.shape[1]):
        shifted = x.copy()
        shifted[:, j] += step
        numeric = (residuals(problem, shifted, direction, orientation)[0] - r) / step
        np.testing.assert_allclose(jac[:, penalties, j], numeric[:, penalties], atol=1e-4)


def test_the_crank_angles_are_an_argument_of_the_residuals():
    """The fit's kinematics at any crank angles, one row of angles per start, is the linkage's."""
    from linkage_micp.incumbent.problem import Problem, forward, residuals
    from linkage_micp.incumbent.starts import orientations

    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    problem = Problem(topology, target, np.linspace(0, 2 * np.pi, T, endpoint=False), 1, 0.1, 1.0, 5.0)
    x, direction = _aligned(topology, target)
    direction = direction[: len(x)]
    orientation = orientations(topology, x)
    default = residuals(problem, x, direction, orientation, True)
    given = residuals(problem, x, direction, orientation, True, angles=np.tile(problem.angles, (len(x), 1)))
    np.testing.assert_array_equal(default[0], given[0])
    np.testing.assert_array_equal(default[1], given[1])
    angles = np.random.default_rng(3).uniform(0, 2 * np.pi, size=(len(x), 7))
    paths, *_ = forward(problem, x, direction, orientation, angles, False)
    for b in range(len(x)):
        pose = x[b, 2:].reshape(-1, 2)
        linkage = Linkage.from_pose(x[b, :2], int(direction[b]), pose, topology.kinds, topology.parents,
                                    end_effector=topology.end_effector)
        np.testing.assert_allclose(paths[topology.end_effector][b], simulate(linkage, angles[b]).end_effector_path,
                                   atol=1e-9)


def _aligned(topology, target):
    """A few aligned starts that assemble (for the derivative checks)."""
    x, direction, _ = aligned_starts(topology, target, 64, (1,), np.random.default_rng(6))
    return x[np.all(np.isfinite(x), axis=1)][:4], direction


# -------------------------------------------------------------------------- budgets and determinism


def test_work_budget_and_rounds_are_honoured(monkeypatch):
    import linkage_micp.incumbent.engine as incumbent

    calls = []
    real = incumbent.fit_topology

    def counted(topology, target, **options):
        calls.append(options["n_starts"])
        return real(topology, target, **options)

    monkeypatch.setattr(incumbent, "fit_topology", counted)
    target, _ = unit_target(five_node())
    assert find_incumbents(target, 4, work=200, seed=0).stopped == "work"
    spent = np.cumsum([2 * n for n in calls])
    assert spent[-2] < 200 <= spent[-1]                  # the last fit started under the budget
    calls.clear()
    assert find_incumbents(target, 4, work=10**6, rounds=2, seed=0).stopped == "end"
    assert calls == [8] * 3 + [16] * 3                   # two rounds over the three topologies


def test_a_search_the_clock_stops_says_so(monkeypatch):
    """Fits that take longer than the whole time budget: the clock ends the search in round 0,
    with work left, and the result says "time"."""
    import time

    import linkage_micp.incumbent.engine as incumbent

    real = incumbent.fit_topology

    def slow(topology, target, **options):
        time.sleep(0.6)
        return real(topology, target, **options)

    monkeypatch.setattr(incumbent, "fit_topology", slow)
    target, _ = unit_target(five_node())
    found = find_incumbents(target, 5, work=10**6, time_budget=0.5, seed=0)
    assert found.stopped == "time" and 1 <= len(found) < len(topologies_up_to(5))


def test_same_seed_same_answer_on_a_slowed_run():
    """The budget is work, not time: a refine hook that sleeps changes nothing."""
    import time

    target, _ = unit_target(five_node())

    def hook(delay):
        def refine(linkage, points):
            time.sleep(delay)
            return SimpleNamespace(linkage=linkage, success=False)
        return refine

    runs = [find_incumbents(target, 4, seed=3, work=300, time_budget=120.0, refine=hook(delay))
            for delay in (0.0, 0.2)]
    assert [c.linkage.to_dict() for c in runs[0]] == [c.linkage.to_dict() for c in runs[1]]
    assert runs[0][0].rms_rel > 1e-6                      # no exact fit: the whole budget was spent


def test_no_admitted_topology_returns_at_once():
    import threading

    target, _ = unit_target(four_bar())
    out = []
    worker = threading.Thread(target=lambda: out.append(find_incumbents(target, 4, admit=lambda t: False)),
                              daemon=True)
    worker.start()
    worker.join(timeout=120.0)   # a guard against the old hang, far above the work (no speed assertion)
    assert out == [[]]


def test_fits_in_memory_chunks_are_the_same_fits(monkeypatch):
    """Fitting one start at a time (the memory bound of long targets) changes no result."""
    import linkage_micp.incumbent.fit as fit

    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    whole = fit_topology(topology, target, n_starts=2, rng=np.random.default_rng(7))
    monkeypatch.setattr(fit, "_FIT_ELEMENTS", 1)
    chunked = fit_topology(topology, target, n_starts=2, rng=np.random.default_rng(7))
    assert [f.linkage.to_dict() for f in chunked] == [f.linkage.to_dict() for f in whole]


def test_no_fit_iterates_past_its_deadline():
    """A deadline already passed (what the engine gives its tasks once its fitting time is
    spent) leaves every start where it was aligned: the fits are the unfitted starts, whose
    error the same fits without a deadline improve on."""
    import linkage_micp.incumbent.least_squares as ls

    target, _ = unit_target(five_node())
    topology = canonical_form(Topology.of(five_node()))
    fitted = fit_topology(topology, target, n_starts=2, rng=np.random.default_rng(7))
    stopped = fit_topology(topology, target, n_starts=2, rng=np.random.default_rng(7), deadline=0.0)
    assert stopped and min(f.sum_sq for f in fitted) < min(f.sum_sq for f in stopped)
    x = np.array([[3.0, -2.0]])
    residual = lambda p, rows, jac: (p, np.broadcast_to(np.eye(2), (len(p), 2, 2)) if jac else None)  # noqa: E731
    assert np.array_equal(ls.levenberg_marquardt(residual, x, 50, np.zeros((1, 2), bool), deadline=0.0)[0], x)
    assert np.abs(ls.levenberg_marquardt(residual, x, 50, np.zeros((1, 2), bool))[0]).max() < 1e-6


def test_candidates_below_the_required_angle_rank_after_those_above():
    """A closer fit that misses the angle verification will ask ranks after one that meets it."""
    from linkage_micp.incumbent import Candidate

    topology = canonical_form(Topology.of(four_bar()))
    close = Candidate(four_bar(), topology, 1e-6, 1e-3, True, 0.30, 0.0, required_sin=0.34)
    clear = Candidate(four_bar(), topology, 1e-2, 1e-1, True, 0.40, 0.0, required_sin=0.34)
    assert sorted([close, clear], key=lambda c: c.rank_key) == [clear, close]
    assert sorted([replace_required(close), replace_required(clear)], key=lambda c: c.rank_key)[0].sum_sq == 1e-6


def replace_required(candidate):
    """``candidate`` asked for no angle at all."""
    from dataclasses import replace

    return replace(candidate, required_sin=0.0)


# ------------------------------------------------------------------------------ free timing


def test_timed_search_is_unchanged_by_free_timing():
    """The numbers of a seeded timed search as they were before free timing existed."""
    target, _ = unit_target(five_node())
    found = find_incumbents(target, 4, seed=1, rounds=1)
    assert found[0].sum_sq == pytest.approx(3.855211194370196e-06, rel=1e-9)
    assert found[0].rms_rel == pytest.approx(0.0005668047278656466, rel=1e-9)
    assert all(c.angles is None for c in found)


def test_bad_timing_raises_before_any_search():
    target, _ = unit_target(four_bar())
    topology = canonical_form(Topology.of(four_bar()))
    with pytest.raises(OptionsError, match="timing"):
        fit_topology(topology, target, timing="untimed")
    with pytest.raises(OptionsError, match="timing"):
        find_incumbents(target, 4, timing="loose", refine=lambda l, p: pytest.fail("searched"))


@pytest.mark.parametrize("substeps", [1, 3])
def test_grid_angles_are_ordered_within_a_turn(substeps):
    z = np.random.default_rng(0).normal(scale=3.0, size=(5, 7))
    z[:, -1] = 0.0
    theta, _ = grid_angles(z, substeps, False)
    assert theta.shape == (5, 7 * substeps) and np.all(theta[:, 0] == 0.0)
    assert np.all(np.diff(theta, axis=1) > 0.0) and np.all(theta[:, -1] < 2 * math.pi)
    samples = theta[:, ::substeps]
    assert np.allclose(grid_angles(logits(samples), substeps, False)[0], theta, atol=1e-12)


def test_arc_length_angles_follow_the_drawing():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [3.0, 0.0], [3.0, 1.0]])   # perimeter 3 + 1 + sqrt(10)
    perimeter = 4.0 + math.sqrt(10.0)
    assert np.allclose(arc_length_angles(square), 2 * math.pi * np.array([0.0, 1.0, 3.0, 4.0]) / perimeter)


def free_problem(linkage: Linkage, substeps: int, sin_weight: float) -> tuple[Problem, np.ndarray, np.ndarray,
                                                                              np.ndarray]:
    """A free-timing problem on ``linkage``'s curve at uneven angles and three aligned starts
    with random gap logits: the problem, the points, directions and orientations."""
    rng = np.random.default_rng(11)
    target, _ = normalize(simulate(linkage, np.sort(rng.uniform(0, 2 * math.pi, T))).end_effector_path)
    topology = canonical_form(Topology.of(linkage))
    problem = Problem(topology, target, crank_angles(T * substeps), substeps, 0.9, sin_weight, 0.5, (), 0.0, "free")
    x, direction, _ = aligned_starts(topology, target, 8, (1, -1), rng)
    x = x[np.isfinite(x).all(axis=1)][:3]
    z = rng.normal(scale=0.5, size=(len(x), T))
    z[:, -1] = 0.0
    return problem, np.concatenate([x, z], axis=1), direction[:len(x)], orientations(topology, x)


@pytest.mark.parametrize("substeps, sin_weight", [(1, 0.0), (2, 1.0)])
def test_free_timing_jacobian_matches_finite_differences(substeps, sin_weight):
    """The residuals' derivatives with respect to the gap logits (and the geometry), through the
    crank pin, the dyads and the singularity penalty, against central differences."""
    problem, x, direction, orientation = free_problem(five_node(), substeps, sin_weight)
    r, jac = residuals(problem, x, direction, orientation, True)
    assert np.isfinite(r).all() and jac.shape == (*r.shape, x.shape[1])
    if sin_weight:
        assert np.any(r[:, 2 * T:-problem.geometry] > 0.0)       # some singularity penalties active
    step = 1e-6
    for column in list(range(problem.geometry, x.shape[1])) + [0, 3, problem.geometry - 1]:
        up, down = x.copy(), x.copy()
        up[:, column] += step
        down[:, column] -= step
        numeric = (residuals(problem, up, direction, orientation)[0]
                   - residuals(problem, down, direction, orientation)[0]) / (2 * step)
        assert np.allclose(jac[:, :, column], numeric, rtol=1e-5, atol=1e-6), column


def hidden(n_nodes: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """A hidden random linkage's curve at uneven random crank angles, in user units off the
    origin, and those angles."""
    rng = np.random.default_rng(seed)
    linkage = random_linkage(n_nodes, rng)
    angles = np.sort(rng.uniform(0.0, 2 * math.pi, T))
    return 37.0 * simulate(linkage, angles).end_effector_path + np.array([120.0, -45.0]), angles


def test_free_timing_recovers_a_hidden_four_node_linkage_at_uneven_angles():
    user, _ = hidden(4, 2)
    target, norm = normalize(user)
    found = find_incumbents(target, 4, timing="free", seed=0)
    best = found[0]
    checked = match_timing(norm.linkage_to_user(best.linkage), user)
    assert best.assembles and checked.assembles and checked.rms_rel < 1e-4
    assert best.rms_rel == pytest.approx(match_timing(best.linkage, target).rms_rel, rel=1e-6, abs=1e-12)
    assert best.angles.shape == (T,) and np.all(np.diff(best.angles) >= 0.0)
    assert best.angles[-1] < best.angles[0] + 2 * math.pi
    assert [c.rank_key for c in found] == sorted(c.rank_key for c in found)


def test_free_timing_fits_keep_a_pinned_centre_and_rank_by_the_matched_error():
    user, _ = hidden(4, 3)
    target, norm = normalize(user)
    topology = canonical_form(Topology.of(four_bar()))
    pin = norm.to_user([0.1, -0.2])
    fits = fit_topology(topology, target, n_starts=4, rng=np.random.default_rng(0), timing="free",
                        constraints=[FixedCentre(*pin)], normalization=norm)
    assert fits and len(fits) <= 2
    for f in fits:
        assert np.allclose(f.linkage.motor.center, [0.1, -0.2], atol=1e-12)
        assert f.matched is not None and f.sum_sq == f.matched.sum_sq
        assert np.array_equal(f.angles, f.matched.angles) and np.all(np.diff(f.angles) >= 0.0)
    assert [f.cost for f in fits] == sorted(f.cost for f in fits)



def test_a_singular_normal_matrix_in_one_start_does_not_stop_the_batch():
    """A singular damped system in one start of the batch (which once raised LinAlgError for
    the whole batch, seen on a 450-point free-timing target) takes the least-norm step there,
    while the regular start gets its exact Levenberg-Marquardt step."""
    from linkage_micp.incumbent.least_squares import _step

    damped = np.array([[[1.0, 1.0], [1.0, 1.0]], [[2.0, 0.0], [0.0, 4.0]]])
    gradient = np.array([[[2.0], [2.0]], [[2.0], [2.0]]])
    with pytest.raises(np.linalg.LinAlgError):
        np.linalg.solve(damped, gradient)
    step = _step(damped, gradient)
    assert np.allclose(step[0, :, 0], [1.0, 1.0]) and np.allclose(step[1, :, 0], [1.0, 0.5])
    assert np.isnan(_step(np.full((1, 2, 2), np.nan), gradient[:1])).all()


def test_a_far_leader_just_before_the_exact_fit_is_not_refined():
    """On a four-bar target the 3-node topology's fit leads far from the target (rms_rel > 1e-3)
    and the four-bar's fit that follows is exact and ends the search: the far leader's
    refinement, which would only have cost the refinement's start-up, is skipped. On a target no
    topology traces exactly the same far leader is refined, as every new leader up to K = 6."""
    calls = []

    def counted(linkage, points):
        calls.append(linkage)
        return SimpleNamespace(linkage=linkage, success=False)

    target, _ = unit_target(four_bar())
    found = find_incumbents(target, 4, seed=0, rounds=1, refine=counted)
    assert found.stopped == "exact" and found[0].rms_rel <= 1e-10
    far = [c for c in found if c.topology.size == 3]
    assert far and far[0].rms_rel > 1e-3 and not far[0].refined
    assert calls == []
    t = np.linspace(0.0, 2 * math.pi, T, endpoint=False)
    ellipse, _ = normalize(np.column_stack([3.0 * np.cos(t), 1.2 * np.sin(t)]))
    find_incumbents(ellipse, 4, seed=0, rounds=1, refine=counted)
    assert calls, "a far leader followed by an inexact fit is refined"
