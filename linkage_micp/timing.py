"""Targets without timing: ordered samples scored at the crank angles that fit them best.

With ``timing="free"`` (``docs/timing.md``, ``shared/linkage-format.md``, *Targets without
timing*) the ``T`` rows of a target are ordered points, and a linkage traces them when its end
effector ``E(t)`` visits them in order during one turn of its motor, in its own turning sense::

    t_0 <= t_1 <= ... <= t_{T-1} < t_0 + 2*pi,      error = min sum_d |E(t_d) - target_d|^2

(``t`` is the crank angle of the format, so increasing ``t`` is the motor's turning sense
whatever its ``direction``). :func:`match_timing` finds those angles:

1. Dynamic programming over the dense cycle ``t = 2*pi*k/n`` (``n`` = :data:`DENSE_STEPS`):
   with the cycle cut at step ``s`` (steps ``s, s+1, ..., s+n-1``), the best monotone
   assignment of samples to steps is ``F_0(k) = C_0(k)``, ``F_d(k) = C_d(k) + min_{j<=k}
   F_{d-1}(j)`` with ``C_d(k) = |E(t_k) - target_d|^2``: a prefix minimum per sample, ``O(T n)``.
2. The cyclic start: the same recurrence with sample 0 in an interval of steps and the last
   sample anywhere after it drops only ``t_{T-1} < t_0 + 2*pi``, so it bounds from below every
   assignment with sample 0 in the interval, and is attained when its answer spans less than a
   turn. Over the whole turn (the doubled cycle) that is the case for every linkage that passes
   the samples in order: one pass. Otherwise best-first branch-and-bound halves the interval
   of smallest bound until its bound is attained (an interval of one step always is): the
   grid optimum, exactly. Work ``O(T n)`` per pass, memory ``O(T n)``.
3. A polish of each angle by golden-section search in its dense step's bracket, clipped to its
   neighbours' angles so the order holds (even samples, then odd ones), re-simulated exactly.

The record also gives the shape distances between the traced path and the target polyline
(closed: the whole cycle against the closed polygon; open: the arc from ``t_0`` to ``t_{T-1}``
against the open polyline), relative like ``rms_rel``. :func:`untimed_samples` turns a dense,
unevenly spaced drawing into the ordered samples the synthesis uses.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .errors import OptionsError, TargetCurveError
from .kinematics import DENSE_STEPS, AssemblyFailure, Simulation, simulate
from .linkage import Linkage
from .target import MAX_SAMPLES, MIN_ROWS, check_target, resample_arc_length

__all__ = ["TIMINGS", "CHECKS", "check_timing", "check_turns", "ordered_target", "untimed_samples", "match_timing",
           "MatchedTiming", "ordered_sum_sq"]

TIMINGS = ("timed", "free")
"""``"timed"``: row ``d`` at crank angle ``2*pi*d/T`` (the default); ``"free"``: ordered rows."""

CHECKS = 36
"""Check angles of free timing, 10 degrees apart (:func:`check_turns`), where the incumbent
engine's fits (:func:`~linkage_micp.incumbent.angles.check_angles`) and the refinement
(:mod:`linkage_micp.refine_free`) hold the mechanism assembled and non-singular: the samples'
angles cluster where the end effector moves slowly, and constraints at the samples alone (or on
a grid between them, which moves with them) leave long stretches of the turn where a fit may
lock or pass a singular pose. On the 450-point trefoil (24 samples, K = 4) the refined 4-node
answer dipped to 3.6 degrees between 36 uniform checks and held 6.0 with 72 (the refinement
then adds the violated turns, :func:`~linkage_micp.refine_free.violated_turns`)."""

MATCH_WORK = 50_000_000
"""Cells (samples x steps) the search for the cyclic start may visit when the samples are not
passed in order (the first pass, ``2 T n`` cells, settles every linkage that passes them in
order): about 15 passes at (T, n) = (500, 3600), every pass to the proof for T <= 24."""

GOLDEN_STEPS = 48
"""Golden-section iterations of the polish: the bracket (two dense steps) shrinks by 0.618^48."""

_CHUNK = 256
"""Points per block of the point-to-polyline distances (bounded memory)."""


def check_turns(count: int = CHECKS) -> np.ndarray:
    """The check angles ``2*pi*(j + 1/2)/count`` ``(count,)``: uniform over the turn, half a step
    off angle 0 (sample 0's, from which free timing's turns are counted)."""
    return 2 * math.pi * (np.arange(count) + 0.5) / count


def check_timing(timing: str) -> str:
    """``timing`` if it is one of :data:`TIMINGS`, else an OptionsError naming them."""
    if timing not in TIMINGS:
        raise OptionsError(f"timing must be one of {TIMINGS}, got {timing!r}; 'free' lets the synthesis "
                           "choose the crank angle of each row, in order")
    return timing


def _distinct(array: np.ndarray, closed: bool) -> np.ndarray:
    """``array`` without consecutive repeats (nor, when ``closed``, a last row equal to the first)."""
    keep = np.concatenate([[True], np.any(np.diff(array, axis=0) != 0.0, axis=1)])
    out = array[keep]
    if closed and len(out) > 1 and np.array_equal(out[0], out[-1]):
        out = out[:-1]
    return out


def ordered_target(points: ArrayLike, closed: bool = True) -> np.ndarray:
    """An ordered target ``(T, 2)`` without repeated consecutive points, or a TargetCurveError.

    Rejects what :func:`~linkage_micp.target.check_target` rejects (wrong shape, NaN or
    infinite values, a curve that does not move) and a curve with fewer than 4 distinct
    points. A closed curve digitized with its first point repeated at the end loses the repeat.
    """
    array = check_target(points)
    out = _distinct(array, closed)
    if len(np.unique(out, axis=0)) < MIN_ROWS:
        raise TargetCurveError(
            f"the ordered target has {len(np.unique(out, axis=0))} distinct points (of {len(array)} rows); "
            f"a curve without timing needs at least {MIN_ROWS} distinct points: digitize it more densely"
        )
    return out


def untimed_samples(points: ArrayLike, samples: int | None = None, *, closed: bool = True,
                    most: int = MAX_SAMPLES) -> np.ndarray:
    """The ordered samples that the fits and the MICP use for a target without timing.

    ``points`` is the drawing, any number of unevenly spaced ordered points (repeats are
    dropped, :func:`ordered_target`). ``samples``: ``T`` points equally spaced in arc length
    (:func:`~linkage_micp.target.resample_arc_length`; ``closed`` includes the segment back to
    the first point, an open path keeps both ends); ``None``: the points themselves when there
    are at most ``most``, else ``most`` resampled points.
    """
    curve = ordered_target(points, closed)
    if samples is None:
        if len(curve) <= most:
            return curve
        samples = most
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or samples < MIN_ROWS:
        raise OptionsError(f"samples must be an integer >= {MIN_ROWS}, got {samples!r}")
    return resample_arc_length(curve, int(samples), closed=closed)


@dataclass(frozen=True)
class MatchedTiming:
    """A linkage's error against an ordered target at its best ordered crank angles.

    ``angles`` ``(T,)``: the matched crank angles, non-decreasing, ``angles[0]`` in ``[0, 2*pi)``
    and ``angles[-1] <= angles[0] + 2*pi``. ``errors``: ``|E(t_d) - target_d|`` there;
    ``sum_sq``, ``rms``, ``rms_rel`` as ``shared/linkage-format.md`` defines them, at these
    angles (infinite when no ordered assignment assembles). ``nearest_rms_rel``: the same with
    every sample at its nearest point of the path, order ignored, and ``order_holds``: the order
    costs nothing at the dense resolution (every sample is matched at a dense point as near as any).
    ``proven``: the dense assignment the angles were polished from is the best on the grid
    (always when the order holds; when it does not, unless the search ran out of work).
    ``chamfer`` / ``hausdorff``: mean / largest distance between the traced path and the target
    polyline, both ways, over the larger side of the target's bounding box. ``assembles``,
    ``min_sin_angle`` and ``failure`` as in :class:`~linkage_micp.kinematics.TrajectoryError`.
    """

    angles: np.ndarray
    errors: np.ndarray
    sum_sq: float
    rms: float
    rms_rel: float
    nearest_rms_rel: float
    order_holds: bool
    proven: bool
    chamfer: float
    hausdorff: float
    closed: bool
    assembles: bool
    min_sin_angle: float
    failure: AssemblyFailure | None

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (infinite values become ``None``)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "timing": "free",
            "closed": self.closed,
            "assembles": self.assembles,
            "rms_rel": num(self.rms_rel),
            "rms": num(self.rms),
            "sum_sq": num(self.sum_sq),
            "order_holds": self.order_holds,
            "proven": self.proven,
            "nearest_rms_rel": num(self.nearest_rms_rel),
            "chamfer": num(self.chamfer),
            "hausdorff": num(self.hausdorff),
            "min_sin_angle": self.min_sin_angle,
            "T": int(len(self.errors)),
            "angles": [float(t) for t in self.angles],
            "failure": None if self.failure is None else {
                "angle": self.failure.angle, "angle_index": self.failure.angle_index, "node": self.failure.node
            },
        }


def _costs(path: np.ndarray, target: np.ndarray) -> np.ndarray:
    """``C[d, k] = |path_k - target_d|^2`` ``(T, n)``, infinite where the path does not assemble."""
    cost = (target[:, 0, None] - path[:, 0]) ** 2 + (target[:, 1, None] - path[:, 1]) ** 2
    return np.where(np.isnan(cost), np.inf, cost)


def _monotone(cost: np.ndarray, cut: int, starts: int) -> tuple[float, np.ndarray]:
    """Best non-decreasing assignment of the samples to the steps ``cut .. cut+starts+n-2`` of
    the periodic ``cost``, sample 0 among the first ``starts`` of them (the prefix-min recurrence
    of the module docstring): its cost and the unwrapped steps ``(T,)``. It drops only
    ``t_{T-1} < t_0 + 2*pi``, so it bounds from below every assignment within one turn with
    sample 0 there, and is one when it spans less than ``n`` steps (always for ``starts = 1``)."""
    n = cost.shape[1]
    window = cost[:, (cut + np.arange(starts + n - 1)) % n]
    best = np.empty_like(window)
    best[0] = window[0]
    best[0, starts:] = np.inf
    for d in range(1, len(window)):
        best[d] = window[d] + np.minimum.accumulate(best[d - 1])
    steps = np.empty(len(window), dtype=np.int64)
    steps[-1] = int(np.argmin(best[-1]))
    for d in range(len(window) - 2, -1, -1):
        steps[d] = int(np.argmin(best[d, : steps[d + 1] + 1]))
    return float(best[-1, steps[-1]]), steps + cut


def _dense_match(cost: np.ndarray) -> tuple[np.ndarray, bool]:
    """Unwrapped dense steps of the best monotone assignment within one turn, and whether it is
    proven the best on the grid.

    Best-first branch-and-bound over the step of sample 0 (module docstring): an interval of
    steps is bounded by :func:`_monotone` with sample 0 in it; the interval of smallest bound is
    halved, each half's answer started exactly at its sample-0 step gives an incumbent, and
    intervals bounded above the incumbent are dropped. It stops when no interval is left below
    the incumbent (proven) or after :data:`MATCH_WORK` cells of passes (not proven).
    """
    count, n = cost.shape
    total, steps = _monotone(cost, 0, n)
    if not math.isfinite(total):
        return np.zeros(count, dtype=np.int64), True
    if steps[-1] - steps[0] < n:
        return steps, True
    best = _monotone(cost, int(steps[0]), 1)
    frontier = [(total, 0, n, steps)]
    work = 3 * count * n
    while frontier and frontier[0][0] < best[0] and work < MATCH_WORK:
        _, cut, starts, _ = heapq.heappop(frontier)
        half = starts // 2
        for first, width in ((cut, half), (cut + half, starts - half)):
            bound, found = _monotone(cost, first, width)
            work += count * (width + n)
            if found[-1] - found[0] < n:                       # attained: this interval's best
                best = min(best, (bound, found), key=lambda r: r[0])
            elif bound < best[0]:
                best = min(best, _monotone(cost, int(found[0]), 1), key=lambda r: r[0])
                work += count * n
                heapq.heappush(frontier, (bound, first, width, found))   # intervals differ in `first`
    return best[1], not frontier or frontier[0][0] >= best[0]


def _sample_costs(linkage: Linkage, target: np.ndarray, angles: np.ndarray) -> np.ndarray:
    """``|E(angles_d) - target_d|^2`` re-simulated, infinite where the linkage does not assemble."""
    cost = np.sum((simulate(linkage, angles).end_effector_path - target) ** 2, axis=1)
    return np.where(np.isnan(cost), np.inf, cost)


def _golden(linkage: Linkage, target: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """Golden-section minimizers of each sample's squared distance over ``[lo_d, hi_d]``."""
    ratio = (math.sqrt(5.0) - 1.0) / 2.0
    a, b = lo.copy(), hi.copy()
    c, d = b - ratio * (b - a), a + ratio * (b - a)
    fc, fd = _sample_costs(linkage, target, c), _sample_costs(linkage, target, d)
    for _ in range(GOLDEN_STEPS):
        left = fc <= fd
        a, b = np.where(left, a, c), np.where(left, d, b)
        new = np.where(left, b - ratio * (b - a), a + ratio * (b - a))
        fnew = _sample_costs(linkage, target, new)
        c, d, fc, fd = (np.where(left, new, d), np.where(left, c, new),
                        np.where(left, fnew, fd), np.where(left, fc, fnew))
    return np.where(fc <= fd, c, d)


def _in_order(linkage: Linkage, target: np.ndarray, angles: np.ndarray, step: float) -> np.ndarray:
    """Each angle at its best value within one dense ``step`` of it, then put back in order
    (each at least its predecessor, at most ``t_0 + 2*pi``)."""
    free = _golden(linkage, target, angles - step, angles + step)
    ordered = np.maximum.accumulate(free)
    return np.minimum(ordered, ordered[0] + 2 * math.pi)


def _between_neighbours(linkage: Linkage, target: np.ndarray, angles: np.ndarray, step: float) -> np.ndarray:
    """Each angle moved to its best value within one dense ``step`` of it, never past its
    neighbours (cyclically, ``angles[0] + 2*pi`` after the last); classes of non-adjacent
    samples move together: even, odd, and the last one alone when ``T`` is odd. No sample's
    error grows."""
    t = angles.copy()
    count = len(t)
    classes = [np.arange(0, count - 1 if count % 2 else count, 2), np.arange(1, count, 2)]
    if count % 2:
        classes.append(np.array([count - 1]))
    for idx in classes:
        previous = np.where(idx > 0, t[idx - 1], t[-1] - 2 * math.pi)
        following = np.where(idx < count - 1, t[(idx + 1) % count], t[0] + 2 * math.pi)
        lo, hi = np.maximum(t[idx] - step, previous), np.minimum(t[idx] + step, following)
        found = _golden(linkage, target[idx], lo, hi)
        better = _sample_costs(linkage, target[idx], found) < _sample_costs(linkage, target[idx], t[idx])
        t[idx] = np.where(better, found, t[idx])
    return t


def _polish(linkage: Linkage, target: np.ndarray, angles: np.ndarray, step: float) -> np.ndarray:
    """The dense angles polished: :func:`_in_order` when it lowers the total error, then
    :func:`_between_neighbours`; the order holds throughout and the error never grows."""
    moved = _in_order(linkage, target, angles, step)
    if np.sum(_sample_costs(linkage, target, moved)) < np.sum(_sample_costs(linkage, target, angles)):
        angles = moved
    return _between_neighbours(linkage, target, angles, step)


def _nearest_rms_rel(linkage: Linkage, target: np.ndarray, cost: np.ndarray, side: float) -> float:
    """``rms_rel`` with every sample at its nearest point of the path, order ignored: the nearest
    dense step, polished within one step by golden-section search."""
    step = 2 * math.pi / cost.shape[1]
    nearest = np.argmin(cost, axis=1)
    grid = cost[np.arange(len(target)), nearest]
    if not np.isfinite(grid).all():
        return math.inf
    found = _golden(linkage, target, nearest * step - step, nearest * step + step)
    best = np.minimum(grid, _sample_costs(linkage, target, found))
    return math.sqrt(float(best.mean())) / side


def _segment_distances(points: np.ndarray, vertices: np.ndarray, closed: bool) -> np.ndarray:
    """Distance of every point to the polyline through ``vertices`` (closed: back to the first)."""
    starts = vertices if closed else vertices[:-1]
    ends = np.roll(vertices, -1, axis=0) if closed else vertices[1:]
    if len(starts) == 0:
        return np.linalg.norm(points - vertices[0], axis=1)
    (sx, sy), (gx, gy) = starts.T, (ends - starts).T
    length2 = np.maximum(gx * gx + gy * gy, np.finfo(float).tiny)
    out = np.empty(len(points))
    for first in range(0, len(points), _CHUNK):
        px, py = (c[:, None] for c in points[first:first + _CHUNK].T)
        s = np.clip(((px - sx) * gx + (py - sy) * gy) / length2, 0.0, 1.0)
        out[first:first + _CHUNK] = np.sqrt(np.min((px - sx - s * gx) ** 2 + (py - sy - s * gy) ** 2, axis=1))
    return out


def _shape_distances(path: np.ndarray, target: np.ndarray, closed: bool, side: float) -> tuple[float, float]:
    """Chamfer (mean of the two directed means) and Hausdorff distances over ``side``."""
    path = path[~np.isnan(path[:, 0])]
    if len(path) == 0:
        return math.inf, math.inf
    there = _segment_distances(path, target, closed)
    back = _segment_distances(target, path, closed)
    return (float(there.mean() + back.mean()) / 2.0 / side, float(max(there.max(), back.max())) / side)


def _traced(full: Simulation, steps: np.ndarray, matched: np.ndarray, closed: bool) -> np.ndarray:
    """The end effector's path that the target is compared with: the whole dense cycle
    (closed), or the arc from the first to the last matched point, the dense steps between
    them and the ``matched`` points ``(T, 2)`` at its ends (open)."""
    path = full.end_effector_path
    if closed:
        return path
    inner = path[np.arange(steps[0] + 1, steps[-1]) % len(path)]
    return np.vstack([matched[:1], inner, matched[-1:]])


def match_timing(linkage: Linkage, target: ArrayLike, *, closed: bool = True, dense: int = DENSE_STEPS,
                 full: Simulation | None = None) -> MatchedTiming:
    """The error of ``linkage`` against the ordered ``target`` ``(T, 2)`` at its best ordered
    crank angles (module docstring); ``closed`` chooses the path compared by the shape
    distances; ``full``, when given, is ``simulate(linkage, dense)`` already computed."""
    target = check_target(target)
    if int(dense) != dense or dense < 2 * len(target):
        raise OptionsError(f"match_timing: dense must be an integer >= 2 T = {2 * len(target)}, got {dense!r}")
    full = simulate(linkage, int(dense)) if full is None else full
    n = len(full.angles)
    cost = _costs(full.end_effector_path, target)
    steps, proven = _dense_match(cost)
    steps = steps - (steps[0] // n) * n
    side = float(np.max(target.max(axis=0) - target.min(axis=0)))
    grid = cost[np.arange(len(target)), steps % n]
    nearest = cost.min(axis=1)
    order_holds = bool(np.all(grid <= nearest * (1 + 1e-9) + (1e-12 * side) ** 2))
    nearest_rms_rel = _nearest_rms_rel(linkage, target, cost, side)
    angles = steps * (2 * math.pi / n)
    if np.isfinite(grid).all():
        angles = _polish(linkage, target, angles, 2 * math.pi / n)
        first = angles[0] % (2 * math.pi)
        angles = angles - angles[0] + (first if first < 2 * math.pi else 0.0)
    samples = simulate(linkage, angles)
    errors = np.linalg.norm(samples.end_effector_path - target, axis=1)
    if np.isnan(errors).any():
        sum_sq = rms = rms_rel = math.inf
    else:
        sum_sq = float(np.sum(errors**2))
        rms = math.sqrt(sum_sq / len(target))
        rms_rel = rms / side
    traced = _traced(full, steps, samples.end_effector_path, closed)
    chamfer, hausdorff = _shape_distances(traced, target, closed, side)
    failure = full.failure or samples.failure
    min_sin = 0.0 if failure else min(full.min_sin_angle, samples.min_sin_angle)
    return MatchedTiming(angles, errors, sum_sq, rms, rms_rel, nearest_rms_rel, order_holds, proven, chamfer,
                         hausdorff, closed, failure is None, min_sin, failure)


def ordered_sum_sq(path: ArrayLike, target: ArrayLike) -> float:
    """The ordered error of a closed dense ``path`` ``(n, 2)`` (equal crank steps of one turn)
    against the ordered ``target`` ``(T, 2)``: the smallest ``sum_d |path_{k_d} - target_d|^2``
    over steps ``k_0 <= ... <= k_{T-1} < k_0 + n`` (cyclically), steps 1 and 2 of the module
    docstring without the polish, so the grid optimum that :func:`match_timing` starts from.
    NaN points of ``path`` (poses that do not assemble) are never matched: infinite when no
    ordered assignment avoids them. For callers that simulate the path themselves, e.g. the
    annealing baseline over its check steps."""
    cost = _costs(np.asarray(path, dtype=float), np.asarray(target, dtype=float))
    steps, _ = _dense_match(cost)
    return float(np.sum(cost[np.arange(len(cost)), steps % cost.shape[1]]))
