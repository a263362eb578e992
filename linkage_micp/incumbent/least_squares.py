"""Generic least squares of the incumbent engine: Levenberg-Marquardt over many starts at once,
and the hinge residual ``max(0, value)`` with its derivative (design constraints' penalties).

Nothing here knows about linkages: a residual function maps points ``(m, n)`` to residuals and
their Jacobian.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable

import numpy as np

__all__ = ["hinge", "levenberg_marquardt"]


def hinge(value: np.ndarray, d_value: np.ndarray | None) -> tuple[np.ndarray, np.ndarray | None]:
    """``max(0, value)`` over ``(B, ...)`` flattened to ``(B, m)``, and its derivative: ``d_value``
    ``(B, ..., P)`` where ``value > 0``, else 0 (None when ``d_value`` is None)."""
    count = len(value)
    r = np.maximum(0.0, value).reshape(count, -1)
    if d_value is None:
        return r, None
    d = np.where((value > 0.0)[..., None], d_value, 0.0)
    return r, d.reshape(count, r.shape[1], -1)


def _step(damped: np.ndarray, gradient: np.ndarray) -> np.ndarray:
    """The Levenberg-Marquardt steps ``damped^-1 gradient`` of a batch of starts; where a damped
    normal matrix is singular (a parameter no residual depends on, with the damping underflowed)
    the least-norm step of the pseudo-inverse, so that one start cannot stop the batch."""
    try:
        return np.linalg.solve(damped, gradient)
    except np.linalg.LinAlgError:
        pass
    try:
        return np.linalg.pinv(damped) @ gradient
    except np.linalg.LinAlgError:      # NaN rows: no step, the start keeps its point
        return np.full_like(gradient, np.nan)


def levenberg_marquardt(
    residual: Callable[[np.ndarray, np.ndarray, bool], tuple[np.ndarray, np.ndarray | None]],
    x: np.ndarray,
    max_iterations: int,
    frozen: np.ndarray,
    deadline: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Minimize ``|residual(x_s)|^2`` from every start ``x_s`` (rows of ``x``) at once.

    ``residual(points, rows, jacobian)`` evaluates the points ``(m, n)`` with the settings of
    starts ``rows`` ``(m,)``, returning residuals and (with ``jacobian``) their Jacobian.
    ``frozen`` ``(count, n)`` marks fixed parameters: their rows and columns of the normal
    equations are replaced by the identity and their gradient by 0, so their step is exactly 0.
    Each iteration solves ``(J'J + lam diag(J'J)) dx = -J'r`` per start, accepts ``dx`` when the
    cost drops (``lam /= 3``) and otherwise raises ``lam`` fourfold; a non-assembling trial (NaN
    residual) is a failed step. A start stops when its cost falls below 1e-26, its relative
    decrease below 1e-12, ``lam`` reaches 1e10, or its Jacobian is not finite (a rod of length
    0; read off the diagonal of ``J'J``, non-finite exactly when a column of ``J`` is, or is so
    large that its square overflows, where no step could be taken either). No iteration starts
    after ``deadline`` (``time.time()``; wall time only stops work: the starts keep the points
    they reached). Returns the final points and residuals.
    """
    count, n = x.shape
    x = x.copy()
    r, _ = residual(x, np.arange(count), False)
    cost = np.sum(r * r, axis=1)
    lam = np.full(count, 1e-3)
    active = np.isfinite(cost)
    eye = np.eye(n)
    for _ in range(max_iterations):
        rows = np.flatnonzero(active)
        if rows.size == 0 or time.time() > deadline:
            break
        ra, jac = residual(x[rows], rows, True)
        free = ~frozen[rows]
        with np.errstate(all="ignore"):      # a non-finite Jacobian: its row is dropped next
            if not free.all():
                jac = jac * free[:, None, :]
            normal = jac.transpose(0, 2, 1) @ jac
        broken = ~np.isfinite(np.diagonal(normal, axis1=1, axis2=2)).all(axis=1)
        if broken.any():
            active[rows[broken]] = False
            rows, ra, jac, normal, free = rows[~broken], ra[~broken], jac[~broken], normal[~broken], free[~broken]
            if rows.size == 0:
                break
        xa = x[rows]
        gradient = jac.transpose(0, 2, 1) @ ra[..., None]
        diagonal = np.diagonal(normal, axis1=1, axis2=2) + 1e-12
        damped = normal + (lam[rows, None, None] * diagonal[:, :, None] + ~free[:, :, None]) * eye
        with np.errstate(all="ignore"):
            trial = xa - _step(damped, gradient)[..., 0]
            rt, _ = residual(trial, rows, False)
        ct = np.sum(rt * rt, axis=1)
        better = ct < cost[rows]
        gain = np.where(better, (cost[rows] - ct) / np.maximum(cost[rows], 1e-300), 1.0)
        x[rows[better]], r[rows[better]], cost[rows[better]] = trial[better], rt[better], ct[better]
        lam[rows] = np.where(better, np.maximum(lam[rows] / 3.0, 1e-12), lam[rows] * 4.0)
        done = (cost[rows] < 1e-26) | (gain < 1e-12) | (lam[rows] >= 1e10)
        active[rows[done]] = False
    return x, r
