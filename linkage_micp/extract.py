"""Between MICP solutions and linkages: :func:`extract_linkage` and :func:`set_start`.

``extract_linkage(model)`` reads the solution loaded in a model of :func:`linkage_micp.model.build_model`
and returns the :class:`~linkage_micp.linkage.Linkage` it describes, in USER units: the topology
from the connectivity binaries (unused nodes dropped, nodes renumbered), kinds from ``F`` and
``U``, and the geometry (fixed positions, crank centre, radius, phase, direction, rod lengths and
orientations) from a pose through :meth:`Linkage.from_pose` (sample 0, or the sample whose
geometry assembles with the least exact error), mapped back with the model's normalization. Its ``extra`` records the MICP objective and the topology validator's
verdict; the exact, re-simulated error is :func:`linkage_micp.kinematics.trajectory_error`::

    result = solve(m, "highs", time_limit=60)
    linkage = extract_linkage(m)
    exact = trajectory_error(linkage, target)       # target in user units
    print(linkage.extra["micp_objective"], exact.rms_rel, exact.assembles)

``set_start(model, linkage)`` is the converse: it writes a linkage (user units) onto EVERY
variable of the model — positions at every sample by exact simulation, binaries, flows, rod
vectors, rod lengths (``L`` and their sector choices, or squared lengths and SOS2 weights), log
binaries, sector choices, errors — so that
``solve(model, warmstart=True)`` hands the solver a complete feasible MIP start. Node labels are
symmetric, so the linkage is relabelled in the model's symmetry-breaking order first (motor,
fixed nodes, movable nodes, unused nodes, end effector).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import replace

import numpy as np
import pyomo.environ as pyo
from numpy.typing import ArrayLike
from pyomo.core.base.block import BlockData

from linkage_micp.blocks.sectors import SectorConeData
from linkage_micp.blocks.sos import LogSOS1Data, LogSOS2Data
from linkage_micp.blocks.squares import SquareUpperPWLData
from linkage_micp.errors import LinkageFormatError
from linkage_micp.kinematics import crank_angles, orientation, simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.topology import validate_topology

__all__ = ["constraint_violations", "extract_linkage", "set_start", "start_order"]

EXTRACT_DENSE = 720
"""Crank angles of the full-cycle check that ranks the candidate geometries of a solution."""

TOLERANCE = 1e-6
"""Absolute tolerance of :func:`constraint_violations` (and so of :func:`set_start`)."""


def _val(v) -> float:
    return float(pyo.value(v, exception=False) or 0.0)


def _used_nodes(model: pyo.ConcreteModel) -> list[int]:
    return [i for i in model.state.nodes if _val(model.state.U[i]) > 0.5]


def _topology(model: pyo.ConcreteModel, used: list[int]) -> tuple[list[str], list[tuple[int, int] | None]]:
    """Kinds and parents (renumbered over the used nodes) at the loaded solution."""
    state, conn = model.state, model.connectivity
    new = {old: k for k, old in enumerate(used)}
    kinds, parents = [], []
    for i in used:
        pair = conn.parents_of(i)
        if i == 0 or _val(state.F[i]) > 0.5:
            kinds.append("motor" if i == 0 else "fixed")
            parents.append(None)
            continue
        if pair is not None and not set(pair) <= set(new):
            raise LinkageFormatError(f"MICP solution: node {i} has parents {pair}, not all used; "
                                     "the loaded values are not a solution of the model")
        kinds.append("movable")
        parents.append(None if pair is None else (new[pair[0]], new[pair[1]]))
    return kinds, parents


def _with_lengths(linkage: Linkage, parents, lengths) -> Linkage:
    """``linkage`` with rod ``s`` of each movable node ``k`` (parent ``p``) set to ``lengths(k, s, p)``."""
    nodes = [node if parents[k] is None else
             replace(node, lengths=tuple(lengths(k, s, p) for s, p in enumerate(parents[k])))
             for k, node in enumerate(linkage.nodes)]
    return replace(linkage, nodes=tuple(nodes))


def _candidates(model: pyo.ConcreteModel, used: list[int], kinds, parents) -> list[tuple[str, Linkage]]:
    """Geometries (normalized units) read from the solution: the pose at each sample (sample 0
    first; its phase moved back to crank angle 0), the sample-0 pose with every rod length
    replaced by its mean over the samples and, with the "sector" length relaxation, the sample-0
    pose with the model's rod lengths ``L``."""
    state, T = model.state, model.state.config.samples
    centre = [_val(model.crank.c[a]) for a in (0, 1)]
    direction = model.crank.direction
    poses = np.array([[[_val(state.N[i, d, a]) for a in (0, 1)] for i in used] for d in range(T)])
    out = []
    for d in range(T):
        linkage = Linkage.from_pose(centre, direction, poses[d], kinds, parents, end_effector=-1)
        motor = replace(linkage.motor, phase=linkage.motor.phase - direction * 2 * math.pi * d / T)
        out.append((f"pose {d}", replace(linkage, motor=motor)))
    first = out[0][1]
    out.append(("mean lengths", _with_lengths(
        first, parents, lambda k, s, p: float(np.mean(np.linalg.norm(poses[:, k] - poses[:, p], axis=1))))))
    if model.micp_options.length_relaxation == "sector":
        out.append(("rod lengths", _with_lengths(
            first, parents, lambda k, s, p: _val(model.lengths[used[k], s].rod.L))))
    return out


def _score(linkage: Linkage, target: np.ndarray) -> tuple[bool, float]:
    """Sort key of a candidate: assembling ones first, then by exact squared error."""
    error = trajectory_error(linkage, target, dense=EXTRACT_DENSE)
    return (not error.assembles, error.sum_sq if math.isfinite(error.sum_sq) else math.inf)


def extract_linkage(model: pyo.ConcreteModel) -> Linkage:
    """The linkage of the solution loaded in ``model``, in user units (see the module docstring).

    The topology is read from the binaries; the geometry from the poses through
    :meth:`Linkage.from_pose`. The MICP bounds squares only piecewise-linearly (Eq. upper), so
    its poses are not exactly rigid and the sample-0 pose alone may lock under exact kinematics.
    The function therefore takes, among the pose at each sample and the sample-0 pose with mean
    rod lengths, the geometry that assembles over the cycle with the least exact error at the
    samples (the sample-0 pose on ties).

    ``extra`` holds ``micp_objective`` (objective value), ``micp_fit`` (exact squared error of
    the MICP's own end-effector samples, normalized units), ``extracted_from`` (which geometry)
    and ``topology_violations`` (messages of :func:`linkage_micp.topology.validate_topology`,
    empty when valid).
    """
    used = _used_nodes(model)
    kinds, parents = _topology(model, used)
    candidates = _candidates(model, used, kinds, parents)
    ranked = sorted(range(len(candidates)), key=lambda k: (*_score(candidates[k][1], model.target_unit), k))
    label, unit = candidates[ranked[0]]
    linkage = model.normalization.linkage_to_user(unit)
    extra = {
        "micp_objective": _val(model.objective.obj),
        "micp_fit": model.objective.exact_fit(),
        "extracted_from": label,
        "topology_violations": [v.message for v in validate_topology(linkage)],
    }
    return replace(linkage, extra={**linkage.extra, **extra})


# -- MIP start -------------------------------------------------------------------------------------


def start_order(linkage: Linkage, K: int) -> dict[int, int] | None:
    """Linkage node index -> MICP node index in the symmetry-breaking order, or ``None`` when
    the linkage cannot be placed (more than ``K`` nodes, or a node depends on the end effector).

    The motor goes to 0, fixed nodes follow in their order, then movable nodes in their (parent
    first) order, the end effector to ``K - 1``; the MICP nodes in between stay unused.
    """
    ee, motor = linkage.end_effector_index, linkage.motor_index
    if len(linkage.nodes) > K or any(p and ee in p for p in linkage.parent_indices):
        return None
    fixed = [i for i, n in enumerate(linkage.nodes) if n.kind == "fixed"]
    movable = [i for i, n in enumerate(linkage.nodes) if n.kind == "movable" and i != ee]
    order = {old: k for k, old in enumerate([motor, *fixed, *movable])}
    order[ee] = K - 1
    return order


def _set(var, value: float) -> None:
    """Set a variable's value unless it is fixed (fixed values are the model's, not the start's)."""
    if not var.fixed:
        var.set_value(float(value), skip_validation=True)


def _parents_in_model(linkage: Linkage, order: dict[int, int]) -> dict[int, tuple[int, int]]:
    return {order[i]: tuple(sorted(order[p] for p in pair))
            for i, pair in enumerate(linkage.parent_indices) if pair is not None}


def _route(edges: dict[int, list[int]], start: int, goal) -> list[int] | None:
    """A path from ``start`` to a node where ``goal(node)`` holds, along ``edges`` (BFS)."""
    previous, queue = {start: None}, deque([start])
    while queue:
        node = queue.popleft()
        if goal(node):
            path = [node]
            while previous[path[-1]] is not None:
                path.append(previous[path[-1]])
            return path[::-1]
        for nxt in edges.get(node, []):
            if nxt not in previous:
                previous[nxt] = node
                queue.append(nxt)
    return None


def _set_flows(model, parents: dict[int, tuple[int, int]], kinds: dict[int, str]) -> bool:
    """Route one unit per node: used nodes -> end effector (Eq. balance), motor -> each movable
    node through movable nodes (Eq. balance2). False when a route does not exist."""
    end = model.state.config.nodes - 1
    children: dict[int, list[int]] = {}
    for i, pair in parents.items():
        for j in pair:
            children.setdefault(j, []).append(i)
    influence = {key: 0.0 for key in model.influence.f}
    for n in kinds:
        path = _route(children, n, lambda x: x == end)
        if path is None:
            return False
        for j, i in zip(path, path[1:]):
            influence[i, j] += 1.0
    drive = {key: 0.0 for key in model.drive.f}
    driving = {j: [i for i in kids if kinds.get(j) != "fixed"] for j, kids in children.items()}
    for n, kind in kinds.items():
        if kind != "movable":
            continue
        path = _route(driving, 0, lambda x: x == n)
        if path is None:
            return False
        for j, i in zip(path, path[1:]):
            drive[i, j] += 1.0
    for key, v in influence.items():
        _set(model.influence.f[key], v)
    for key, v in drive.items():
        _set(model.drive.f[key], v)
    return True


def _set_pwl(block: SquareUpperPWLData, x: float) -> None:
    """SOS2 weights of the two breakpoints around ``x`` (exact interpolation)."""
    points = block.points
    k = int(np.clip(np.searchsorted(points, x) - 1, 0, len(points) - 2))
    t = float(np.clip((x - points[k]) / (points[k + 1] - points[k]), 0.0, 1.0))
    for j in range(len(points)):
        _set(block.lam[j], 0.0)
    _set(block.lam[k], 1.0 - t)
    _set(block.lam[k + 1], t)


def _set_log_binaries(model: pyo.ConcreteModel) -> None:
    """Binaries of every log SOS block consistent with its weights: ``z_l = 1`` exactly when a
    nonzero weight lies in the branch ``L_l``."""
    for block in model.component_data_objects(pyo.Block, descend_into=True):
        if isinstance(block, (LogSOS1Data, LogSOS2Data)) and block.method == "log":
            support = {k for k, w in enumerate(block.weights) if _val(w) > 1e-12}
            for l, z in enumerate(block.binaries):
                _set(z, 1.0 if support & set(block.branching.left[l]) else 0.0)


def _rod(positions: np.ndarray, parents: dict[int, tuple[int, int]], i: int, s: int, d: int) -> np.ndarray:
    pair = parents.get(i)
    return positions[d, i] - positions[d, pair[s]] if pair else np.zeros(2)


def _set_geometry(model, positions: np.ndarray, parents: dict[int, tuple[int, int]]) -> None:
    """Rod vectors, rod lengths, orientations and sectors from the poses."""
    rods = model.rods
    T = positions.shape[0]
    for (i, s) in rods.rods:
        for d in range(T):
            for a in (0, 1):
                _set(rods.D[i, s, d, a], _rod(positions, parents, i, s, d)[a])
    if model.micp_options.length_relaxation == "pwl":
        _set_squared_lengths(model, positions, parents)
    _set_orientations_and_sectors(model, positions, parents)
    if model.micp_options.length_relaxation == "sector":
        for (i, s) in rods.rods:      # after the sectors: the first rods refine their choice
            model.lengths[i, s].rod.assign(float(np.linalg.norm(_rod(positions, parents, i, s, 0))))


def _set_squared_lengths(model, positions: np.ndarray, parents: dict[int, tuple[int, int]]) -> None:
    """Squared lengths (Eq. equidistant) and PWL weights (Eq. upper) of the "pwl" relaxation."""
    lengths = model.lengths
    T = positions.shape[0]
    for (i, s) in model.rods.rods:
        for d in range(T):
            vec = _rod(positions, parents, i, s, d)
            for a in (0, 1):
                _set(lengths.q[i, s, d, a], vec[a] ** 2)
                _set_pwl(lengths.squares[i, s, d, a].pwl, vec[a])
    for key in lengths.l:
        i, s = key[0], key[1]
        samples = range(T) if len(key) == 2 else (key[2], (key[2] + 1) % T)
        _set(lengths.l[key], max(_val(lengths.q[i, s, d, 0]) + _val(lengths.q[i, s, d, 1]) for d in samples))


def _set_orientations_and_sectors(model, positions: np.ndarray, parents: dict[int, tuple[int, int]]) -> None:
    """Orientation binaries (from sample 0) and sector choices (Eq. sectorFinal)."""
    T = positions.shape[0]
    for i in model.orientation:
        pair = parents.get(i)
        sign = int(orientation(positions[0, pair[0]], positions[0, pair[1]], positions[0, i])) if pair else 0
        _set(model.orientation[i], 1.0 if sign > 0 else 0.0)   # 0 for a node that is not movable
        for d in range(T):
            first = positions[d, i] - positions[d, pair[0]] if pair else np.zeros(2)
            second = positions[d, i] - positions[d, pair[1]] if pair else np.zeros(2)
            _set_sector(model.sectors[i, d].cone, -first, -second)


def _set_sector(block: SectorConeData, u: np.ndarray, v: np.ndarray) -> None:
    """Sector binaries: the first sector holding ``u`` whose cone holds ``v`` (the sector of
    ``u`` when none does; sector 0, all binaries 0, when the block is inactive)."""
    width, count = block.sector_width, 2 * block.sectors
    if _val(block.switch) < 0.5:
        for z in block.binaries:
            _set(z, 0.0)
        return
    base = int(math.floor((math.atan2(u[1], u[0]) % (2 * math.pi)) / width)) % count
    for j in (base, (base - 1) % count, (base + 1) % count):
        for z, bit in zip(block.binaries, block.choice.codes[j]):
            _set(z, bit)
        if not constraint_violations(block):
            return
    for z, bit in zip(block.binaries, block.choice.codes[base]):
        _set(z, bit)


def _set_crank(model, centre: np.ndarray, direction: int, radius_arms: np.ndarray) -> None:
    crank = model.crank
    for a in (0, 1):
        _set(crank.c[a], centre[a])
    _set(crank.g, 1.0 if direction > 0 else 0.0)
    for (d, a), block in crank.squares.items():
        _set_pwl(block.pwl, radius_arms[d, a])
    if model.component("crank_length") is not None:
        model.crank_length.assign(float(np.linalg.norm(radius_arms[0])))
    if model.component("crank_order") is not None:
        model.crank_order.assign()


def _set_objective(model, end_path: np.ndarray) -> None:
    objective = model.objective
    for (d, a) in objective.e:
        err = end_path[d, a] - objective.target[d][a]
        _set(objective.e[d, a], err)
        _set(objective.s[d, a], err**2)


def set_start(model: pyo.ConcreteModel, linkage: Linkage, angles: ArrayLike | None = None) -> bool:
    """Write ``linkage`` (user units) onto every variable of ``model`` as a MIP start.

    ``angles``: the crank angle of each sample (default ``2*pi*d/T``); with free timing, e.g.
    the matched angles of :func:`linkage_micp.timing.match_timing`.

    Returns True when the start is complete and satisfies every constraint of the model within
    :data:`TOLERANCE` (see :func:`constraint_violations`); False when the linkage has too many
    nodes, does not assemble at the samples, or violates a constraint (e.g. a rod shorter than
    ``min_length``, a pose outside the box, or an angle outside the sectors) — the values are
    still written as far as possible, which a solver may complete.
    """
    K = model.state.config.nodes
    T = model.state.config.samples
    order = start_order(linkage, K)
    if order is None:
        return False
    unit = model.normalization.linkage_to_unit(linkage)
    sim = simulate(unit, crank_angles(T) if angles is None else angles)
    if not sim.assembles or np.isnan(sim.positions).any():
        return False
    positions = np.zeros((T, K, 2))
    for old, new in order.items():
        positions[:, new] = sim.positions[:, old]
    kinds = {order[i]: n.kind for i, n in enumerate(linkage.nodes)}
    parents = _parents_in_model(linkage, order)
    state = model.state
    for i in range(K):
        kind = kinds.get(i, "unused")
        _set(state.U[i], 0.0 if kind == "unused" else 1.0)
        _set(state.F[i], 1.0 if kind == "fixed" else 0.0)
        for d in range(T):
            for a in (0, 1):
                _set(state.N[i, d, a], positions[d, i, a])
    for (i, s, j) in model.connectivity.P:
        _set(model.connectivity.P[i, s, j], 1.0 if parents.get(i, (None, None))[s] == j else 0.0)
    routed = _set_flows(model, parents, kinds)
    _set_geometry(model, positions, parents)
    centre = np.asarray(unit.motor.center)
    _set_crank(model, centre, unit.motor.direction, positions[:, 0] - centre)
    _set_objective(model, positions[:, K - 1])
    _set_log_binaries(model)
    return routed and not constraint_violations(model)


def constraint_violations(model: BlockData, tol: float = TOLERANCE) -> list[tuple[str, float]]:
    """Every active constraint, variable bound and integrality broken at the current values
    by more than ``tol``: ``(name, amount)`` pairs, worst first. Unset values count as broken."""
    broken = []
    for c in model.component_data_objects(pyo.Constraint, active=True, descend_into=True):
        body = pyo.value(c.body, exception=False)
        if body is None:
            broken.append((c.name, math.inf))
            continue
        lower = -math.inf if c.lower is None else pyo.value(c.lower)
        upper = math.inf if c.upper is None else pyo.value(c.upper)
        amount = max(lower - body, body - upper)
        if amount > tol:
            broken.append((c.name, amount))
    seen = set()
    for v in model.component_data_objects(pyo.Var, descend_into=True):
        if id(v) in seen:
            continue
        seen.add(id(v))
        if v.value is None:
            broken.append((v.name, math.inf))
            continue
        amount = max((v.lb if v.lb is not None else -math.inf) - v.value,
                     v.value - (v.ub if v.ub is not None else math.inf))
        if v.is_integer():
            amount = max(amount, abs(v.value - round(v.value)))
        if amount > tol:
            broken.append((v.name, amount))
    return sorted(broken, key=lambda item: -item[1])
