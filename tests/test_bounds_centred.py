"""The centred (mean-value) bound of a box (linkage_micp.bounds.centred): its Jacobian matches
finite differences, its interval Jacobian encloses the Jacobian of thousands of linkages in the
box, its convex bound never exceeds the exact error of a linkage in the box, and it is sharper
than the enclosures on small boxes near a good fit."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from linkage_micp.bounds.enclosure import dyad_disk
from linkage_micp.bounds.centred import centre_jacobian, convex_lower_bound, interval_jacobian
from linkage_micp.bounds.search import Layout, Task, _enclosures, box_bounds, evaluate
from linkage_micp.enumeration import enumerate_topologies
from linkage_micp.kinematics import crank_angles, simulate
from linkage_micp.references import compact_five_node
from linkage_micp.target import normalize

MIN_SIN = math.sin(math.radians(5))
FOUR_BAR = enumerate_topologies(4)[0]
TOPOLOGIES = [*enumerate_topologies(4), *enumerate_topologies(5)[1:3]]


def _task(topology, samples=10, seed=0) -> Task:
    rng = np.random.default_rng(seed)
    layout = Layout(topology)
    lo, hi = layout.initial_box(1.5, 0.1)
    q = normalize(simulate(compact_five_node(), samples).end_effector_path)[0]
    return Task(topology, int(rng.choice((1, -1))), tuple(int(v) for v in rng.choice((1, -1), len(layout.movable))),
                lo, hi, q, 1.5, MIN_SIN, math.inf, 0.5, 1e-12, 10**6, None)


def _members(task: Task, rng, count: int) -> np.ndarray:
    x = task.lo + rng.random((1000 * count, len(task.lo))) * (task.hi - task.lo)
    return x[np.isfinite(evaluate(task, x))][:count]


def _boxes_around(task, x, rng, fraction):
    width = fraction * (task.hi - task.lo)
    lo = x - rng.random(x.shape) * width
    return lo, lo + width


def test_the_centre_jacobian_matches_finite_differences():
    task = _task(FOUR_BAR)
    x = _members(task, np.random.default_rng(1), 20)
    layout, angles = Layout(FOUR_BAR), crank_angles(len(task.target))
    pos, jac = centre_jacobian(layout, task.direction, task.orientations, angles, x)
    step = 1e-6
    for p in range(x.shape[1]):
        moved = x.copy()
        moved[:, p] += step
        diff = (centre_jacobian(layout, task.direction, task.orientations, angles, moved)[0][-1] - pos[-1]) / step
        assert np.allclose(diff, jac[-1][..., p], atol=1e-3 * (1 + np.abs(jac[-1][..., p]).max()))


@pytest.mark.parametrize("topology", TOPOLOGIES, ids=lambda t: str(t.parents))
def test_the_interval_jacobian_encloses_every_linkage_of_a_certified_box(topology):
    rng = np.random.default_rng(4)
    task = _task(topology)
    layout, angles = Layout(topology), crank_angles(len(task.target))
    x = _members(task, rng, 200)
    checked = 0
    for fraction in (1e-4, 1e-3):
        lo, hi = _boxes_around(task, x, rng, fraction)
        disks, enclosure, _ = _enclosures(task, lo, hi, 0.0)
        centre = centre_jacobian(layout, task.direction, task.orientations, angles, (lo + hi) / 2)[0]
        (j_lo, j_hi), ok = interval_jacobian(layout, task.direction, angles, lo, hi, [*disks, dyad_disk(enclosure)],
                                             centre)
        for _ in range(30):           # random linkages in each certified box (none needs to be in the class)
            p = lo + rng.random(lo.shape) * (hi - lo)
            jac = centre_jacobian(layout, task.direction, task.orientations, angles, p)[1][-1]
            slack = 1e-9 * (1 + np.abs(jac))
            assert np.all(((jac >= j_lo - slack) & (jac <= j_hi + slack))[ok])
            checked += int(ok.sum())
    assert checked >= (1000 if topology.size == 4 else 300)     # K = 5 linkages rarely assemble at random


@pytest.mark.parametrize("topology", TOPOLOGIES, ids=lambda t: str(t.parents))
def test_box_bounds_with_the_centred_form_never_exceed_the_exact_error(topology):
    rng = np.random.default_rng(8)
    task = _task(topology, samples=6)
    x = _members(task, rng, 100)
    checked = 0
    for fraction in (1e-4, 1e-3, 1e-2):
        lo, hi = _boxes_around(task, x, rng, fraction)
        bound = box_bounds(task, lo, hi)
        for _ in range(10):
            p = lo + rng.random(lo.shape) * (hi - lo)
            exact = evaluate(task, p)
            assert np.all(bound <= exact * (1 + 1e-9) + 1e-12)
            checked += int(np.isfinite(exact).sum())
    assert checked >= (1000 if topology.size == 4 else 100)


def test_the_convex_bound_is_at_most_the_model_minimum():
    """The linearization bound never exceeds g at any point of the box (brute force over points)."""
    rng = np.random.default_rng(2)
    n, samples, dims = 200, 6, 5
    residual = rng.normal(size=(n, samples, 2))
    jac = rng.normal(size=(n, samples, 2, dims))
    radius = rng.random((n, samples)) * 0.3
    half = rng.random((n, dims)) * 0.5
    bound = convex_lower_bound(residual, jac, radius, half)
    delta = (rng.random((400, n, dims)) * 2 - 1) * half
    y = residual + np.einsum("ntcp,knp->kntc", jac, delta)
    g = (np.maximum(np.hypot(y[..., 0], y[..., 1]) - radius, 0.0) ** 2).sum(-1)
    assert np.all(bound <= g.min(0) * (1 + 1e-9) + 1e-12)
    assert np.median(bound / g.min(0)) > 0.9          # and it is close to the minimum


def test_on_small_boxes_the_centred_form_is_sharper_than_the_enclosures():
    rng = np.random.default_rng(11)
    task = _task(FOUR_BAR)
    x = _members(task, rng, 200)
    lo, hi = _boxes_around(task, x, rng, 1e-4)
    centred, plain = box_bounds(task, lo, hi), box_bounds(replace(task, centred=False), lo, hi)
    assert np.all(centred >= plain)
    gap = lambda bound: evaluate(task, x) - bound  # noqa: E731
    assert np.median(gap(centred) / gap(plain)) < 0.7       # measured: about 0.52
