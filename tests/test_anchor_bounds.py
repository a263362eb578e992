"""Anchor bounds (the error of an end effector hung from a fixed node or the crank pin) and the
anchor cuts that carry them into the MICP."""

from __future__ import annotations

import math

import numpy as np
import pyomo.environ as pyo
import pytest

from linkage_micp.anchor_bounds import anchor_bounds, crank_pin_bound, fixed_anchor_bound, interval_fit
from linkage_micp.blocks.anchor import EndEffectorAnchorCuts
from linkage_micp.errors import OptionsError, TargetCurveError
from linkage_micp.extract import constraint_violations, set_start
from linkage_micp.kinematics import simulate
from linkage_micp.model import MICPOptions, build_model
from linkage_micp.references import compact_five_node, compact_four_bar, random_linkage
from linkage_micp.target import normalize

HAVE_HIGHS = pyo.SolverFactory("appsi_highs").available(exception_flag=False)


def unit(points) -> np.ndarray:
    return normalize(np.asarray(points, dtype=float))[0]


def circle_fit(target: np.ndarray, centres: np.ndarray, l_min: float, l_max: float) -> np.ndarray:
    """Best radius fit for each candidate centre, by brute force (the clipped mean radius)."""
    d = np.hypot(*(target[None] - centres[:, None]).transpose(2, 0, 1))
    radius = np.clip(d.mean(axis=1, keepdims=True), l_min, l_max)
    return ((d - radius) ** 2).sum(axis=1)


# -- interval_fit ---------------------------------------------------------------------------------


def test_interval_fit_is_the_exact_minimum_over_l():
    rng = np.random.default_rng(0)
    lo = rng.uniform(0, 1, (40, 7))
    hi = lo + rng.uniform(0, 0.3, (40, 7))
    grid = np.linspace(0.1, 2.0, 40001)
    brute = ((np.maximum(lo[:, None] - grid[None, :, None], 0) +
              np.maximum(grid[None, :, None] - hi[:, None], 0)) ** 2).sum(axis=2).min(axis=1)
    exact = interval_fit(lo, hi, 0.1, 2.0)
    assert np.all(exact <= brute + 1e-15) and np.all(brute - exact < 1e-6)


def test_interval_fit_zero_when_the_intervals_meet_and_infinite_for_empty_boxes():
    assert interval_fit([[0.2, 0.3]], [[0.5, 0.6]], 0.0, 1.0)[0] == 0.0
    # they meet at 0.35 only outside [l_min, l_max] = [0.5, 1]: l = 0.5 leaves 0.15 from [0.2, 0.35]
    assert interval_fit([[0.2, 0.3]], [[0.35, 0.6]], 0.5, 1.0)[0] == pytest.approx(0.15**2)
    assert interval_fit([[np.inf, 0.3]], [[np.inf, 0.6]], 0.0, 1.0)[0] == np.inf


# -- the two bounds ----------------------------------------------------------------------------


def test_a_circle_in_the_box_has_fixed_anchor_bound_zero():
    t = np.linspace(0, 2 * np.pi, 12, endpoint=False)
    target = np.column_stack([0.2 + 0.4 * np.cos(t), -0.1 + 0.4 * np.sin(t)])
    bound = fixed_anchor_bound(target, abs_tol=1e-9)
    assert bound.converged and bound.lower <= bound.upper < 1e-12


def test_an_arc_whose_centre_lies_outside_the_box_is_not_free():
    """A flat arc of radius 5 around (5, 0): a circle fits it exactly, but not one centred in
    [-B, B]^2; the bound is positive with B = 1.5 and zero with B = 6."""
    t = np.linspace(-0.1, 0.1, 10)
    target = np.column_stack([5 - 5 * np.cos(t), 5 * np.sin(t)])
    tight = fixed_anchor_bound(target, box=1.5, min_length=0.1)
    loose = fixed_anchor_bound(target, box=6.0, min_length=0.1, abs_tol=1e-9)
    assert tight.lower > 1e-4 and loose.lower < 1e-9


def test_fixed_anchor_bound_is_below_every_circle_and_near_the_best():
    target = unit(simulate(compact_five_node(), 10).end_effector_path)
    bound = fixed_anchor_bound(target, box=1.5, min_length=0.1, rel_tol=1e-3)
    g = np.linspace(-1.5, 1.5, 301)
    centres = np.stack(np.meshgrid(g, g), -1).reshape(-1, 2)
    best_on_grid = circle_fit(target, centres, 0.1, 2 * math.sqrt(2) * 1.5).min()
    assert bound.converged
    assert bound.lower <= bound.upper <= best_on_grid + 1e-12
    assert bound.lower >= (bound.upper / (1 + 1e-3) - 1e-9) * (1 - 1e-9)
    assert best_on_grid - bound.lower < 0.01 * best_on_grid       # the grid is 0.01 apart


def test_crank_pin_bound_is_zero_when_the_end_effector_hangs_from_the_crank_pin():
    """The four-bar's coupler point and the five-node linkage's end effector both hang from the
    crank pin: a crank exists at error 0, found at once."""
    for linkage in (compact_four_bar(), compact_five_node()):
        bound = crank_pin_bound(unit(simulate(linkage, 10).end_effector_path), abs_tol=1e-8)
        assert bound.converged and bound.lower == 0.0 and bound.upper < 1e-8 and bound.boxes < 100


def test_crank_pin_bound_is_below_an_attained_crank_on_random_points():
    rng = np.random.default_rng(3)
    target = rng.uniform(-0.5, 0.5, (7, 2))
    bound = crank_pin_bound(target, rel_tol=1.0, abs_tol=1e-6)
    assert bound.converged and 0 < bound.lower <= bound.upper <= 2 * (bound.lower + 1e-6) * (1 + 1e-9)
    # every crank (centre, radius, phase, direction) and distance has at least the bound
    steps = 2 * np.pi * np.arange(7) / 7
    for _ in range(2000):
        c, r, phi, g = rng.uniform(-1.5, 1.5, 2), rng.uniform(0.1, 1.5), rng.uniform(0, 2 * np.pi), rng.choice([-1, 1])
        pins = c + r * np.column_stack([np.cos(phi + g * steps), np.sin(phi + g * steps)])
        d = np.hypot(*(target - pins).T)
        assert ((d - max(d.mean(), 0.1)) ** 2).sum() >= bound.lower


def test_a_time_cap_keeps_a_valid_weaker_bound():
    rng = np.random.default_rng(3)
    target = rng.uniform(-0.5, 0.5, (7, 2))
    full = crank_pin_bound(target, rel_tol=1.0, abs_tol=1e-6)
    capped = crank_pin_bound(target, rel_tol=1.0, abs_tol=1e-6, time_limit=0.2)
    assert not capped.converged and capped.seconds < 5.0
    assert 0 <= capped.lower <= full.upper and capped.lower <= capped.upper


def test_bad_targets_and_options_are_named():
    with pytest.raises(TargetCurveError, match="T >= 4"):
        fixed_anchor_bound(np.eye(3, 2))
    with pytest.raises(TargetCurveError, match="finite"):
        crank_pin_bound(np.array([[0.0, 0.0], [np.nan, 1.0], [1.0, 1.0], [1.0, 0.0]]))
    with pytest.raises(OptionsError, match="min_length"):
        fixed_anchor_bound(np.eye(4, 2), box=1.0, min_length=5.0)
    with pytest.raises(OptionsError, match="anchor_cuts"):
        MICPOptions(anchor_cuts="some")


def test_anchor_bounds_are_cached_and_the_crank_pin_is_optional():
    target = unit(simulate(compact_four_bar(), 8).end_effector_path)
    first = anchor_bounds(target)
    assert anchor_bounds(target) is first and first.crank_pin is None
    assert anchor_bounds(target, crank_pin=True).crank_pin.lower == 0.0


def test_a_time_limited_anchor_bound_is_valid_weaker_and_not_cached():
    """The path of a random four-bar, whose circle fit is far from 0: cut off at once (the
    build's deadline passed), the search keeps a valid bound below the converged one, and a
    later build with time gets the full bound."""
    target = unit(simulate(random_linkage(4, np.random.default_rng([4, 2])), 10).end_effector_path)
    cut = anchor_bounds(target, time_limit=0.0)
    full = anchor_bounds(target)
    assert not cut.fixed.converged and full.fixed.converged and anchor_bounds(target) is full
    assert 0.0 <= cut.fixed.lower <= full.fixed.lower <= full.fixed.upper
    assert full.fixed.lower >= full.fixed.upper / 1.02 * (1 - 1e-9) - 1e-9   # FIXED_REL_TOL, ABS_TOL


# -- the cuts ----------------------------------------------------------------------------------


def cut_model(fixed_anchor: float, crank_pin: float, counted: bool = False) -> pyo.ConcreteModel:
    """End effector 3 with candidate parents 0 (the motor), 1 and 2; all four nodes used (and
    counted by the cuts when ``counted``), none fixed, ``fit`` 0."""
    m = pyo.ConcreteModel()
    m.C = pyo.Var([(3, 0), (3, 1), (3, 2)], bounds=(0, 1), initialize=0)
    m.F = pyo.Var(range(4), bounds=(0, 1), initialize=0)
    m.U = pyo.Var(range(4), bounds=(0, 1), initialize=1)
    m.fit = pyo.Var(bounds=(0, 10), initialize=0.0)
    m.anchor = EndEffectorAnchorCuts(fit=m.fit, connection=m.C, fixed=m.F, used=m.U if counted else None,
                                     node=3, fixed_anchor=fixed_anchor, crank_pin=crank_pin)
    return m


def violated(m: pyo.ConcreteModel) -> list[str]:
    return [name for name, _ in constraint_violations(m.anchor)]


def test_cuts_bind_only_the_chosen_anchor():
    m = cut_model(fixed_anchor=0.2, crank_pin=0.05)
    m.fit.set_value(0.01)
    assert not violated(m)
    m.C[3, 1].set_value(1)                        # hung from node 1, movable: no bound
    assert not violated(m)
    m.F[1].set_value(1)                           # node 1 fixed: the circle bound
    assert violated(m) == ["anchor.fixed_parent[1]"]
    m.fit.set_value(0.2)
    assert not violated(m)
    m.C[3, 0].set_value(1)
    m.fit.set_value(0.04)                         # hung from the crank pin too: both bounds
    assert set(violated(m)) == {"anchor.fixed_parent[1]", "anchor.crank_pin_parent"}


def test_count_cuts_bind_linkages_of_three_and_four_nodes():
    m = cut_model(fixed_anchor=0.2, crank_pin=0.3, counted=True)
    assert violated(m) == ["anchor.count[4]"]     # 4 nodes: fit >= min(0.2 / 2, 0.3) = 0.1
    m.fit.set_value(0.1)
    assert not violated(m)
    m.U[2].set_value(0)                           # 3 nodes: the circle bound, and 2 * 0.1 from count[4]
    assert set(violated(m)) == {"anchor.count[3]", "anchor.count[4]"}
    m.fit.set_value(0.2)
    assert not violated(m)
    m.U[2].set_value(0.5)                         # a fractional count pays in proportion
    m.fit.set_value(0.12)                         # count[3]: 0.2 * 0.5, count[4]: 0.1 * 1.5
    assert violated(m) == ["anchor.count[4]"]
    m.fit.set_value(0.15)
    assert not violated(m)


def test_a_zero_bound_adds_no_constraint_and_a_bad_node_is_refused():
    m = cut_model(fixed_anchor=0.0, crank_pin=0.0)
    assert sum(1 for _ in m.component_data_objects(pyo.Constraint)) == 0
    m2 = pyo.ConcreteModel()
    m2.C = pyo.Var([(3, 0)])
    m2.F = pyo.Var(range(4))
    m2.fit = pyo.Var()
    with pytest.raises(OptionsError, match="node"):
        m2.anchor = EndEffectorAnchorCuts(fit=m2.fit, connection=m2.C, fixed=m2.F, node=5)


def test_the_true_linkages_stay_feasible_with_the_cuts():
    for linkage, K, T in ((compact_four_bar(), 4, 8), (compact_five_node(), 5, 10)):
        for cuts in ("fixed", "all"):
            m = build_model(simulate(linkage, T).end_effector_path, MICPOptions(max_nodes=K, anchor_cuts=cuts))
            assert m.anchor_bounds.fixed.lower > 0.05
            assert set_start(m, linkage)


@pytest.mark.skipif(not HAVE_HIGHS, reason="HiGHS is not installed")
def test_three_node_models_are_bounded_by_the_circle_fit():
    """K = 3: every linkage is motor, fixed pivot and an end effector on a circle. Without the
    cuts the relaxation's bound stays near the node cost; with them it starts at the circle fit
    (10 s each, a time limit: only the bounds are compared)."""
    from linkage_micp.solve import solve
    target = simulate(compact_five_node(), 8).end_effector_path
    bounds = {}
    for cuts in ("fixed", "none"):
        m = build_model(target, MICPOptions(max_nodes=3, anchor_cuts=cuts))
        result = solve(m, "highs", time_limit=10)
        bounds[cuts] = result.bound
    w = MICPOptions().weight
    circle = anchor_bounds(unit(target)).fixed.lower
    assert bounds["fixed"] >= (3 * w + circle) * (1 - 1e-3)
    assert bounds["none"] < 3 * w + 0.5 * circle
