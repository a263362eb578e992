"""The coupler-point elimination: an end effector rigid with a rod is one complex scalar ``m``.

When one parent of the end effector ``E`` (the *tip* ``D``) hangs by a rod from the other (the
*base* ``P``), the triangle ``P, D, E`` has three constant sides, so ``E_t = P_t + m (D_t - P_t)``
for one complex ``m`` (Eq. dyad read in complex numbers: ``E - P = l e^{i alpha} (D - P) / L``,
``L = |D - P|`` the tip's rod): ``|m| L`` and ``|1 - m| L`` are the end effector's two rods and
the sign of ``Im m`` its orientation (flipped when the base is its second parent). The search
then branches on ``(Re m, Im m)`` instead of the two rod lengths, and bounds a box by
minimizing over ``m`` instead of enclosing ``E``:

with ``P_t`` in the disk ``(p_t, rho_P)`` and ``D_t`` in ``(d_t, rho_D)`` (:mod:`.enclosure`),
``E_t - q_t = (p_t - q_t + m v_t) + (1 - m) dP + m dD`` with ``v_t = d_t - p_t``, so

    |E_t - q_t| >= |r_t + m v_t| - c_t,   r_t = p_t - q_t,   c_t = max|1 - m| rho_P + max|m| rho_D

(the maxima over the box's ``m`` rectangle), and every linkage of the box has error at least
``min_m sum_t max(0, |r_t + m v_t| - c_t)^2``: a convex function of ``m`` on a rectangle.
:func:`coupler_bound` minimizes it by accelerated projected gradient and returns the
linearization bound, valid whatever point the iterations reach. On a point box (``rho = 0``) it
is the exact linear least-squares fit of ``m``. The class's limits on the end effector's rods
and angle are dropped (a larger set: the bound stays valid), except ``|m| L <= 2 sqrt(2) box``,
``|1 - m| L <= 2 sqrt(2) box`` and ``|m| L, |1 - m| L >= min_length``, which empty a box.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..linkage import MOVABLE
from ..topology import Topology

__all__ = ["Coupler", "coupler_of", "m_limits", "m_empty", "m_rods", "coupler_bound", "best_m", "ITERATIONS", "MARGIN"]

ITERATIONS = 12
"""Accelerated projected-gradient steps of :func:`coupler_bound`."""
MARGIN = 1e-9
"""Relative safety margin of the returned bound (rounding)."""


@dataclass(frozen=True)
class Coupler:
    """The end effector of a topology as ``E = P + m (D - P)``: ``base`` ``P`` and ``tip`` ``D``
    (node indices), ``rod``: the index (0 or 1) of the tip's rod to the base among the tip's
    lengths; ``flip``: -1 when the base is the end effector's second parent (then the
    orientation is ``-sign(Im m)``), else 1."""

    base: int
    tip: int
    rod: int
    flip: int


def coupler_of(topology: Topology) -> Coupler | None:
    """The coupler structure of ``topology``'s end effector, None when neither parent hangs
    from the other by a rod."""
    first, second = topology.parents[topology.end_effector]
    for base, tip, flip in ((first, second, 1), (second, first, -1)):
        if topology.kinds[tip] == MOVABLE and base in topology.parents[tip]:
            return Coupler(base, tip, topology.parents[tip].index(base), flip)
    return None


def m_limits(orientation: int, flip: int, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The initial rectangle ``lo``, ``hi`` of ``(Re m, Im m)`` for an end-effector
    ``orientation``: ``|Re m|, |Im m| <= reach`` (``reach`` = the longest rod over the shortest:
    ``|m| L`` is a rod and ``L >= min_length``), ``Im m`` on the orientation's side."""
    side = orientation * flip
    return np.array([-reach, 0.0 if side > 0 else -reach]), np.array([reach, reach if side > 0 else 0.0])


def _corner_abs(lo: np.ndarray, hi: np.ndarray, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact min and max of ``|m - shift|`` over rectangles ``lo``, ``hi`` ``(n, 2)`` of ``m``."""
    re_lo, re_hi = lo[:, 0] - shift, hi[:, 0] - shift
    far = np.hypot(np.maximum(np.abs(re_lo), np.abs(re_hi)), np.maximum(np.abs(lo[:, 1]), np.abs(hi[:, 1])))
    near = np.hypot(np.maximum(0.0, np.maximum(re_lo, -re_hi)), np.maximum(0.0, np.maximum(lo[:, 1], -hi[:, 1])))
    return near, far


def m_empty(lo: np.ndarray, hi: np.ndarray, rod_lo: np.ndarray, rod_hi: np.ndarray, min_length: float,
            longest: float) -> np.ndarray:
    """Boxes ``(n,)`` whose ``m`` rectangle holds no end effector with both rods in
    ``[min_length, longest]`` for a tip rod ``L`` in ``[rod_lo, rod_hi]``."""
    out = np.zeros(len(lo), dtype=bool)
    for shift in (0.0, 1.0):
        shortest, farthest = m_rods(lo, hi, rod_lo, rod_hi, shift)
        out |= (shortest > longest * (1 + MARGIN)) | (farthest < min_length * (1 - MARGIN))
    return out


def m_rods(lo: np.ndarray, hi: np.ndarray, rod_lo: np.ndarray, rod_hi: np.ndarray,
           shift: float) -> tuple[np.ndarray, np.ndarray]:
    """The range ``(n,)`` of the end effector's rod to the base (``shift`` 0: ``|m| L``) or to
    the tip (``shift`` 1: ``|1 - m| L``) over the ``m`` rectangles and tip rods ``L``."""
    near, far = _corner_abs(lo, hi, shift)
    return near * rod_lo, far * rod_hi


def best_m(r: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``argmin_m sum_t |r_t + m v_t|^2`` ``(n,)`` complex, for complex ``r``, ``v`` ``(n, T)``."""
    return -(np.conj(v) * r).sum(-1) / np.maximum((np.abs(v) ** 2).sum(-1), 1e-300)


def _objective(r: np.ndarray, v: np.ndarray, c: np.ndarray, m: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``f(m) = sum_t max(0, |r_t + m v_t| - c_t)^2`` and its gradient (as a complex number
    ``df/dRe + i df/dIm``)."""
    y = r + m[:, None] * v
    norm = np.abs(y)
    excess = np.maximum(norm - c, 0.0)
    pull = np.where(norm > 0, 2 * excess / np.where(norm > 0, norm, 1.0), 0.0) * y
    return (excess**2).sum(-1), (pull * np.conj(v)).sum(-1)


def coupler_bound(r: np.ndarray, v: np.ndarray, rho_base: np.ndarray, rho_tip: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray) -> np.ndarray:
    """A lower bound ``(n,)`` on ``min_{m in [lo, hi]} sum_t max(0, |r_t + m v_t| - c_t)^2`` (module
    docstring; ``r``, ``v`` complex ``(n, T)``, ``rho_*`` ``(n, T)``, ``lo``, ``hi`` ``(n, 2)``
    the ``(Re m, Im m)`` rectangles): :data:`ITERATIONS` accelerated projected-gradient steps
    from the clipped least-squares point, then ``f(u) + min_{m in box} grad f(u) . (m - u)``
    (``f`` is convex, so no ``m`` of the rectangle is below it)."""
    c = _corner_abs(lo, hi, 1.0)[1][:, None] * rho_base + _corner_abs(lo, hi, 0.0)[1][:, None] * rho_tip
    lipschitz = 2 * (np.abs(v) ** 2).sum(-1) + 1e-30
    clip = lambda m: np.clip(m.real, lo[:, 0], hi[:, 0]) + 1j * np.clip(m.imag, lo[:, 1], hi[:, 1])  # noqa: E731
    u = prev = clip(best_m(r, v))
    momentum = 1.0
    for _ in range(ITERATIONS):
        following = (1 + math.sqrt(1 + 4 * momentum**2)) / 2
        z = u + (momentum - 1) / following * (u - prev)
        _, grad = _objective(r, v, c, z)
        prev, u, momentum = u, clip(z - grad / lipschitz), following
    value, grad = _objective(r, v, c, u)
    drop = sum(np.minimum(g * (lo[:, k] - x), g * (hi[:, k] - x))
               for k, (g, x) in enumerate(((grad.real, u.real), (grad.imag, u.imag))))
    return np.maximum((value + drop) * (1 - MARGIN) - MARGIN * 1e-6, 0.0)
