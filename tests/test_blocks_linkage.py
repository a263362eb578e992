"""The linkage blocks of the MICP, each alone: first at hand-set points (no solver), then with
every available solver (HiGHS through appsi, SCIP through scip_direct)."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pyomo.environ as pyo
import pytest
from pyomo.opt import TerminationCondition

from linkage_micp.blocks.connectivity import Connectivity
from linkage_micp.blocks.distance import RodVectors
from linkage_micp.blocks.equidistance import Equidistance
from linkage_micp.blocks.flow import InfluenceFlow, MotorFlow
from linkage_micp.blocks.min_length import MinLength
from linkage_micp.blocks.objective import TrajectoryObjective
from linkage_micp.blocks.rotation import CrankRotation
from linkage_micp.blocks.state import NodeState
from linkage_micp.errors import OptionsError

SOLVERS = [name for name in ("appsi_highs", "scip_direct") if pyo.SolverFactory(name).available(exception_flag=False)]


def broken(component, tol: float = 1e-7) -> list[str]:
    """Names of the constraints of ``component`` (a Constraint or a block) violated at the
    current values."""
    datas = (component.values() if isinstance(component, pyo.Constraint) else
             component.component_data_objects(pyo.Constraint, active=True, descend_into=True))
    out = []
    for c in datas:
        body = pyo.value(c.body)
        if (c.lower is not None and body < pyo.value(c.lower) - tol) or (
                c.upper is not None and body > pyo.value(c.upper) + tol):
            out.append(c.name)
    return out


def feasible(model: pyo.ConcreteModel, solver: str) -> bool:
    """Whether ``solver`` finds the model feasible (a zero objective is added when none)."""
    if not list(model.component_data_objects(pyo.Objective, active=True)):
        model.zero = pyo.Objective(expr=0.0)
    result = pyo.SolverFactory(solver).solve(model, load_solutions=False)
    condition = result.solver.termination_condition
    assert condition in (TerminationCondition.optimal, TerminationCondition.infeasible,
                         TerminationCondition.infeasibleOrUnbounded), condition
    return condition == TerminationCondition.optimal


def network(K: int = 4, T: int = 2, symmetry: bool = True) -> pyo.ConcreteModel:
    m = pyo.ConcreteModel()
    m.state = NodeState(nodes=K, samples=T, box=1.5, symmetry_breaking=symmetry)
    m.conn = Connectivity(used=m.state.U, fixed=m.state.F)
    return m


def set_topology(m: pyo.ConcreteModel, kinds: str, parents: dict[int, tuple[int, int]], fix=False) -> None:
    """``kinds``: one letter per node, m(otor) f(ixed) v (movable) u(nused)."""
    for i, k in enumerate(kinds):
        for var, val in ((m.state.U[i], k != "u"), (m.state.F[i], k == "f")):
            if not var.fixed:
                var.fix(int(val)) if fix else var.set_value(int(val))
    for (i, s, j), var in m.conn.P.items():
        val = int(parents.get(i, (None, None))[s] == j)
        var.fix(val) if fix else var.set_value(val)


FOUR_BAR = ("mfvv", {2: (0, 1), 3: (0, 2)})


# -- state -------------------------------------------------------------------------------------


def test_state_accepts_a_four_bar_and_refuses_broken_states():
    m = network(K=5, T=3)
    set_topology(m, "mfvvu"[:3] + "uv", {2: (0, 1), 4: (0, 2)})
    for d in range(3):
        for a in (0, 1):
            m.state.N[1, d, a] = 0.4
            m.state.N[3, d, a] = 0.0
            for i in (0, 2, 4):
                m.state.N[i, d, a] = 0.1 * d + 0.2 * i
    assert broken(m.state) == []
    m.state.N[1, 2, 0] = 0.5                      # the fixed pivot moves
    assert broken(m.state) == ["state.still_upper[1,2,0]"]
    m.state.N[1, 2, 0] = 0.4
    m.state.N[3, 1, 1] = 0.2                      # an unused node away from the origin
    assert broken(m.state) == ["state.unused_upper[3,1,1]"]
    m.state.N[3, 1, 1] = 0.0
    m.state.F[3] = 1                              # fixed but unused
    assert "state.fixed_used[3]" in broken(m.state)
    m.state.F[3] = 0
    m.state.U[2], m.state.U[3] = 0, 1             # a used node after an unused one
    assert "state.used_order[2]" in broken(m.state)


def test_state_fixes_endpoints_and_symmetry():
    m = network(K=4)
    assert [m.state.U[i].fixed for i in range(4)] == [True, True, False, True]
    assert (m.state.U[0].value, m.state.F[0].value, m.state.F[3].value, m.state.F[1].value) == (1, 0, 0, 1)
    plain = network(K=4, symmetry=False)
    assert not plain.state.F[1].fixed and plain.state.component("used_order") is None
    with pytest.raises(OptionsError, match="nodes"):
        pyo.ConcreteModel().s = NodeState(nodes=2, samples=3)


# -- connectivity ------------------------------------------------------------------------------


def test_connectivity_accepts_a_four_bar():
    m = network()
    set_topology(m, *FOUR_BAR)
    assert broken(m.conn) == []
    assert m.conn.parents_of(3) == (0, 2) and m.conn.parents_of(1) is None
    assert pyo.value(m.conn.C[3, 2]) == 1 and pyo.value(m.conn.C[3, 1]) == 0


@pytest.mark.parametrize("kinds, parents, rule", [
    ("mfvv", {2: (1, 0), 3: (0, 2)}, "slot_order[2]"),        # slot 0 must be the lower parent
    ("mfvv", {2: (0, 0), 3: (0, 2)}, "distinct_used[2,0]"),   # the same parent twice
    ("mfvv", {2: (0, 1), 3: (0, None)}, "slot_choice[3,1]"),  # a single parent
    ("mfuv", {3: (0, 2)}, "distinct_used[3,2]"),             # an unused parent
    ("mffv", {2: (0, 1), 3: (1, 2)}, "slot_choice[2,0]"),     # a fixed node with parents
])
def test_connectivity_refuses(kinds, parents, rule):
    m = network()
    set_topology(m, kinds, parents)
    assert f"conn.{rule}" in broken(m.conn)


# -- flows -------------------------------------------------------------------------------------


def flow_model(kinds: str, parents: dict[int, tuple[int, int]], block) -> pyo.ConcreteModel:
    m = network(K=len(kinds), symmetry=False)
    set_topology(m, kinds, parents, fix=True)
    m.flow = block(used=m.state.U, fixed=m.state.F, connection=m.conn.C)
    return m


WASTED = ("mfvvv", {2: (0, 1), 3: (0, 2), 4: (0, 2)})        # node 3 drives nothing
RIGID = ("mffvv", {3: (1, 2), 4: (0, 3)})                     # node 3 hangs on two pivots only


@pytest.mark.parametrize("solver", SOLVERS)
def test_influence_flow_refuses_a_wasted_node(solver):
    assert feasible(flow_model(*FOUR_BAR, InfluenceFlow), solver)
    assert feasible(flow_model(*RIGID, InfluenceFlow), solver)
    assert not feasible(flow_model(*WASTED, InfluenceFlow), solver)


@pytest.mark.parametrize("solver", SOLVERS)
def test_motor_flow_refuses_a_node_not_driven_by_the_motor(solver):
    assert feasible(flow_model(*FOUR_BAR, MotorFlow), solver)
    assert feasible(flow_model(*WASTED, MotorFlow), solver)
    assert not feasible(flow_model(*RIGID, MotorFlow), solver)


def test_flow_balance_at_hand_set_flows():
    m = flow_model(*FOUR_BAR, InfluenceFlow)
    # motor -> 2 -> 3 carries motor and pivot units: f[2,0] = 1, f[2,1] = 1, f[3,2] = 3 ...
    values = {(2, 0): 0.0, (2, 1): 1.0, (3, 0): 1.0, (3, 2): 2.0}
    for key, var in m.flow.f.items():
        var.set_value(values.get(key, 0.0))
    assert broken(m.flow) == []
    m.flow.f[3, 2].set_value(1.0)
    assert "flow.balance[2]" in broken(m.flow)


# -- rod vectors, lengths, minimum length ------------------------------------------------------


def rod_model(T: int = 4, per_sample: bool = True) -> pyo.ConcreteModel:
    m = network(T=T)
    m.rods = RodVectors(positions=m.state.N, parents=m.conn.P, used=m.state.U, fixed=m.state.F, box=1.5)
    m.lengths = Equidistance(vectors=m.rods.D, active=m.state.movable, box=1.5, breakpoints=9,
                             per_sample=per_sample)
    m.min_rod = MinLength(lengths=m.lengths.l, active=m.state.movable, min_length=0.3)
    return m


def test_rod_vectors_follow_the_chosen_parents():
    m = rod_model(T=2)
    set_topology(m, *FOUR_BAR)
    rng = np.random.default_rng(3)
    for (i, d, a), var in m.state.N.items():
        var.set_value(0.4 if i == 1 else float(rng.uniform(-1, 1)))
    for (i, s, d, a), var in m.rods.D.items():
        var.set_value(pyo.value(m.state.N[i, d, a] - m.state.N[FOUR_BAR[1][i][s], d, a]))
    assert broken(m.rods) == []
    m.rods.D[3, 1, 0, 0].set_value(m.rods.D[3, 1, 0, 0].value + 0.01)
    assert set(broken(m.rods)) == {"rods.def_upper[3,1,2,0,0]"}
    # extreme positions: the big-M 4B leaves a rod to an unchosen parent free
    m.rods.D[3, 1, 0, 0].set_value(3.0)
    m.state.N[3, 0, 0].set_value(1.5)
    m.state.N[2, 0, 0].set_value(-1.5)
    m.rods.P[3, 1, 2].set_value(0)
    m.rods.P[3, 1, 1].set_value(1)
    m.state.N[1, 0, 0].set_value(-1.5)
    assert not [n for n in broken(m.rods) if "[3,1,2," in n]


@pytest.mark.parametrize("solver", SOLVERS)
@pytest.mark.parametrize("per_sample", [True, False])
def test_lengths_admit_a_turning_rod_and_refuse_a_stretching_one(solver, per_sample):
    def rod(radii):
        m = rod_model(T=4, per_sample=per_sample)
        set_topology(m, *FOUR_BAR, fix=True)
        for d, r in enumerate(radii):
            angle = 0.7 + 2 * math.pi * d / 4
            for (i, s) in m.rods.rods:
                for a, value in enumerate((r * math.cos(angle), r * math.sin(angle))):
                    m.rods.D[i, s, d, a].fix(value)
        m.rods.deactivate()   # positions are not part of this test
        m.state.deactivate()
        return m

    assert feasible(rod([0.8] * 4), solver)
    assert not feasible(rod([0.8, 0.8, 1.6, 1.6]), solver)
    assert not feasible(rod([0.05] * 4), solver)   # PWL(0.05) < min_length^2 = 0.09


def test_min_length_only_binds_used_rods():
    m = pyo.ConcreteModel()
    m.l = pyo.Var([(2, 0), (3, 1)], initialize=0.0)
    m.on = pyo.Param([2, 3], initialize={2: 1, 3: 0}, mutable=True)
    m.min = MinLength(lengths=m.l, active=m.on, min_length=0.5)
    assert broken(m.min) == ["min.bound[2,0]"]
    m.l[2, 0] = 0.25
    assert broken(m.min) == []


# -- crank rotation ----------------------------------------------------------------------------


def crank_model(T: int = 6) -> pyo.ConcreteModel:
    m = pyo.ConcreteModel()
    m.state = NodeState(nodes=3, samples=T, box=1.5)
    m.crank = CrankRotation(positions=m.state.N, node=0, box=1.5, breakpoints=9)
    m.crank_min = MinLength(lengths=m.crank.radius_upper, min_length=0.2)
    return m


def set_crank_path(m, centre, radius, steps, fix=False):
    T = len(steps)
    angles = 0.4 + np.cumsum([0.0, *steps[:-1]])
    for d in range(T):
        for a, value in enumerate(np.asarray(centre) + radius * np.array([math.cos(angles[d]), math.sin(angles[d])])):
            m.state.N[0, d, a].fix(value) if fix else m.state.N[0, d, a].set_value(value)


ROTATION = ("ccw_upper", "ccw_lower", "cw_upper", "cw_lower")


def test_rotation_at_hand_set_points():
    m = crank_model()
    step = 2 * math.pi / 6
    set_crank_path(m, (0.2, -0.1), 0.5, [step] * 6)
    m.crank.c[0], m.crank.c[1], m.crank.g = 0.2, -0.1, 1
    assert not [n for c in ROTATION for n in broken(m.crank.component(c))]
    m.crank.g = 0                                           # wrong direction
    assert [n for n in broken(m.crank.cw_upper)] or [n for n in broken(m.crank.cw_lower)]
    set_crank_path(m, (0.2, -0.1), 0.5, [-step] * 6)        # clockwise turn
    assert not [n for c in ROTATION for n in broken(m.crank.component(c))]
    assert m.crank.direction == -1


@pytest.mark.parametrize("solver", SOLVERS)
def test_rotation_admits_a_true_crank_and_refuses_a_non_uniform_one(solver):
    step = 2 * math.pi / 6
    m = crank_model()
    set_crank_path(m, (0.2, -0.1), 0.5, [-step] * 6, fix=True)
    assert feasible(m, solver)
    pyo.SolverFactory(solver).solve(m)
    assert m.crank.direction == -1
    assert [m.crank.c[a].value for a in (0, 1)] == pytest.approx([0.2, -0.1], abs=1e-6)
    uneven = crank_model()
    set_crank_path(uneven, (0.2, -0.1), 0.5, [step * 1.2] * 3 + [step * 0.8] * 3, fix=True)
    assert not feasible(uneven, solver)
    tiny = crank_model()
    set_crank_path(tiny, (0.2, -0.1), 0.02, [step] * 6, fix=True)   # PWL of the radius < 0.2^2
    assert not feasible(tiny, solver)


# -- objective ---------------------------------------------------------------------------------


@pytest.mark.parametrize("lower", ["tangent", "conic"])
def test_objective_is_the_squared_error_plus_node_cost(lower):
    T = 4
    target = np.array([[0.1 * d, -0.2 * d] for d in range(T)])
    m = network(T=T)
    set_topology(m, *FOUR_BAR)
    m.objective = TrajectoryObjective(positions=m.state.N, used=m.state.U, target=target, node=3,
                                      weight=0.01, lower=lower, box=1.5)
    for d in range(T):
        for a in (0, 1):
            m.state.N[3, d, a] = target[d, a] + 0.1
            m.objective.e[d, a] = 0.1
            m.objective.s[d, a] = 0.01
    assert broken(m.objective) == []
    assert m.objective.exact_fit() == pytest.approx(T * 2 * 0.01)
    assert pyo.value(m.objective.obj) == pytest.approx(T * 2 * 0.01 + 4 * 0.01)
    m.objective.s[0, 0] = 0.005                           # below the square, and the tangent at 0.1
    assert any(("cuts[0,0," if lower == "tangent" else "square[0,0]") in n for n in broken(m.objective))


def test_blocks_pickle_and_clone():
    m = rod_model(T=2)
    copy = m.clone()
    assert copy.lengths.D[2, 0, 0, 0] is copy.rods.D[2, 0, 0, 0]
    assert copy.rods.D[2, 0, 0, 0] is not m.rods.D[2, 0, 0, 0]
    again = pickle.loads(pickle.dumps(m))
    assert again.lengths.config.breakpoints == 9 and len(again.lengths.squares) == len(m.lengths.squares)
