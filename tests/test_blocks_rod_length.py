"""RodLengthSectors: constant rod length by SO(2) sectors, at hand-picked points and with solvers."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pyomo.environ as pyo
import pytest

from linkage_micp.blocks.rod_length import RodLengthSectors, inner_error, outer_error
from linkage_micp.blocks.sos import LogChoice
from linkage_micp.errors import OptionsError
from linkage_micp.extract import constraint_violations

HAVE = {name: pyo.SolverFactory(plugin).available(exception_flag=False)
        for name, plugin in (("highs", "appsi_highs"), ("scip", "scip_direct"))}
SAMPLES = range(5)


def rod_model(sectors: int = 8, shared_sectors: int | None = None, **options) -> pyo.ConcreteModel:
    """A rod vector ``(x[d], y[d])`` per sample in ``[-2, 2]^2``, optionally with coarse choices
    over ``2 * shared_sectors`` sectors of ``sign * vector``."""
    m = pyo.ConcreteModel()
    m.x = pyo.Var(SAMPLES, bounds=(-2, 2))
    m.y = pyo.Var(SAMPLES, bounds=(-2, 2))
    shared = None
    if shared_sectors is not None:
        m.coarse = LogChoice(SAMPLES, n=2 * shared_sectors)
        shared = {d: m.coarse[d] for d in SAMPLES}
    m.rod = RodLengthSectors(vectors={d: (m.x[d], m.y[d]) for d in SAMPLES}, bound=2.0,
                             sectors=sectors, shared=shared, **options)
    return m


def place(m: pyo.ConcreteModel, radii, angles) -> None:
    for d, (r, t) in enumerate(zip(radii, angles)):
        m.x[d].set_value(r * math.cos(t))
        m.y[d].set_value(r * math.sin(t))


def set_coarse(m: pyo.ConcreteModel, sign: int, width: float) -> None:
    """Coarse binaries: the sector of width ``width`` holding ``sign * vector`` at each sample."""
    for d in SAMPLES:
        angle = math.atan2(sign * m.y[d].value, sign * m.x[d].value) % (2 * math.pi)
        k = int(angle // width) % m.coarse[d].n
        for z, bit in zip(m.coarse[d].binaries, m.coarse[d].codes[k]):
            z.set_value(bit)


ANGLES = (0.0, 1.1, 2.5, 3.9, 5.6)


def test_tolerances_and_records():
    assert inner_error(8) == pytest.approx(1 - math.cos(math.pi / 16))
    assert inner_error(16) < 0.005 < inner_error(8) < 0.02
    assert outer_error(32) == pytest.approx(1 / math.cos(math.pi / 32) - 1)
    m = rod_model(sectors=8)
    assert m.rod.n_binaries == 4 * len(SAMPLES) and m.rod.refine == 1 and m.rod.coarse is None
    assert len(m.rod.outer) == 32 * len(SAMPLES) and len(m.rod.inner) == 16 * len(SAMPLES)
    shared = rod_model(sectors=16, shared_sectors=8, sign=-1)
    assert shared.rod.refine == 2 and shared.rod.n_binaries == len(SAMPLES)
    assert rod_model(sectors=8, shared_sectors=8).rod.n_binaries == 0
    again = pickle.loads(pickle.dumps(shared))
    assert len(again.rod.inner) == len(shared.rod.inner) and again.rod.refine == 2


def test_a_turning_rod_of_constant_length_is_admitted():
    m = rod_model(sectors=8, min_length=0.3)
    place(m, [0.7] * 5, ANGLES)
    m.rod.assign_length(0.7)
    assert constraint_violations(m) == []
    assert [m.rod.sector_of(d) for d in SAMPLES] == [int(t // (math.pi / 8)) for t in ANGLES]


@pytest.mark.parametrize("sign", [1, -1])
def test_shared_coarse_choice_is_refined_and_wrong_coarse_sectors_are_refused(sign):
    m = rod_model(sectors=16, shared_sectors=8, sign=sign)
    place(m, [0.7] * 5, ANGLES)
    set_coarse(m, sign, math.pi / 8)
    m.rod.assign_length(0.7)
    assert constraint_violations(m) == []
    for z, bit in zip(m.coarse[2].binaries, m.coarse[2].codes[(m.coarse[2].selected() + 3) % 16]):
        z.set_value(bit)                     # a coarse sector far from the vector of sample 2
    m.rod.assign_length(0.7)
    assert any("inner[2," in name for name, _ in constraint_violations(m))


def test_a_rod_that_shrinks_beyond_the_tolerance_is_refused():
    m = rod_model(sectors=8)
    shrink = 1 - 1.2 * inner_error(8)
    place(m, [0.7, 0.7, 0.7 * shrink, 0.7, 0.7], ANGLES)
    for length in np.linspace(0.0, m.rod.longest, 150):
        m.rod.assign_length(length)              # the best sector at every sample for this length
        assert constraint_violations(m), length
    within = rod_model(sectors=8)
    place(within, [0.7, 0.7, 0.7 * (1 - 0.5 * inner_error(8)), 0.7, 0.7],
          [(k + 0.5) * math.pi / 8 for k in (0, 3, 7, 9, 14)])   # at the bisectors
    within.rod.assign_length(0.7)
    assert constraint_violations(within) == []


def test_an_inactive_rod_has_no_length_and_an_active_one_a_minimum():
    m = rod_model(sectors=8, min_length=0.3, active=0)
    place(m, [0.0] * 5, ANGLES)
    m.rod.assign_length(0.0)
    assert constraint_violations(m) == []
    m.rod.assign_length(0.2)
    assert any("limit" in name for name, _ in constraint_violations(m))
    short = rod_model(sectors=8, min_length=0.3)
    place(short, [0.2] * 5, ANGLES)
    short.rod.assign_length(0.2)
    assert [name for name, _ in constraint_violations(short)] == ["rod.shortest"]


@pytest.mark.parametrize("options, words", [
    (dict(shared_sectors=6, sectors=8), "shared"),
    (dict(sectors=1), "sectors >= 2"),
    (dict(facets=3), "facets >= 4"),
    (dict(min_length=5.0), "min_length"),
])
def test_bad_options_name_the_fix(options, words):
    with pytest.raises(OptionsError, match=words):
        rod_model(**options)
    with pytest.raises(OptionsError, match="bound"):
        m = pyo.ConcreteModel()
        m.v = pyo.Var(range(2))
        m.rod = RodLengthSectors(vectors=[(m.v[0], m.v[1])])


@pytest.mark.parametrize("solver", ["highs", "scip"])
def test_solver_keeps_the_length_within_the_tolerances(solver):
    """Sample 0 is pinned to length 0.7 along a polygon facet (so L = 0.7); the rod at sample 2
    points along a fixed direction with free length t: min and max t are the tolerances."""
    if not HAVE[solver]:
        pytest.skip(f"{solver} is not installed")
    from linkage_micp.solve import solve
    m = rod_model(sectors=8, facets=32)
    m.t = pyo.Var(bounds=(0, 2))
    m.x[0].fix(0.7)
    m.y[0].fix(0.0)
    angle = 1.0
    m.along = pyo.ConstraintList()
    m.along.add(m.x[2] == m.t * math.cos(angle))
    m.along.add(m.y[2] == m.t * math.sin(angle))
    lengths = {}
    for sense in (pyo.minimize, pyo.maximize):
        m.del_component("goal")
        m.goal = pyo.Objective(expr=m.t, sense=sense)
        result = solve(m, solver, time_limit=20)
        assert result.status == "optimal"
        assert m.rod.L.value == pytest.approx(0.7, abs=1e-6)
        lengths[sense] = m.t.value
    assert 0.7 * (1 - inner_error(8)) - 1e-6 <= lengths[pyo.minimize] < 0.7
    assert 0.7 < lengths[pyo.maximize] <= 0.7 * (1 + outer_error(32)) + 1e-6
    m.t.fix(0.7 * (1 - 1.2 * inner_error(8)))
    assert solve(m, solver, time_limit=20).status == "infeasible"
