"""Class-bound cuts (linkage_micp.blocks.class_cuts): no linkage of any size is cut below its
class's proven bound, the relaxation's fractional counts pay, and bad bounds say what to give."""

from __future__ import annotations

import pyomo.environ as pyo
import pytest

from linkage_micp.blocks import ClassBoundCuts
from linkage_micp.blocks.class_cuts import cut_coefficient
from linkage_micp.errors import OptionsError


def _model(bounds, nodes=6):
    m = pyo.ConcreteModel()
    m.N = pyo.RangeSet(0, nodes - 1)
    m.U = pyo.Var(m.N, bounds=(0, 1))
    m.fit = pyo.Var(bounds=(0, None))
    m.cuts = ClassBoundCuts(fit=m.fit, used=m.U, bounds=bounds)
    return m


def _broken(m) -> bool:
    return any(min(c.lslack(), c.uslack()) < -1e-12 for c in m.cuts.component_data_objects(pyo.Constraint))


def _violated(m, fit, used):
    m.fit.set_value(fit)
    for i in m.N:
        m.U[i].set_value(1.0 if i < used else 0.0)
    return _broken(m)


@pytest.mark.parametrize("bounds", [{4: 0.03}, {3: 0.2, 4: 0.03}, {3: 0.01, 4: 0.03, 5: 0.002}, {5: 0.5}])
def test_no_linkage_is_cut_below_the_bound_of_its_size(bounds):
    m = _model(bounds)
    for used in range(3, 7):
        proven = max((b for k, b in bounds.items() if k >= used), default=0.0)
        assert not _violated(m, proven, used)                   # a linkage at its class's bound stays
        if proven > 0 and used == max(k for k in bounds if k >= used):
            assert _violated(m, proven * 0.9, used) or cut_coefficient(bounds, used) < proven


def test_the_largest_class_is_cut_at_its_bound_and_larger_linkages_are_free():
    m = _model({3: 0.2, 4: 0.03})
    assert _violated(m, 0.029, 4) and not _violated(m, 0.03, 4)
    assert not _violated(m, 0.0, 5)
    m.fit.set_value(0.0)
    for i in m.N:
        m.U[i].set_value(1.0 if i < 4 else 0.5)                  # n = 5: the count cut asks 0
    assert not _broken(m)


def test_a_fractional_count_pays_in_the_relaxation():
    m = _model({3: 0.1, 4: 0.02})
    m.fit.set_value(0.01)
    for i in m.N:
        m.U[i].set_value(1.0 if i < 4 else (0.5 if i == 4 else 0.0))   # n = 4.5: the cut asks 0.01
    assert not _broken(m)
    m.fit.set_value(0.009)
    assert _broken(m)


def test_the_coefficient_never_asks_a_smaller_linkage_more_than_its_class():
    # at n = 3 the cut asks 2 c: at most the best bound proven for 3 nodes
    assert cut_coefficient({3: 0.1, 4: 0.08}, 4) == pytest.approx(0.05)
    assert cut_coefficient({3: 0.3, 4: 0.08}, 4) == pytest.approx(0.08)
    assert cut_coefficient({4: 0.1}, 4) == pytest.approx(0.05)      # n = 3 is in the class of at most 4 nodes
    assert cut_coefficient({3: 0.3, 4: 0.1, 5: 0.01}, 5) == pytest.approx(0.01)


def test_bad_bounds_say_what_to_give():
    with pytest.raises((OptionsError, ValueError), match="bounds"):
        _model({2: 0.1})
    with pytest.raises(OptionsError, match="bounds"):
        _model({})


def test_a_class_bound_gives_the_cuts_their_bounds_by_size():
    from linkage_micp.bounds import ClassBound, ClassStatement, TopologyBound
    from linkage_micp.enumeration import topologies_up_to

    rows = tuple(TopologyBound(t, "circle", 0.3 if t.size == 3 else 0.02 + 0.01 * i, 1.0, 10, True)
                 for i, t in enumerate(topologies_up_to(4)))
    bound = ClassBound(ClassStatement(4, len(rows), 10, 1.5, 0.1, 0.0), 0.02, 1.0, None, 10, 1.0, True, rows)
    sizes = bound.by_size()
    assert sizes[3] == 0.3 and sizes[4] == min(r.lower for r in rows)
    m = _model(sizes)
    assert not _violated(m, sizes[4], 4) and _violated(m, sizes[4] * 0.99, 4)
