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
angles are variables too, ordered within one turn, and the model carries check poses spread over
the whole turn (rods and non-singularity, no error term) so that the answer stays assembled and
non-singular between clustered samples; that part of the model, with its names, is
:mod:`linkage_micp.refine_free`'s. The rods, fixed pivots and non-singularity constraints are
indexed by ``m.POSE``: the samples ``m.D``, then (free timing) the check poses ``m.CHECK``.
"""

from __future__ import annotations

import math
import time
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
from .refine_free import CHECK_ROUNDS, add_free_crank, initialize_angles, pose_angles, violated_turns
from .target import Normalization, check_target, normalize
from .timing import MatchedTiming, check_timing, check_turns, match_timing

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


_LEAST_SOLVE = 0.5
"""Seconds of Ipopt CPU time a solve gets however little of :func:`refine`'s budget is left."""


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
                       min_length: float, timing: str = "timed", frame: Normalization | None = None,
                       checks: ArrayLike = ()) -> pe.ConcreteModel:
    """The Eq. NLP model for ``linkage``'s topology and a normalized ``target`` ``(T, 2)``.

    ``linkage`` must already be in normalized units; its geometry sets ``m.motor_node``,
    ``m.step`` (``direction * 2*pi/T``) and the orientations, not the variables' values.
    ``timing="free"`` replaces the fixed crank steps by ordered angle variables and adds
    check poses at the turns ``checks`` (radians from sample 0) for the whole turn
    (:mod:`linkage_micp.refine_free`, e.g. :func:`~linkage_micp.timing.check_turns`).
    ``box`` bounds every coordinate of ``m.N`` and ``m.c`` to ``[-box, box]``; ``min_length``
    is the lower bound of the crank radius ``m.mechanism.r`` and of ``m.L``. ``frame`` (default:
    the identity) is the normalization, ``m.scale`` and ``m.offset``.
    """
    count, samples = len(linkage.nodes), len(target)
    checks = np.empty(0) if check_timing(timing) == "timed" else np.asarray(checks, dtype=float)
    dyads = [(i, *pair) for i, pair in enumerate(linkage.parent_indices) if pair is not None]
    m = pe.ConcreteModel(name="refine")
    m.D = pe.RangeSet(0, samples - 1)
    m.POSE = pe.RangeSet(0, samples + len(checks) - 1)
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
    m.mechanism = Mechanism(nodes=count, samples=samples + len(checks), box=box, kinds=[n.kind for n in linkage.nodes],
                            motor=linkage.motor_index, end_effector=linkage.end_effector_index,
                            rods=list(linkage.rods), min_length=min_length, scale=frame.scale,
                            offset=tuple(frame.offset))
    m.N = pe.Reference(m.mechanism.N)
    m.c = pe.Reference(m.mechanism.c)
    m.L = pe.Reference(m.mechanism.L)
    m.scale = pe.Param(initialize=frame.scale)
    m.offset = pe.Param(m.XY, initialize={k: float(frame.offset[k]) for k in (0, 1)})
    m.e = pe.Var(m.D, m.XY)

    if timing == "timed":
        m.crank_step = pe.Constraint(m.D, m.XY, rule=_crank_step_rule)
    else:
        add_free_crank(m, linkage.motor.direction, checks)
    m.crank_radius = pe.Constraint(rule=_crank_radius_rule)
    m.rod_length = pe.Constraint(m.ROD, m.POSE, rule=_rod_length_rule)
    m.fixed_pivot = pe.Constraint(m.FIXED, m.POSE, m.XY, rule=_fixed_pivot_rule)
    m.transmission = pe.Constraint(m.DYAD, m.POSE, rule=_transmission_rule)
    m.residual = pe.Constraint(m.D, m.XY, rule=_residual_rule)
    m.error = pe.Objective(rule=_error_rule, sense=pe.minimize)
    return m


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


def _start_positions(linkage: Linkage, angles: np.ndarray, initial: ArrayLike | None, frame: Normalization,
                     checks: np.ndarray) -> np.ndarray:
    """Start positions ``(T + C, K, 2)`` of every pose (normalized units): ``initial``
    (caller's units) at the samples when given, else ``linkage`` simulated there
    (:func:`_initial_positions`); simulated at the check poses (turns ``checks``) of free timing
    (:func:`~linkage_micp.refine_free.pose_angles`)."""
    if initial is None:
        return _initial_positions(linkage, pose_angles(angles, checks))
    given = frame.to_unit(_check_initial_positions(initial, (len(angles), len(linkage.nodes), 2)))
    if not len(checks):
        return given
    return np.concatenate([given, _initial_positions(linkage, pose_angles(angles, checks))[len(angles):]])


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
    checks: np.ndarray = np.empty(0),
    deadline: float = math.inf,
) -> tuple[pe.ConcreteModel, NLPResult, Linkage]:
    """One Ipopt solve of Eq. NLP for ``linkage`` (caller's units) with its own crank direction.

    ``unit_target`` is the target in the normalized units of ``frame``. With free timing the
    start is at the matched angles of ``linkage`` (:func:`~linkage_micp.timing.match_timing`),
    and ``fix_angles`` keeps the angles there; check poses at the turns ``checks`` from sample 0
    (:mod:`linkage_micp.refine_free`, free timing only). Ipopt's ``max_cpu_time`` is cut to what
    is left before ``deadline`` (``time.perf_counter()``; at least :data:`_LEAST_SOLVE` s).

    Returns the solved model, the Ipopt result and the rebuilt linkage in the caller's units.
    """
    normalized = frame.linkage_to_unit(linkage)
    angles = (crank_angles(len(unit_target)) if timing == "timed"
              else match_timing(normalized, unit_target, closed=closed).angles)
    positions = _start_positions(normalized, angles, initial_positions, frame, checks)
    m = build_refine_model(normalized, unit_target, min_transmission_angle=min_transmission_angle, box=box,
                           min_length=min_length, timing=timing, frame=frame, checks=checks)
    _initialize(m, normalized, positions)
    if timing == "free":
        initialize_angles(m, angles)
        for var in (*m.half.values(), *m.turn.values()) if fix_angles else ():
            var.fix()
    if extra is not None:
        extra(m)
    seconds = max(_LEAST_SOLVE, min(float(ipopt_options.get("max_cpu_time", math.inf)),
                                    deadline - time.perf_counter()))
    result = solve_nlp(m, {**ipopt_options, "max_cpu_time": seconds})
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
        if time.perf_counter() > common["deadline"]:
            break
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
    :data:`DEFAULT_REFINE_IPOPT_OPTIONS`; their ``max_cpu_time`` bounds the whole call (each
    solve gets what is left of it), however many solves free timing makes.

    ``timing="free"`` (``docs/timing.md``): the rows are ordered points; the crank angle of each
    sample is a variable too, in order within one turn in the motor's turning sense, started
    from the input's matched angles; the errors are those of
    :func:`~linkage_micp.timing.match_timing` (``closed`` says whether the curve closes, for its
    shape distances). The refined linkage's crank angle 0 is at sample 0. When the answer locks
    or drops below ``min_transmission_angle`` between the samples (clustered matched angles leave
    stretches of the turn unchecked), it is solved again with
    check poses over the whole turn, uniform ones and then where it still fails, for up to
    :data:`~linkage_micp.refine_free.CHECK_ROUNDS` more solves (:mod:`linkage_micp.refine_free`),
    and an answer that holds over the whole turn is preferred.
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
                  extra=extra, ipopt_options=options, timing=timing, closed=closed,
                  deadline=time.perf_counter() + float(options["max_cpu_time"]))
    results = []
    for start, initial in starts:
        if timing == "free":
            start, initial = _settle_angles(start, initial, target, unit_target, frame, common)
        checks, solves = np.empty(0), 1 + (CHECK_ROUNDS if timing == "free" else 0)
        for solve in range(solves):
            m, result, refined = _refine_once(start, unit_target, frame, initial_positions=initial, checks=checks,
                                              **common)
            after = _verify(refined, target, timing, closed)
            results.append(RefineResult(linkage=refined, nlp=result, objective=result.objective * frame.scale**2,
                                        error_before=error_before, error_after=after.sum_sq, verification=after,
                                        success=result.success and after.assembles, model=m))
            if solve + 1 == solves or _whole_turn(after, min_transmission_angle) \
                    or time.perf_counter() > common["deadline"]:
                break
            checks = np.union1d(checks if len(checks) else check_turns(),
                                violated_turns(refined, math.sin(min_transmission_angle)))
    return min(results, key=lambda r: (not r.success, timing == "free" and not _whole_turn(r.verification,
                                                                                        min_transmission_angle),
                                       r.error_after))


def _whole_turn(error: TrajectoryError | MatchedTiming, min_transmission_angle: float) -> bool:
    """The linkage assembles over the whole dense cycle and its transmission angle stays at least
    ``min_transmission_angle`` there (not only at the samples)."""
    return error.assembles and error.min_sin_angle >= math.sin(min_transmission_angle)
