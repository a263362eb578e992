"""The solver layer: statuses, bounds, history, MIP starts, watchdog, with real HiGHS and SCIP."""

import importlib.util
import inspect
import io
import itertools
import math
import pickle
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pyomo.environ as pyo
import pytest

from linkage_micp.errors import OptionsError, SolverUnavailableError
from linkage_micp.solvers import BACKENDS, Backend, Reporter
from linkage_micp.solve import SolveResult, solve

solve_mod = importlib.import_module("linkage_micp.solve")   # the module; linkage_micp.solve is the function

HAS = {name: importlib.util.find_spec(mod) is not None for name, mod in solve_mod.SOLVER_MODULES.items()}
BOTH = [
    pytest.param(s, marks=pytest.mark.skipif(not HAS[s], reason=f"{s} not installed"))
    for s in ("highs", "scip")
]
needs_highs = pytest.mark.skipif(not HAS["highs"], reason="highspy not installed")
needs_scip = pytest.mark.skipif(not HAS["scip"], reason="pyscipopt not installed")

WEIGHTS = [23, 31, 29, 44, 53, 38, 63, 85, 89, 82, 17, 41]
VALUES = [92, 57, 49, 68, 60, 43, 67, 84, 87, 72, 21, 50]
CAPACITY = 165


def knapsack() -> pyo.ConcreteModel:
    """Maximization knapsack with a fixed variable in its constraint."""
    m = pyo.ConcreteModel()
    m.I = pyo.RangeSet(0, len(WEIGHTS) - 1)
    m.x = pyo.Var(m.I, within=pyo.Binary)
    m.spare = pyo.Var(bounds=(0, 100))
    m.spare.fix(10)
    m.cap = pyo.Constraint(expr=sum(WEIGHTS[i] * m.x[i] for i in m.I) + m.spare <= CAPACITY + 10)
    m.o = pyo.Objective(expr=sum(VALUES[i] * m.x[i] for i in m.I), sense=pyo.maximize)
    return m


def knapsack_optimum() -> int:
    """Brute-force optimum of `knapsack()`."""
    best = 0
    for pick in itertools.product((0, 1), repeat=len(WEIGHTS)):
        if np.dot(pick, WEIGHTS) <= CAPACITY:
            best = max(best, int(np.dot(pick, VALUES)))
    return best


COVER_SETS = [(0, 1, 2), (2, 3), (3, 4, 5), (0, 5), (1, 4), (4, 5, 6), (6, 0), (2, 6)]
COVER_COST = [5, 3, 6, 3, 2, 5, 3, 3]


def set_cover() -> pyo.ConcreteModel:
    """Minimization set cover over elements 0..6 with an objective constant."""
    m = pyo.ConcreteModel()
    m.S = pyo.RangeSet(0, len(COVER_SETS) - 1)
    m.E = pyo.RangeSet(0, 6)
    m.y = pyo.Var(m.S, within=pyo.Binary)
    m.cover = pyo.Constraint(m.E, rule=lambda m, e: sum(m.y[s] for s in m.S if e in COVER_SETS[s]) >= 1)
    m.o = pyo.Objective(expr=sum(COVER_COST[s] * m.y[s] for s in m.S) + 1.5)
    return m


def set_cover_optimum() -> float:
    """Brute-force optimum of `set_cover()`."""
    best = math.inf
    for pick in itertools.product((0, 1), repeat=len(COVER_SETS)):
        covered = {e for s, p in enumerate(pick) if p for e in COVER_SETS[s]}
        if covered == set(range(7)):
            best = min(best, float(np.dot(pick, COVER_COST)))
    return best + 1.5


def market_split(slack: bool) -> pyo.ConcreteModel:
    """Cornuejols-Dawande market split, 4 x 30: hard for branch and bound.

    With slack variables (minimize total slack) incumbents come at once but the bound stays at 0;
    without them the equalities have (almost surely) no solution that a solver finds in seconds.
    """
    a = np.random.default_rng(0).integers(0, 100, (4, 30))
    m = pyo.ConcreteModel()
    m.I = pyo.RangeSet(0, 3)
    m.J = pyo.RangeSet(0, 29)
    m.x = pyo.Var(m.J, within=pyo.Binary)
    rows = [sum(int(a[i, j]) * m.x[j] for j in m.J) for i in m.I]
    rhs = [int(a[i].sum() // 2) for i in m.I]
    if slack:
        m.sp = pyo.Var(m.I, bounds=(0, None))
        m.sm = pyo.Var(m.I, bounds=(0, None))
        m.c = pyo.Constraint(m.I, rule=lambda m, i: rows[i] + m.sp[i] - m.sm[i] == rhs[i])
        m.o = pyo.Objective(expr=sum(m.sp[i] + m.sm[i] for i in m.I))
    else:
        m.c = pyo.Constraint(m.I, rule=lambda m, i: rows[i] == rhs[i])
        m.o = pyo.Objective(expr=sum(m.x[j] for j in m.J))
    return m


def quadratic_sos(sense=pyo.minimize, sos: bool = True) -> pyo.ConcreteModel:
    """A binding convex quadratic constraint and an SOS1 set (minimum 4 - 2*sqrt(6), maximum 4)."""
    m = pyo.ConcreteModel()
    m.I = pyo.RangeSet(3)
    m.x = pyo.Var(m.I, bounds=(0, 4))
    m.x[3].setub(1)
    m.y = pyo.Var(within=pyo.Binary)
    m.z = pyo.Var(within=pyo.Integers, bounds=(-3, 3))
    m.c = pyo.Constraint(expr=m.x[1] ** 2 + m.x[2] ** 2 <= 4 * m.y + 2)
    m.c2 = pyo.Constraint(expr=m.x[1] + m.z >= 1)
    if sos:
        m.s = pyo.SOSConstraint(var=m.x, sos=1)
    m.o = pyo.Objective(expr=-m.x[1] - 2 * m.x[2] - m.x[3] + m.y + 3, sense=sense)
    return m


def assert_history(result: SolveResult, minimize: bool) -> None:
    """History times are nondecreasing, objectives improve and bounds tighten."""
    times = [t for t, _, _ in result.history]
    assert times == sorted(times)
    objectives = [o for _, o, _ in result.history if o is not None]
    bounds = [b for _, _, b in result.history if b is not None]
    assert objectives == sorted(objectives, reverse=minimize)
    assert bounds == sorted(bounds, reverse=not minimize)
    if result.ok:
        assert objectives[-1] == pytest.approx(result.objective)


@pytest.mark.parametrize("solver", BOTH)
def test_known_maximization_milp_is_optimal_and_loaded(solver):
    m = knapsack()
    result = solve(m, solver, time_limit=20)
    best = knapsack_optimum()
    assert result.status == "optimal" and result.ok and result.solver == solver
    assert result.objective == pytest.approx(best)
    assert pyo.value(m.o) == pytest.approx(best)
    assert result.bound >= best - 1e-6 and result.gap <= 1e-4
    assert sum(WEIGHTS[i] * round(pyo.value(m.x[i])) for i in m.I) <= CAPACITY
    assert m.spare.fixed and pyo.value(m.spare) == 10
    assert result.start_accepted is None and result.history
    assert_history(result, minimize=False)


@pytest.mark.parametrize("solver", BOTH)
def test_known_minimization_milp_with_constant_is_optimal(solver):
    m = set_cover()
    result = solve(m, solver, time_limit=20)
    assert result.status == "optimal"
    assert result.objective == pytest.approx(set_cover_optimum())
    assert pyo.value(m.o) == pytest.approx(result.objective)
    assert result.bound <= result.objective + 1e-6
    assert_history(result, minimize=True)


@pytest.mark.parametrize("solver", BOTH)
def test_linear_program_bound_equals_objective(solver):
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(0, None))
    m.c = pyo.Constraint(expr=m.x >= 1.5)
    m.o = pyo.Objective(expr=2 * m.x + 1)
    result = solve(m, solver, time_limit=10)
    assert result.status == "optimal" and result.objective == pytest.approx(4.0)
    assert result.bound == pytest.approx(4.0) and pyo.value(m.x) == pytest.approx(1.5)


@pytest.mark.parametrize("solver", BOTH)
def test_infeasible_integer_model_is_a_status(solver):
    m = pyo.ConcreteModel()
    m.x = pyo.Var(within=pyo.Integers, bounds=(0, 10))
    m.y = pyo.Var(within=pyo.Integers, bounds=(0, 10))
    m.c = pyo.Constraint(expr=2 * m.x + 2 * m.y == 3)
    m.o = pyo.Objective(expr=m.x)
    result = solve(m, solver, time_limit=10)
    assert result.status == "infeasible" and not result.ok
    assert result.objective is None and result.gap == math.inf
    assert m.x.value is None


@pytest.mark.parametrize("solver", BOTH)
def test_unbounded_model_is_a_status(solver):
    m = pyo.ConcreteModel()
    m.x = pyo.Var(within=pyo.NonNegativeIntegers)
    m.y = pyo.Var(bounds=(0, None))
    m.c = pyo.Constraint(expr=m.x - m.y <= 1.5)
    m.o = pyo.Objective(expr=-m.x - m.y)
    assert solve(m, solver, time_limit=10).status == "unbounded"


@pytest.mark.parametrize("solver", BOTH)
def test_time_limit_returns_incumbent_and_gap(solver):
    m = market_split(slack=True)
    result = solve(m, solver, time_limit=1.0)
    assert result.status == "time_limit" and result.ok
    assert result.gap > 0 and result.bound is not None and result.bound < result.objective
    assert result.nodes > 0
    assert pyo.value(m.o) == pytest.approx(result.objective, abs=1e-6)
    assert_history(result, minimize=True)


@pytest.mark.parametrize("solver", BOTH)
def test_no_incumbent_is_a_status(solver):
    m = market_split(slack=False)
    result = solve(m, solver, time_limit=1.0)
    assert result.status == "no_incumbent" and not result.ok
    assert result.objective is None and result.gap == math.inf
    assert all(v.value is None for v in m.x.values())


@pytest.mark.parametrize("solver", BOTH)
def test_full_warm_start_is_the_first_incumbent(solver):
    m = knapsack()
    for i in m.I:
        m.x[i].value = 1 if i < 3 else 0
    start = pyo.value(m.o)
    result = solve(m, solver, time_limit=20, warmstart=True)
    assert result.start_accepted is True
    assert result.history[0][1] == pytest.approx(start)
    assert result.status == "optimal" and result.objective == pytest.approx(knapsack_optimum())
    assert_history(result, minimize=False)


@pytest.mark.parametrize("solver", BOTH)
def test_partial_warm_start_is_completed(solver):
    m = knapsack()
    m.x[0].value = 1
    m.x[7].value = 1
    result = solve(m, solver, time_limit=20, warmstart=True)
    assert result.start_accepted is True
    assert result.history[0][1] >= VALUES[0] + VALUES[7]
    assert result.status == "optimal"


@pytest.mark.parametrize("solver", BOTH)
def test_infeasible_warm_start_is_rejected_but_solve_goes_on(solver):
    m = knapsack()
    for i in m.I:
        m.x[i].value = 1
    result = solve(m, solver, time_limit=20, warmstart=True)
    assert result.start_accepted is False and "rejected" in result.message
    assert result.status == "optimal" and result.objective == pytest.approx(knapsack_optimum())


@needs_scip
@pytest.mark.parametrize(
    ("sense", "optimum"), [(pyo.minimize, 4 - 2 * math.sqrt(6)), (pyo.maximize, 4.0)]
)
def test_scip_solves_quadratic_sos_model(sense, optimum):
    m = quadratic_sos(sense)
    result = solve(m, "scip", time_limit=20)
    assert result.status == "optimal"
    assert result.objective == pytest.approx(optimum, abs=1e-5)
    assert sum(abs(pyo.value(m.x[i])) > 1e-6 for i in m.I) <= 1
    assert pyo.value(m.o) == pytest.approx(optimum, abs=1e-5)


@needs_scip
def test_scip_warm_start_on_quadratic_sos_model():
    m = quadratic_sos()
    m.y.value = 1
    m.z.value = 1
    result = solve(m, "scip", time_limit=20, warmstart=True)
    assert result.start_accepted is True
    assert result.objective == pytest.approx(4 - 2 * math.sqrt(6), abs=1e-5)


PWL_VALUES = (3.0, 0.0, 2.0, 0.5, 4.0)
"""A nonconvex piecewise-linear f on the breakpoints 0..4 (SOS2 is what makes it exact)."""
PWL_BLOCKS = 3
PWL_TOTAL = 5


def native_sos2() -> pyo.ConcreteModel:
    """Minimize sum f(x_i) subject to sum x_i = 5, f interpolated by continuous SOS2 weights.

    No variable is integer, so a MIP start can only be used when its continuous part is.
    """
    m = pyo.ConcreteModel()
    m.I = pyo.RangeSet(0, PWL_BLOCKS - 1)
    m.K = pyo.RangeSet(0, len(PWL_VALUES) - 1)
    m.w = pyo.Var(m.I, m.K, bounds=(0, 1))
    m.x = pyo.Var(m.I, bounds=(0, len(PWL_VALUES) - 1))
    m.y = pyo.Var(m.I, bounds=(min(PWL_VALUES), max(PWL_VALUES)))
    m.convex = pyo.Constraint(m.I, rule=lambda m, i: sum(m.w[i, k] for k in m.K) == 1)
    m.at = pyo.Constraint(m.I, rule=lambda m, i: m.x[i] == sum(k * m.w[i, k] for k in m.K))
    m.f = pyo.Constraint(
        m.I, rule=lambda m, i: m.y[i] == sum(PWL_VALUES[k] * m.w[i, k] for k in m.K)
    )
    m.sos = pyo.SOSConstraint(m.I, rule=lambda m, i: [m.w[i, k] for k in m.K], sos=2)
    m.total = pyo.Constraint(expr=sum(m.x[i] for i in m.I) == PWL_TOTAL)
    m.o = pyo.Objective(expr=sum(m.y[i] for i in m.I))
    return m


def native_sos2_optimum() -> float:
    """Brute-force optimum of `native_sos2()` over breakpoints (an optimal vertex has at most one
    x_i between breakpoints, and with integer breakpoints and total that one is integer too)."""
    return min(
        sum(PWL_VALUES[k] for k in pick)
        for pick in itertools.product(range(len(PWL_VALUES)), repeat=PWL_BLOCKS)
        if sum(pick) == PWL_TOTAL
    )


def set_pwl_start(m: pyo.ConcreteModel, xs: tuple[int, ...]) -> float:
    """Set every variable of `native_sos2()` to the breakpoints `xs`; return the objective."""
    for i in m.I:
        for k in m.K:
            m.w[i, k].value = float(k == xs[i])
        m.x[i].value = xs[i]
        m.y[i].value = PWL_VALUES[xs[i]]
    return pyo.value(m.o)


@needs_scip
def test_scip_takes_a_full_start_with_continuous_sos2_weights_as_given():
    m = native_sos2()
    start = set_pwl_start(m, (0, 1, 4))
    assert start > native_sos2_optimum()
    result = solve(m, "scip", time_limit=20, warmstart=True)
    assert result.start_accepted is True and "accepted as given" in result.message
    assert result.history[0][1] == pytest.approx(start)
    assert result.status == "optimal"
    assert result.objective == pytest.approx(native_sos2_optimum(), abs=1e-6)
    assert_history(result, minimize=True)


@needs_scip
def test_scip_rejects_a_full_start_that_violates_a_constraint_and_solves_on():
    m = native_sos2()
    set_pwl_start(m, (0, 1, 3))
    assert sum(pyo.value(m.x[i]) for i in m.I) != PWL_TOTAL
    result = solve(m, "scip", time_limit=20, warmstart=True)
    assert result.start_accepted is False and "infeasible" in result.message
    assert result.status == "optimal"
    assert result.objective == pytest.approx(native_sos2_optimum(), abs=1e-6)


def set_split_start(m: pyo.ConcreteModel, extra: float) -> float:
    """Start `market_split(slack=True)` at x = 0 with both slacks of each row `extra` too large."""
    for j in m.J:
        m.x[j].value = 0
    for i in m.I:
        rhs = m.c[i].upper
        m.sp[i].value = rhs + extra
        m.sm[i].value = extra
    return pyo.value(m.o)


@needs_highs
def test_highs_takes_a_full_start_as_given_not_its_best_completion():
    m = market_split(slack=True)
    start = set_split_start(m, extra=1.0)
    result = solve(m, "highs", time_limit=2, warmstart=True)
    assert result.start_accepted is True and "accepted as given" in result.message
    assert result.history[0][1] == pytest.approx(start)
    # then its integers fixed and the slacks re-solved: both slacks of every row 1 smaller
    assert "re-solved" in result.message
    assert result.history[1][1] == pytest.approx(start - 2 * len(m.I))
    assert result.ok and result.objective < start
    assert_history(result, minimize=True)


@needs_highs
def test_highs_completes_a_full_start_that_violates_a_row():
    m = market_split(slack=True)
    start = set_split_start(m, extra=0.0)
    for i in m.I:
        m.sp[i].value = 0
    result = solve(m, "highs", time_limit=2, warmstart=True)
    assert result.start_accepted is True and "completed" in result.message
    assert "below the lower side of row 'c_e_c(" in result.message
    assert result.history[0][1] == pytest.approx(start)


@needs_highs
def test_highs_refuses_sos_and_quadratic_components():
    with pytest.raises(OptionsError, match=r"SOS constraint 's'.*sos='log'"):
        solve(quadratic_sos(), "highs")
    with pytest.raises(OptionsError, match=r"constraint 'c' is nonlinear.*quadratic='outer'"):
        solve(quadratic_sos(sos=False), "highs")
    m = knapsack()
    m.o.deactivate()
    m.q = pyo.Objective(expr=sum(m.x[i] ** 2 for i in m.I))
    with pytest.raises(OptionsError, match=r"objective 'q'"):
        solve(m, "highs")


@needs_scip
def test_non_quadratic_model_is_refused():
    m = pyo.ConcreteModel()
    m.x = pyo.Var(bounds=(0, 1))
    m.c = pyo.Constraint(expr=pyo.sin(m.x) <= 0.5)
    m.o = pyo.Objective(expr=m.x)
    with pytest.raises(OptionsError, match="linear/quadratic"):
        solve(m, "scip")


@pytest.mark.parametrize(
    "kwargs",
    [{"solver": "cplex"}, {"time_limit": 0}, {"time_limit": math.inf}, {"mip_gap": -1},
     {"threads": 0}, {"log": "yes"}],
)
def test_bad_options_raise(kwargs):
    with pytest.raises(OptionsError, match=next(iter(kwargs))):
        solve(knapsack(), **kwargs)


def test_missing_solver_package_raises(monkeypatch):
    monkeypatch.setitem(solve_mod.SOLVER_MODULES, "highs", "highspy_is_not_installed")
    with pytest.raises(SolverUnavailableError, match="highspy_is_not_installed"):
        solve(knapsack(), "highs")


@pytest.mark.skipif(HAS["gurobi"], reason="gurobipy is installed")
def test_gurobi_without_gurobipy_raises():
    with pytest.raises(SolverUnavailableError, match="gurobipy"):
        solve(knapsack(), "gurobi")


@pytest.mark.parametrize("solver", BOTH)
def test_log_callable_receives_solver_lines(solver):
    lines = []
    solve(knapsack(), solver, time_limit=10, log=lines.append)
    assert any(solver in line.lower() for line in lines)


@needs_highs
def test_log_true_prints_and_false_is_silent(capsys):
    solve(knapsack(), "highs", time_limit=10, log=True)
    assert "HiGHS" in capsys.readouterr().out
    solve(knapsack(), "highs", time_limit=10)
    captured = capsys.readouterr()
    assert captured.out == "" and captured.err == ""


HANGING_WORKER = """
import os, pickle, time
out = os.fdopen(os.dup(1), "wb")
for message in (("columns", ["x"]), ("incumbent", 0.25, 7.0, [7.0], 3)):
    pickle.dump(message, out)
    out.flush()
time.sleep(600)
"""


def tiny_integer_model() -> pyo.ConcreteModel:
    m = pyo.ConcreteModel()
    m.x = pyo.Var(within=pyo.Integers, bounds=(0, 10))
    m.c = pyo.Constraint(expr=m.x >= 6.5)
    m.o = pyo.Objective(expr=m.x)
    return m


def test_watchdog_kills_a_child_that_ignores_its_time_limit(monkeypatch, tmp_path):
    worker = tmp_path / "hanging_worker.py"
    worker.write_text(HANGING_WORKER)
    monkeypatch.setattr(solve_mod, "_WORKER", worker)
    monkeypatch.setattr(solve_mod, "_grace_seconds", lambda time_limit: 0.5)
    m = tiny_integer_model()
    result = solve(m, "highs" if HAS["highs"] else "scip", time_limit=0.5)
    assert result.status == "time_limit" and "killed" in result.message
    assert result.objective == 7.0 and pyo.value(m.x) == 7.0 and result.nodes == 3
    assert result.history == ((0.25, 7.0, None),)
    assert result.wall_time < 60


@pytest.mark.parametrize("solver", BOTH)
def test_watchdog_keeps_the_incumbents_a_real_solver_streamed(monkeypatch, solver):
    monkeypatch.setattr(solve_mod, "_grace_seconds", lambda time_limit: 3.0 - time_limit)
    m = market_split(slack=True)
    result = solve(m, solver, time_limit=120)
    assert result.status == "time_limit" and "killed" in result.message
    assert result.ok and pyo.value(m.o) == pytest.approx(result.objective, abs=1e-6)
    assert result.wall_time < 60
    assert_history(result, minimize=True)


def test_the_time_the_write_took_is_taken_off_the_solver_limit(monkeypatch):
    """solve's time_limit covers writing the LP file: the solver and its watchdog get the rest."""
    write, watch, seen = solve_mod._write_lp, solve_mod._watch, {}

    def slow_write(model, path):
        time.sleep(0.6)
        return write(model, path)

    def spy(request_path, time_limit, *args, **kwargs):
        seen.update(pickle.loads(Path(request_path).read_bytes()), watched=time_limit)
        return watch(request_path, time_limit, *args, **kwargs)

    monkeypatch.setattr(solve_mod, "_write_lp", slow_write)
    monkeypatch.setattr(solve_mod, "_watch", spy)
    solve(tiny_integer_model(), "highs" if HAS["highs"] else "scip", time_limit=5.0)
    assert seen["time_limit"] <= 5.0 - 0.6 and seen["watched"] == seen["time_limit"]


def test_the_solver_keeps_a_share_of_its_limit_however_long_the_write():
    assert solve_mod._solver_limit(10.0, 3.0) == 7.0
    assert solve_mod._solver_limit(10.0, 30.0) == pytest.approx(solve_mod.MIN_SOLVER_SHARE * 10.0)


def test_crashing_child_is_an_error_status(monkeypatch, tmp_path):
    worker = tmp_path / "crashing_worker.py"
    worker.write_text("import sys\nsys.stderr.write('boom\\n')\nsys.exit(3)\n")
    monkeypatch.setattr(solve_mod, "_WORKER", worker)
    result = solve(tiny_integer_model(), "highs" if HAS["highs"] else "scip", time_limit=5)
    assert result.status == "error" and not result.ok
    assert "code 3" in result.message and "boom" in result.message


@needs_highs
def test_keyboard_interrupt_kills_the_solver_and_removes_its_files(tmp_path, monkeypatch):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    seen = []

    def interrupt_after_incumbents(line):
        seen.append(line)
        if len(seen) > 40:
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        solve(market_split(slack=True), "highs", time_limit=60, log=interrupt_after_incumbents)
    assert list(tmp_path.iterdir()) == []   # linkage_micp_*/model.lp and request.pkl removed


@pytest.mark.parametrize(("minimize", "objectives", "kept"), [
    (True, [5.0, 7.0, 5.0, 3.0, 1e20], [5.0, 3.0]),
    (False, [5.0, 3.0, 5.0, 7.0, -math.inf], [5.0, 7.0]),
])
def test_worker_streams_only_strictly_improving_incumbents(minimize, objectives, kept):
    out = io.BytesIO()
    reporter = Reporter(out, minimize=minimize, t0=0.0)
    for k, objective in enumerate(objectives):
        reporter.incumbent(objective, [float(k)], nodes=k)
    out.seek(0)
    sent = []
    while out.tell() < len(out.getvalue()):
        sent.append(pickle.load(out))
    assert [m[2] for m in sent] == kept and all(m[0] == "incumbent" for m in sent)
    assert reporter.objective == kept[-1] and list(reporter.values) == [3.0]


@pytest.mark.parametrize("solver", sorted(BACKENDS))
def test_every_backend_implements_the_protocol(solver):
    backend = BACKENDS[solver]
    for name in ("restricted", "check_start", "set_start", "solve"):
        assert inspect.signature(getattr(backend, name)) == inspect.signature(getattr(Backend, name)), name


@needs_highs
def test_the_worker_imports_only_its_package_numpy_and_the_solver(tmp_path):
    """Run by path, the child loads ``linkage_micp.solvers`` without ``linkage_micp`` itself (and
    so without Pyomo and matplotlib); an unreadable model is reported as an error message."""
    request = tmp_path / "request.pkl"
    request.write_bytes(pickle.dumps({"lp_path": str(tmp_path / "missing.lp"), "columns": [], "solver": "highs",
                                      "time_limit": 5.0, "mip_gap": 1e-4, "log": False, "threads": 1, "start": None}))
    with open(tmp_path / "imports.txt", "wb") as log:
        worker = subprocess.Popen([sys.executable, "-P", "-X", "importtime", str(solve_mod._WORKER), str(request)],
                                  stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=log)
        try:
            message = pickle.load(worker.stdout)
            worker.wait(timeout=60)
        finally:
            worker.stdin.close()
            worker.kill()
            worker.wait()
    assert message[0] == "error" and "missing.lp" in message[1]
    imported = {line.rsplit("|", 1)[1].strip() for line in (tmp_path / "imports.txt").read_text().splitlines()
                if line.startswith("import time:") and "|" in line}
    assert "linkage_micp.solvers.highs" in imported
    library = {name for name in imported if name.split(".")[0] in ("linkage_micp", "pyomo", "matplotlib")}
    assert all(name.startswith("linkage_micp.solvers") for name in library), sorted(library)


@pytest.mark.parametrize("solver", BOTH)
def test_unreadable_model_file_is_an_error_status(monkeypatch, solver):
    real_write = solve_mod._write_lp

    def write_garbage(model, path):
        written = real_write(model, path)
        path.write_text("this is not an LP file ^ [\n")
        return written

    monkeypatch.setattr(solve_mod, "_write_lp", write_garbage)
    result = solve(tiny_integer_model(), solver, time_limit=5)
    assert result.status == "error" and not result.ok
    assert "worker raised" in result.message


@pytest.mark.slow
def test_a_stalled_branch_and_bound_stops_with_its_incumbent():
    """The five-node target's MICP keeps its bound at 4w for minutes (micp_scaling --diagnose):
    with ``stall`` the solve ends once nothing improves for that long, keeping the start."""
    from linkage_micp.extract import set_start
    from linkage_micp.model import MICPOptions, build_model
    from linkage_micp.references import compact_five_node
    from linkage_micp.kinematics import simulate

    linkage = compact_five_node()
    model = build_model(simulate(linkage, 10).end_effector_path, MICPOptions(max_nodes=5))
    assert set_start(model, linkage)
    result = solve(model, solver="highs", time_limit=300, warmstart=True, stall=3.0)
    assert result.status == "stalled" and result.ok and "did not" not in result.message
    assert "improved for 3 s" in result.message
    assert result.gap > 0.1        # not proven: the stop is the stall's, not the gap's
    last_improvement = max(t for t, _, _ in result.history)
    assert result.wall_time >= last_improvement + 3.0


def test_stall_must_be_positive():
    model = pyo.ConcreteModel()
    model.x = pyo.Var(bounds=(0, 1))
    model.o = pyo.Objective(expr=model.x)
    with pytest.raises(OptionsError, match="stall must be a positive number"):
        solve(model, stall=0)
