"""Exact refinement of a linkage whose topology is fixed (the paper's Eq. NLP), solved by Ipopt.

With the topology known, the paper's exact problem is a small smooth non-convex program whose
constraints are all quadratic in the node positions ``N_i^d`` at the ``T`` target samples
``t_d = 2*pi*d/T``, the crank centre ``c``, the crank radius ``r`` and the rod lengths ``L``:

- crank: ``N_m^{d+1} - c = R(direction * 2*pi/T) (N_m^d - c)`` and ``|N_m^0 - c|^2 = r^2``;
- rods: ``|N_i^d - N_p^d|^2 = L_pi^2`` for every rod ``(p, i)`` and sample ``d``;
- fixed pivots: ``N_f^d = N_f^0``;
- non-singularity (transmission angle): ``o_i cross(P1 - N_i, P2 - N_i) >= sin(theta_min) L_1 L_2``
  at every sample, i.e. the angle at every movable node stays at least ``theta_min`` away from
  0 and pi and keeps its orientation ``o_i``;
- objective: ``sum_d |N_ee^d - target_d|^2``, written ``sum_d |e^d|^2`` with the residuals
  ``e^d = N_ee^d - target_d`` as variables (linear constraints), so the expanded quadratic has no
  large constant that cancels in floating point near an exact fit.

Ipopt solves it from the simulated pose of the given linkage (:mod:`linkage_micp.nlp`) in normalized
units (the target's box centred, larger side 1); the answer is mapped back and re-simulated exactly.

Model names (for ``extra`` callbacks; every quantity is in normalized units, a user-unit point
``p`` is ``(p - m.offset[k]) / m.scale`` there):

- ``m.mechanism``: the :class:`~linkage_micp.blocks.mechanism.Mechanism` block, with the MICP's
  names (topology Params ``U``, ``F``), so that a constraint written against it holds in both
  models; ``m.N``, ``m.c``, ``m.L`` are References to its variables;
- ``m.D`` samples ``0..T-1``; ``m.NODE`` node indices (the linkage's order); ``m.XY`` = {0, 1};
- ``m.N[i, d, k]`` coordinate ``k`` (0 = x, 1 = y) of node ``i`` at sample ``d``; ``m.c[k]``
  crank centre; ``m.mechanism.r`` crank radius; ``m.L[p, i]`` length of rod ``(p, i)``
  (``m.ROD`` lists the rods as in ``Linkage.rods``);
- ``m.e[d, k]`` the end effector's residual at sample ``d``;
- sets ``m.FIXED`` (fixed-node indices) and ``m.DYAD`` (``(i, p1, p2)`` per movable node);
  parameters ``m.motor_node``, ``m.end_effector``, ``m.orientation[i]``, ``m.sin_min``,
  ``m.step`` (crank angle per sample, signed by the direction);
- ``m.scale``, ``m.offset[k]`` the normalization; ``m.target[d, k]`` the normalized target;
- constraints ``m.crank_step``, ``m.crank_radius``, ``m.rod_length``, ``m.fixed_pivot``,
  ``m.transmission``, ``m.residual``; objective ``m.error``.

Free timing (``timing="free"``, ``docs/timing.md``): the rows are ordered points and the crank
angles ``t_0 <= ... <= t_{T-1} <= t_0 + 2*pi`` are variables too. The Ipopt bridge takes
quadratic expressions only, so the turn ``phi_d = t_d - t_0`` from sample 0 is written by its
half angle, a unit vector ``(a_d, b_d) = (cos(phi_d/2), sin(phi_d/2))`` with ``b_d >= 0``
(``phi_d`` in ``[0, 2*pi]``), the rotation by its double-angle formulas, and the order as
``a_d <= a_{d-1}`` (``cos`` decreases on ``[0, pi]``), all exact:

- ``a_d^2 + b_d^2 = 1``, ``C_d = a_d^2 - b_d^2``, ``S_d = 2 a_d b_d`` (``cos phi_d``, ``sin phi_d``);
- ``N_m^d - c = R(direction * phi_d) (N_m^0 - c)``, bilinear in ``(C_d, S_d)`` and ``N_m^0 - c``;
- ``a_d <= a_{d-1}`` for ``d >= 2``.

Names: ``m.LATER`` samples ``1..T-1``; ``m.half[d, k]`` (``a_d``, ``b_d``), ``m.turn[d, k]`` (``C_d``, ``S_d``);
parameter ``m.direction``; constraints ``m.half_unit``, ``m.turn_angle``, ``m.crank_pin``, ``m.crank_order``.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace

import numpy as np
import pyomo.environ as pe
from numpy.typing import ArrayLike

from .errors import OptionsError
from .kinematics import TrajectoryError, crank_angles, signed_area, simulate, trajectory_error
from .linkage import FIXED, Linkage
from .blocks.mechanism import Mechanism
from .nlp import NLPResult, solve_nlp
from .target import Normalization, check_target, normalize
from .timing import MatchedTiming, check_timing, match_timing

__all__ = ["refine", "RefineResult", "build_refine_model", "DEFAULT_REFINE_IPOPT_OPTIONS"]

DEFAULT_REFINE_IPOPT_OPTIONS: Mapping[str, int | float | str] = {
    "tol": 1e-12,
    "mu_init": 1e-6,
    "max_iter": 1000,
    "max_cpu_time": 60.0,
}
"""Ipopt options of :func:`refine` unless overridden.

A tight ``tol`` because the answer is re-simulated exactly. A small initial barrier parameter
because the start is already good: with Ipopt's default ``mu_init = 0.1`` the barrier terms of the
``box`` bounds and of the transmission inequalities pull the first iterates towards the centre of
the feasible region, and Ipopt leaves even an exact solution for a worse local optimum (measured
on the four-bar of the tests: from the exact geometry it ended at rms_rel 2e-3).
"""


@dataclass(frozen=True)
class RefineResult:
    """Outcome of :func:`refine`.

    ``linkage``: the refined mechanism in the caller's units, rebuilt with ``Linkage.from_pose``
    from the solution at ``t = 0`` (same ids, node order and end effector as the input).
    ``nlp``: the Ipopt run (objective and violations in normalized units). ``objective``: Ipopt's
    objective in the caller's units (``nlp.objective * scale**2``). ``error_before`` /
    ``error_after``: ``trajectory_error(...).sum_sq`` of the input and of the refined linkage,
    exactly re-simulated at the target's samples (``inf`` where one does not assemble); with
    ``timing="free"``, ``match_timing(...).sum_sq``, at the matched angles.
    ``verification``: the refined linkage's full :class:`TrajectoryError` (dense cycle), or its
    :class:`~linkage_micp.timing.MatchedTiming` with free timing.
    ``success``: Ipopt converged and the refined linkage assembles over the whole dense cycle.
    ``model``: the solved Pyomo model (names in the module docstring).
    """

    linkage: Linkage
    nlp: NLPResult
    objective: float
    error_before: float
    error_after: float
    verification: TrajectoryError | MatchedTiming
    success: bool
    model: pe.ConcreteModel = field(compare=False, repr=False)


# --- Pyomo rules (module level so the model clones and pickles) ------------------------------


def _crank_step_rule(m, d, k):
    """``N_m^{d+1} - c = R(step) (N_m^d - c)`` for ``d < T-1`` (the last step closes by itself)."""
    if d == m.D.last():
        return pe.Constraint.Skip
    mo = pe.value(m.motor_node)
    cos, sin = math.cos(pe.value(m.step)), math.sin(pe.value(m.step))
    u, v = m.N[mo, d, 0] - m.c[0], m.N[mo, d, 1] - m.c[1]
    rotated = cos * u - sin * v if k == 0 else sin * u + cos * v
    return m.N[mo, d + 1, k] - m.c[k] == rotated


def _crank_radius_rule(m):
    """``|N_m^0 - c|^2 = r^2``."""
    return sum((m.N[pe.value(m.motor_node), 0, k] - m.c[k]) ** 2 for k in m.XY) == m.mechanism.r**2


def _half_unit_rule(m, d):
    """``a_d^2 + b_d^2 = 1``: the half turn from sample 0 is a unit vector."""
    return m.half[d, 0] ** 2 + m.half[d, 1] ** 2 == 1.0


def _turn_angle_rule(m, d, k):
    """``C_d = a_d^2 - b_d^2``, ``S_d = 2 a_d b_d``: the turn ``phi_d`` from its half angle."""
    a, b = m.half[d, 0], m.half[d, 1]
    return m.turn[d, k] == (a * a - b * b if k == 0 else 2.0 * a * b)


def _half_bounds(m, d, k):
    """``a_d`` in ``[-1, 1]``, ``b_d`` in ``[0, 1]`` (half angles in ``[0, pi]``)."""
    return (-1.0, 1.0) if k == 0 else (0.0, 1.0)


def _crank_pin_rule(m, d, k):
    """``N_m^d - c = R(direction * phi_d) (N_m^0 - c)``."""
    mo = pe.value(m.motor_node)
    u, v = m.N[mo, 0, 0] - m.c[0], m.N[mo, 0, 1] - m.c[1]
    cos, sin = m.turn[d, 0], m.direction * m.turn[d, 1]
    return m.N[mo, d, k] - m.c[k] == (cos * u - sin * v if k == 0 else sin * u + cos * v)


def _crank_order_rule(m, d):
    """``a_d <= a_{d-1}``: the half angles, so the crank angles, do not decrease."""
    if d == m.LATER.first():
        return pe.Constraint.Skip
    return m.half[d, 0] <= m.half[d - 1, 0]


def _rod_length_rule(m, p, i, d):
    """``|N_i^d - N_p^d|^2 = L_pi^2``."""
    return sum((m.N[i, d, k] - m.N[p, d, k]) ** 2 for k in m.XY) == m.L[p, i] ** 2


def _fixed_pivot_rule(m, f, d, k):
    """``N_f^d = N_f^0``."""
    if d == m.D.first():
        return pe.Constraint.Skip
    return m.N[f, d, k] == m.N[f, 0, k]


def _transmission_rule(m, i, p1, p2, d):
    """``o_i cross(P1 - N_i, P2 - N_i) >= sin(theta_min) L_1 L_2`` (non-singular dyad)."""
    point = [(m.N[j, d, 0], m.N[j, d, 1]) for j in (p1, p2, i)]
    return m.orientation[i] * signed_area(*point) >= m.sin_min * m.L[p1, i] * m.L[p2, i]


def _residual_rule(m, d, k):
    """``e^d = N_ee^d - target_d``."""
    return m.e[d, k] == m.N[pe.value(m.end_effector), d, k] - m.target[d, k]


def _error_rule(m):
    """``sum_d |e^d|^2``, the trajectory error (normalized units)."""
    return sum(m.e[d, k] ** 2 for d in m.D for k in m.XY)


def build_refine_model(linkage: Linkage, target: np.ndarray, *, min_transmission_angle: float, box: float | None,
                       min_length: float, timing: str = "timed", frame: Normalization | None = None
                       ) -> pe.ConcreteModel:
    """The Eq. NLP model for ``linkage``'s topology and a normalized ``target`` ``(T, 2)``.

    ``linkage`` must already be in normalized units; its geometry sets ``m.motor_node``,
    ``m.step`` (``direction * 2*pi/T``) and the orientations, not the variables' values.
    ``timing="free"`` replaces the fixed crank steps by ordered angle variables (module docstring).
    ``box`` bounds every coordinate of ``m.N`` and ``m.c`` to ``[-box, box]``; ``min_length``
    is the lower bound of the crank radius ``m.mechanism.r`` and of ``m.L``. ``frame`` (default:
    the identity) is the normalization, ``m.scale`` and ``m.offset``.
    """
    count, samples = len(linkage.nodes), len(target)
    dyads = [(i, *pair) for i, pair in enumerate(linkage.parent_indices) if pair is not None]
    m = pe.ConcreteModel(name="refine")
    m.D = pe.RangeSet(0, samples - 1)
    m.NODE = pe.RangeSet(0, count - 1)
    m.XY = pe.Set(initialize=[0, 1], ordered=True)
    m.ROD = pe.Set(dimen=2, initialize=linkage.rods, ordered=True)
    m.DYAD = pe.Set(dimen=3, initialize=dyads, ordered=True)
    m.FIXED = pe.Set(
        initialize=[i for i, n in enumerate(linkage.nodes) if n.kind == FIXED], ordered=True
    )
    m.motor_node = pe.Param(initialize=linkage.motor_index, within=pe.NonNegativeIntegers)
    m.end_effector = pe.Param(initialize=linkage.end_effector_index, within=pe.NonNegativeIntegers)
    m.step = pe.Param(initialize=linkage.motor.direction * 2.0 * math.pi / samples)
    m.sin_min = pe.Param(initialize=math.sin(min_transmission_angle))
    m.orientation = pe.Param(
        [i for i, *_ in dyads], initialize={i: linkage.nodes[i].orientation for i, *_ in dyads}
    )
    m.target = pe.Param(
        m.D, m.XY, initialize={(d, k): float(target[d, k]) for d in range(samples) for k in (0, 1)}
    )
    frame = Normalization(scale=1.0, offset=(0.0, 0.0)) if frame is None else frame
    m.mechanism = Mechanism(nodes=count, samples=samples, box=box, kinds=[n.kind for n in linkage.nodes],
                            motor=linkage.motor_index, end_effector=linkage.end_effector_index,
                            rods=list(linkage.rods), min_length=min_length, scale=frame.scale,
                            offset=tuple(frame.offset))
    m.N = pe.Reference(m.mechanism.N)
    m.c = pe.Reference(m.mechanism.c)
    m.L = pe.Reference(m.mechanism.L)
    m.scale = pe.Param(initialize=frame.scale)
    m.offset = pe.Param(m.XY, initialize={k: float(frame.offset[k]) for k in (0, 1)})
    m.e = pe.Var(m.D, m.XY)

    if check_timing(timing) == "timed":
        m.crank_step = pe.Constraint(m.D, m.XY, rule=_crank_step_rule)
    else:
        _add_free_crank(m, linkage.motor.direction)
    m.crank_radius = pe.Constraint(rule=_crank_radius_rule)
    m.rod_length = pe.Constraint(m.ROD, m.D, rule=_rod_length_rule)
    m.fixed_pivot = pe.Constraint(m.FIXED, m.D, m.XY, rule=_fixed_pivot_rule)
    m.transmission = pe.Constraint(m.DYAD, m.D, rule=_transmission_rule)
    m.residual = pe.Constraint(m.D, m.XY, rule=_residual_rule)
    m.error = pe.Objective(rule=_error_rule, sense=pe.minimize)
    return m


def _add_free_crank(m: pe.ConcreteModel, direction: int) -> None:
    """The ordered crank angles of free timing (module docstring) on model ``m``."""
    m.LATER = pe.RangeSet(1, m.D.last())
    m.direction = pe.Param(initialize=direction)
    m.half = pe.Var(m.LATER, m.XY, bounds=_half_bounds)
    m.turn = pe.Var(m.LATER, m.XY, bounds=(-1.0, 1.0))
    m.half_unit = pe.Constraint(m.LATER, rule=_half_unit_rule)
    m.turn_angle = pe.Constraint(m.LATER, m.XY, rule=_turn_angle_rule)
    m.crank_pin = pe.Constraint(m.LATER, m.XY, rule=_crank_pin_rule)
    m.crank_order = pe.Constraint(m.LATER, rule=_crank_order_rule)


def _initialize_angles(m: pe.ConcreteModel, angles: np.ndarray) -> None:
    """Start values of the half angles and turns from crank angles ``(T,)`` (free timing)."""
    for d in m.LATER:
        phi = float(angles[d] - angles[0])
        for k, value in enumerate((math.cos(phi / 2), math.sin(phi / 2))):
            m.half[d, k].set_value(value, skip_validation=True)
        for k, value in enumerate((math.cos(phi), math.sin(phi))):
            m.turn[d, k].set_value(value, skip_validation=True)


def _initial_positions(linkage: Linkage, angles: np.ndarray) -> np.ndarray:
    """Node positions ``(T, K, 2)`` simulated at the samples' crank angles; gaps filled from the
    nearest sample.

    Where a movable node does not assemble at sample ``d``, it starts at its position at the
    cyclically nearest sample where it does assemble.
    """
    samples = len(angles)
    positions = simulate(linkage, angles).positions
    ok = ~np.isnan(positions[:, :, 0])
    d = np.arange(samples)
    gap = np.abs(d[:, None] - d[None, :])
    cyclic = np.minimum(gap, samples - gap)  # (T, T)
    for i in range(len(linkage.nodes)):
        if ok[:, i].all():
            continue
        if not ok[:, i].any():
            raise OptionsError(
                f"refine: node {linkage.nodes[i].id!r} assembles at none of the {samples} target "
                "samples, so the linkage gives no starting point; pass initial_positions"
            )
        nearest = np.argmin(np.where(ok[None, :, i], cyclic, samples + 1), axis=1)
        positions[:, i] = positions[nearest, i]
    return positions


def _check_initial_positions(initial: ArrayLike, shape: tuple[int, int, int]) -> np.ndarray:
    """``initial`` as a finite float array of ``shape``."""
    array = np.asarray(initial, dtype=float)
    if array.shape != shape or not np.all(np.isfinite(array)):
        raise OptionsError(
            f"refine: initial_positions must be a finite array of shape {shape} "
            f"(samples, nodes, xy), got shape {array.shape}"
        )
    return array


def _initialize(m: pe.ConcreteModel, linkage: Linkage, positions: np.ndarray) -> None:
    """Start values: node positions, crank centre and radius, rod lengths of ``linkage``."""
    for (i, d, k), var in m.N.items():
        var.set_value(float(positions[d, i, k]), skip_validation=True)
    ee = linkage.end_effector_index
    for (d, k), var in m.e.items():
        var.set_value(float(positions[d, ee, k] - pe.value(m.target[d, k])), skip_validation=True)
    for k in m.XY:
        m.c[k].set_value(linkage.motor.center[k], skip_validation=True)
    m.mechanism.r.set_value(linkage.motor.radius, skip_validation=True)
    for p, i in m.ROD:
        node = linkage.nodes[i]
        m.L[p, i].set_value(node.lengths[node.parents.index(linkage.nodes[p].id)], skip_validation=True)


def _solution_linkage(m: pe.ConcreteModel, like: Linkage) -> Linkage:
    """``Linkage.from_pose`` of the solution at ``t = 0``, with ``like``'s ids and extra fields."""
    pose = np.array([[pe.value(m.N[i, 0, k]) for k in m.XY] for i in m.NODE])
    rebuilt = Linkage.from_pose(
        center=[pe.value(m.c[k]) for k in m.XY],
        direction=like.motor.direction,
        pose=pose,
        kinds=[n.kind for n in like.nodes],
        parents=like.parent_indices,
        end_effector=like.end_effector_index,
        ids=like.ids,
    )
    nodes = tuple(replace(new, extra=old.extra) for new, old in zip(rebuilt.nodes, like.nodes))
    motor = replace(rebuilt.motor, extra=like.motor.extra)
    return replace(rebuilt, motor=motor, nodes=nodes, extra=like.extra)


def _refine_once(
    linkage: Linkage,
    unit_target: np.ndarray,
    frame: Normalization,
    *,
    min_transmission_angle: float,
    box: float | None,
    min_length: float,
    extra: Callable[[pe.ConcreteModel], None] | None,
    initial_positions: ArrayLike | None,
    ipopt_options: Mapping[str, int | float | str],
    timing: str,
    closed: bool,
    fix_angles: bool = False,
) -> tuple[pe.ConcreteModel, NLPResult, Linkage]:
    """One Ipopt solve of Eq. NLP for ``linkage`` (caller's units) with its own crank direction.

    ``unit_target`` is the target in the normalized units of ``frame``. With free timing the
    start is at the matched angles of ``linkage`` (:func:`~linkage_micp.timing.match_timing`),
    and ``fix_angles`` keeps the angles there.

    Returns the solved model, the Ipopt result and the rebuilt linkage in the caller's units.
    """
    normalized = frame.linkage_to_unit(linkage)
    shape = (len(unit_target), len(linkage.nodes), 2)
    angles = (crank_angles(len(unit_target)) if timing == "timed"
              else match_timing(normalized, unit_target, closed=closed).angles)
    positions = (_initial_positions(normalized, angles) if initial_positions is None
                 else frame.to_unit(_check_initial_positions(initial_positions, shape)))
    m = build_refine_model(normalized, unit_target, min_transmission_angle=min_transmission_angle, box=box,
                           min_length=min_length, timing=timing, frame=frame)
    _initialize(m, normalized, positions)
    if timing == "free":
        _initialize_angles(m, angles)
        for var in (*m.half.values(), *m.turn.values()) if fix_angles else ():
            var.fix()
    if extra is not None:
        extra(m)
    result = solve_nlp(m, ipopt_options)
    return m, result, frame.linkage_to_user(_solution_linkage(m, normalized))


FREE_ROUNDS = 4
"""Solves with the crank angles fixed at the matched angles before the joint solve of free
timing. Measured on the four-bar of ``tests/test_refine.py`` from its perturbed start, on
targets sampled at random angles, (T, seed) in {12, 20, 30} x {2, 3}: the joint solve alone
reached rms_rel <= 3e-10 on 2 of the 6; after 4 such rounds on 4 of the 6 (T = 12, seed 2 stops
at 1.1e-5 without converging, T = 30, seed 3 at 4.3e-4: other local optima). 8 rounds did worse
(2 of 6)."""


def _settle_angles(start: Linkage, initial: ArrayLike | None, target: np.ndarray, unit_target: np.ndarray,
                   frame: Normalization, common: dict) -> tuple[Linkage, ArrayLike | None]:
    """The first stage of free timing: up to :data:`FREE_ROUNDS` solves with the crank angles
    fixed at the current linkage's matched angles, each answer kept while it lowers the matched
    error (a block-coordinate descent: geometry, then angles). Returns the joint solve's start."""
    best = _verify(start, target, "free", common["closed"]).sum_sq
    for _ in range(FREE_ROUNDS):
        _, _, refined = _refine_once(start, unit_target, frame, initial_positions=initial, fix_angles=True,
                                     **common)
        error = _verify(refined, target, "free", common["closed"]).sum_sq
        if not error < best:
            break
        start, initial, best = refined, None, error
    return start, initial


def _verify(linkage: Linkage, target: np.ndarray, timing: str, closed: bool) -> TrajectoryError | MatchedTiming:
    """The exact error of ``linkage`` against ``target`` under ``timing``, dense cycle included."""
    if timing == "timed":
        return trajectory_error(linkage, target)
    return match_timing(linkage, target, closed=closed)


def refine(
    linkage: Linkage,
    target: ArrayLike,
    *,
    min_transmission_angle: float = math.radians(10.0),
    fix_direction: bool = True,
    box: float | None = 5.0,
    min_length: float = 1e-3,
    extra: Callable[[pe.ConcreteModel], None] | None = None,
    initial_positions: ArrayLike | None = None,
    ipopt_options: Mapping[str, int | float | str] | None = None,
    timing: str = "timed",
    closed: bool = True,
) -> RefineResult:
    """Refine the geometry of ``linkage`` (topology fixed) to trace ``target`` (Eq. NLP).

    ``target`` ``(T, 2)`` is in any units (row ``d`` at crank angle ``2*pi*d/T``); the answer is
    in the same units. Internally everything is normalized by the target's bounding box, so
    ``box`` and ``min_length`` are fractions of the box's larger side: ``box`` bounds every node
    and the crank centre to a square of half-side ``box`` around the box's centre, and
    ``min_length`` bounds the crank radius and every rod from below. Keep ``box`` finite for
    targets no linkage traces exactly: there the infimum is often approached by ever longer rods
    (a slider in the limit) and an unbounded run (``box=None``) diverges.

    ``min_transmission_angle`` (radians, default 10 degrees): at every sample, the angle at every
    movable node stays in ``[theta, pi - theta]`` with the node's orientation (only at the ``T``
    samples; ``result.verification`` checks the dense cycle). ``fix_direction=False`` also solves
    with the opposite crank direction (started from the same geometry turning the other way) and
    returns the answer with the smaller re-simulated error among those that succeed (twice the
    work).

    ``extra(model)``, called after the model is built and initialized and before the solve, may
    add quadratic constraints or fix variables (names in the module docstring), e.g.
    ``m.c[0].fix(...)``. ``initial_positions`` ``(T, K, 2)`` (caller's units, node order of
    ``linkage``) replaces the simulated starting pose for ``linkage``'s own direction, e.g. the
    MICP's node positions (the opposite direction always starts from simulation); by default
    the linkage is simulated at the samples and a node that does not assemble at a sample
    starts where it is at the nearest sample where it does. ``ipopt_options`` override
    :data:`DEFAULT_REFINE_IPOPT_OPTIONS`.

    ``timing="free"`` (``docs/timing.md``): the rows are ordered points; the crank angle of each
    sample is a variable too, in order within one turn in the motor's turning sense, started
    from the input's matched angles; the errors are those of
    :func:`~linkage_micp.timing.match_timing` (``closed`` says whether the curve closes, for its
    shape distances). The refined linkage's crank angle 0 is at sample 0.
    """
    target = check_target(target)
    check_timing(timing)
    unit_target, frame = normalize(target)
    if not 0.0 <= min_transmission_angle < math.pi / 2:
        raise OptionsError(
            f"refine: min_transmission_angle must be in [0, pi/2) radians, got {min_transmission_angle!r}"
        )
    if not min_length > 0 or (box is not None and not box > 0):
        raise OptionsError(
            f"refine: min_length and box must be positive, got min_length={min_length!r}, box={box!r}"
        )
    options = {**DEFAULT_REFINE_IPOPT_OPTIONS, **(ipopt_options or {})}
    starts = [(linkage, initial_positions)]
    if not fix_direction:
        flipped = replace(linkage.motor, direction=-linkage.motor.direction)
        starts.append((replace(linkage, motor=flipped), None))
    error_before = _verify(linkage, target, timing, closed).sum_sq
    common = dict(min_transmission_angle=min_transmission_angle, box=box, min_length=min_length,
                  extra=extra, ipopt_options=options, timing=timing, closed=closed)
    results = []
    for start, initial in starts:
        if timing == "free":
            start, initial = _settle_angles(start, initial, target, unit_target, frame, common)
        m, result, refined = _refine_once(start, unit_target, frame, initial_positions=initial, **common)
        after = _verify(refined, target, timing, closed)
        results.append(
            RefineResult(
                linkage=refined,
                nlp=result,
                objective=result.objective * frame.scale**2,
                error_before=error_before,
                error_after=after.sum_sq,
                verification=after,
                success=result.success and after.assembles,
                model=m,
            )
        )
    return min(results, key=lambda r: (not r.success, r.error_after))
