"""The coupler-point elimination: an end effector rigid with a rod is one complex scalar.

When one parent of the end effector ``E`` (the *tip* ``D``) hangs by a rod from the other (the
*base* ``P``), the triangle ``P, D, E`` has three constant sides, so ``E_t = P_t + m (D_t - P_t)``
for one complex ``m`` (Eq. dyad read in complex numbers): ``|m| L`` and ``|1 - m| L`` are the end
effector's rods (``L = |D - P|`` the tip's rod to the base) and the sign of ``Im m`` its
orientation (flipped when the base is its second parent). With ``w = 1 / m``,

    E_t - q_t = m (D_t - D*_t),   D*_t = P_t + w (q_t - P_t) = (1 - w) P_t + w q_t,

and ``D_t`` is at the constant distance ``l2`` from the tip's other parent ``B`` (the *anchor*),
so every linkage has ``sum_t |E_t - q_t|^2 >= |m|^2 sum_t (|D*_t - B_t| - l2)^2``: the error of
the points ``D*_t`` from a circle around the anchor (Eq. rotation for the four-bar's fixed
``B``). The search branches on the crank, the anchor and ``(Re w, Im w)``; the tip's two rods and
the end effector's two rods are eliminated (never split). Over a box, with ``P_t`` in the disk
``(p_t, rho_P)``, ``B_t`` in ``(b_t, rho_B)`` and ``w`` in a rectangle of centre ``w0`` and
half-diagonal ``h``, ``D*_t`` lies in the disk of centre ``(1 - w0) p_t + w0 q_t`` and radius
``max|1 - w| rho_P + h |q_t - p_t|``, so ``|D*_t - B_t|`` lies in an interval per sample and
:func:`coupler_bound` is ``interval_fit`` of those intervals over the rod ``l2``'s range divided
by ``max |w|^2`` (exact where the box is a point), or, where larger, the squared distances of
the ``D*_t`` disks from the class's box (the tip stays in it) so divided. The class's limits on the tip's orientation
and angle and on the end effector's angle are dropped (a larger set: the bound stays valid);
``min_length <= |m| L <= longest`` gives ``1 / reach <= |w| <= reach`` (``reach`` = longest /
min_length), which empties a box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..anchor_bounds import interval_fit
from ..linkage import MOVABLE
from ..topology import Topology

__all__ = ["Coupler", "coupler_of", "w_limits", "w_empty", "coupler_bound", "MARGIN"]

MARGIN = 1e-9
"""Relative safety margin of every radius and of the returned bound (rounding)."""


@dataclass(frozen=True)
class Coupler:
    """The end effector of a topology as ``E = P + m (D - P)``: node indices ``base`` ``P``,
    ``tip`` ``D`` and ``anchor`` ``B`` (the tip's other parent); ``rod``: the index (0 or 1) of
    the base among the tip's parents (its rod ``L``); ``flip``: -1 when the base is the end
    effector's second parent (then its orientation is ``-sign(Im m)``), else 1."""

    base: int
    tip: int
    anchor: int
    rod: int
    flip: int


def coupler_of(topology: Topology) -> Coupler | None:
    """The coupler structure of ``topology``'s end effector, None when neither parent hangs
    from the other by a rod."""
    first, second = topology.parents[topology.end_effector]
    for base, tip, flip in ((first, second, 1), (second, first, -1)):
        if topology.kinds[tip] == MOVABLE and base in topology.parents[tip]:
            rod = topology.parents[tip].index(base)
            return Coupler(base, tip, topology.parents[tip][1 - rod], rod, flip)
    return None


def w_limits(orientation: int, flip: int, reach: float) -> tuple[np.ndarray, np.ndarray]:
    """The initial rectangle ``lo``, ``hi`` of ``(Re w, Im w)``: ``|Re w|, |Im w| <= reach``,
    ``Im w`` on the side of the end effector's ``orientation`` (``sign Im w = -orientation flip``)."""
    side = -orientation * flip
    return np.array([-reach, 0.0 if side > 0 else -reach]), np.array([reach, reach if side > 0 else 0.0])


def corner_abs(lo: np.ndarray, hi: np.ndarray, shift: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact min and max ``(n,)`` of ``|w - shift|`` over rectangles ``lo``, ``hi`` ``(n, 2)``."""
    re_lo, re_hi = lo[:, 0] - shift, hi[:, 0] - shift
    far = np.hypot(np.maximum(np.abs(re_lo), np.abs(re_hi)), np.maximum(np.abs(lo[:, 1]), np.abs(hi[:, 1])))
    near = np.hypot(np.maximum(0.0, np.maximum(re_lo, -re_hi)), np.maximum(0.0, np.maximum(lo[:, 1], -hi[:, 1])))
    return near, far


def w_empty(lo: np.ndarray, hi: np.ndarray, reach: float) -> np.ndarray:
    """Rectangles ``(n,)`` of ``w`` with no ``1 / reach <= |w| <= reach``."""
    near, far = corner_abs(lo, hi, 0.0)
    return (near > reach * (1 + MARGIN)) | (far * reach < 1 - MARGIN)


def star_disks(q: np.ndarray, p: np.ndarray, rho_p: np.ndarray, lo: np.ndarray,
               hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Disks ``(n, T)`` complex centres and radii holding ``D*_t = (1 - w) P_t + w q_t`` for
    ``P_t`` in ``(p_t, rho_P)`` (complex ``p`` ``(n, T)``, ``q`` ``(T,)``) and ``w`` in the
    rectangles (module docstring)."""
    w0 = ((lo[:, 0] + hi[:, 0]) + 1j * (lo[:, 1] + hi[:, 1]))[:, None] / 2
    half = np.hypot(hi[:, 0] - lo[:, 0], hi[:, 1] - lo[:, 1])[:, None] / 2
    radius = corner_abs(lo, hi, 1.0)[1][:, None] * rho_p + half * np.abs(q - p)
    return (1 - w0) * p + w0 * q, radius * (1 + MARGIN) + MARGIN


def coupler_bound(q: np.ndarray, p: np.ndarray, rho_p: np.ndarray, b: np.ndarray, rho_b: np.ndarray, lo: np.ndarray,
                  hi: np.ndarray, l_lo: np.ndarray, l_hi: np.ndarray, box: float) -> np.ndarray:
    """``max(min_{l2 in [l_lo, l_hi]} sum_t dist(l2, I_t)^2, sum_t dist(D*_t, [-box, box]^2)^2) /
    max|w|^2`` ``(n,)``, ``I_t`` the interval of ``|D*_t - B_t|`` over the box (module docstring;
    the tip ``D_t`` lies on the anchor's circle and in the class's box; complex ``q`` ``(T,)``,
    ``p``, ``b`` ``(n, T)``, radii ``(n, T)``, ``w`` rectangles ``lo``, ``hi`` ``(n, 2)``): a lower
    bound on the error of every linkage of the box."""
    centre, radius = star_disks(q, p, rho_p, lo, hi)
    distance, slack = np.abs(centre - b), radius + rho_b
    fit = interval_fit(np.maximum(distance - slack, 0.0), distance + slack, l_lo, l_hi)
    outside = np.hypot(np.maximum(np.abs(centre.real) - box, 0.0), np.maximum(np.abs(centre.imag) - box, 0.0))
    fit = np.maximum(fit, (np.maximum(outside - radius, 0.0) ** 2).sum(-1))
    return np.maximum(fit / corner_abs(lo, hi, 0.0)[1] ** 2 * (1 - MARGIN), 0.0)
