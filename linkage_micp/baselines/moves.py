"""The moves of the annealing baseline (the table of :mod:`linkage_micp.baselines`).

Each move takes the current :class:`~linkage_micp.baselines.mechanism.Mechanism`, a random
generator and the geometric step (normalized units) and returns a candidate, or None when the
move would create a rod or crank shorter than :data:`MIN_ROD`. :func:`propose` draws one.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import replace

import numpy as np

from ..kinematics import orientation as orientation_of
from ..linkage import FIXED, MOVABLE
from .mechanism import Mechanism

__all__ = ["GEOMETRIC_MOVES", "MIN_ROD", "propose", "pose_at_zero"]

GEOMETRIC_MOVES = (
    "rod_length", "fixed_pivot", "crank_centre", "crank_radius", "crank_phase", "translate", "rotate", "scale",
    "orientation", "direction",
)
"""The geometric moves, in the order of the package docstring's table."""

MIN_ROD = 1e-3
"""Shortest rod or crank radius a move may create (normalized units)."""

_POSE_MARGIN = 0.5
"""How far beyond the mechanism's bounding box (at crank angle 0) a new fixed pivot may be drawn
(normalized units)."""

_ADD_SPREAD = 2.0
"""Spread of a new end effector's pose around the current one, in units of the geometric step."""


def pose_at_zero(positions: np.ndarray) -> np.ndarray:
    """Positions ``(K, 2)`` of every node at crank angle 0 (the first traced angle) of a trace
    ``(K, n, 2)``."""
    return positions[:, 0]


def _move_rod_length(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism | None:
    movable = [i for i, k in enumerate(m.kinds) if k == MOVABLE]
    i, side = movable[rng.integers(len(movable))], rng.integers(2)
    lengths = m.lengths.copy()
    lengths[i, side] += rng.normal(0.0, step)
    return replace(m, lengths=lengths) if lengths[i, side] >= MIN_ROD else None


def _move_fixed_pivot(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism | None:
    fixed_nodes = [i for i, k in enumerate(m.kinds) if k == FIXED]
    i = fixed_nodes[rng.integers(len(fixed_nodes))]
    fixed = m.fixed.copy()
    fixed[i] += rng.normal(0.0, step, size=2)
    return replace(m, fixed=fixed)


def _move_crank_centre(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism:
    return replace(m, center=m.center + rng.normal(0.0, step, size=2))


def _move_crank_radius(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism | None:
    radius = m.radius + rng.normal(0.0, step)
    return replace(m, radius=radius) if radius >= MIN_ROD else None


def _move_crank_phase(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism:
    return replace(m, phase=float(m.phase + rng.normal(0.0, math.pi * step)))


def _move_translate(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism:
    shift = rng.normal(0.0, step, size=2)
    return replace(m, center=m.center + shift, fixed=m.fixed + shift)


def _move_rotate(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism:
    """The whole mechanism turned by ``N(0, pi * step)`` about the target's centre (the origin)."""
    angle = rng.normal(0.0, math.pi * step)
    c, s = math.cos(angle), math.sin(angle)
    turn = np.array([[c, -s], [s, c]])
    return replace(m, center=turn @ m.center, fixed=m.fixed @ turn.T, phase=float(m.phase + angle))


def _move_scale(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism:
    """The whole mechanism scaled by ``exp(N(0, step))`` about the target's centre (the origin)."""
    factor = math.exp(rng.normal(0.0, step))
    return replace(m, center=factor * m.center, fixed=factor * m.fixed, radius=factor * m.radius,
                   lengths=factor * m.lengths)


def _move_orientation(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism:
    movable = [i for i, k in enumerate(m.kinds) if k == MOVABLE]
    orientation = m.orientation.copy()
    orientation[movable[rng.integers(len(movable))]] *= -1.0
    return replace(m, orientation=orientation)


def _move_direction(m: Mechanism, rng: np.random.Generator, step: float) -> Mechanism:
    return replace(m, direction=-m.direction)


def _append_node(m: Mechanism, kind: str, position: np.ndarray, parents: tuple[int, int] | None,
                 lengths: tuple[float, float] | None, orientation: float) -> Mechanism:
    """``m`` with one node appended (the new end effector if it is movable)."""
    return replace(
        m,
        kinds=(*m.kinds, kind),
        parents=(*m.parents, parents),
        fixed=np.vstack([m.fixed, position if kind == FIXED else (np.nan, np.nan)]),
        lengths=np.vstack([m.lengths, lengths if kind == MOVABLE else (np.nan, np.nan)]),
        orientation=np.append(m.orientation, orientation),
    )


def _move_add(m: Mechanism, pose: np.ndarray, rng: np.random.Generator, step: float,
              p_new_pivot: float, max_nodes: int) -> Mechanism | None:
    """Node addition: a new movable end effector on two random distinct earlier nodes, one of
    them a new random fixed pivot with probability ``p_new_pivot``. Its pose at crank angle 0 is
    drawn ``N(0, ADD_SPREAD * step)`` around the current end effector's, so its path starts near
    the current one; its rods are the distances from that pose to its parents'."""
    ee = pose[m.size - 1]
    if m.size + 2 <= max_nodes and rng.random() < p_new_pivot:
        low, high = pose.min(axis=0) - _POSE_MARGIN, pose.max(axis=0) + _POSE_MARGIN
        pivot = rng.uniform(low, high)
        m = _append_node(m, FIXED, pivot, None, None, 0.0)
        pose = np.vstack([pose, pivot])
        parents = (m.size - 1, int(rng.integers(m.size - 1)))
    else:
        parents = tuple(int(v) for v in rng.choice(m.size, size=2, replace=False))
    new = ee + rng.normal(0.0, _ADD_SPREAD * step, size=2)
    r1, r2 = (float(np.hypot(*(pose[p] - new))) for p in parents)
    if min(r1, r2) < MIN_ROD:
        return None
    orientation = float(orientation_of(pose[parents[0]], pose[parents[1]], new))
    return _append_node(m, MOVABLE, new, parents, (r1, r2), orientation)


def _delete_nodes(m: Mechanism, drop: set[int]) -> Mechanism:
    """``m`` without the nodes ``drop`` (none of them a parent of a kept node), renumbered."""
    keep = [i for i in range(m.size) if i not in drop]
    new = {old: k for k, old in enumerate(keep)}
    return replace(
        m,
        kinds=tuple(m.kinds[i] for i in keep),
        parents=tuple(None if m.parents[i] is None else (new[m.parents[i][0]], new[m.parents[i][1]]) for i in keep),
        fixed=m.fixed[keep],
        lengths=m.lengths[keep],
        orientation=m.orientation[keep],
    )


def _move_remove(m: Mechanism) -> Mechanism:
    """Node removal: delete the end effector and the fixed pivots it leaves without a child; the
    last remaining node (a movable node, else the topology check rejects it) is the end effector."""
    m = _delete_nodes(m, {m.size - 1})
    used = {p for pair in m.parents if pair for p in pair}
    orphans = {i for i, k in enumerate(m.kinds) if k == FIXED and i not in used}
    return _delete_nodes(m, orphans) if orphans else m


_GEOMETRIC: dict[str, Callable[[Mechanism, np.random.Generator, float], Mechanism | None]] = {
    "rod_length": _move_rod_length,
    "fixed_pivot": _move_fixed_pivot,
    "crank_centre": _move_crank_centre,
    "crank_radius": _move_crank_radius,
    "crank_phase": _move_crank_phase,
    "translate": _move_translate,
    "rotate": _move_rotate,
    "scale": _move_scale,
    "orientation": _move_orientation,
    "direction": _move_direction,
}


def _geometric_moves(m: Mechanism) -> list[str]:
    """The geometric moves that apply to ``m`` (a move on fixed pivots needs a fixed pivot)."""
    has_fixed = FIXED in m.kinds
    return [name for name in GEOMETRIC_MOVES if name != "fixed_pivot" or has_fixed]


def propose(m: Mechanism, pose: np.ndarray, rng: np.random.Generator, step: float, p_add: float, p_remove: float,
            p_new_pivot: float, max_nodes: int) -> Mechanism | None:
    """One random candidate: a topology move with probability ``p_add`` / ``p_remove`` when it
    applies (room for a node / more than four nodes), else a uniform geometric move."""
    u = rng.random()
    if u < p_add and m.size < max_nodes:
        return _move_add(m, pose, rng, step, p_new_pivot, max_nodes)
    if p_add <= u < p_add + p_remove and m.size > 4:
        return _move_remove(m)
    names = _geometric_moves(m)
    return _GEOMETRIC[names[rng.integers(len(names))]](m, rng, step)
