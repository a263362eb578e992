"""Lower bounds on the trajectory error from what the end effector hangs from (beyond the paper).

The end effector ``E`` is a dyad: two rods of constant length to two parents (Eq. state). Two
kinds of parent pin its path down whatever the rest of the linkage does:

* **a fixed node** ``b``: ``E`` stays on the circle of radius ``l`` around ``b``, so its error is
  at least the best circle fit of the target, timing free::

      fixed_anchor = min_{b in [-B, B]^2, l in [Lmin, Lmax]}  sum_d ( |q_d - b| - l )^2

  (every ``E^d`` on the circle is at least ``| |q_d - b| - l |`` from ``q_d``);
* **the motor node** (the crank pin ``a^d = c + r (cos th_d, sin th_d)``, ``th_d = phi +
  g 2 pi d / T``, Eq. rotation): ``E`` keeps a constant distance ``l`` to a point turning at the
  prescribed crank angles::

      crank_pin = min_{c in [-B, B]^2, r in [Lmin, Lmax], phi, g = +-1, l in [Lmin, Lmax]}
                  sum_d ( |q_d - a^d| - l )^2

with ``Lmax = 2 sqrt(2) B``, the longest rod in the box. Both hold for every linkage whose nodes
stay in the MICP's box, with or without any relaxation: they are bounds of the exact problem.
The MICP's relaxation cannot see them (its rods may shrink between samples, so a 3-node
"mechanism" fits any curve at error 0); :class:`~linkage_micp.blocks.anchor.EndEffectorAnchorCuts`
adds them to the model as linear cuts.

Each is a global minimization over 2 (circle centre) or 4 (crank centre, radius, phase) box
parameters, solved by branch-and-bound. A box of parameters gives every sample an interval
``[lo_d, hi_d]`` that holds ``|q_d - b|`` (or ``|q_d - a^d|``) for every point of the box;
:func:`interval_fit` minimizes ``sum_d dist(l, [lo_d, hi_d])^2`` over ``l`` exactly (a convex
piecewise quadratic), which bounds the box from below. Box centres, polished by a local
least-squares fit, give attained values that prune. The bound returned is certified:
``lower <= `` the true minimum, with ``lower >= upper / (1 + rel_tol) - abs_tol`` when
``converged``.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike
from scipy.optimize import least_squares

from .errors import OptionsError
from .target import check_target

__all__ = ["AnchorBound", "AnchorBounds", "interval_fit", "fixed_anchor_bound", "crank_pin_bound",
           "anchor_bounds"]

MAX_BOXES = 4_000_000
"""Default budget of boxes per bound; a budget hit returns the (valid, weaker) bound reached."""
ABS_TOL = 1e-9
"""Default absolute precision (squared normalized units): a bound of 0 is proven once a fit
within it is found."""
FIXED_REL_TOL = 0.02
"""Relative precision of the fixed-anchor bound in :func:`anchor_bounds`: a cut 2 % weaker
loses nothing the MICP can use, and 1e-3 cost up to 2 million boxes (28 s) on a four-bar's
path that 0.02 bounds in 50 thousand (2 s)."""
CRANK_PIN_REL_TOL = 0.1
"""Relative precision of the crank-pin bound in :func:`anchor_bounds` (1e-3 costs 3-5x more)."""
CRANK_PIN_SECONDS = 15.0
"""Time cap of the crank-pin bound in :func:`anchor_bounds` (a model build must not eat a
synthesis's time limit): at the cap the valid bound reached is kept, ``converged`` False."""
_POLISH = 8
"""Polish this many of the best box centres of every level by local least squares."""

BoxBounds = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]


@dataclasses.dataclass(frozen=True)
class AnchorBound:
    """A certified lower bound on ``sum_d |E^d - q_d|^2`` over one anchor class.

    ``lower``: every linkage of the class has at least this error (normalized units).
    ``upper``: the error of the best parameters found (attained by the relaxation of the class:
    a circle, not necessarily a linkage). ``converged``: ``lower >= upper / (1 + rel_tol) -
    abs_tol`` (otherwise the box budget ran out and ``lower`` is the weaker bound reached).
    """

    kind: str
    lower: float
    upper: float
    boxes: int
    seconds: float
    converged: bool

    def to_dict(self) -> dict[str, object]:
        return dataclasses.asdict(self)


@dataclasses.dataclass(frozen=True)
class AnchorBounds:
    """The anchor bounds of a target: ``fixed`` (hung from a fixed node) and ``crank_pin``
    (hung from the motor node; ``None`` when not computed)."""

    fixed: AnchorBound
    crank_pin: AnchorBound | None

    def to_dict(self) -> dict[str, object]:
        return {"fixed": self.fixed.to_dict(),
                "crank_pin": None if self.crank_pin is None else self.crank_pin.to_dict()}


def interval_fit(lo: ArrayLike, hi: ArrayLike, l_min: ArrayLike, l_max: ArrayLike) -> np.ndarray:
    """``min_{l in [l_min, l_max]} sum_d dist(l, [lo_d, hi_d])^2`` for each row of ``(n, T)``
    arrays, exactly; ``l_min``, ``l_max`` are numbers or one per row.

    The sum is convex and quadratic between consecutive interval ends; on each such piece its
    stationary point (the mean of the ends that bind there) is clipped into the piece and into
    ``[l_min, l_max]``, and the smallest value over all pieces is the minimum (0 at once when
    the intervals share a point of ``[l_min, l_max]``).
    """
    lo, hi = np.atleast_2d(np.asarray(lo, float)), np.atleast_2d(np.asarray(hi, float))
    l_min, l_max = (np.broadcast_to(np.asarray(v, float), (len(lo),)) for v in (l_min, l_max))
    common = np.maximum(lo.max(axis=1), l_min) <= np.minimum(hi.min(axis=1), l_max)
    finite = np.isfinite(lo).all(axis=1) & np.isfinite(hi).all(axis=1)
    result = np.where(finite, 0.0, np.inf)
    rest = finite & ~common
    if rest.any():
        result[rest] = _piecewise_minimum(lo[rest], hi[rest], l_min[rest, None], l_max[rest, None])
    return result


def _fit_at(lo: np.ndarray, hi: np.ndarray, length: np.ndarray) -> np.ndarray:
    """``sum_d dist(l, [lo_d, hi_d])^2`` at one ``l`` per row (an upper estimate of
    :func:`interval_fit`)."""
    gap = np.maximum(lo - length[:, None], 0.0) + np.maximum(length[:, None] - hi, 0.0)
    return (gap**2).sum(axis=1)


def _piecewise_minimum(lo: np.ndarray, hi: np.ndarray, l_min: np.ndarray, l_max: np.ndarray) -> np.ndarray:
    """:func:`interval_fit` for rows whose intervals share no point of ``[l_min, l_max]``."""
    ends = np.sort(np.concatenate([lo, hi], axis=1), axis=1)
    left = np.concatenate([np.full((len(ends), 1), -np.inf), ends], axis=1)
    right = np.concatenate([ends, np.full((len(ends), 1), np.inf)], axis=1)
    inside = np.where(np.isfinite(left) & np.isfinite(right), (left + right) / 2,
                      np.where(np.isfinite(left), left + 1.0, right - 1.0))
    above = hi[:, None, :] < inside[:, :, None]      # l beyond the interval: (l - hi)^2 binds
    below = lo[:, None, :] > inside[:, :, None]      # l short of it: (lo - l)^2 binds
    count = above.sum(axis=2) + below.sum(axis=2)
    total = (hi[:, None, :] * above).sum(axis=2) + (lo[:, None, :] * below).sum(axis=2)
    stationary = np.where(count > 0, total / np.maximum(count, 1), inside)
    candidate = np.clip(np.clip(stationary, left, right), l_min, l_max)
    gap = np.maximum(lo[:, None, :] - candidate[:, :, None], 0.0) + \
        np.maximum(candidate[:, :, None] - hi[:, None, :], 0.0)
    return (gap**2).sum(axis=2).min(axis=1)


def _rectangle_distances(points: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Nearest and farthest distance from each point ``(n, T, 2)`` to its box ``(n, 1, 2)``."""
    near = np.maximum(np.maximum(lo - points, points - hi), 0.0)
    far = np.maximum(np.abs(points - lo), np.abs(points - hi))
    return np.hypot(near[..., 0], near[..., 1]), np.hypot(far[..., 0], far[..., 1])


def _circle_box_bounds(target: np.ndarray) -> BoxBounds:
    """Distance intervals from every sample to a box of circle centres ``(bx, by)``."""
    def bounds(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _rectangle_distances(target[None], lo[:, None, :], hi[:, None, :])
    return bounds


def _crank_box_bounds(target: np.ndarray, box: float) -> BoxBounds:
    """Distance intervals from every sample ``q_d`` to the crank pins ``c + r e(phi + g th_d)``
    of a box of ``(cx, cy, r, phi, g)`` (``g = +-1`` is never split): the pin's offset from
    ``c`` lies within ``rho`` of the offset at the box's mid radius and phase (``rho =`` half
    r-width ``+ r_max *`` chord of the half phi-width), and ``c`` in its rectangle. A box whose
    pin surely leaves ``[-B, B]^2`` at some sample (the motor node stays in the box) gets
    infinite intervals."""
    steps = 2.0 * np.pi * np.arange(len(target)) / len(target)

    def bounds(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        mid, half = (lo + hi) / 2, (hi - lo) / 2
        angle = mid[:, 3, None] + mid[:, 4, None] * steps[None]
        offset = mid[:, 2, None, None] * np.stack([np.cos(angle), np.sin(angle)], axis=-1)
        rho = half[:, 2] + hi[:, 2] * 2.0 * np.sin(np.minimum(half[:, 3], np.pi) / 2)
        near, far = _rectangle_distances(target[None] - offset, lo[:, None, :2], hi[:, None, :2])
        pin_lo, pin_hi = lo[:, None, :2] + offset - rho[:, None, None], hi[:, None, :2] + offset + rho[:, None, None]
        outside = ((pin_lo > box) | (pin_hi < -box)).any(axis=(1, 2))
        near[outside] = np.inf
        return np.maximum(near - rho[:, None], 0.0), far + rho[:, None]
    return bounds


def _branch_and_bound(kind: str, bounds: BoxBounds, lows: np.ndarray, highs: np.ndarray,
                      scale: Callable[[np.ndarray, np.ndarray], np.ndarray],
                      evaluate: Callable[[np.ndarray], np.ndarray],
                      polish: Callable[[np.ndarray], float],
                      l_range: tuple[float, float], rel_tol: float, abs_tol: float,
                      max_boxes: int, time_limit: float | None, cutoff: float = math.inf) -> AnchorBound:
    """Minimize over the initial boxes ``(n, p)`` of parameters (breadth first, vectorized).
    ``bounds`` gives each box's per-sample distance intervals, ``evaluate`` the attained error
    at points (box centres), ``polish`` the attained error of a local fit from a point (both
    upper bounds of the minimum, so they prune). ``scale(lo, hi)``-weighted
    half-widths pick the split axis (the widest in its effect on the distances). Past
    ``max_boxes`` or ``time_limit`` seconds the smallest bound of the open boxes is kept."""
    start = time.perf_counter()
    lows, highs = np.atleast_2d(lows).astype(float), np.atleast_2d(highs).astype(float)
    upper, boxes = math.inf, 0
    open_floor = math.inf
    while len(lows):
        boxes += len(lows)
        near, far = bounds(lows, highs)
        centres = (lows + highs) / 2
        values = evaluate(centres)
        upper = min(upper, float(values.min()), *(polish(centres[k]) for k in np.argsort(values)[:_POLISH]))
        threshold = min(cutoff, upper / (1 + rel_tol) - abs_tol)
        guess = np.clip(np.nan_to_num((near + far).mean(axis=1) / 2, posinf=l_range[1]), *l_range)
        lower_box = _fit_at(near, far, guess)           # >= the box's bound: below threshold, keep
        exact = lower_box >= threshold
        lower_box[exact] = interval_fit(near[exact], far[exact], *l_range)
        keep = lower_box < threshold
        lows, highs, lower_box = lows[keep], highs[keep], lower_box[keep]
        if not len(lows):
            break
        if boxes + 2 * len(lows) > max_boxes or (
                time_limit is not None and time.perf_counter() - start > time_limit):
            open_floor = float(lower_box.min())
            break
        widths = (highs - lows) / 2 * scale(lows, highs)
        axis = np.argmax(widths, axis=1)
        rows = np.arange(len(lows))
        cut = (lows[rows, axis] + highs[rows, axis]) / 2
        upper_half_lo, lower_half_hi = lows.copy(), highs.copy()
        upper_half_lo[rows, axis] = cut
        lower_half_hi[rows, axis] = cut
        lows, highs = np.concatenate([lows, upper_half_lo]), np.concatenate([lower_half_hi, highs])
    converged = not math.isfinite(open_floor)
    lower = max(0.0, min(cutoff, upper / (1 + rel_tol) - abs_tol, open_floor) * (1 - 1e-12))
    return AnchorBound(kind, lower, upper, boxes, time.perf_counter() - start, converged)


def _check(target_unit: ArrayLike, box: float, min_length: float) -> tuple[np.ndarray, float, float]:
    """The target (:func:`~linkage_micp.target.check_target`) and the box and minimum rod length checked."""
    target = check_target(target_unit)
    if not (box > 0 and 0 <= min_length <= 2 * math.sqrt(2) * box):
        raise OptionsError(f"anchor bounds need box > 0 and 0 <= min_length <= 2 sqrt(2) box, got box={box!r}, "
                           f"min_length={min_length!r}")
    return target, float(box), float(min_length)


def _mean_fit(distances: np.ndarray, l_range: tuple[float, float]) -> np.ndarray:
    """``min_l sum_d (dist_d - l)^2`` with ``l`` in ``l_range``: ``l`` the clipped mean."""
    length = np.clip(distances.mean(axis=-1, keepdims=True), *l_range)
    return ((distances - length) ** 2).sum(axis=-1)


def fixed_anchor_bound(target_unit: ArrayLike, *, box: float = 1.5, min_length: float = 0.1,
                       rel_tol: float = 1e-3, abs_tol: float = ABS_TOL, max_boxes: int = MAX_BOXES,
                       time_limit: float | None = None, cutoff: float = math.inf) -> AnchorBound:
    """The circle-fit bound of every end effector hung from a fixed node (module docstring);
    ``time_limit`` (seconds, None: none) caps the search like ``max_boxes``; ``cutoff``: the most
    that needs proving (the bound is then ``min(cutoff, ...)``, found sooner)."""
    target, box, min_length = _check(target_unit, box, min_length)
    l_range = (min_length, 2 * math.sqrt(2) * box)

    def distances(points: np.ndarray) -> np.ndarray:
        return np.hypot(*(target[None] - points[:, None, :2]).transpose(2, 0, 1))

    def polish(point: np.ndarray) -> float:
        fit = least_squares(lambda x: distances(x[None])[0] - x[2],
                            np.append(point, np.clip(distances(point[None])[0].mean(), *l_range)),
                            bounds=([-box, -box, l_range[0]], [box, box, l_range[1]]))
        return float(_mean_fit(distances(fit.x[None, :2]), l_range)[0])

    return _branch_and_bound("fixed", _circle_box_bounds(target), np.array([-box, -box]), np.array([box, box]),
                             lambda lo, hi: np.ones_like(lo), lambda p: _mean_fit(distances(p), l_range),
                             polish, l_range, rel_tol, abs_tol, max_boxes, time_limit, cutoff)


def crank_pin_bound(target_unit: ArrayLike, *, box: float = 1.5, min_length: float = 0.1,
                    rel_tol: float = 1e-3, abs_tol: float = ABS_TOL, max_boxes: int = MAX_BOXES,
                    time_limit: float | None = None) -> AnchorBound:
    """The bound of every end effector hung from the crank pin, either direction (module
    docstring). The boxes are over ``(cx, cy, r, phi, g)``, one initial box per direction;
    ``time_limit`` (seconds, None: none) caps the search like ``max_boxes``."""
    target, box, min_length = _check(target_unit, box, min_length)
    l_range = (min_length, 2 * math.sqrt(2) * box)
    steps = 2.0 * np.pi * np.arange(len(target)) / len(target)
    r_max = 2 * math.sqrt(2) * box

    def distances(points: np.ndarray) -> np.ndarray:
        angle = points[:, 3, None] + points[:, 4, None] * steps[None]
        pins = points[:, None, :2] + points[:, 2, None, None] * np.stack([np.cos(angle), np.sin(angle)], -1)
        return np.hypot(*(target[None] - pins).transpose(2, 0, 1))

    def polish(point: np.ndarray) -> float:
        g = point[4]
        start = np.append(point[:4], np.clip(distances(point[None])[0].mean(), *l_range))
        fit = least_squares(lambda x: distances(np.append(x[:4], g)[None])[0] - x[4], start,
                            bounds=([-box, -box, min_length, -np.inf, l_range[0]], [box, box, r_max, np.inf, l_range[1]]))
        return float(_mean_fit(distances(np.append(fit.x[:4], g)[None]), l_range)[0])

    def scale(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        ones = np.ones(len(lo))
        return np.stack([ones, ones, ones, hi[:, 2], 0 * ones], axis=1)

    lows = np.array([[-box, -box, min_length, 0.0, g] for g in (1.0, -1.0)])
    highs = np.array([[box, box, r_max, 2 * np.pi, g] for g in (1.0, -1.0)])
    return _branch_and_bound("crank_pin", _crank_box_bounds(target, box), lows, highs, scale,
                             lambda p: _mean_fit(distances(p), l_range), polish, l_range, rel_tol, abs_tol,
                             max_boxes, time_limit)


_CACHE: dict[tuple, AnchorBounds] = {}
"""Converged :func:`anchor_bounds` by target and options (at most :data:`_CACHE_SIZE`)."""
_CACHE_SIZE = 32


def anchor_bounds(target_unit: ArrayLike, *, box: float = 1.5, min_length: float = 0.1,
                  abs_tol: float = ABS_TOL, crank_pin: bool = False,
                  time_limit: float | None = None) -> AnchorBounds:
    """The anchor bounds of a normalized target: ``fixed`` (to :data:`FIXED_REL_TOL`), and
    ``crank_pin`` when asked (``None`` otherwise; capped at :data:`CRANK_PIN_SECONDS`).
    ``abs_tol``: precision not worth paying for, e.g. a small fraction of the node weight ``w``.
    ``time_limit`` (seconds, None: none; e.g. what is left of a model build's deadline) caps
    each search: a capped bound is valid but weaker (``converged`` False). Cached unless that
    limit cut a search short: the MICP is built several times per synthesis."""
    target = tuple(tuple(float(v) for v in row) for row in np.asarray(target_unit, dtype=float))
    key = (target, float(box), float(min_length), float(abs_tol), bool(crank_pin))
    if key in _CACHE:
        return _CACHE[key]
    options = dict(box=key[1], min_length=key[2], abs_tol=key[3])
    crank_seconds = CRANK_PIN_SECONDS if time_limit is None else min(CRANK_PIN_SECONDS, time_limit)
    bounds = AnchorBounds(fixed_anchor_bound(target, rel_tol=FIXED_REL_TOL, time_limit=time_limit, **options),
                          crank_pin_bound(target, rel_tol=CRANK_PIN_REL_TOL, time_limit=crank_seconds, **options)
                          if crank_pin else None)
    capped = bounds.crank_pin is not None and not bounds.crank_pin.converged and crank_seconds < CRANK_PIN_SECONDS
    if bounds.fixed.converged and not capped:   # the bounds any later build would compute
        if len(_CACHE) >= _CACHE_SIZE:
            _CACHE.pop(next(iter(_CACHE)))
        _CACHE[key] = bounds
    return bounds
