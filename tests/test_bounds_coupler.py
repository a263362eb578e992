"""The coupler elimination (linkage_micp.bounds.coupler): the identity it rests on, its box
bound against the exact errors of thousands of random four-bars, the linkage it builds from a
box, and the search's tasks over it."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from linkage_micp.bounds import class_tasks
from linkage_micp.bounds.coupler import Coupler, coupler_of
from linkage_micp.bounds.search import (Layout, Task, _centres, _positions, _w_space, coupler_box_bounds, evaluate,
                                        orientation_choices, run_task, tip_variants)
from linkage_micp.enumeration import enumerate_topologies
from linkage_micp.kinematics import simulate
from linkage_micp.references import compact_five_node, compact_four_bar
from linkage_micp.target import normalize

MIN_SIN = math.sin(math.radians(5))
FOUR_BAR = enumerate_topologies(4)[0]


def _task(q, rng, **changes) -> Task:
    lo, hi = Layout(FOUR_BAR).initial_box(1.5, 0.1)
    settings = dict(topology=FOUR_BAR, direction=int(rng.choice((1, -1))),
                    orientations=tuple(int(v) for v in rng.choice((1, -1), 2)), lo=lo, hi=hi, target=q, box=1.5,
                    min_sin=MIN_SIN, cutoff=math.inf, rel_tol=0.5, abs_tol=1e-12, max_boxes=10**6, deadline=None,
                    coupler=True)
    return Task(**{**settings, **changes})


def _complex(points):
    return points[..., 0] + 1j * points[..., 1]


def _in_w_space(task, x):
    """Members' parameters with the end effector's rods replaced by ``w = (D - P) / (E - P)``."""
    positions, _ = _positions(task, x)
    base, tip, end = (_complex(positions[:, 0, i]) for i in (0, 2, 3))
    w = (tip - base) / (end - base)
    out = x.copy()
    out[:, 8], out[:, 9] = w.real, w.imag
    return out


def _members(task, rng, count):
    """``count`` random four-bars of the class in the task's box."""
    found = []
    while sum(map(len, found)) < count:
        x = task.lo + rng.random((200_000, len(task.lo))) * (task.hi - task.lo)
        found.append(x[np.isfinite(evaluate(task, x))])
    return np.concatenate(found)[:count]


def test_the_four_bars_are_couplers_and_the_dyad_is_not():
    assert coupler_of(FOUR_BAR) == Coupler(base=0, tip=2, anchor=1, rod=0, flip=1)
    assert coupler_of(enumerate_topologies(4)[1]) == Coupler(base=1, tip=2, anchor=0, rod=1, flip=1)
    assert coupler_of(enumerate_topologies(3)[0]) is None
    assert orientation_choices(FOUR_BAR) == [(1, 1), (1, -1)]


def test_the_end_effector_error_is_m_times_the_tip_offset_from_its_star_point():
    rng = np.random.default_rng(1)
    q = normalize(simulate(compact_five_node(), 10).end_effector_path)[0]
    task = _task(q, rng)
    x = _members(task, rng, 200)
    positions, _ = _positions(task, x)
    base, tip, end = (_complex(positions[:, :, i]) for i in (0, 2, 3))
    w = _complex(_in_w_space(task, x)[:, 8:10])[:, None]
    star = (1 - w) * base + w * _complex(q)
    assert np.allclose(end - _complex(q), (tip - star) / w, atol=1e-9)


@pytest.mark.parametrize("seed", range(4))
def test_coupler_box_bounds_never_exceed_the_exact_error_of_a_four_bar_in_the_box(seed):
    rng = np.random.default_rng(seed)
    q = normalize(simulate(compact_five_node(), 10).end_effector_path)[0]
    task = _task(q, rng)
    x = _members(task, rng, 300)
    xw = _in_w_space(task, x)
    lo, hi = _w_space(task)
    assert np.all((xw >= lo - 1e-12) & (xw <= hi + 1e-12))
    exact, tight = evaluate(task, x), []
    for fraction in (0.0, 0.001, 0.01, 0.1, 0.5):
        width = fraction * (hi - lo)
        box_lo = np.minimum(np.maximum(lo, xw - rng.random(xw.shape) * width), xw)
        box_hi = np.maximum(np.minimum(hi, box_lo + width), xw)
        bound, weights = coupler_box_bounds(task, box_lo, box_hi)
        assert np.all(bound <= exact * (1 + 1e-9) + 1e-12)
        assert np.all(weights >= 0) and np.all(weights[:, [6, 7]] == 0)      # the tip's rods are eliminated
        tight.append(np.median(bound / exact))
    assert len(x) == 300 and tight[0] > 0.05 and tight[0] >= tight[-1]


def test_the_linkage_of_a_point_box_at_a_four_bar_target_reproduces_it():
    points = simulate(compact_four_bar(), 10).end_effector_path
    q, norm = normalize(points)
    unit = norm.linkage_to_unit(compact_four_bar())
    x = np.array([[*unit.motor.center, unit.motor.radius, unit.motor.phase % (2 * math.pi),
                   *unit.nodes[1].position, *unit.nodes[2].lengths, *unit.nodes[3].lengths]])
    task = _task(q, np.random.default_rng(0), direction=unit.motor.direction,
                 orientations=(unit.nodes[2].orientation, unit.nodes[3].orientation))
    assert evaluate(task, x)[0] < 1e-20
    xw = _in_w_space(task, x)
    bound, _ = coupler_box_bounds(task, xw, xw)
    assert bound[0] < 1e-12
    assert evaluate(task, _centres(task, xw, xw))[0] < 1e-18


def test_class_tasks_fix_only_the_end_effector_orientation_of_a_coupler():
    q = normalize(simulate(compact_five_node(), 6).end_effector_path)[0]
    tasks = class_tasks(q, FOUR_BAR, box=1.5, min_length=0.1, min_sin=MIN_SIN, rel_tol=1.0, abs_tol=1e-12,
                        max_boxes=10, deadline=None, cells=2)
    assert len(tasks) == 2 * 2 * 2 and {t.orientations[0] for t in tasks} == {1} and all(t.coupler for t in tasks)


def test_a_coupler_task_meets_a_four_bar_whose_tip_takes_the_other_orientation():
    """The subtrees fix the tip's orientation to +1 (its bound holds for both), so the
    linkages they meet must try both: a target traced with the tip at -1 is met exactly, and
    the result names the orientations its best parameters are evaluated with."""
    original = compact_four_bar()
    linkage = replace(original, nodes=tuple(replace(n, orientation=-1) if n.id == "c" else n for n in original.nodes))
    points = simulate(linkage, 10).end_effector_path
    q, norm = normalize(points)
    unit = norm.linkage_to_unit(linkage)
    x = np.array([*unit.motor.center, unit.motor.radius, unit.motor.phase % (2 * math.pi),
                  *unit.nodes[1].position, *unit.nodes[2].lengths, *unit.nodes[3].lengths])
    lo, hi = Layout(FOUR_BAR).initial_box(2.0, 0.1)         # its fixed node is 1.6 from the centre
    half = 0.01 * (hi - lo)
    lo[:6], hi[:6] = x[:6] - half[:6], x[:6] + half[:6]        # a cell of crank and fixed node; the rods free
    task = _task(q, np.random.default_rng(0), direction=unit.motor.direction, orientations=(1, unit.nodes[3].orientation),
                 lo=lo, hi=hi, box=2.0, max_boxes=20_000)
    assert evaluate(task, x[None])[0] > 1.0           # the task's own orientations miss the target ...
    result = run_task(task)
    assert result.orientations == (-1, unit.nodes[3].orientation) and result.upper < 1e-10   # ... its tip variant meets it
    assert result.upper == pytest.approx(float(evaluate(replace(task, orientations=result.orientations),
                                                        result.best[None])[0]), abs=1e-15)
    assert tip_variants(task)[1].orientations == result.orientations and len(tip_variants(replace(task, coupler=False))) == 1
