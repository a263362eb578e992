"""The crank pin's sectors in order with one wrap (free timing): admitted ordered poses, refused
out-of-order ones, solver-free and with HiGHS."""

from __future__ import annotations

import math
import pickle

import numpy as np
import pyomo.environ as pyo
import pytest

from linkage_micp.blocks.crank_order import CrankOrder
from linkage_micp.blocks.rod_length import RodLengthSectors
from linkage_micp.blocks.sos import LogChoice
from linkage_micp.errors import OptionsError
from linkage_micp.extract import constraint_violations

HAVE_HIGHS = pyo.SolverFactory("appsi_highs").available(exception_flag=False)
SECTORS = 8                     # 16 sectors of pi/8
T = 6


def crank_model(samples: int = T) -> pyo.ConcreteModel:
    """A crank pin ``V[d]`` per sample on a sector circle, its sectors ordered by CrankOrder."""
    m = pyo.ConcreteModel()
    m.D = pyo.RangeSet(0, samples - 1)
    m.V = pyo.Var(m.D, [0, 1], bounds=(-2, 2))
    m.g = pyo.Var(within=pyo.Binary)
    m.circle = RodLengthSectors(vectors={d: (m.V[d, 0], m.V[d, 1]) for d in m.D}, bound=2.0,
                                sectors=SECTORS, min_length=0.1)
    m.order = CrankOrder(choices=m.circle.choice, turning=m.g)
    return m


def place(m: pyo.ConcreteModel, angles, radius: float = 0.8, direction: int = 1, phase: float = 0.3) -> None:
    """Pins at crank angles ``angles`` (``alpha = phase + direction * t``), start values of the
    circle and of the order from them."""
    for d, t in zip(m.D, angles):
        alpha = phase + direction * t
        m.V[d, 0].set_value(radius * math.cos(alpha))
        m.V[d, 1].set_value(radius * math.sin(alpha))
    m.g.set_value(1.0 if direction > 0 else 0.0)
    m.circle.assign_length(radius)
    m.order.assign()


def set_wrap(m: pyo.ConcreteModel, step: int) -> None:
    """The wrap on ``step`` (weights and their log binaries)."""
    for k, weight in m.order.wrap.items():
        weight.set_value(1.0 if k == step else 0.0)
    for z, bit in zip(m.order.wraps.binaries, m.order.wraps.branching.codes[step]):
        z.set_value(float(bit))


@pytest.mark.parametrize("direction", [1, -1])
@pytest.mark.parametrize("seed", range(5))
def test_ordered_angles_within_one_turn_are_admitted(direction, seed):
    rng = np.random.default_rng(seed)
    angles = rng.uniform(0, 2 * math.pi) + np.sort(rng.uniform(0, 2 * math.pi - 1e-3, T))
    m = crank_model()
    place(m, angles, direction=direction)
    assert constraint_violations(m) == []


def at_sectors(order, direction: int = 1, phase: float = 0.3) -> np.ndarray:
    """Crank angles putting the pin at the centres of sectors ``order`` (no sector boundary is
    ambiguous): ``phase + direction * t`` is the centre's angle."""
    return np.array([direction * ((j + 0.5) * math.pi / SECTORS - phase) for j in order])


@pytest.mark.parametrize("direction", [1, -1])
def test_an_out_of_order_assignment_is_refused_whatever_the_wrap(direction):
    m = crank_model()
    sectors = [1, 4, 9, 7, 12, 14]                        # sample 3 comes before sample 2
    place(m, at_sectors(sectors[::direction], direction), direction=direction)
    for step in range(T):
        set_wrap(m, step)
        assert any(name.startswith("order.") for name, _ in constraint_violations(m))
    in_order = [1, 4, 7, 9, 12, 14]
    place(m, at_sectors(in_order[::direction], direction), direction=direction)
    assert constraint_violations(m) == []


def test_the_wrong_turning_sense_is_refused():
    m = crank_model()
    place(m, at_sectors([1, 4, 7, 9, 12, 14]))
    m.g.set_value(0.0)                                    # the same poses, turning clockwise
    for step in range(T):
        set_wrap(m, step)
        assert constraint_violations(m)


def solve_feasibility(m: pyo.ConcreteModel) -> str:
    from linkage_micp.solve import solve

    for v in m.V.values():
        v.fix()
    m.goal = pyo.Objective(expr=m.circle.L)
    return solve(m, "highs", time_limit=30).status


@pytest.mark.skipif(not HAVE_HIGHS, reason="HiGHS is not installed")
def test_highs_finds_the_sectors_of_ordered_pins_and_refuses_swapped_ones():
    angles = 0.4 + np.sort(np.random.default_rng(7).uniform(0, 2 * math.pi - 1e-3, T))
    m = crank_model()
    place(m, angles)
    assert solve_feasibility(m) == "optimal"
    assert m.circle.L.value == pytest.approx(0.8, rel=0.01)
    swapped = angles[[0, 1, 3, 2, 4, 5]]
    if abs(angles[3] - angles[2]) < 2 * math.pi / SECTORS:     # keep the swap visible to the sectors
        swapped = angles[[0, 3, 2, 1, 4, 5]]
    m = crank_model()
    place(m, swapped)
    assert solve_feasibility(m) == "infeasible"


def test_options_are_checked_and_the_block_pickles():
    m = crank_model()
    assert m.order.sectors == 2 * SECTORS and m.order.n_binaries == math.ceil(math.log2(T))
    pickle.loads(pickle.dumps(m))
    m.other = LogChoice([0], n=4)
    with pytest.raises(OptionsError, match="two samples or more"):
        m.bad = CrankOrder(choices=m.other)
    with pytest.raises(OptionsError, match="LogChoice"):
        m.bad2 = CrankOrder(choices={0: m.V[0, 0], 1: m.V[1, 0]})
