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

``set_start(model, linkage)`` is the converse: it simulates the linkage (user units) at the
samples, relabels it in the model's symmetry-breaking order (motor, fixed nodes, movable nodes,
unused nodes, end effector; node labels are symmetric), and hands the result, a
:class:`~linkage_micp.blocks.mechanism.Start` in model units, to the ``assign(start)`` hook of
every block of the model, parents first: the mechanism's poses and binaries, then each block's
own variables (flows, rod vectors, lengths and their sector choices or squared lengths and SOS2
weights, log binaries, sector choices, errors, design constraints' choices), so that
``solve(model, warmstart=True)`` hands the solver a complete feasible MIP start. A block with
variables of its own and no hook (a user's block) is left to the solver to complete.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pyomo.environ as pyo
from numpy.typing import ArrayLike
from pyomo.core.base.block import BlockData

from linkage_micp.blocks.base import START_TOLERANCE, has_assign, violations
from linkage_micp.blocks.mechanism import Start
from linkage_micp.errors import LinkageFormatError
from linkage_micp.kinematics import crank_angles, simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.topology import validate_topology

__all__ = ["constraint_violations", "extract_linkage", "set_start", "start_order", "start_violations"]

EXTRACT_DENSE = 720
"""Crank angles of the full-cycle check that ranks the candidate geometries of a solution."""

TOLERANCE = START_TOLERANCE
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


def _parents_in_model(linkage: Linkage, order: dict[int, int]) -> dict[int, tuple[int, int]]:
    return {order[i]: tuple(sorted(order[p] for p in pair))
            for i, pair in enumerate(linkage.parent_indices) if pair is not None}


def _start(model: pyo.ConcreteModel, linkage: Linkage, angles: ArrayLike | None) -> Start | None:
    """``linkage`` (user units) as a :class:`~linkage_micp.blocks.mechanism.Start` of ``model``
    (model units, MICP node order); None when it has too many nodes or does not assemble."""
    mech = model.mechanism
    K, T = len(mech.nodes), len(mech.samples)
    order = start_order(linkage, K)
    if order is None:
        return None
    unit = model.normalization.linkage_to_unit(linkage)
    angles = crank_angles(T) if angles is None else np.asarray(angles, dtype=float)
    sim = simulate(unit, angles)
    if not sim.assembles or np.isnan(sim.positions).any():
        return None
    positions = np.zeros((T, K, 2))
    for old, new in order.items():
        positions[:, new] = sim.positions[:, old]
    return Start(positions=positions, kinds={order[i]: n.kind for i, n in enumerate(linkage.nodes)},
                 parents=_parents_in_model(linkage, order), centre=np.asarray(unit.motor.center, dtype=float),
                 direction=unit.motor.direction, angles=angles)


def _owns_variables(block: BlockData) -> bool:
    return any(not var.is_reference() for var in block.component_objects(pyo.Var, descend_into=False))


def _assigned_blocks(model: pyo.ConcreteModel, active: bool | None = None) -> list[BlockData]:
    """The model and its blocks (the active ones only with ``active=True``), parents first,
    that a start writes or checks: all but
    the blocks left to the solver, those with variables of their own and no ``assign`` hook,
    neither theirs nor an ancestor's (a user's block), and their sub-blocks."""
    out, covered, skipped = [], set(), set()
    for block in model.block_data_objects(active=active, descend_into=True):
        parent = block.parent_block()
        if parent is not None and id(parent) in skipped:
            skipped.add(id(block))
            continue
        if has_assign(block) or (parent is not None and id(parent) in covered):
            covered.add(id(block))
        elif parent is not None and _owns_variables(block):
            skipped.add(id(block))
            continue
        out.append(block)
    return out


def start_violations(model: pyo.ConcreteModel, tol: float = TOLERANCE) -> list[tuple[str, float]]:
    """:func:`constraint_violations` of the blocks a start writes (:func:`set_start`): those of
    blocks left to the solver (own variables, no ``assign`` hook) are not counted."""
    broken = [item for block in _assigned_blocks(model, active=True) for item in violations(block, tol, descend_into=False)]
    return sorted(broken, key=lambda item: -item[1])


def set_start(model: pyo.ConcreteModel, linkage: Linkage, angles: ArrayLike | None = None) -> bool:
    """Write ``linkage`` (user units) onto every variable of ``model`` as a MIP start.

    ``angles``: the crank angle of each sample (default ``2*pi*d/T``); with free timing, e.g.
    the matched angles of :func:`linkage_micp.timing.match_timing`.

    Returns True when the start satisfies every constraint of the blocks it writes within
    :data:`TOLERANCE` (:func:`start_violations`; the blocks left to the solver are not
    counted); False when the linkage has too many
    nodes, does not assemble at the samples, or violates a constraint (e.g. a rod shorter than
    ``min_length``, a pose outside the box, or an angle outside the sectors) — the values are
    still written as far as possible, which a solver may complete.
    """
    start = _start(model, linkage, angles)
    if start is None:
        return False
    for block in _assigned_blocks(model):
        if has_assign(block):
            block.assign(start)
    return not start_violations(model)


def constraint_violations(model: BlockData, tol: float = TOLERANCE) -> list[tuple[str, float]]:
    """Every active constraint, variable bound and integrality broken at the current values
    by more than ``tol``: ``(name, amount)`` pairs, worst first. Unset values count as broken
    (:func:`linkage_micp.blocks.base.violations`)."""
    return violations(model, tol)
