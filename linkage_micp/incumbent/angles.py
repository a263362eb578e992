"""The sample angles of a free-timing fit, monotone by construction.

Under free timing (``docs/timing.md``, *Free timing*) the ``T`` rows of the target are ordered
points that the end effector must visit in order during one turn of the motor, at crank angles
``t_0 <= t_1 <= ... <= t_{T-1} < t_0 + 2*pi`` that the synthesis chooses. The incumbent engine
makes those angles variables of its Levenberg-Marquardt fit, parametrized so that every value of
the variables is an admissible timing:

- ``t_0 = 0``: the pose parameters (the positions at crank angle 0) already carry the phase;
- ``T`` gap logits ``z``; the gaps ``g = 2*pi*softmax(z)`` are positive and sum to one turn, and
  ``t_d = sum_{k<d} g_k``. Gap ``k < T - 1`` lies between samples ``k`` and ``k + 1``; the last one
  is the wrap ``t_0 + 2*pi - t_{T-1}``, so the order and ``t_{T-1} < t_0 + 2*pi`` always hold;
- the last logit is fixed at 0 (a frozen parameter of the fit): softmax is invariant under a
  common shift of its logits, and fixing one removes that direction;
- a fitting-grid angle ``s`` substeps (of ``substeps``) after sample ``d`` is
  ``t_d + (s / substeps) g_d``: linear between its two neighbouring samples' angles.

Every grid angle is ``theta_j = sum_k W_jk g_k`` for fixed weights ``W`` (:func:`grid_weights`),
so with ``p = softmax(z)`` its derivative is ``d theta_j / d z_i = 2*pi W_ji p_i - theta_j p_i``
(:func:`grid_angles`).
"""

from __future__ import annotations

import math

import numpy as np

from ..target import resample_arc_length
from ..timing import CHECKS, check_turns

__all__ = ["MIN_GAP", "TIMED_SHARE", "check_angles", "grid_weights", "grid_angles", "logits", "arc_length_angles", "start_timings"]

MIN_GAP = 1e-9
"""Smallest gap (a fraction of the turn) :func:`logits` gives two samples at equal angles: the
softmax never reaches 0."""


TIMED_SHARE = 0.5
"""Share of a free-timing fit's starts at the timed angles ``2*pi*d/T`` (:func:`start_timings`):
the timed problem is the free one with those angles, so these starts are the timed fit's own,
and free timing searches everything timed timing does (at half its starts)."""


def grid_weights(samples: int, substeps: int) -> np.ndarray:
    """``W`` ``(samples * substeps, samples)``: grid angle ``j = d * substeps + s`` is
    ``sum_k W_jk g_k`` with ``W_jk = 1`` for ``k < d``, ``s / substeps`` for ``k = d``, else 0."""
    d, s = np.divmod(np.arange(samples * substeps), substeps)
    k = np.arange(samples)
    return (k[None, :] < d[:, None]) + (k[None, :] == d[:, None]) * (s[:, None] / substeps)


def grid_angles(z: np.ndarray, substeps: int, jacobian: bool) -> tuple[np.ndarray, np.ndarray | None]:
    """The fitting grid's crank angles ``(B, T * substeps)`` of the gap logits ``z`` ``(B, T)``
    (module docstring; every ``substeps``-th is a sample, the first is 0) and, with
    ``jacobian``, their derivatives ``(B, T * substeps, T)`` with respect to ``z``."""
    weights = grid_weights(z.shape[1], substeps)
    shifted = np.exp(z - z.max(axis=1, keepdims=True))
    p = shifted / shifted.sum(axis=1, keepdims=True)
    angles = 2 * math.pi * p @ weights.T
    if not jacobian:
        return angles, None
    return angles, p[:, None, :] * (2 * math.pi * weights[None] - angles[..., None])


def logits(angles: np.ndarray) -> np.ndarray:
    """Gap logits ``(B, T)`` (last 0) whose samples are ``angles - angles[:, :1]`` for ordered
    ``angles`` ``(B, T)`` within one turn (gaps below :data:`MIN_GAP` of a turn are raised to it)."""
    angles = np.asarray(angles, dtype=float)
    wrap = angles[:, :1] + 2 * math.pi
    gaps = np.maximum(np.diff(np.concatenate([angles, wrap], axis=1), axis=1), 2 * math.pi * MIN_GAP)
    return np.log(gaps) - np.log(gaps[:, -1:])


def arc_length_angles(target: np.ndarray) -> np.ndarray:
    """Angles ``(T,)`` uniform in the arc length of the closed polygon through ``target``
    ``(T, 2)``: ``t_d = 2*pi l_d / L``, the natural timing of a drawn curve traced at constant
    speed (for an open path the closing chord stands for the part of the turn outside it)."""
    steps = np.diff(np.vstack([target, target[:1]]), axis=0)
    lengths = np.hypot(steps[:, 0], steps[:, 1])
    return 2 * math.pi * np.concatenate([[0.0], np.cumsum(lengths[:-1])]) / lengths.sum()


def check_angles(timing: str, count: int = CHECKS) -> np.ndarray:
    """The fixed check angles a fit's grid carries after the samples
    (:func:`~linkage_micp.timing.check_turns`; :data:`~linkage_micp.timing.CHECKS`): under free
    timing, where they cannot be pushed away from a singular stretch as the grid between the
    samples can (assembly, the singularity penalty and the design constraints' penalties hold
    there too); none when timed (the timed grid is uniform already)."""
    return np.empty(0) if timing == "timed" else check_turns(count)


def start_timings(target: np.ndarray, count: int) -> list[tuple[tuple[np.ndarray, np.ndarray], int]]:
    """The start timings of a free-timing fit of ``target`` ``(T, 2)`` with ``count`` starts, each
    ``((reference, angles), share)``: starts aligned onto ``reference`` ``(T, 2)`` with sample angles
    ``angles`` ``(T,)``. The timed ones (the target itself at ``2*pi*d/T``, :data:`TIMED_SHARE` of
    the starts) and the drawn ones (the target resampled uniformly in arc length, at the angles
    uniform in arc length, :func:`arc_length_angles`: a curve traced at constant speed)."""
    samples = len(target)
    timed = int(round(TIMED_SHARE * count))
    drawn = (resample_arc_length(target, samples, closed=True), arc_length_angles(target))
    uniform = (target, 2 * math.pi * np.arange(samples) / samples)
    return [(timing, share) for timing, share in ((uniform, timed), (drawn, count - timed)) if share > 0]
