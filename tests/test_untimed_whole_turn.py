"""Free timing over the whole turn (docs/timing.md, *The whole turn*): the fits and refinement hold
the linkage assembled and non-singular between clustered matched angles, not only at them; the
free fits start from the timed angles too."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pyomo.environ as pe
import pytest

from linkage_micp.incumbent.angles import TIMED_SHARE, check_angles, start_timings
from linkage_micp.incumbent.problem import Problem
from linkage_micp.kinematics import crank_angles, simulate
from linkage_micp.refine import build_refine_model
from linkage_micp.refine_free import initialize_angles, pose_angles, violated_turns
from linkage_micp.timing import CHECKS, check_turns
from linkage_micp.synthesis import synthesize
from linkage_micp.target import load_target, normalize
from linkage_micp.timing import untimed_samples
from linkage_micp.topology import Topology
from test_refine import TRUE, four_bar

TREFOIL = Path(__file__).resolve().parents[1] / "benchmarks" / "targets" / "digitized" / "trefoil.csv"


def _uneven(seed: int, count: int) -> np.ndarray:
    return 0.4 + np.sort(np.random.default_rng(seed).uniform(0.0, 2 * math.pi - 0.5, count))


def _violations(m: pe.ConcreteModel) -> float:
    """Largest violation of any active constraint of ``m`` at its variables' values."""
    worst = 0.0
    for c in m.component_data_objects(pe.Constraint, active=True):
        body = pe.value(c.body)
        if c.has_lb():
            worst = max(worst, pe.value(c.lower) - body)
        if c.has_ub():
            worst = max(worst, body - pe.value(c.upper))
    return worst


def test_check_poses_admit_the_true_linkages_poses_over_the_whole_turn():
    angles = _uneven(5, 10)
    target = simulate(TRUE, angles).end_effector_path
    unit, frame = normalize(target)
    linkage = frame.linkage_to_unit(TRUE)
    turns = check_turns(12)
    m = build_refine_model(linkage, unit, min_transmission_angle=math.radians(10), box=5.0, min_length=1e-3,
                           timing="free", frame=frame, checks=turns)
    assert len(m.CHECK) == 12 and len(m.POSE) == 22 and len(m.check_pin) == 24
    assert len(m.transmission) == 2 * 22 and len(m.e) == 2 * 10     # checks: no error term
    poses = simulate(linkage, pose_angles(angles, turns)).positions
    for (i, d, k), var in m.N.items():
        var.set_value(float(poses[d, i, k]))
    for k in m.XY:
        m.c[k].set_value(linkage.motor.center[k])
    m.mechanism.r.set_value(linkage.motor.radius)
    for p, i in m.ROD:
        node = linkage.nodes[i]
        m.L[p, i].set_value(node.lengths[node.parents.index(linkage.nodes[p].id)])
    for d in m.D:
        for k in m.XY:
            m.e[d, k].set_value(float(poses[d, linkage.end_effector_index, k] - pe.value(m.target[d, k])))
    initialize_angles(m, angles)
    assert _violations(m) < 1e-9
    m.N[linkage.motor_index, 15, 0].set_value(pe.value(m.N[linkage.motor_index, 15, 0]) + 0.1)
    assert _violations(m) > 0.05                # a crank pin off its check turn is refused


def test_violated_turns_mark_every_stretch_that_locks_or_goes_singular():
    assert len(violated_turns(TRUE, math.sin(math.radians(10)))) == 0     # min 43.8 degrees
    strict = math.sin(math.radians(60))
    found = violated_turns(TRUE, strict)
    assert len(found) >= 1
    assert np.all(np.abs(simulate(TRUE, found).sin_angles[:, 2:]).min(axis=1) < strict)
    locking = four_bar(rocker=(2.0, 2.0))       # the crank pin leaves the rocker's reach
    assert not simulate(locking, 720).assembles
    turns = violated_turns(locking, 0.1)
    assert len(turns) >= 1 and not simulate(locking, turns).assembles


def test_free_fits_check_a_fixed_grid_over_the_whole_turn():
    angles = check_angles("free")
    assert len(angles) == CHECKS and len(check_angles("timed")) == 0
    np.testing.assert_allclose(np.diff(angles), 2 * math.pi / CHECKS)
    topology = Topology(("motor", "fixed", "movable", "movable"), (None, None, (0, 1), (0, 2)), 3)
    target = simulate(TRUE, 8).end_effector_path
    problem = Problem(topology, target, crank_angles(8), 1, 0.1, 1.0, 5.0, timing="free", checks=angles)
    x = np.zeros((3, problem.geometry + 8))
    grid, d_grid = problem.grid(x, True)
    assert grid.shape == (3, 8 + CHECKS) and d_grid.shape == (3, 8 + CHECKS, problem.geometry + 8)
    np.testing.assert_allclose(grid[:, 8:], np.broadcast_to(angles, (3, CHECKS)))
    assert not d_grid[:, 8:].any() and d_grid[:, 1:8, problem.geometry:].any()


def test_free_fits_start_from_the_timed_angles_too():
    target = simulate(TRUE, 12).end_effector_path
    (timed, timed_count), (drawn, drawn_count) = start_timings(target, 40)
    assert timed_count == round(TIMED_SHARE * 40) and timed_count + drawn_count == 40
    np.testing.assert_array_equal(timed[0], target)
    np.testing.assert_allclose(timed[1], crank_angles(12))
    assert not np.allclose(drawn[1], crank_angles(12))


def test_free_timing_ties_timed_timing_on_a_timed_curve_at_equal_work():
    target = simulate(TRUE, 12).end_effector_path * 20.0 + np.array([100.0, -40.0])
    runs = {t: synthesize(target, max_nodes=4, micp=False, timing=t, incumbent_work=64, time_limit=600)
            for t in ("timed", "free")}
    assert runs["timed"].verification.valid and runs["free"].verification.valid
    assert runs["free"].verification.error.rms_rel <= max(runs["timed"].verification.error.rms_rel * 1.001, 1e-9)


@pytest.mark.skipif(not TREFOIL.exists(), reason="benchmarks/targets/digitized/trefoil.csv not in this tree")
def test_a_dense_clustered_drawing_gets_an_answer_that_verifies_over_the_whole_turn():
    drawing = load_target(TREFOIL)                  # 450 unevenly spaced points, three crossings
    result = synthesize(drawing, max_nodes=4, micp=False, timing="free", samples=16, incumbent_work=96,
                        time_limit=900)
    assert len(result.samples) == 16 and result.target.shape == (450, 2)
    assert result.linkage is not None and result.verification.valid
    assert result.verification.error.assembles and result.verification.error.rms_rel < 0.1
    assert np.all(np.diff(result.verification.angles) >= 0)
    assert untimed_samples(drawing, 16).shape == (16, 2)
