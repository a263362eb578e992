"""The mechanism's formulas, once: the dyad, its orientation sign, its transmission sine, the
crank pin, and their derivatives, vectorized over any leading axes (samples, starts, tries).

Simulation, the incumbent engine's Levenberg-Marquardt, the extraction of a MICP answer, the
random reference linkages and :meth:`Linkage.from_pose` call these rather than re-deriving them.
Pure numpy: no import of the rest of the library.

Each movable node ``N`` is the intersection of two circles (Eq. dyad), centred at its parents
``P1``, ``P2`` with radii ``r1``, ``r2`` (the paper's rod lengths). With ``d = |P2 - P1|``,
``u = (P2 - P1)/d`` and ``perp(u) = (-u_y, u_x)``::

    a = (r1^2 - r2^2 + d^2) / (2 d),   h^2 = r1^2 - a^2,   N = P1 + a u + o h perp(u)

where ``o`` is the node's orientation, the sign of ``cross(P1 - N, P2 - N)``, which equals
``o h d``. The circles meet iff ``h^2 >= 0``. The transmission sine, the signed sine of the angle
at the node, is ``cross(P1 - N, P2 - N) / (r1 r2) = o h d / (r1 r2)``; its absolute value
measures the distance from a singular (flat, dead-centre) pose (the transmission-angle
constraint of Eq. NLP).

Derivatives follow from differentiating the circle equations ``|N - P_j|^2 = r_j^2``:
``(N - P_j) . dN = (N - P_j) . dP_j + r_j dr_j`` for ``j = 1, 2``, a 2x2 system whose
determinant is ``cross(N - P1, N - P2)``, non-zero away from singular poses. Derivative arrays
carry one trailing axis of length ``P`` (the parameters differentiated against) after the
value's own axes: a point's derivative is ``(..., 2, P)``, a scalar's ``(..., P)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

__all__ = [
    "cross",
    "signed_area",
    "orientation",
    "rod",
    "dyad",
    "dyad_derivative",
    "transmission_sine",
    "transmission_sine_derivative",
    "crank_pin",
]


def cross(a: ArrayLike, b: ArrayLike) -> np.ndarray:
    """z-component of ``a x b`` over the 2-vectors on the last axis."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def orientation(p1: ArrayLike, p2: ArrayLike, node: ArrayLike) -> np.ndarray:
    """Orientation of the dyad ``node`` on parents ``p1``, ``p2`` (Eq. dyad's ``o``): the sign of
    ``cross(P1 - N, P2 - N)`` (``shared/linkage-format.md``), ``+1`` for a flat (singular) pose;
    as floats ``1.0``/``-1.0`` over the leading axes."""
    node = np.asarray(node, dtype=float)
    return np.where(cross(np.asarray(p1, dtype=float) - node, np.asarray(p2, dtype=float) - node) >= 0.0, 1.0, -1.0)


def signed_area(p1, p2, node):
    """``cross(P1 - N, P2 - N)`` for points given as ``(x, y)`` pairs of numbers, arrays or
    algebraic expressions (Pyomo's, in the refinement model): the quantity whose sign is the
    orientation and which, over ``r1 r2``, is the transmission sine (Eq. dyad; Eq. NLP's
    non-singularity constraint)."""
    ax, ay = p1[0] - node[0], p1[1] - node[1]
    bx, by = p2[0] - node[0], p2[1] - node[1]
    return ax * by - ay * bx


def rod(a: ArrayLike, b: ArrayLike) -> tuple[np.ndarray, np.ndarray]:
    """Length ``|a - b|`` over the leading axes and its gradient with respect to ``a``, the unit
    vector ``(a - b) / |a - b|`` (the gradient with respect to ``b`` is its negative)."""
    vector = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    length = np.hypot(vector[..., 0], vector[..., 1])
    return length, vector / length[..., None]


def dyad(
    p1: ArrayLike, p2: ArrayLike, r1: ArrayLike, r2: ArrayLike, orientation: ArrayLike
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Circle intersection of one dyad (Eq. dyad), broadcast over leading dimensions.

    Returns ``(position (..., 2), h2 (...), sin (...))``: the node, ``h^2`` and the transmission
    sine ``o h d / (r1 r2)``. ``h2 < 0`` where the circles do not meet (also where the parents
    coincide); there ``position`` and ``sin`` are NaN.
    """
    p1, p2 = np.asarray(p1, dtype=float), np.asarray(p2, dtype=float)
    r1, r2, o = (np.asarray(v, dtype=float) for v in (r1, r2, orientation))
    delta = p2 - p1
    d2 = np.einsum("...k,...k->...", delta, delta)
    with np.errstate(divide="ignore", invalid="ignore"):
        d = np.sqrt(d2)
        a = (r1 * r1 - r2 * r2 + d2) / (2.0 * d)
        h2 = np.where(d2 > 0.0, r1 * r1 - a * a, -1.0)
        meets = h2 >= 0.0
        h = np.sqrt(np.where(meets, h2, np.nan))
        u = delta / d[..., None]
        perp = np.stack([-u[..., 1], u[..., 0]], axis=-1)
        position = p1 + a[..., None] * u + (o * h)[..., None] * perp
        sin = o * h * d / (r1 * r2)
    return position, h2, sin


def transmission_sine(node: ArrayLike, p1: ArrayLike, p2: ArrayLike, r1: ArrayLike, r2: ArrayLike) -> np.ndarray:
    """Signed sine of the angle at ``node`` between its rods to ``p1`` and ``p2`` of lengths
    ``r1``, ``r2``: ``cross(P1 - N, P2 - N) / (r1 r2)`` (the transmission-angle constraint of
    Eq. NLP bounds its absolute value; :func:`dyad` returns the same value in closed form)."""
    node = np.asarray(node, dtype=float)
    return cross(np.asarray(p1, dtype=float) - node, np.asarray(p2, dtype=float) - node) / (
        np.asarray(r1, dtype=float) * np.asarray(r2, dtype=float))


def dyad_derivative(node: np.ndarray, p1: np.ndarray, p2: np.ndarray, r1: np.ndarray, r2: np.ndarray,
                    d_p1: np.ndarray, d_p2: np.ndarray, d_r1: np.ndarray, d_r2: np.ndarray) -> np.ndarray:
    """Derivative ``(..., 2, P)`` of the dyad node ``node`` (Eq. dyad) from those of its parents
    ``d_p1``, ``d_p2`` ``(..., 2, P)`` and rod lengths ``d_r1``, ``d_r2`` ``(..., P)`` (implicit
    differentiation of the circle equations, module docstring: Cramer's rule on the 2x2 system
    with determinant ``cross(N - P1, N - P2)``). ``r1``, ``r2`` broadcast against ``node[..., 0]``."""
    v1, v2 = node - p1, node - p2
    rhs = [np.sum(v[..., None] * d_p, axis=-2) + r[..., None] * d_r
           for v, d_p, r, d_r in ((v1, d_p1, r1, d_r1), (v2, d_p2, r2, d_r2))]
    det = cross(v1, v2)[..., None]
    return np.stack([(v2[..., 1:] * rhs[0] - v1[..., 1:] * rhs[1]) / det,
                     (v1[..., :1] * rhs[1] - v2[..., :1] * rhs[0]) / det], axis=-2)


def transmission_sine_derivative(node: np.ndarray, p1: np.ndarray, p2: np.ndarray, r1: np.ndarray,
                                 r2: np.ndarray, sine: np.ndarray, d_node: np.ndarray, d_p1: np.ndarray,
                                 d_p2: np.ndarray, d_r1: np.ndarray, d_r2: np.ndarray) -> np.ndarray:
    """Derivative ``(..., P)`` of the transmission sine ``sine = cross(N - P1, N - P2) / (r1 r2)``
    (:func:`transmission_sine`) from the derivatives of the node, its parents and its rods
    (shapes as in :func:`dyad_derivative`): ``d cross / (r1 r2) - sine (dr1 / r1 + dr2 / r2)``."""
    v1, v2 = node - p1, node - p2
    dv1, dv2 = d_node - d_p1, d_node - d_p2
    d_det = (dv1[..., 0, :] * v2[..., 1:] - dv1[..., 1, :] * v2[..., :1]
             + v1[..., :1] * dv2[..., 1, :] - v1[..., 1:] * dv2[..., 0, :])
    d_log_r = d_r1 / r1[..., None] + d_r2 / r2[..., None]
    return d_det / (r1 * r2)[..., None] - sine[..., None] * d_log_r


Rotation = tuple[tuple[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""A 2x2 rotation matrix as rows of arrays (one matrix per crank angle)."""


def crank_pin(centre: np.ndarray, arm: np.ndarray, theta: np.ndarray) -> tuple[np.ndarray, Rotation]:
    """The motor node turned by ``theta`` about the crank centre (Eq. rotation):
    ``c + R(theta) arm``, ``arm = N_m(0) - c``; ``centre``, ``arm`` ``(..., 2)`` broadcast against
    ``theta`` ``(...)``. Returns the positions ``(..., 2)`` and the rotation ``R(theta)`` as
    nested pairs of ``(...)`` arrays (the derivative with respect to ``arm``; with respect to
    ``centre`` it is ``I - R``)."""
    cos, sin = np.cos(theta), np.sin(theta)
    position = centre + np.stack([cos * arm[..., 0] - sin * arm[..., 1], sin * arm[..., 0] + cos * arm[..., 1]],
                                 axis=-1)
    return position, ((cos, -sin), (sin, cos))
