"""Exact refinement (Eq. NLP) with Ipopt: recovery of a four-bar and Jansen's leg, constraints,
units, user constraints, options."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pyomo.environ as pe
import pytest

pytest.importorskip("cyipopt")

from linkage_micp.errors import OptionsError, TargetCurveError
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage, Motor, Node
from linkage_micp.references import jansen
from linkage_micp.refine import RefineResult, refine

T = 12


def four_bar(
    center=(0.0, 0.0), radius=1.0, phase=0.3, ground=(3.5, 0.4), rocker=(3.6, 3.0), coupler=(2.2, 2.0)
) -> Linkage:
    """A crank-rocker four-bar with a coupler point (K = 4), min |sin| about 0.69 over the cycle."""
    return Linkage(
        Motor(center, radius, phase, 1),
        (
            Node("crank", "motor"),
            Node("ground", "fixed", position=ground),
            Node("rocker", "movable", parents=("crank", "ground"), lengths=rocker, orientation=1),
            Node("coupler", "movable", parents=("crank", "rocker"), lengths=coupler, orientation=-1),
        ),
        end_effector="coupler",
    )


def geometry(linkage: Linkage) -> np.ndarray:
    """Every geometric parameter of a four-bar as one vector (for comparisons)."""
    m = linkage.motor
    return np.array(
        [*m.center, m.radius, m.phase, *linkage.node("ground").position,
         *linkage.node("rocker").lengths, *linkage.node("coupler").lengths]
    )


TRUE = four_bar()
PERTURBED = four_bar(
    center=(0.1, -0.08), radius=1.06, phase=0.25, ground=(3.4, 0.5), rocker=(3.5, 3.1), coupler=(2.3, 1.9)
)
TARGET = simulate(TRUE, T).end_effector_path


def test_recovers_four_bar_from_perturbed_start():
    result = refine(PERTURBED, TARGET)
    assert isinstance(result, RefineResult)
    assert result.success and result.nlp.success
    assert result.verification.rms_rel < 1e-8
    assert result.error_before > 1e-2 > 1e-14 > result.error_after
    np.testing.assert_allclose(geometry(result.linkage), geometry(TRUE), atol=1e-6)
    assert result.linkage.ids == TRUE.ids and result.linkage.end_effector == "coupler"


def test_recovers_jansen_in_millimetres():
    """K = 7, lengths in mm, 1% perturbed: back to the holy numbers (the leg is ill-conditioned,
    so the recovery is limited to ~1e-9 relative; at T = 24 its angles reach 8.8 degrees)."""
    true = jansen()
    target = simulate(true, 24).end_effector_path
    rng = np.random.default_rng(1)
    nodes = tuple(
        replace(n, lengths=tuple(np.array(n.lengths) * (1 + 0.01 * rng.normal(size=2)))) if n.lengths else n
        for n in true.nodes
    )
    start = replace(true, nodes=nodes, motor=replace(true.motor, radius=1.01 * true.motor.radius))
    result = refine(start, target, min_transmission_angle=math.radians(5.0))
    assert result.success
    assert result.error_before > 10.0 and result.verification.rms_rel < 1e-7
    for got, want in zip(result.linkage.nodes, true.nodes):
        if want.lengths:
            assert got.lengths == pytest.approx(want.lengths, abs=1e-2)


def test_exact_start_stays_exact():
    result = refine(TRUE, TARGET)
    assert result.success and result.verification.rms_rel < 1e-9
    np.testing.assert_allclose(geometry(result.linkage), geometry(TRUE), atol=1e-8)


def test_ipopt_objective_equals_resimulated_error():
    """On a target no four-bar traces exactly, Ipopt's objective is the exact re-simulated error."""
    rng = np.random.default_rng(3)
    noisy = TARGET + 0.05 * rng.normal(size=TARGET.shape)
    result = refine(TRUE, noisy)
    assert result.success
    assert result.error_after > 1e-4
    assert result.objective == pytest.approx(result.error_after, rel=1e-8)
    assert result.error_after <= result.error_before
    m = result.model
    solved_path = np.array([[pe.value(m.N[3, d, k]) for k in (0, 1)] for d in range(T)])
    offset = np.array([pe.value(m.offset[k]) for k in (0, 1)])
    np.testing.assert_allclose(
        pe.value(m.scale) * solved_path + offset, simulate(result.linkage, T).end_effector_path, atol=1e-9
    )


def test_min_transmission_angle_is_respected_at_every_sample():
    """Asking for more than the true four-bar's angles forces a different, non-singular answer."""
    sample_min = np.nanmin(np.abs(simulate(TRUE, T).sin_angles))
    theta = math.asin(min(sample_min + 0.1, 0.95))
    result = refine(PERTURBED, TARGET, min_transmission_angle=theta)
    assert result.nlp.success
    sines = simulate(result.linkage, T).sin_angles[:, 2:]
    orientations = [n.orientation for n in result.linkage.nodes[2:]]
    assert orientations == [1, -1]
    assert np.all(sines * orientations >= math.sin(theta) - 1e-7)
    assert result.error_after > 1e-8  # the exact answer is cut off
    assert result.error_after <= result.error_before
    assert result.objective == pytest.approx(result.error_after, rel=1e-6)


def test_units_do_not_change_the_answer():
    """A target in millimetres far from the origin gives the unit-box answer, mapped back."""
    scale, offset = 250.0, np.array([1e4, -3e3])
    side = np.max(TARGET.max(axis=0) - TARGET.min(axis=0))
    centre = (TARGET.max(axis=0) + TARGET.min(axis=0)) / 2
    unit_target = (TARGET - centre) / side
    unit_start = PERTURBED.transformed(1 / side, -centre / side)
    mm_target = scale * unit_target + offset
    mm_start = unit_start.transformed(scale, offset)

    unit = refine(unit_start, unit_target)
    mm = refine(mm_start, mm_target)
    assert unit.success and mm.success
    assert mm.verification.rms_rel < 1e-8
    np.testing.assert_allclose(
        geometry(mm.linkage), geometry(unit.linkage.transformed(scale, offset)), rtol=1e-9, atol=1e-6
    )
    assert mm.nlp.iterations == unit.nlp.iterations


def test_extra_constraints_are_honoured():
    """A user constraint fixing the crank centre (given in user units) holds in the answer."""
    wanted = (0.3, -0.2)

    def fix_centre(m):
        for k in m.XY:
            m.c[k].fix((wanted[k] - pe.value(m.offset[k])) / pe.value(m.scale))

    def ground_left_of(m):
        m.ground_bound = pe.Constraint(m.D, rule=lambda m, d: m.N[1, d, 0] <= 0.2)

    fixed = refine(PERTURBED, TARGET, extra=fix_centre)
    assert fixed.nlp.success
    assert fixed.linkage.motor.center == pytest.approx(wanted, abs=1e-12)
    assert fixed.error_after > 1e-8 and fixed.objective == pytest.approx(fixed.error_after, rel=1e-6)

    bounded = refine(PERTURBED, TARGET, extra=ground_left_of)
    x_max = 0.2 * pe.value(bounded.model.scale) + pe.value(bounded.model.offset[0])
    assert bounded.linkage.node("ground").position[0] <= x_max + 1e-7


def test_unassembled_start_is_filled_from_nearest_sample():
    """A start that locks at some samples still refines (error_before is infinite).

    From this start Ipopt finds a nearby local optimum, not the true four-bar.
    """
    start = four_bar(rocker=(2.5, 1.8))
    broken = np.isnan(simulate(start, T).positions[:, 2, 0])
    assert broken.any() and not broken.all()
    result = refine(start, TARGET)
    assert math.isinf(result.error_before)
    assert result.success and result.verification.rms_rel < 0.01
    assert result.objective == pytest.approx(result.error_after, rel=1e-8)


def test_opposite_direction_is_tried_when_direction_is_free():
    backwards = replace(TRUE, motor=replace(TRUE.motor, direction=-1))
    fixed = refine(backwards, TARGET)
    free = refine(backwards, TARGET, fix_direction=False)
    assert fixed.linkage.motor.direction == -1 and fixed.error_after > 1e-3
    assert free.linkage.motor.direction == 1 and free.success and free.error_after < 1e-14
    assert free.error_before == fixed.error_before


def test_box_bounds_every_node():
    result = refine(PERTURBED, TARGET, box=0.6)
    m = result.model
    values = np.array([v.value for v in m.N.values()] + [v.value for v in m.c.values()])
    assert np.all(np.abs(values) <= 0.6 + 1e-7)


def test_bad_inputs_raise():
    with pytest.raises(TargetCurveError, match="zero bounding box"):
        refine(TRUE, np.ones((T, 2)))
    with pytest.raises(TargetCurveError, match="shape \\(T, 2\\)"):
        refine(TRUE, TARGET[:, :1])
    with pytest.raises(OptionsError, match="min_transmission_angle"):
        refine(TRUE, TARGET, min_transmission_angle=2.0)
    with pytest.raises(OptionsError, match="initial_positions"):
        refine(TRUE, TARGET, initial_positions=np.zeros((T, 3, 2)))
    locked = four_bar(rocker=(0.5, 0.5))
    with pytest.raises(OptionsError, match="'rocker' assembles at none"):
        refine(locked, TARGET)


# --- free timing (docs/timing.md) -------------------------------------------------------------


def uneven_target(T: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """The true four-bar's coupler at ``T`` sorted random crank angles (not given to refine)."""
    angles = 0.7 + np.sort(np.random.default_rng(seed).uniform(0.0, 2 * math.pi, T))
    return simulate(TRUE, angles).end_effector_path, angles


@pytest.mark.parametrize("T, seed", [(20, 2), (20, 3)])
def test_free_timing_recovers_a_target_sampled_at_unknown_uneven_angles(T, seed):
    target, _ = uneven_target(T, seed)
    timed = refine(PERTURBED, target)
    assert timed.verification.rms_rel > 1e-3           # no linkage meets these rows at 2*pi*d/T
    result = refine(PERTURBED, target, timing="free")
    assert result.success and result.verification.rms_rel < 1e-8
    assert result.error_after < 1e-6 * result.error_before
    m = result.model
    cosines = [pe.value(m.half[d, 0]) for d in m.LATER]
    assert all(b <= a + 1e-9 for a, b in zip(cosines, cosines[1:]))     # ordered half angles
    turns = 2 * np.arccos(np.clip(cosines, -1.0, 1.0))
    angles = result.verification.angles
    np.testing.assert_allclose(turns, angles[1:] - angles[0], atol=1e-5)


def test_free_timing_model_replaces_the_crank_steps_and_clones():
    target, _ = uneven_target(8, 4)
    result = refine(TRUE, target, timing="free", closed=False)
    m = result.model
    assert m.component("crank_step") is None and len(m.crank_pin) == 2 * 7 and len(m.crank_order) == 6
    assert result.verification.rms_rel < 1e-8 and not result.verification.closed
    m.clone()
    assert refine(TRUE, simulate(TRUE, 8).end_effector_path).model.component("half") is None


def test_free_timing_is_checked():
    with pytest.raises(OptionsError, match="timing must be one of"):
        refine(TRUE, TARGET, timing="untimed")
