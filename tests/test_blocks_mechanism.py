"""The mechanism's variables shared by the MICP and the refinement, and MIP starts through the
blocks' assign(start) hooks (a user's block with variables of its own is left to the solver)."""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
import pytest

from linkage_micp.blocks.base import BuildRecord, violations
from linkage_micp.blocks.mechanism import Mechanism
from linkage_micp.errors import OptionsError
from linkage_micp.extract import set_start, start_violations
from linkage_micp.kinematics import simulate
from linkage_micp.model import MICPOptions, build_model
from linkage_micp.references import four_bar
from linkage_micp.refine import build_refine_model
from linkage_micp.target import normalize
from linkage_micp.topology import Topology

TARGET = simulate(four_bar(), 6).end_effector_path
OPTIONS = MICPOptions(max_nodes=4, box=2.5, topology=Topology.of(four_bar()))


def micp():
    return build_model(TARGET, OPTIONS)


def refinement():
    unit, frame = normalize(TARGET)
    return build_refine_model(frame.linkage_to_unit(four_bar()), unit, min_transmission_angle=0.1, box=5.0,
                              min_length=1e-3, frame=frame)


def test_both_models_name_the_mechanism_alike():
    frame = normalize(TARGET)[1]
    for model in (micp(), refinement()):
        mech = model.mechanism
        assert all(mech.component(name) is not None for name in ("N", "c", "U", "F", "movable", "r", "L"))
        assert (len(mech.nodes), len(mech.samples)) == (4, 6)
        assert (mech.scale, mech.offset) == (frame.scale, tuple(frame.offset))
    m, r = micp(), refinement()
    assert m.mechanism.U[1].is_variable_type() and not m.mechanism.topology_fixed
    assert r.mechanism.topology_fixed and r.mechanism.exact_lengths and not m.mechanism.exact_lengths
    assert [pyo.value(r.mechanism.F[i]) for i in r.mechanism.nodes] == [0, 1, 0, 0]
    assert m.state.N[0, 0, 0] is m.mechanism.N[0, 0, 0] and m.crank.c[1] is m.mechanism.c[1]
    assert r.N[2, 3, 1] is r.mechanism.N[2, 3, 1]


def test_mechanism_records_what_it_built_and_checks_options():
    m = pyo.ConcreteModel()
    m.mech = Mechanism(nodes=4, samples=3)
    assert m.mech.record == BuildRecord(variables=4 + 4 + 4 * 3 * 2 + 2, binaries=4, constraints=0)
    with pytest.raises(OptionsError, match="nodes"):
        pyo.ConcreteModel().mech = Mechanism(nodes=2, samples=3)
    with pytest.raises(OptionsError, match="one kind per node"):
        pyo.ConcreteModel().mech = Mechanism(nodes=4, samples=3, kinds=["motor", "fixed"])


def _left_of_ground(b):
    """One rule on ``m.mechanism``: the crank centre left of the ground pivot (4, 0)."""
    mech = b.model().mechanism
    return mech.c[0] <= mech.to_unit((4.0, 0.0))[0]


def test_a_rule_written_once_holds_in_both_models():
    for model in (micp(), refinement()):
        model.user = pyo.Block()
        model.user.left = pyo.Constraint(rule=_left_of_ground)
        model.mechanism.c[0].set_value(model.mechanism.to_unit((4.5, 0.0))[0])
        assert [name for name, _ in violations(model.user)] == ["user.left"]
        model.mechanism.c[0].set_value(model.mechanism.to_unit((0.0, 0.0))[0])
        assert violations(model.user) == []


def test_a_user_block_with_its_own_variables_does_not_fail_the_start():
    model = micp()
    model.user = pyo.Block()
    model.user.x = pyo.Var(bounds=(-3, 3))
    model.user.link = pyo.Constraint(expr=model.user.x == model.mechanism.N[1, 0, 0])
    assert set_start(model, four_bar())
    assert model.user.x.value is None                 # the solver's to complete
    assert start_violations(model) == []


def test_a_user_constraint_on_the_mechanism_is_checked_by_the_start():
    model = micp()
    model.user = pyo.Block()
    model.user.right = pyo.Constraint(expr=model.mechanism.c[0] >= 1.0)   # the four-bar's centre is left of it
    assert not set_start(model, four_bar())
    assert [name for name, _ in start_violations(model)] == ["user.right"]


@pytest.mark.slow
def test_highs_gets_the_start_of_a_model_with_a_user_block():
    pytest.importorskip("highspy")
    from linkage_micp.solve import solve

    model = micp()
    model.user = pyo.Block()
    model.user.x = pyo.Var(bounds=(-3, 3))
    model.user.link = pyo.Constraint(expr=model.user.x == model.mechanism.N[1, 0, 0])
    assert set_start(model, four_bar())
    result = solve(model, "highs", time_limit=30, warmstart=True, threads=1)
    assert result.ok and result.start_accepted
    assert model.user.x.value == pytest.approx(model.mechanism.N[1, 0, 0].value, abs=1e-6)
    assert result.objective == pytest.approx(4 * OPTIONS.weight, abs=1e-6)


def test_blocks_without_a_hook_and_without_variables_are_checked():
    model = micp()
    assert set_start(model, four_bar())
    model.mechanism.N[1, 0, 0].set_value(model.mechanism.N[1, 0, 0].value + 0.5)
    broken = {name.split(".")[0] for name, _ in start_violations(model)}
    assert "state" in broken or "rods" in broken
    assert np.isfinite(model.mechanism.N[1, 0, 0].value)
