"""The assembled MICP (Eq. MICP): options, structure, user extensions and solves on a
four-bar target with a MIP start."""

from __future__ import annotations

import pickle

import numpy as np
import pyomo.environ as pyo
import pytest

from linkage_micp.blocks.rod_length import RodLengthSectorsData
from linkage_micp.errors import OptionsError, TargetCurveError
from linkage_micp.extract import constraint_violations, extract_linkage, set_start
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.model import MICPOptions, build_model, model_statistics
from linkage_micp.references import compact_four_bar
from linkage_micp.topology import Topology

HAVE = {name: pyo.SolverFactory(plugin).available(exception_flag=False)
        for name, plugin in (("highs", "appsi_highs"), ("scip", "scip_direct"))}


def four_bar_target(T: int) -> np.ndarray:
    return simulate(compact_four_bar(), T).end_effector_path


# -- options -----------------------------------------------------------------------------------


@pytest.mark.parametrize("change, option", [
    ({"max_nodes": 2}, "max_nodes"), ({"pieces": 1}, "pieces"), ({"box": 0.0}, "box"),
    ({"box": -1.0}, "box"), ({"sectors": 2}, "sectors"), ({"sos": "sos3"}, "sos"),
    ({"quadratic": "cubic"}, "quadratic"), ({"weight": -1.0}, "weight"),
    ({"sector_epsilon": 3.0}, "sector_epsilon"), ({"kinds": {0: "fixed"}}, "kinds"),
    ({"parents": {2: (1, 1)}}, "parents"), ({"min_length": 5.0}, "min_length"),
    ({"length_relaxation": "exact"}, "length_relaxation"), ({"length_sectors": 1}, "length_sectors"),
    ({"length_facets": 3}, "length_facets"),
])
def test_impossible_options_name_the_option(change, option):
    with pytest.raises(OptionsError, match=option):
        MICPOptions(**change)


def test_target_and_box_are_checked():
    with pytest.raises(TargetCurveError, match="T >= 4"):
        build_model(four_bar_target(3))
    with pytest.raises(OptionsError, match="box"):
        build_model(four_bar_target(6), MICPOptions(box=0.4))


def test_topology_option_pins_the_binaries():
    topo = Topology.of(compact_four_bar())
    options = MICPOptions(max_nodes=5, topology=topo)
    assert options.kinds == {0: "motor", 1: "fixed", 2: "movable", 3: "unused", 4: "movable"}
    assert options.parents == {2: (0, 1), 4: (0, 2)}
    assert options.replace(weight=0.01).kinds == options.kinds
    assert options.replace(topology=None).kinds == {}
    m = build_model(four_bar_target(6), options)
    assert m.state.U[3].fixed and m.state.U[3].value == 0
    assert m.connectivity.P[4, 1, 2].fixed and m.connectivity.P[4, 1, 2].value == 1
    free = model_statistics(build_model(four_bar_target(6), MICPOptions(max_nodes=5)))
    assert model_statistics(m)["binaries"] < free["binaries"]
    bad = Topology(kinds=("fixed", "motor", "movable"), parents=(None, None, (0, 1)), end_effector=2)
    with pytest.raises(OptionsError, match="topology"):
        MICPOptions(topology=bad)


# -- structure ---------------------------------------------------------------------------------


def test_model_structure_and_statistics():
    target = four_bar_target(6)
    m = build_model(target, MICPOptions(max_nodes=4))
    assert set(m.handles) == {"mechanism", "state", "connectivity", "influence", "drive", "rods", "lengths",
                              "crank", "crank_length", "orientation", "sectors", "objective", "anchor"}
    assert "anchor" not in build_model(target, MICPOptions(max_nodes=4, anchor_cuts="none")).handles
    assert m.target_unit.shape == (6, 2)
    assert np.allclose(m.normalization.to_user(m.target_unit), target)
    stats = model_statistics(m)
    assert stats["binaries"] > 100 and stats["continuous"] > 100 and stats["sos"] == 0
    plain = model_statistics(build_model(target, MICPOptions(max_nodes=4, symmetry_breaking=False)))
    assert plain["binaries"] > stats["binaries"]
    again = pickle.loads(pickle.dumps(m))
    assert model_statistics(again) == stats
    pwl = build_model(target, MICPOptions(max_nodes=4, length_relaxation="pwl"))
    assert {"min_length", "crank_min_length"} <= set(pwl.handles) and "crank_length" not in pwl.handles
    base = model_statistics(pwl)
    native = model_statistics(build_model(target, MICPOptions(max_nodes=4, sos="native", length_relaxation="pwl")))
    assert native["sos"] > 0 and native["binaries"] < base["binaries"]
    every = model_statistics(build_model(target, MICPOptions(max_nodes=4, motor_square_sample0=False,
                                                             length_relaxation="pwl")))
    assert every["binaries"] > base["binaries"]


def test_sector_lengths_share_the_sector_binaries_of_the_first_rod():
    """(K, T) = (4, 6): 2 movable nodes x 6 samples; M_L = 16 refines the M = 8 sectors of the
    first rod with 1 binary and gives the second rod 5; the crank radius 5 more; no PWL binaries."""
    target = four_bar_target(6)
    m = build_model(target, MICPOptions(max_nodes=4, length_sectors=16))
    first, second = m.lengths[2, 0].rod, m.lengths[2, 1].rod
    assert isinstance(first, RodLengthSectorsData) and first.refine == 2 and first.sign == -1
    assert first.coarse[3] is m.sectors[2, 3].cone.choice and second.coarse is None
    assert (first.n_binaries, second.n_binaries, m.crank_length.n_binaries) == (6, 30, 5)
    assert not m.crank.squares.active
    stats = model_statistics(m)
    assert stats["binaries"] == model_statistics(build_model(target, MICPOptions(max_nodes=4, length_sectors=8)))[
        "binaries"] + 2 * 6 + 2 * 6 + 1
    assert MICPOptions().length_sector_pairs == 16 and MICPOptions(sectors=12).length_sector_pairs == 24
    assert MICPOptions().replace(sectors=9).length_sector_pairs == 18
    assert MICPOptions(length_sectors=5).length_sector_pairs == 5
    odd = build_model(target, MICPOptions(max_nodes=4, length_sectors=12))   # not a multiple of 8
    assert odd.lengths[2, 0].rod.coarse is None and odd.lengths[2, 0].rod.n_binaries == 6 * 5


def test_true_mechanism_is_a_feasible_point_of_every_variant():
    linkage = compact_four_bar()
    for options in (MICPOptions(), MICPOptions(quadratic="conic", sos="native"),
                    MICPOptions(length_sectors=8), MICPOptions(length_sectors=12, length_facets=16),
                    MICPOptions(length_relaxation="pwl"),
                    MICPOptions(length_relaxation="pwl", quadratic="conic", sos="native"),
                    MICPOptions(length_relaxation="pwl", per_sample_lengths=False, motor_square_sample0=False),
                    MICPOptions(max_nodes=5, symmetry_breaking=False)):
        m = build_model(four_bar_target(6), options)
        assert set_start(m, linkage), (options, constraint_violations(m)[:3])


# -- solves ------------------------------------------------------------------------------------


def solve_or_skip(solver: str):
    if not HAVE[solver]:
        pytest.skip(f"{solver} is not installed")
    from linkage_micp.solve import solve
    return solve


@pytest.mark.parametrize("solver", ["highs", "scip"])
def test_user_constraint_on_the_crank_centre_is_respected(solver):
    solve = solve_or_skip(solver)
    options = MICPOptions(topology=Topology.of(compact_four_bar()))   # a small subproblem
    m = build_model(four_bar_target(6), options)
    assert set_start(m, compact_four_bar())
    centre = m.crank.c[0].value
    m.centre_right = pyo.Constraint(expr=m.crank.c[0] >= centre + 0.05)   # normalized units
    assert not set_start(m, compact_four_bar())          # the true mechanism is cut off now
    result = solve(m, solver, time_limit=6, warmstart=True)
    assert result.ok
    assert m.crank.c[0].value >= centre + 0.05 - 1e-6
    assert not constraint_violations(m, tol=1e-4)


@pytest.mark.parametrize("solver", ["highs", "scip"])
def test_fixed_topology_subproblem_recovers_the_four_bar(solver):
    solve = solve_or_skip(solver)
    target = four_bar_target(6)
    options = MICPOptions(topology=Topology.of(compact_four_bar()),
                          quadratic="conic" if solver == "scip" else "outer")
    m = build_model(target, options)
    assert set_start(m, compact_four_bar())
    result = solve(m, solver, time_limit=60, warmstart=True)
    assert result.ok and result.objective <= 4e-3 + 1e-6 and result.bound <= result.objective + 1e-9
    linkage = extract_linkage(m)
    assert [n.kind for n in linkage.nodes] == ["motor", "fixed", "movable", "movable"]
    assert trajectory_error(linkage, target).assembles


@pytest.mark.slow
@pytest.mark.parametrize("solver", ["highs", "scip"])
def test_four_bar_target_proven_optimal_with_sector_lengths(solver):
    """The judged case (K, T, S) = (4, 8, 5) with the default "sector" lengths (S is unused):
    both solvers prove the optimum from the true mechanism's start and the extracted linkage is
    a four-bar that assembles over the cycle with exact relative RMS error under 5 %.
    Measured: HiGHS 7 s, SCIP 24 s (quadratic "outer"; with "conic" SCIP had not closed the gap
    after 120 s)."""
    solve = solve_or_skip(solver)
    target = four_bar_target(8)
    options = MICPOptions(max_nodes=4, pieces=5, quadratic="outer", sos="log")
    m = build_model(target, options)
    assert set_start(m, compact_four_bar())
    result = solve(m, solver, time_limit=300, warmstart=True)
    assert result.status == "optimal", result.message
    linkage = extract_linkage(m)
    exact = trajectory_error(linkage, target)
    assert len(linkage.nodes) == 4 and exact.assembles and exact.rms_rel < 0.05


@pytest.mark.slow
@pytest.mark.parametrize("solver, T, S", [("highs", 8, 17), ("scip", 6, 9)])
def test_four_bar_target_proven_optimal_with_pwl_lengths(solver, T, S):
    """Measured: HiGHS (4, 8, 17) 10 s, SCIP (4, 6, 9) 6 s to the proven optimum, a four-bar
    within 2% relative RMS error under exact kinematics."""
    solve = solve_or_skip(solver)
    target = four_bar_target(T)
    options = MICPOptions(max_nodes=4, pieces=S, quadratic="conic" if solver == "scip" else "outer",
                          length_relaxation="pwl")
    m = build_model(target, options)
    assert set_start(m, compact_four_bar())
    result = solve(m, solver, time_limit=300, warmstart=True)
    assert result.status == "optimal"
    linkage = extract_linkage(m)
    exact = trajectory_error(linkage, target)
    assert len(linkage.nodes) == 4 and exact.assembles and exact.rms_rel < 0.05


@pytest.mark.slow
def test_too_few_pieces_prefer_a_three_node_mechanism_that_locks():
    """The measured failure of S = 5 without the anchor cuts (HiGHS, about 9 s): the proven
    optimum of the MICP has 3 nodes, and under exact kinematics it does not follow the four-bar's
    curve. With the anchor cuts (the default) that 3-node 'mechanism' is gone: no end effector
    hung from a fixed node fits a curve that is no circle, and the four-bar is proven at once."""
    solve = solve_or_skip("highs")
    target = four_bar_target(8)
    for cuts in ("none", "fixed"):
        m = build_model(target, MICPOptions(max_nodes=4, pieces=5, length_relaxation="pwl", anchor_cuts=cuts))
        assert set_start(m, compact_four_bar())
        result = solve(m, "highs", time_limit=300, warmstart=True)
        assert result.status == "optimal"
        linkage = extract_linkage(m)
        exact = trajectory_error(linkage, target)
        if cuts == "none":
            assert result.objective < 4 * m.micp_options.weight
            assert len(linkage.nodes) == 3 and not (exact.assembles and exact.rms_rel < 0.05)
        else:
            assert len(linkage.nodes) == 4 and exact.assembles and exact.rms_rel < 1e-6


@pytest.mark.slow
def test_log_and_native_encodings_hold_the_same_optimum_with_scip():
    """PWL lengths, (K, T, S) = (4, 6, 9). Log: proven optimal from the MIP start. Native SOS2:
    SCIP accepts the same start as it is, but its bound lags (measured: gap still open after
    240 s), so only the incumbent and a valid bound are asserted."""
    solve = solve_or_skip("scip")
    target = four_bar_target(6)
    results = {}
    for sos, limit in (("log", 120), ("native", 30)):
        m = build_model(target, MICPOptions(max_nodes=4, quadratic="conic", sos=sos, length_relaxation="pwl"))
        assert set_start(m, compact_four_bar())
        results[sos] = solve(m, "scip", time_limit=limit, warmstart=True)
        assert results[sos].start_accepted, (sos, results[sos].message)
    assert results["log"].status == "optimal", results["log"].message
    native = results["native"]
    assert native.ok and native.objective == pytest.approx(results["log"].objective, abs=1e-4)
    assert native.bound <= native.objective + 1e-9


@pytest.mark.slow
@pytest.mark.parametrize("pieces", [5, 9])
def test_log_and_native_encodings_prove_the_same_optimum_with_scip_on_a_fixed_topology(pieces):
    """PWL lengths with the four-bar's topology pinned: SCIP proves both encodings optimal at the
    same value (measured: native 4.7-5.3 s, log 0.4 s). Over all topologies native SOS2 does
    not close in 90 s where log proves in 5 s (the test above)."""
    solve = solve_or_skip("scip")
    target = four_bar_target(6)
    optimum = {}
    for sos in ("native", "log"):
        m = build_model(target, MICPOptions(max_nodes=4, quadratic="conic", sos=sos, length_relaxation="pwl",
                                            pieces=pieces, topology=Topology.of(compact_four_bar())))
        assert set_start(m, compact_four_bar())
        result = solve(m, "scip", time_limit=60, warmstart=True)
        assert result.status == "optimal", (sos, result.message)
        optimum[sos] = result.objective
    # equal to SCIP's absolute tolerances (objective ~4e-4: native stops at the start's 4e-4)
    assert optimum["native"] == pytest.approx(optimum["log"], abs=2e-7)


def test_a_build_past_its_deadline_stops_with_a_budget_error():
    import time

    from linkage_micp.errors import BudgetExceeded

    target = four_bar_target(8)
    with pytest.raises(BudgetExceeded, match=r"\(K, T\) = \(4, 8\).*give more time"):
        build_model(target, MICPOptions(max_nodes=4), deadline=time.perf_counter())
    assert build_model(target, MICPOptions(max_nodes=4), deadline=time.perf_counter() + 600).handles


# -- free timing (docs/timing.md) ----------------------------------------------------------------


def uneven_angles(T: int, seed: int) -> np.ndarray:
    return 0.4 + np.sort(np.random.default_rng(seed).uniform(0.0, 2 * np.pi - 1e-3, T))


def test_free_timing_replaces_the_rotation_by_the_crank_order():
    target = four_bar_target(6)
    timed, free = (build_model(target, MICPOptions(timing=t)) for t in ("timed", "free"))
    assert timed.crank.component("ccw_upper") is not None and timed.component("crank_order") is None
    assert free.crank.component("ccw_upper") is None and free.crank_order.samples == list(range(6))
    assert free.crank_length.samples == list(range(6)) and timed.crank_length.samples == [0]
    assert "crank_order" in free.handles
    # the crank's sector choice at 5 more samples (5 binaries each), the wrapping step (3)
    assert model_statistics(free)["binaries"] == model_statistics(timed)["binaries"] + 5 * 5 + 3
    with pytest.raises(OptionsError, match="length_relaxation='sector'"):
        MICPOptions(timing="free", length_relaxation="pwl")
    with pytest.raises(OptionsError, match="option 'timing'"):
        MICPOptions(timing="loose")
    with pytest.raises(OptionsError, match="anchor_cuts='fixed'"):
        MICPOptions(timing="free", anchor_cuts="all")


def test_a_linkage_at_uneven_ordered_angles_is_feasible_only_with_free_timing():
    linkage, angles = compact_four_bar(), uneven_angles(6, 1)
    target = simulate(linkage, angles).end_effector_path
    free = build_model(target, MICPOptions(timing="free"))
    assert set_start(free, linkage, angles), constraint_violations(free)[:3]
    assert pyo.value(free.objective.fit) < 1e-9
    assert not set_start(build_model(target, MICPOptions()), linkage, angles)
    swapped = angles[[0, 1, 4, 3, 2, 5]]
    assert not set_start(free, linkage, swapped)
    assert any(name.startswith("crank_order.") for name, _ in constraint_violations(free))


def test_free_timing_model_with_highs_bounds_the_untimed_fit():
    solve = solve_or_skip("highs")
    linkage, angles = compact_four_bar(), uneven_angles(6, 2)
    target = simulate(linkage, angles).end_effector_path
    m = build_model(target, MICPOptions(timing="free", topology=Topology.of(linkage)))
    assert set_start(m, linkage, angles)
    start = pyo.value(m.objective.obj)                  # the exact fit: node costs only
    result = solve(m, "highs", time_limit=30, warmstart=True)
    assert result.ok and result.bound <= result.objective + 1e-9 <= start + 1e-6
    assert not constraint_violations(m, tol=1e-4)


def test_a_build_past_its_deadline_inside_a_block_raises_without_pyomo_logging_an_error(monkeypatch, caplog):
    """The deadline checked inside a per-sample block (a Pyomo rule) raises BudgetExceeded to the
    caller, and Pyomo's "Constructing component ... failed" ERROR line is not printed."""
    import linkage_micp.model as model_module
    from linkage_micp.references import four_bar
    from linkage_micp.errors import BudgetExceeded

    def late_in_the_sectors(m, stage):
        if stage.startswith("sectors of node"):
            raise BudgetExceeded(f"build_model: stopped at {stage}")

    monkeypatch.setattr(model_module, "_on_time", late_in_the_sectors)
    with pytest.raises(BudgetExceeded, match="sectors of node"):
        model_module.build_model(simulate(four_bar(), 8).end_effector_path, MICPOptions(max_nodes=4, pieces=5))
    assert not [r for r in caplog.records if "Constructing component" in r.getMessage()]
