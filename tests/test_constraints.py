"""Design constraints: validation, dense checks, exact refinement with Ipopt, MICP big-M forms."""

from __future__ import annotations

import numpy as np
import pyomo.environ as pyo
import pytest

from linkage_micp.constraints import (BoundedRegion, FixedCentre, FixedPivot, ForbiddenRegion,
                                      RodLengthLimits, SizeLimits, apply_to_micp, check, refine_extra)
from linkage_micp.errors import OptionsError
from linkage_micp.extract import constraint_violations, set_start
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.model import MICPOptions, build_model
from linkage_micp.references import compact_four_bar, four_bar
from linkage_micp.topology import Topology
from linkage_micp.verify import verify

# four_bar(): crank circle of radius 1 about the origin, ground (4, 0); the rocker pin and the
# coupler point stay in y >= 1.49, every pivot in [-1, 4] x [-1, 2.95].
ROOMY = [(-1.5, -1.5), (4.5, -1.5), (4.5, 3.5), (-1.5, 3.5)]
NARROW = [(-1.5, -1.5), (3.5, -1.5), (3.5, 3.5), (-1.5, 3.5)]   # the ground (4, 0) is outside
CLEAR = [(2.0, -2.0), (3.0, -2.0), (2.5, -0.5)]                   # below the coupler, off the crank
ON_GROUND = [(3.8, -0.2), (4.2, -0.2), (4.2, 0.2), (3.8, 0.2)]


def rectangle(x0, y0, x1, y1):
    return [(x0, y0), (x1, y0), (x1, y1), (x0, y1)]


@pytest.mark.parametrize("polygon, words", [
    ([(0, 0), (1, 0)], "at least 3"),
    ([(0, 0), (0, 1), (1, 1), (1, 0)], "clockwise"),
    ([(0, 0), (2, 0), (1, 0.2), (1, 2)], "not strictly convex"),
    ([(0, 0), (1, 0), (2, 0), (1, 1)], "not strictly convex"),
    ([(0, 0), (1, 0), (1, 0), (0, 1)], "repeats a vertex"),
])
def test_bad_polygons_are_refused(polygon, words):
    for kind in (BoundedRegion, ForbiddenRegion):
        with pytest.raises(OptionsError, match=words):
            kind(polygon)


def test_bad_limits_are_refused():
    with pytest.raises(OptionsError, match="min_length"):
        RodLengthLimits(min_length=2.0, max_length=1.0)
    with pytest.raises(OptionsError, match="give min_length"):
        RodLengthLimits()
    with pytest.raises(OptionsError, match="tol"):
        FixedCentre(0.0, 0.0, tol=-1.0)


def test_fixed_centre_check():
    assert check(four_bar(), [FixedCentre(0.0, 0.0)]) == []
    assert check(four_bar(), [FixedCentre(0.05, 0.0, tol=0.1)]) == []
    (message,) = check(four_bar(), [FixedCentre(0.5, 0.0, tol=0.1)])
    assert message.startswith("FixedCentre: crank centre")


def test_bounded_region_check():
    assert check(four_bar(), [BoundedRegion(ROOMY)]) == []
    (message,) = check(four_bar(), [BoundedRegion(NARROW)])
    assert "ground leaves the region by 0.5" in message
    # the end effector is free to leave; the crank centre is not
    assert check(four_bar(), [BoundedRegion(rectangle(-1.5, -1.5, 4.5, 3.0))]) == []
    messages = check(four_bar(), [BoundedRegion(rectangle(0.5, -1.5, 4.5, 3.5))])
    assert any(m.startswith("BoundedRegion: crank centre") for m in messages)
    assert any("crank leaves" in m for m in messages)


def test_forbidden_region_check():
    assert check(four_bar(), [ForbiddenRegion(CLEAR)]) == []
    (message,) = check(four_bar(), [ForbiddenRegion(ON_GROUND)])
    assert "ground enters the forbidden region" in message
    # the end effector counts: a square on its path
    messages = check(four_bar(), [ForbiddenRegion(rectangle(0.97, 2.4, 1.17, 2.6))])
    assert messages and all("coupler enters" in m for m in messages)


def test_rod_length_check():
    # compact_four_bar: crank 0.27, rods 0.56 .. 0.92
    assert check(compact_four_bar(), [RodLengthLimits(min_length=0.25, max_length=0.95)]) == []
    messages = check(compact_four_bar(), [RodLengthLimits(min_length=0.3, max_length=0.9)])
    assert len(messages) == 2
    assert any("crank radius" in m for m in messages) and any("rod c-e" in m for m in messages)


# ---------------------------------------------------------------------------- refinement

T = 12
TARGET = simulate(four_bar(), T).end_effector_path


def test_refine_pins_crank_centre():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    pin = FixedCentre(0.1, -0.05)
    result = refine(four_bar(), TARGET, extra=refine_extra([pin]))
    assert result.success
    assert np.allclose(result.linkage.motor.center, (0.1, -0.05), atol=1e-8, rtol=0)
    assert check(result.linkage, [pin]) == []
    assert verify(result.linkage, TARGET).valid
    assert result.model.design_constraints[0].parent_block() is result.model


def test_refine_keeps_nodes_inside_region():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    # the start's ground pivot (4, 0) is outside: it must move to x <= 3.9
    region = BoundedRegion(rectangle(-1.5, -1.5, 3.9, 3.5))
    result = refine(four_bar(), TARGET, extra=refine_extra([region]))
    assert result.success
    m = result.model
    scale, offset = pyo.value(m.scale), np.array([pyo.value(m.offset[k]) for k in (0, 1)])
    ee = pyo.value(m.end_effector)
    for i in m.NODE:
        if i == ee:
            continue
        samples = np.array([[pyo.value(m.N[i, d, k]) for k in (0, 1)] for d in m.D]) * scale + offset
        assert samples[:, 0].max() <= 3.9 + 1e-7
        assert samples[:, 0].min() >= -1.5 - 1e-7
    assert result.linkage.node("ground").position[0] <= 3.9 + 1e-7
    assert check(result.linkage, [region]) == []
    assert verify(result.linkage, TARGET).valid


def test_refine_rod_limits_and_forbidden_region():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    limits = RodLengthLimits(max_length=3.2)   # the rocker (3.5) must shorten
    forbid = ForbiddenRegion(CLEAR)
    result = refine(four_bar(), TARGET, extra=refine_extra([limits, forbid]))
    assert result.success
    assert max(max(n.lengths) for n in result.linkage.nodes if n.lengths) <= 3.2 * (1 + 1e-7)
    assert check(result.linkage, [limits, forbid]) == []
    m = result.model
    block = m.design_constraints[1]
    assert len(block.outside) == len(m.NODE) * T


def test_refine_pushes_node_out_of_forbidden_region():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    # the start's ground pivot (4, 0) is 0.1 inside, nearest the left edge x = 3.9
    forbid = ForbiddenRegion(rectangle(3.9, -0.3, 4.5, 0.3))
    assert check(four_bar(), [forbid])
    result = refine(four_bar(), TARGET, extra=refine_extra([forbid]))
    assert result.success
    assert result.model.design_constraints[0].side[1, 0] == 3     # edge 3: x >= 3.9
    assert result.linkage.node("ground").position[0] <= 3.9 + 1e-7
    assert check(result.linkage, [forbid]) == []
    assert verify(result.linkage, TARGET).valid


# ---------------------------------------------------------------------------------- MICP

MICP_TARGET = simulate(four_bar(), 6).end_effector_path


def started_model():
    model = build_model(MICP_TARGET, MICPOptions(max_nodes=4, box=2.5))
    assert set_start(model, four_bar())
    return model


@pytest.mark.parametrize("constraints", [
    [BoundedRegion(ROOMY)],
    [ForbiddenRegion(CLEAR)],
    [FixedCentre(0.0, 0.0, tol=1e-6), RodLengthLimits(min_length=0.9, max_length=3.6)],
])
def test_micp_start_satisfying_constraints_stays_feasible(constraints):
    model = started_model()
    apply_to_micp(model, constraints)
    assert constraint_violations(model) == []
    assert len(model.design_constraints) == len(constraints)


@pytest.mark.parametrize("constraints, where", [
    ([FixedCentre(3.0, 3.0)], "design_constraints[0].pin"),
    ([BoundedRegion(NARROW)], "design_constraints[0].inside"),
    ([ForbiddenRegion(ON_GROUND)], "design_constraints[0].outside"),
    ([RodLengthLimits(max_length=3.0)], "design_constraints[0].upper"),
])
def test_micp_start_violating_constraints_is_caught(constraints, where):
    model = started_model()
    apply_to_micp(model, constraints)
    broken = [name for name, _ in constraint_violations(model)]
    assert broken and all(name.startswith("design_constraints") for name in broken)
    assert any(name.startswith(where) for name in broken)


def test_micp_constraints_applied_once():
    model = started_model()
    apply_to_micp(model, [FixedCentre(0.0, 0.0)])
    with pytest.raises(OptionsError, match="one call"):
        apply_to_micp(model, [FixedCentre(0.0, 0.0)])


def test_micp_rod_limits_need_sector_lengths():
    model = build_model(MICP_TARGET, MICPOptions(max_nodes=4, box=2.5, length_relaxation="pwl"))
    with pytest.raises(OptionsError, match="length_relaxation"):
        apply_to_micp(model, [RodLengthLimits(max_length=3.0)])


@pytest.mark.slow
def test_micp_solve_honours_constraints():
    """HiGHS from the four-bar start (about 9 s): the answer keeps the pinned centre and the regions."""
    pytest.importorskip("highspy")
    from linkage_micp.extract import extract_linkage
    from linkage_micp.solve import solve

    model = started_model()
    constraints = [FixedCentre(0.0, 0.0), ForbiddenRegion(CLEAR), BoundedRegion(ROOMY)]
    apply_to_micp(model, constraints)
    result = solve(model, "highs", time_limit=30, warmstart=True, threads=1)
    assert result.ok
    centre = [pyo.value(model.crank.c[k]) for k in (0, 1)]
    assert np.allclose(centre, model.normalization.to_unit([0.0, 0.0]), atol=1e-9)
    linkage = extract_linkage(model)
    assert check(linkage, constraints) == []


def test_micp_fixed_centre_outside_box_is_refused():
    model = build_model(MICP_TARGET, MICPOptions(max_nodes=4, box=2.5))
    with pytest.raises(OptionsError, match="MICPOptions.box"):
        apply_to_micp(model, [FixedCentre(20.0, 0.0)])


# ----------------------------------------------------------------------------------- SizeLimits


@pytest.mark.parametrize("kwargs, words", [
    ({}, "give nodes, rods"),
    ({"nodes": 2}, "integers >= 3"),
    ({"nodes": (6, 4)}, "at least 6 and at most 4"),
    ({"rods": 4.5}, r"a count or a \(low, high\) pair"),
    ({"rods": (3, 4.5)}, "integers >= 3"),
    ({"nodes": True}, "integers >= 3"),
])
def test_bad_size_limits_are_refused(kwargs, words):
    with pytest.raises(OptionsError, match=words):
        SizeLimits(**kwargs)


def test_size_limits_count_nodes_and_rods():
    linkage = four_bar()                       # 4 nodes, 2 movable: 1 + 2 * 2 = 5 rods
    topology = Topology.of(linkage)
    assert SizeLimits(nodes=4).admits(topology) and SizeLimits(rods=5).admits(topology)
    assert SizeLimits(nodes=(None, 4), rods=(5, None)).admits(topology)
    assert not SizeLimits(nodes=5).admits(topology) and not SizeLimits(rods=(7, 9)).admits(topology)
    assert check(linkage, [SizeLimits(nodes=(3, 4))]) == []
    (message,) = check(linkage, [SizeLimits(nodes=(5, None))])
    assert message == "SizeLimits: 4 nodes, outside [5, inf]"


@pytest.mark.parametrize("limits, broken", [
    (SizeLimits(nodes=4, rods=5), False),
    (SizeLimits(nodes=(None, 3)), True),
    (SizeLimits(rods=(7, None)), True),
])
def test_micp_size_limits_on_the_node_state(limits, broken):
    model = started_model()
    apply_to_micp(model, [limits])
    names = [name for name, _ in constraint_violations(model)]
    assert bool(names) == broken
    assert all(name.startswith("design_constraints[0].size") for name in names)


def test_synthesis_with_an_exact_node_count():
    """The incumbent engine fits only admitted topologies: a four-bar curve, five nodes asked."""
    from linkage_micp.synthesis import synthesize

    result = synthesize(MICP_TARGET, max_nodes=5, micp=False, time_limit=20, constraints=[SizeLimits(nodes=5)])
    assert result.ok and len(result.linkage.nodes) == 5
    assert all(c.nodes == 5 for c in result.candidates)


# The four-bar's crank circle reaches y = -1 at 270 deg, between its samples at T = 6 (y = -0.866).
ABOVE_CRANK_BOTTOM = rectangle(-1.5, -0.95, 4.5, 3.5)


def test_the_crank_circle_between_samples_is_held_to_a_region():
    region = BoundedRegion(ABOVE_CRANK_BOTTOM)
    (message,) = check(four_bar(), [region])                     # only the crank, between samples
    assert message.startswith("BoundedRegion: crank leaves the region")
    model = started_model()                                       # the MICP at T = 6 sees the circle
    apply_to_micp(model, [region])
    broken = {name.split("[")[1].split(".")[1] for name, _ in constraint_violations(model)}
    assert broken == {"crank_inside"}


def test_refine_holds_the_whole_crank_circle_and_tightens_regions():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    region = BoundedRegion(ABOVE_CRANK_BOTTOM)
    six = simulate(four_bar(), 6).end_effector_path
    result = refine(four_bar(), six, extra=refine_extra([region]))
    assert result.success and check(result.linkage, [region]) == []
    motor = result.linkage.motor
    assert motor.center[1] - motor.radius >= -0.95 - 1e-7        # n.c + r <= b, exactly
    tight = refine(four_bar(), six, extra=refine_extra([region], margin=0.1))
    assert tight.success and tight.linkage.motor.center[1] - tight.linkage.motor.radius >= -0.85 - 1e-7
    with pytest.raises(OptionsError, match="margin"):
        refine_extra([region], margin=-1.0)


# ----------------------------------------------------------------------------------- FixedPivot


def test_fixed_pivot_check_and_topologies():
    assert check(four_bar(), [FixedPivot(4.0, 0.0)]) == []             # the four-bar's ground pivot
    assert check(four_bar(), [FixedPivot(4.05, 0.0, tol=0.1)]) == []
    (message,) = check(four_bar(), [FixedPivot(0.0, 0.0)])             # the crank centre is no pivot
    assert message.startswith("FixedPivot: no fixed pivot at [0.0, 0.0]")
    assert FixedPivot(1.0, 1.0).admits(Topology.of(four_bar()))


@pytest.mark.parametrize("pivot, broken", [(FixedPivot(4.0, 0.0), False), (FixedPivot(3.0, 0.5), True)])
def test_micp_fixed_pivot_chooses_a_fixed_node(pivot, broken):
    model = started_model()
    apply_to_micp(model, [pivot])
    names = [name for name, _ in constraint_violations(model)]
    assert bool(names) == broken
    assert all(name.startswith("design_constraints[0].near") for name in names)
    assert sum(v.value for v in model.design_constraints[0].a.values()) == 1


def test_refine_pins_a_fixed_pivot():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    pivot = FixedPivot(3.8, 0.2)
    result = refine(four_bar(), TARGET, extra=refine_extra([pivot]))
    assert result.success and check(result.linkage, [pivot]) == []
    np.testing.assert_allclose(result.linkage.node("ground").position, (3.8, 0.2), atol=1e-9)
    boxed = refine(four_bar(), TARGET, extra=refine_extra([FixedPivot(3.8, 0.2, tol=0.05)]))
    assert boxed.success and np.max(np.abs(np.subtract(boxed.linkage.node("ground").position, (3.8, 0.2)))) <= 0.05 + 1e-7


# ------------------------------------------------------------------- the incumbent engine's fits


def unit_fits(constraints, n_starts=4, seed=0):
    """Fits of the four-bar's topology to its 10-sample curve, normalized, with ``constraints``
    in user units; returns the fits and their linkages moved back to user units."""
    from linkage_micp.incumbent import fit_topology
    from linkage_micp.target import normalize
    from linkage_micp.topology import canonical_form

    unit, norm = normalize(TARGET)
    fits = fit_topology(canonical_form(Topology.of(four_bar())), unit, n_starts=n_starts,
                        rng=np.random.default_rng(seed), constraints=constraints, normalization=norm, substeps=3)
    return fits, [norm.linkage_to_user(f.linkage) for f in fits]


def test_fits_pin_centre_and_pivot_in_user_units():
    """Pins are fixed parameters: every fit has them, to round-off of the unit mapping."""
    fits, linkages = unit_fits([FixedCentre(0.3, -0.2), FixedPivot(4.2, 0.1)])
    assert fits
    for fit in linkages:
        np.testing.assert_allclose(fit.motor.center, (0.3, -0.2), atol=1e-12)
        assert check(fit, [FixedPivot(4.2, 0.1, tol=1e-12)]) == []


@pytest.mark.parametrize("constraint, loose", [
    (RodLengthLimits(max_length=2.8), RodLengthLimits(max_length=2.81)),
    (BoundedRegion(NARROW), BoundedRegion(rectangle(-1.51, -1.51, 3.51, 3.51))),
    (ForbiddenRegion(rectangle(0.6, -0.3, 1.4, 0.3)), ForbiddenRegion(rectangle(0.61, -0.29, 1.39, 0.29))),
])
def test_fit_penalties_steer_the_fits_into_the_constraint(constraint, loose):
    """The four-bar breaks each constraint (a 3.5 rod; the ground at x = 4; the crank pin passes
    through the rectangle). The best fit that states it meets it but for the slack of a soft
    penalty (it meets ``loose``, the constraint relaxed by 0.01) close to the target, and
    refinement from it then meets it exactly."""
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    assert check(four_bar(), [loose])
    _, linkages = unit_fits([constraint])
    assert check(linkages[0], [loose]) == [] and trajectory_error(linkages[0], TARGET).rms_rel < 0.05
    refined = refine(linkages[0], TARGET, extra=refine_extra([constraint]))
    assert refined.success and check(refined.linkage, [constraint]) == []
    assert trajectory_error(refined.linkage, TARGET).rms_rel < 0.05


# ------------------------------------------------ one statement: MICP, refinement, verification

PINNED = MICPOptions(max_nodes=4, box=2.5, topology=Topology.of(four_bar()))


def _user(model, point):
    """A model-unit point of the mechanism in user units."""
    mech = model.mechanism
    return np.asarray(point) * mech.scale + np.asarray(mech.offset)


def _micp_nodes(model):
    """User-unit positions ``(T, 2)`` of every used node at the samples: ``{i: array}``, and ``F``."""
    mech = model.mechanism
    used = [i for i in mech.nodes if pyo.value(mech.U[i]) > 0.5]
    return {i: np.array([_user(model, [mech.N[i, d, k].value for k in (0, 1)]) for d in mech.samples])
            for i in used}, {i: pyo.value(mech.F[i]) > 0.5 for i in used}


def _inside(polygon, points, slack=1e-7):
    from linkage_micp.constraints.base import _halfplanes

    normals, offsets = _halfplanes(np.asarray(polygon, dtype=float))
    return (points @ normals.T - offsets).max(axis=1) <= slack


def _holds_in_micp(name, model, constraint):
    """The solved MICP's values meet ``constraint``, checked here from the values alone."""
    mech = model.mechanism
    centre = _user(model, [mech.c[k].value for k in (0, 1)])
    paths, fixed = _micp_nodes(model)
    if name == "FixedCentre":
        return np.max(np.abs(centre - constraint.point)) <= constraint.tol + 1e-7
    if name == "FixedPivot":
        return any(fixed[i] and np.max(np.abs(paths[i][0] - constraint.point)) <= constraint.tol + 1e-7
                   for i in paths)
    if name == "BoundedRegion":
        inner = [p for i, p in paths.items() if i != mech.end_effector]
        return all(_inside(constraint.polygon, p).all() for p in inner) and _inside(constraint.polygon, centre[None]).all()
    if name == "ForbiddenRegion":
        from linkage_micp.constraints.base import _halfplanes

        normals, offsets = _halfplanes(constraint.polygon)
        points = np.concatenate([*paths.values(), centre[None]])
        return bool(((points @ normals.T - offsets).max(axis=1) >= -1e-7).all())
    if name == "RodLengthLimits":
        lengths = [pyo.value(mech.r)] + [pyo.value(mech.L[rod]) for rod in mech.L
                                         if pyo.value(mech.movable[mech.rod_node[rod]]) > 0.5]
        return all(constraint.min_length / mech.scale * (1 - 1e-7) <= v <= constraint.max_length / mech.scale
                   * (1 + 1e-7) for v in lengths)
    low, high = constraint.limits["nodes"]
    return low <= len(paths) <= (high or len(paths))


# name: (stated in the MICP, binding in refinement from four_bar(), broken by four_bar() in verification)
ONCE = {
    "FixedCentre": (FixedCentre(0.0, 0.0, tol=1e-3), FixedCentre(0.1, -0.05), FixedCentre(0.5, 0.0, tol=0.1)),
    "FixedPivot": (FixedPivot(4.0, 0.0, tol=1e-3), FixedPivot(3.8, 0.2), FixedPivot(0.0, 0.0)),
    "BoundedRegion": (BoundedRegion(ROOMY), BoundedRegion(rectangle(-1.5, -1.5, 3.9, 3.5)), BoundedRegion(NARROW)),
    "ForbiddenRegion": (ForbiddenRegion(CLEAR), ForbiddenRegion(rectangle(3.9, -0.3, 4.5, 0.3)),
                        ForbiddenRegion(ON_GROUND)),
    "RodLengthLimits": (RodLengthLimits(min_length=0.5, max_length=3.6), RodLengthLimits(max_length=3.2),
                        RodLengthLimits(max_length=3.0)),
    "SizeLimits": (SizeLimits(nodes=(3, 4)), SizeLimits(nodes=4, rods=5), SizeLimits(nodes=5)),
}


@pytest.mark.parametrize("name", list(ONCE))
def test_a_constraint_written_once_holds_in_micp_refinement_and_verification(name):
    """One class, one statement: a solved MICP respects it, refinement imposes it, check flags it."""
    pytest.importorskip("highspy")
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine
    from linkage_micp.solve import solve

    in_micp, in_refine, broken = ONCE[name]
    model = build_model(MICP_TARGET, PINNED)
    assert set_start(model, four_bar())
    apply_to_micp(model, [in_micp])
    result = solve(model, "highs", time_limit=30, warmstart=True, threads=1)
    assert result.ok
    assert constraint_violations(model.design_constraints[0]) == []
    assert _holds_in_micp(name, model, in_micp)

    refined = refine(four_bar(), TARGET, extra=refine_extra([in_refine]))
    assert refined.success
    assert refined.model.design_constraints[0].constraint is in_refine
    assert check(refined.linkage, [in_refine]) == []

    messages = check(four_bar(), [broken])
    assert messages and all(m.startswith(f"{name}: ") for m in messages)


def _docstring_example() -> type:
    """``CentreLeftOf``, the user's constraint of :mod:`linkage_micp.constraints`' docstring, as
    written there."""
    import textwrap

    import linkage_micp.constraints as module

    code = module.__doc__.split("(user units)::\n", 1)[1].split("\n\nEverything", 1)[0]
    namespace: dict = {}
    exec(textwrap.dedent(code), namespace)
    return namespace["CentreLeftOf"]


def test_a_users_constraint_holds_in_both_models():
    pytest.importorskip("cyipopt")
    from linkage_micp.refine import refine

    CentreLeftOf = _docstring_example()

    model = started_model()
    apply_to_micp(model, [CentreLeftOf(0.5)])
    assert constraint_violations(model) == []
    tight = started_model()
    apply_to_micp(tight, [CentreLeftOf(-0.1)])                   # the four-bar's centre is at x = 0
    assert [name for name, _ in constraint_violations(tight)] == ["design_constraints[0].left"]

    result = refine(four_bar(), TARGET, extra=refine_extra([CentreLeftOf(-0.05)]))
    assert result.success and result.linkage.motor.center[0] <= -0.05 + 1e-7
    assert check(result.linkage, [CentreLeftOf(-0.05)]) == []
