"""Spatial branch-and-bound over the continuous parameters of one topology (one subtree).

A :class:`Layout` lists a topology's parameters: the crank ``(cx, cy, r, phi)``, the position of
every fixed node and the two rod lengths of every movable node; the crank direction ``g`` and the
movable nodes' orientations are fixed per subtree (:class:`Task`). A box of parameters is
bounded below by ``sum_d dist(q_d, S_d)^2``, ``S_d`` the end effector's enclosure at sample
``d`` (:mod:`.enclosure`, propagated dyad by dyad in the topology's order); box centres
evaluated exactly, and the best of each batch polished by local least squares, give attained
errors of linkages of the class (upper bounds). A box is pruned when its bound reaches the
threshold ``min(cutoff, upper / (1 + rel_tol) - abs_tol)``. A task with ``coupler`` set (those of
``class_tasks``) on a topology whose end effector is a coupler point branches on ``w`` instead of
the end effector's and the tip's rods and is bounded by :mod:`.coupler`, the crank's columns
split first. The search is depth first in
vectorized batches; the budget is counted in boxes and wall time only stops it, so a task's
numbers depend on its inputs alone.
"""

from __future__ import annotations

import itertools
import math
import time
from dataclasses import replace

import numpy as np
from scipy.optimize import least_squares

from ..anchor_bounds import interval_fit
from ..kinematics import crank_angles
from ..linkage import FIXED, MOTOR
from ..topology import Topology
from .coupler import Coupler, coupler_bound, coupler_of, w_empty, w_limits
from .centred import assembles, centre_jacobian, convex_lower_bound, interval_jacobian, remainder_radius
from .enclosure import dyad_disk, dyad_set, fixed_disk, motor_disk, nearest_distance, outside_box
from .layout import Layout, Task, TaskResult, _positions, evaluate  # noqa: F401 (re-exported)

__all__ = ["Layout", "Task", "TaskResult", "box_bounds", "coupler_box_bounds", "evaluate", "orientation_choices",
           "run_task", "tip_variants"]

BATCH = 2048
"""Boxes bounded at once, at least."""
SHARE = 16
"""A batch is at least this share of the open boxes: each batch copies the open set, so fixed
batches would cost time quadratic in it."""
STARTS = 2
"""Random linkages polished at the start of a task (:func:`_seeded`)."""
MAX_OPEN = 400_000
"""Open boxes beyond which the search goes depth first (bounds the memory)."""
CENTRED_RADIUS = 0.1
"""The centred bound is tried on a box only while every node's enclosing disk is narrower than
this (normalized units): on wider boxes its remainder exceeds the enclosures (measured on the
four-bar of ``compact_five_node``: the remainder equals the end effector's disk radius near 0.05
and is 1.4 times it at 0.15), and it costs several times their time."""

BOX_PENALTY, BOX_MARGIN = 100.0, 1e-4
"""Weight of a node's excursion beyond ``(1 - BOX_MARGIN) box`` among a polish's residuals."""
POLISH_EVERY = 4
"""Every this many batches, the centre of the batch's box of smallest bound is polished
(:func:`_promising`), in the class or not."""

CRANK_RES = 0.02
"""A coupler task splits the crank's columns first (weight :data:`CRANK_FIRST`) while the crank
pin's disk is wider than this (normalized units): the pin's length fit prunes whole crank cells
before the other parameters are split."""
CRANK_FIRST = 1e3


def box_bounds(task: Task, lo: np.ndarray, hi: np.ndarray, threshold: float = math.inf) -> np.ndarray:
    """``sum_d dist(q_d, S_d)^2`` for boxes ``lo``, ``hi`` ``(n, p)`` (inf: no linkage of the
    class in the box), raised by the centred bound (:mod:`.centred`) on the boxes whose
    enclosure bound is below ``threshold`` (the others are pruned already)."""
    with np.errstate(invalid="ignore", divide="ignore"):     # NaN marks circles that do not meet
        return _propagate(task, lo, hi, threshold)


def _propagate(task: Task, lo: np.ndarray, hi: np.ndarray, threshold: float) -> np.ndarray:
    """:func:`box_bounds`: the enclosures' bound, and the centred bound where it is tighter. The
    centred bound's disks drop the ``min_sin`` half-plane: the mean-value theorem needs
    enclosures of every linkage of the box, not only of those in the class."""
    t = task.topology
    disks, enclosure, empty = _enclosures(task, lo, hi, task.min_sin)
    (c1, rho1), (c2, rho2) = disks[t.parents[-1][0]], disks[t.parents[-1][1]]
    s = Layout(t).start[-1]
    dist = nearest_distance(enclosure, task.target)
    bound = np.maximum.reduce([(dist**2).sum(-1), _length_fit(task.target, c1, rho1, lo[:, s], hi[:, s]),
                               _length_fit(task.target, c2, rho2, lo[:, s + 1], hi[:, s + 1])])
    rows = np.flatnonzero(~empty & (bound < threshold) & (_widest_disk(disks) < CENTRED_RADIUS))
    if task.centred and len(rows):
        lo, hi = lo[rows], hi[rows]
        if task.min_sin > 0:
            disks, enclosure, _ = _enclosures(task, lo, hi, 0.0)
        else:
            disks = [(c[rows], rho[rows]) for c, rho in disks]
            enclosure = {key: value[rows] for key, value in enclosure.items()}
        bound[rows] = np.maximum(bound[rows], _centred(task, lo, hi, [*disks, dyad_disk(enclosure)]))
    return np.where(empty, np.inf, bound)


def _enclosures(task: Task, lo: np.ndarray, hi: np.ndarray, min_sin: float,
                stop: int | None = None) -> tuple[list, dict, np.ndarray] | tuple[list, np.ndarray]:
    """Every node's disks but the end effector's in the topology's order (:mod:`.enclosure`),
    the end effector's set ``S``, and which boxes hold no linkage of the class; with ``stop``,
    only the disks of the nodes before ``stop`` and the boxes they show empty."""
    layout, t = Layout(task.topology), task.topology
    angles = task.direction * crank_angles(len(task.target))
    sign = dict(zip(layout.movable, task.orientations))
    disks: list[tuple[np.ndarray, np.ndarray]] = []
    empty = np.zeros(len(lo), dtype=bool)
    for i, kind in enumerate(t.kinds):
        s = layout.start[i]
        if i == stop:
            return disks, empty
        if kind == MOTOR:
            centre, radius = motor_disk(lo[:, :4], hi[:, :4], angles)
        elif kind == FIXED:
            centre, radius = fixed_disk(lo[:, s:s + 2], hi[:, s:s + 2], len(angles))
        else:
            (c1, rho1), (c2, rho2) = disks[t.parents[i][0]], disks[t.parents[i][1]]
            enclosure = dyad_set(c1, rho1, c2, rho2, (lo[:, s], hi[:, s]), (lo[:, s + 1], hi[:, s + 1]),
                                 sign[i], min_sin)
            if i == t.end_effector:
                return disks, enclosure, empty
            centre, radius = dyad_disk(enclosure)
        bad = ~np.isfinite(radius)
        empty |= bad.any(-1) | outside_box(np.where(bad[..., None], 0.0, centre), np.where(bad, np.inf, radius), task.box)
        disks.append((np.where(bad[..., None], 0.0, centre), np.where(bad, 0.0, radius)))
    raise AssertionError("the end effector is a movable node")  # validate_topology guarantees it


def _widest_disk(disks: list) -> np.ndarray:
    """The radius ``(n,)`` of the widest of the nodes' disks over the samples."""
    return np.maximum.reduce([rho.max(-1) for _, rho in disks])


def _centred(task: Task, lo: np.ndarray, hi: np.ndarray, disks: list[tuple[np.ndarray, np.ndarray]]) -> np.ndarray:
    """The centred bound (:mod:`.centred`) of the boxes whose dyads are all certified, 0 elsewhere;
    ``disks``: every node's enclosing disks over the boxes, the end effector's last."""
    layout, angles = Layout(task.topology), crank_angles(len(task.target))
    out = np.zeros(len(lo))
    rows = np.flatnonzero(np.isfinite(disks[-1][1]).all(-1) & assembles(layout, lo, hi, disks))
    if not len(rows):
        return out
    lo, hi, disks = lo[rows], hi[rows], [(c[rows], rho[rows]) for c, rho in disks]
    centre, half = (lo + hi) / 2, (hi - lo) / 2
    positions, jacobians = centre_jacobian(layout, task.direction, task.orientations, angles, centre)
    enclosure, ok = interval_jacobian(layout, task.direction, angles, lo, hi, disks, positions)
    if not ok.any():
        return out
    jac, radius = jacobians[-1][ok], remainder_radius((enclosure[0][ok], enclosure[1][ok]), jacobians[-1][ok], half[ok])
    out[rows[ok]] = convex_lower_bound(positions[-1][ok] - task.target, jac, radius, half[ok])
    return out


def _length_fit(q: np.ndarray, centre: np.ndarray, rho: np.ndarray, l_lo: np.ndarray, l_hi: np.ndarray) -> np.ndarray:
    """``min_l sum_d dist(l, [|q_d - c_d| - rho_d, |q_d - c_d| + rho_d])^2`` over the rod's
    length range: the end effector stays ``l`` from a parent in the disk ``(c_d, rho_d)``, so
    it is at least that far from ``q_d`` (:func:`~linkage_micp.anchor_bounds.interval_fit`; the
    length need not be split to be bounded)."""
    d = np.hypot(*(q[None] - centre).transpose(2, 0, 1))
    return interval_fit(np.maximum(d - rho, 0.0), d + rho, l_lo, l_hi)


def _polish(task: Task, x0: np.ndarray) -> tuple[float, np.ndarray]:
    """Local least-squares fit from ``x0`` within the task's box (the phase free), every node's
    excursion beyond the class's box a residual (weight :data:`BOX_PENALTY`); returns the exact
    error of the result (inf if it left the class) and the parameters."""
    lo, hi = task.lo.copy(), task.hi.copy()
    lo[3], hi[3] = -np.inf, np.inf
    end = task.topology.end_effector

    def residuals(x: np.ndarray) -> np.ndarray:
        positions, _ = _positions(task, np.atleast_2d(x))
        outside = np.maximum(np.abs(positions) - task.box * (1 - BOX_MARGIN), 0.0).reshape(len(positions), -1)
        fit = (positions[:, :, end] - task.target).reshape(len(positions), -1)
        return np.nan_to_num(np.concatenate([fit, BOX_PENALTY * outside], 1), nan=10.0)

    def jacobian(x: np.ndarray) -> np.ndarray:
        """Forward differences, all columns in one vectorized evaluation."""
        step = 1e-7 * np.maximum(1.0, np.abs(x))
        values = residuals(np.vstack([x, x + np.diag(step)]))
        return ((values[1:] - values[0]) / step[:, None]).T

    fit = least_squares(lambda x: residuals(x)[0], np.clip(x0, lo, hi), jac=jacobian, bounds=(lo, hi), max_nfev=100)
    return float(evaluate(task, fit.x[None])[0]), fit.x


def _threshold(task: Task, upper: float) -> float:
    """Prune a box whose bound reaches this."""
    return min(task.cutoff, upper / (1 + task.rel_tol) - task.abs_tol)


def _split(lo: np.ndarray, hi: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bisect every box across its widest side weighted by ``weights`` ``(n, p)``."""
    axis = np.argmax((hi - lo) * weights, axis=1)
    rows = np.arange(len(lo))
    cut = (lo[rows, axis] + hi[rows, axis]) / 2
    upper_lo, lower_hi = lo.copy(), hi.copy()
    upper_lo[rows, axis] = cut
    lower_hi[rows, axis] = cut
    return np.concatenate([lo, upper_lo]), np.concatenate([lower_hi, hi])


def run_task(task: Task) -> TaskResult:
    """Branch-and-bound of one subtree (module docstring): best first (the :data:`BATCH` open
    boxes of smallest bound), depth first (the newest) while more than :data:`MAX_OPEN` are open."""
    lo, hi = _w_space(task) if _coupler(task) else (task.lo, task.hi)
    lo, hi, floor = lo[None].copy(), hi[None].copy(), np.zeros(1)
    variants = tip_variants(task)
    upper, best, winner = _seeded(variants) if task.polish else (math.inf, None, task)
    boxes = batches = 0
    while len(lo):
        batches += 1
        pick = _next_batch(floor)
        rest = np.ones(len(lo), dtype=bool)
        rest[pick] = False
        open_lo, open_hi, open_floor = lo[rest], hi[rest], floor[rest]
        lo, hi = lo[pick], hi[pick]
        boxes += len(lo)
        bound, weights = _bounded(task, lo, hi, _threshold(task, upper))
        bound = np.maximum(floor[pick], bound)
        centres = _centres(task, lo, hi)
        upper, best, winner = _attained(variants, centres, (upper, best, winner))
        if task.polish and batches % POLISH_EVERY == 0 and np.isfinite(bound).any() and not _late(task):
            upper, best, winner = _promising(variants, centres[int(np.argmin(bound))], (upper, best, winner))
        keep = bound < _threshold(task, upper)
        lo, hi, bound, weights = lo[keep], hi[keep], bound[keep], weights[keep]
        live = open_floor < _threshold(task, upper)
        open_lo, open_hi, open_floor = open_lo[live], open_hi[live], open_floor[live]
        if len(lo) and (boxes >= task.max_boxes or _late(task)):
            floor = min(float(bound.min()), float(open_floor.min(initial=math.inf)))
            return TaskResult(max(0.0, min(_threshold(task, upper), floor)), upper, best, boxes, False,
                              winner.orientations)
        lo, hi = _split(lo, hi, weights)
        lo, hi = np.concatenate([open_lo, lo]), np.concatenate([open_hi, hi])
        floor = np.concatenate([open_floor, bound, bound])
    return TaskResult(max(0.0, _threshold(task, upper)), upper, best, boxes, True, winner.orientations)


Attained = tuple[float, "np.ndarray | None", Task]
"""The best error met, its parameters and the task (orientations) that evaluates them."""


def tip_variants(task: Task) -> list[Task]:
    """The tasks whose linkages a box of ``task`` holds: itself, and for a coupler task (whose
    bound holds for both of the tip's orientations, :func:`orientation_choices`) the task with
    the tip flipped. Upper bounds evaluate every variant, so the best linkage met is the best of
    either orientation."""
    c = _coupler(task)
    if c is None:
        return [task]
    k = Layout(task.topology).movable.index(c.tip)
    flipped = tuple(-o if i == k else o for i, o in enumerate(task.orientations))
    return [task, replace(task, orientations=flipped)]


def _seeded(variants: list[Task]) -> Attained:
    """The best of :data:`STARTS` polished random linkages of the class in the task's box
    (drawn with the task's ``seed``), in each of its ``variants``: an early cutoff. None starts
    after the task's deadline (:func:`_late`): a polish takes tens of milliseconds, far more on a
    loaded machine, and a class bound runs them in every subtree."""
    task = variants[0]
    rng = np.random.default_rng(task.seed)
    x = task.lo + rng.random((STARTS * 1000, len(task.lo))) * (task.hi - task.lo)
    met: Attained = (math.inf, None, task)
    for variant in variants:
        values = evaluate(variant, x)
        for k in np.argsort(values)[:STARTS]:
            if _late(task):
                return met
            if np.isfinite(values[k]):
                met = min(met, (*_polish(variant, x[k]), variant), key=lambda found: found[0])
    return met


def _late(task: Task) -> bool:
    """The task's deadline has passed: the search stops, and no polish starts any more (wall
    time only stops work)."""
    return task.deadline is not None and time.time() > task.deadline


def _next_batch(floor: np.ndarray) -> np.ndarray:
    """Indices of the next boxes to bound (module docstring of :func:`run_task`)."""
    size = max(BATCH, len(floor) // SHARE)
    if len(floor) <= size:
        return np.arange(len(floor))
    if len(floor) > MAX_OPEN:
        return np.arange(len(floor) - size, len(floor))
    return np.sort(np.argpartition(floor, size)[:size])


def _attained(variants: list[Task], centres: np.ndarray, met: Attained) -> Attained:
    """The best error met so far, after the exact errors of ``centres`` in every variant
    (:func:`tip_variants`) and a polish of the best of them when it beats the best (a polish
    costs tens of milliseconds; none when the task does not polish, :attr:`Task.polish`)."""
    values = np.stack([evaluate(variant, centres) for variant in variants])
    v, k = np.unravel_index(int(np.argmin(values)), values.shape)
    if values[v, k] < met[0]:
        met = (float(values[v, k]), centres[k], variants[v])
        if not variants[v].polish or _late(variants[v]):
            return met
        polished, x = _polish(variants[v], centres[k])
        if polished < met[0]:
            met = (polished, x, variants[v])
    return met


def _promising(variants: list[Task], x: np.ndarray, met: Attained) -> Attained:
    """The best error met after a polish from ``x`` (the centre of a batch's box of smallest
    bound) in every variant: a box's centre need not be in the class (a coupler box's tip or
    end effector may leave the class's box) while the box holds good linkages."""
    for variant in variants:
        polished, point = _polish(variant, x)
        met = min(met, (polished, point, variant), key=lambda found: found[0])
    return met


def _coupler(task: Task) -> Coupler | None:
    """The task's coupler structure (:mod:`.coupler`) when it branches on ``w``."""
    return coupler_of(task.topology) if task.coupler else None


def orientation_choices(topology: Topology) -> list[tuple[int, ...]]:
    """The movable nodes' orientations the subtrees of ``topology`` fix: all, but a coupler's
    tip (:mod:`.coupler`) only +1, since its bound holds for both of the tip's orientations."""
    layout, coupler = Layout(topology), coupler_of(topology)
    return [o for o in itertools.product((1, -1), repeat=len(layout.movable))
            if coupler is None or o[layout.movable.index(coupler.tip)] == 1]


def _bounded(task: Task, lo: np.ndarray, hi: np.ndarray, threshold: float) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(n,)`` of the search's boxes and the weights ``(n, p)`` to split them by."""
    if _coupler(task):
        return coupler_box_bounds(task, lo, hi)
    return box_bounds(task, lo, hi, threshold), Layout(task.topology).split_weights(hi)


def _rod_limits(task: Task) -> tuple[float, float]:
    """The shortest and longest end-effector rod of the task's box."""
    s = Layout(task.topology).start[task.topology.end_effector]
    return float(min(task.lo[s], task.lo[s + 1])), float(max(task.hi[s], task.hi[s + 1]))


def _columns(task: Task) -> tuple[int, int, int]:
    """The first columns of the end effector (``w`` in the coupler's space), of the tip's rod to
    the base and of its rod to the anchor."""
    layout, c = Layout(task.topology), _coupler(task)
    tip = layout.start[c.tip]
    return layout.start[task.topology.end_effector], tip + c.rod, tip + 1 - c.rod


def _w_space(task: Task) -> tuple[np.ndarray, np.ndarray]:
    """The task's box with the end effector's rod columns replaced by the ``(Re w, Im w)``
    rectangle (:func:`~.coupler.w_limits`)."""
    layout, c = Layout(task.topology), _coupler(task)
    s = _columns(task)[0]
    orientation = dict(zip(layout.movable, task.orientations))[task.topology.end_effector]
    shortest, longest = _rod_limits(task)
    lo, hi = task.lo.copy(), task.hi.copy()
    lo[s:s + 2], hi[s:s + 2] = w_limits(orientation, c.flip, longest / shortest)
    return lo, hi


def _complex(points: np.ndarray) -> np.ndarray:
    return points[..., 0] + 1j * points[..., 1]


def coupler_box_bounds(task: Task, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Bounds ``(n,)`` of boxes ``lo``, ``hi`` in the coupler's ``w`` space (:func:`_w_space`):
    the larger of :func:`~.coupler.coupler_bound` and the end effector's length fit from the
    base, inf where the box holds no linkage of the class; and the weights to split them by:
    the crank's columns first (:data:`CRANK_RES`), the ``w`` columns by how far a unit of ``w``
    moves ``D*`` (``max |q_t - p_t|``), the eliminated rods 0."""
    t, c = task.topology, _coupler(task)
    s, rod, other = _columns(task)
    with np.errstate(invalid="ignore", divide="ignore"):
        disks, empty = _enclosures(task, lo, hi, task.min_sin, stop=c.tip)
    (p, rho_p), (b, rho_b) = disks[c.base], disks[c.anchor]
    shortest, longest = _rod_limits(task)
    empty |= w_empty(lo[:, s:s + 2], hi[:, s:s + 2], longest / shortest)
    q, pc = _complex(task.target), _complex(p)
    bound = np.maximum(coupler_bound(q, pc, rho_p, _complex(b), rho_b, lo[:, s:s + 2], hi[:, s:s + 2], lo[:, other],
                                     hi[:, other], task.box),
                       _length_fit(task.target, p, rho_p, shortest, longest))
    weights = Layout(t).split_weights(hi)
    weights[:, s:s + 2] = np.abs(q - pc).max(-1)[:, None]
    weights[:, [rod, other]] = 0.0
    weights[:, :4] *= np.where(disks[0][1][:, 0] > CRANK_RES, CRANK_FIRST, 1.0)[:, None]
    return np.where(empty, np.inf, bound), weights


def _centres(task: Task, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Parameters (rods, not ``w``) of a linkage of each box: its centre; for a coupler, the
    tip's rods the best fits of ``D*_t`` (:mod:`.coupler`) at the centre's ``w``: ``L`` the mean of
    ``|D*_t - P_t|``, ``l2`` of ``|D*_t - B_t|``, and the end effector's rods ``|m| L``,
    ``|1 - m| L``."""
    x, c = (lo + hi) / 2, _coupler(task)
    if not c:
        return x
    s, rod, other = _columns(task)
    with np.errstate(invalid="ignore", divide="ignore"):
        positions, _ = _positions(task, x)
        p, b = _complex(positions[:, :, c.base]), _complex(positions[:, :, c.anchor])
        w = x[:, s] + 1j * x[:, s + 1]
        star = (1 - w[:, None]) * p + w[:, None] * _complex(task.target)
        x[:, rod], x[:, other] = np.abs(star - p).mean(-1), np.abs(star - b).mean(-1)
        m = 1 / w
    rods = np.abs(m) * x[:, rod], np.abs(1 - m) * x[:, rod]
    x[:, s], x[:, s + 1] = rods if c.flip > 0 else rods[::-1]
    return x
