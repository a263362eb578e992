"""The centred (mean-value) bound of a box: an affine model of the end effector with a rigorous
remainder, and a convex program over the box that bounds the box's error from below.

At the box centre ``p0`` the end effector at sample ``d`` is ``E_d(p) = E_d(p0) + J_d(p0)(p - p0)
+ R_d(p)`` (Eq. dyad differentiated, :func:`~linkage_micp.kinematics.core.dyad_derivative`). By
the mean-value theorem, applied to each coordinate, ``R_d(p) = (J_d(xi) - J_d(p0))(p - p0)`` for
some ``xi`` in the box, so ``|R_d| <= r_d = |sum_j max|[J_d]_j - J_d(p0)_j| h_j|`` where
``[J_d]`` encloses the Jacobian over the whole box (interval arithmetic along the topology's
order, :func:`interval_jacobian`) and ``h`` is the box's half-width. Every linkage in the box
then has

    sum_d |E_d(p) - q_d|^2 >= g(p) = sum_d max(0, |E_d(p0) + J_d(p0)(p - p0) - q_d| - r_d)^2,

a convex function of ``p``; :func:`convex_lower_bound` minimizes it approximately over the box
and returns the weak-duality (linearization) bound ``g(u) + min_v grad g(u) . (v - u)``, which
holds whatever ``u`` the iterations reach. ``r_d`` shrinks with the square of the box's width,
so boxes prune once the target's residual exceeds it (the enclosures of :mod:`.enclosure`
shrink only linearly).

The mean-value theorem needs the end effector to be smooth on the whole box: every dyad is
*certified* first (the parents' distance interval strictly inside ``(|l1 - l2|, l1 + l2)`` for
every rod length of the box, and the interval of ``cross(N - P1, N - P2)`` free of 0); a box
with an uncertified dyad gets bound 0 here (the caller keeps the enclosure's bound). The class's
further restrictions (nodes inside the box, ``|sin| >= min_sin``) only shrink the set, so
leaving them out keeps the bound valid.
"""

from __future__ import annotations

import itertools

import numpy as np

from ..kinematics import cross, dyad, dyad_derivative
from ..linkage import FIXED, MOTOR

__all__ = ["assembles", "centre_jacobian", "interval_jacobian", "remainder_radius", "convex_lower_bound", "ITERATIONS",
           "MARGIN"]

ITERATIONS = 40
"""Accelerated projected-gradient steps of :func:`convex_lower_bound`."""
MARGIN = 1e-9
"""Relative safety margin of every certified interval and of the returned bound (rounding)."""

Interval = tuple[np.ndarray, np.ndarray]


def _mul(a: Interval, b: Interval) -> Interval:
    """Interval product, elementwise with broadcasting."""
    products = np.stack(np.broadcast_arrays(a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]))
    return products.min(0), products.max(0)


def _cross(a: tuple[Interval, Interval], b: tuple[Interval, Interval]) -> Interval:
    """Exact range of :func:`~linkage_micp.kinematics.core.cross` over independent intervals of the
    four components (it is multilinear in them, so its extremes are at the 16 vertices)."""
    values = np.stack([cross(np.stack(np.broadcast_arrays(a[0][i], a[1][j]), -1),
                             np.stack(np.broadcast_arrays(b[0][k], b[1][m]), -1))
                       for i, j, k, m in itertools.product((0, 1), repeat=4)])
    return values.min(0), values.max(0)


def _trig(lo: np.ndarray, hi: np.ndarray) -> tuple[Interval, Interval]:
    """Enclosures of ``cos`` and ``sin`` over ``[lo, hi]`` (mid value +- half-width, clipped to [-1, 1])."""
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    out = []
    for f in (np.cos, np.sin):
        value = f(mid)
        out.append((np.maximum(value - half, -1.0), np.minimum(value + half, 1.0)))
    return out[0], out[1]


def _motor_derivative(mid_or_lo: np.ndarray, hi: np.ndarray, angles: np.ndarray, dims: int) -> Interval:
    """``d(c + r e(phi + t_d)) / dp`` enclosed over the crank box ``lo``, ``hi`` ``(n, 4)``
    (a point box gives the exact derivative): ``(n, T, 2, P)`` lower and upper arrays."""
    n, samples = len(hi), len(angles)
    lo_d, hi_d = np.zeros((n, samples, 2, dims)), np.zeros((n, samples, 2, dims))
    for arr in (lo_d, hi_d):
        arr[:, :, 0, 0] = arr[:, :, 1, 1] = 1.0
    cos, sin = _trig(mid_or_lo[:, 3, None] + angles, hi[:, 3, None] + angles)
    radius = (mid_or_lo[:, 2, None], hi[:, 2, None])
    lo_d[:, :, 0, 2], hi_d[:, :, 0, 2] = cos
    lo_d[:, :, 1, 2], hi_d[:, :, 1, 2] = sin
    lo_d[:, :, 0, 3], hi_d[:, :, 0, 3] = _mul(radius, (-sin[1], -sin[0]))
    lo_d[:, :, 1, 3], hi_d[:, :, 1, 3] = _mul(radius, cos)
    return lo_d, hi_d


def centre_jacobian(layout, direction: int, orientations: tuple[int, ...], angles: np.ndarray,
                    x: np.ndarray) -> tuple[list[np.ndarray], list[np.ndarray]]:
    """Every node's positions ``(n, T, 2)`` and Jacobians ``(n, T, 2, P)`` of parameters ``x``
    ``(n, P)`` (forward mode through :func:`~linkage_micp.kinematics.core.dyad_derivative`; NaN
    where a dyad does not assemble). ``angles`` are the crank steps ``t_d`` (unsigned)."""
    t, dims = layout.topology, x.shape[1]
    sign = dict(zip(layout.movable, orientations))
    pos, jac = [], []
    for i, kind in enumerate(t.kinds):
        s = layout.start[i]
        if kind == MOTOR:
            theta = x[:, 3, None] + direction * angles
            pos.append(x[:, None, :2] + x[:, 2, None, None] * np.stack([np.cos(theta), np.sin(theta)], -1))
            jac.append(_motor_derivative(x, x, direction * angles, dims)[0])
        elif kind == FIXED:
            pos.append(np.broadcast_to(x[:, None, s:s + 2], (len(x), len(angles), 2)))
            d = np.zeros((len(x), len(angles), 2, dims))
            d[:, :, 0, s] = d[:, :, 1, s + 1] = 1.0
            jac.append(d)
        else:
            j, k = t.parents[i]
            node, _, _ = dyad(pos[j], pos[k], x[:, s, None], x[:, s + 1, None], sign[i])
            unit = np.zeros((2, dims))
            unit[0, s] = unit[1, s + 1] = 1.0
            jac.append(dyad_derivative(node, pos[j], pos[k], x[:, s, None], x[:, s + 1, None], jac[j], jac[k],
                                       unit[0], unit[1]))
            pos.append(node)
    return pos, jac


def _dot(v: Interval, d: Interval) -> Interval:
    """``sum_k v_k dP_k``: ``v`` ``(n, T, 2)``, ``d`` ``(n, T, 2, P)`` intervals -> ``(n, T, P)``."""
    lo, hi = _mul((v[0][..., None], v[1][..., None]), d)
    return lo.sum(-2), hi.sum(-2)


def _distance(layout, i: int, disks: list[Interval], lo: np.ndarray, hi: np.ndarray) -> Interval:
    """Interval of ``|P2 - P1|`` for the parents of node ``i`` over the box: from their disks,
    and the rod length when one parent hangs from the other."""
    t = layout.topology
    j, k = t.parents[i]
    (c1, rho1), (c2, rho2) = disks[j], disks[k]
    gap = np.hypot(*(c2 - c1).transpose(2, 0, 1))
    d_lo, d_hi = np.maximum(gap - rho1 - rho2, 0.0), gap + rho1 + rho2
    for child, parent in ((k, j), (j, k)):
        if t.parents[child] is not None and parent in t.parents[child]:
            col = layout.start[child] + t.parents[child].index(parent)
            d_lo, d_hi = np.maximum(d_lo, lo[:, col, None]), np.minimum(d_hi, hi[:, col, None])
    return d_lo, d_hi


def _spread(jac: Interval, half: np.ndarray) -> np.ndarray:
    """``max over |delta| <= h`` of ``|[J] delta|`` per coordinate ``(n, T, 2)``."""
    return (np.maximum(np.abs(jac[0]), np.abs(jac[1])) * half[:, None, None, :]).sum(-1)


def _meet(a: Interval, centre: np.ndarray, radius: np.ndarray) -> Interval:
    """The intersection of box ``a`` with ``centre +- radius``."""
    return np.maximum(a[0], centre - radius), np.minimum(a[1], centre + radius)


def assembles(layout, lo: np.ndarray, hi: np.ndarray, disks: list[Interval]) -> np.ndarray:
    """Boxes ``(n,)`` in which every linkage assembles at every sample with every dyad strictly
    away from flat: the parents' distance interval lies strictly inside ``(|l1 - l2|, l1 + l2)``
    for all rod lengths of the box (Eq. dyad's ``h > 0``), dyad by dyad (``disks`` enclose the
    parents because their own dyads assemble)."""
    ok = np.ones(len(lo), dtype=bool)
    for i in layout.movable:
        s = layout.start[i]
        d_lo, d_hi = _distance(layout, i, disks, lo, hi)
        l1, l2 = (lo[:, s, None], hi[:, s, None]), (lo[:, s + 1, None], hi[:, s + 1, None])
        tight = np.maximum(l1[1] - l2[0], l2[1] - l1[0]) * (1 + MARGIN) + MARGIN
        ok &= ((d_lo > tight) & (d_hi * (1 + MARGIN) + MARGIN < l1[0] + l2[0])).all(-1)
    return ok


def _dyad_jacobian(v1: Interval, v2: Interval, rhs_parts: list, free_out: list) -> Interval:
    """``dN`` enclosed by Cramer's rule (:func:`~linkage_micp.kinematics.core.dyad_derivative`)
    over the enclosures ``v_j`` of ``N - P_j``; ``rhs_parts`` ``[(jac P_j, length interval,
    column)]``; appends whether ``cross(v1, v2)`` is free of 0 to ``free_out``."""
    rhs = []
    for v, (d_parent, length, col) in zip((v1, v2), rhs_parts):
        r_lo, r_hi = _dot(v, d_parent)
        r_lo[..., col] += length[0]
        r_hi[..., col] += length[1]
        rhs.append((r_lo, r_hi))
    comp = lambda v, c: (v[0][..., c, None], v[1][..., c, None])  # noqa: E731
    det = _cross((comp(v1, 0), comp(v2, 0)), (comp(v1, 1), comp(v2, 1)))
    free = (det[0] > 0) | (det[1] < 0)         # 1/det is monotone on an interval free of 0
    free_out.append(free.all((-1, -2)))
    inverse = (1 / np.where(free, det[1], np.nan), 1 / np.where(free, det[0], np.nan))
    dx = _mul(_cross((rhs[0], rhs[1]), (comp(v1, 1), comp(v2, 1))), inverse)
    dy = _mul(_cross((comp(v1, 0), comp(v2, 0)), (rhs[0], rhs[1])), inverse)
    return np.stack([dx[0], dy[0]], -2), np.stack([dx[1], dy[1]], -2)


def interval_jacobian(layout, direction: int, angles: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                      disks: list[Interval], centre: list[np.ndarray]) -> tuple[Interval, np.ndarray]:
    """An enclosure ``(n, T, 2, P)`` of the end effector's Jacobian over boxes ``lo``, ``hi``
    ``(n, P)``, and which boxes are certified smooth (module docstring). ``disks[i]`` are node
    ``i``'s enclosing disks ``(n, T, 2)``, ``(n, T)`` over the box (:mod:`.enclosure`),
    ``centre[i]`` its positions at the box centre. Each position box is met with its mean-value
    enclosure ``N(p0) +- |[J_N]| h``, and each rod vector ``N - P_j`` with ``N(p0) - P_j(p0) +-
    |[J_N] - [J_Pj]| h`` (a second pass of Cramer's rule once ``[J_N]`` is known): the rod
    vectors keep the correlation between a node and its parents that boxes of both lose."""
    t, (n, dims) = layout.topology, lo.shape
    half = (hi - lo) / 2
    ok = assembles(layout, lo, hi, disks)
    boxes = [(c - rho[..., None], c + rho[..., None]) for c, rho in disks]
    jac: list[Interval] = []
    for i, kind in enumerate(t.kinds):
        s = layout.start[i]
        if kind == MOTOR:
            jac.append(_motor_derivative(lo, hi, direction * angles, dims))
        elif kind == FIXED:
            d = np.zeros((n, len(angles), 2, dims))
            d[:, :, 0, s] = d[:, :, 1, s + 1] = 1.0
            jac.append((d, d))
        else:
            j, k = t.parents[i]
            l1, l2 = (lo[:, s, None], hi[:, s, None]), (lo[:, s + 1, None], hi[:, s + 1, None])
            parts = [(jac[j], l1, s), (jac[k], l2, s + 1)]
            v1 = (boxes[i][0] - boxes[j][1], boxes[i][1] - boxes[j][0])
            v2 = (boxes[i][0] - boxes[k][1], boxes[i][1] - boxes[k][0])
            free: list[np.ndarray] = []
            first = _dyad_jacobian(v1, v2, parts, free)
            with np.errstate(invalid="ignore"):
                v1, v2 = (_meet(v, centre[i] - centre[p], _spread((first[0] - jac[p][1], first[1] - jac[p][0]), half))
                          for v, p in ((v1, j), (v2, k)))
                node = _dyad_jacobian(v1, v2, parts, free)
                node = (np.maximum(node[0], first[0]), np.minimum(node[1], first[1]))
            ok &= free[0] & free[1]
            boxes[i] = _meet(boxes[i], centre[i], _spread(node, half))
            jac.append(node)
    return jac[t.end_effector], ok


def remainder_radius(enclosure: Interval, j0: np.ndarray, half: np.ndarray) -> np.ndarray:
    """``r_d`` ``(n, T)`` of the module docstring: ``|sum_j max|[J]_j - J0_j| h_j|`` per
    coordinate, their Euclidean norm, enlarged by :data:`MARGIN`."""
    spread = np.maximum(np.abs(enclosure[0] - j0), np.abs(enclosure[1] - j0))
    per_axis = (spread * half[:, None, None, :]).sum(-1)
    return np.hypot(per_axis[..., 0], per_axis[..., 1]) * (1 + MARGIN) + MARGIN


def _objective(residual: np.ndarray, jac: np.ndarray, radius: np.ndarray, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``g(u)`` and its gradient for the scaled problem (``residual + jac u``, ``u`` in [-1, 1]^P)."""
    y = residual + np.einsum("ntcp,np->ntc", jac, u)
    norm = np.hypot(y[..., 0], y[..., 1])
    excess = np.maximum(norm - radius, 0.0)
    pull = np.where(norm > 0, 2 * excess / np.where(norm > 0, norm, 1.0), 0.0)[..., None] * y
    return (excess**2).sum(-1), np.einsum("ntc,ntcp->np", pull, jac)


def convex_lower_bound(residual: np.ndarray, jac: np.ndarray, radius: np.ndarray, half: np.ndarray) -> np.ndarray:
    """A valid lower bound ``(n,)`` on ``min_{|delta_j| <= h_j} sum_d max(0, |residual_d + J_d
    delta| - r_d)^2`` (``residual`` ``(n, T, 2)`` = ``E(p0) - q``, ``jac`` ``(n, T, 2, P)``):
    :data:`ITERATIONS` accelerated projected-gradient steps from the clipped least-squares point,
    then the linearization bound ``g(u) - |grad|_1 - grad . u`` on the scaled box ``[-1, 1]^P``
    (convexity: no point of the box is below it)."""
    scaled = jac * half[:, None, None, :]
    normal = np.einsum("ntcp,ntcq->npq", scaled, scaled)
    lipschitz = 2 * np.linalg.eigvalsh(normal)[:, -1] + 1e-30
    ridge = 1e-9 * np.trace(normal, axis1=1, axis2=2)[:, None, None] * np.eye(len(half[0])) + 1e-30 * np.eye(len(half[0]))
    start = -np.linalg.solve(normal + ridge, np.einsum("ntcp,ntc->np", scaled, residual)[..., None])[..., 0]
    u = prev = np.clip(start, -1.0, 1.0)
    momentum = 1.0
    for _ in range(ITERATIONS):
        following = (1 + np.sqrt(1 + 4 * momentum**2)) / 2
        z = u + (momentum - 1) / following * (u - prev)
        _, grad = _objective(residual, scaled, radius, z)
        prev, u, momentum = u, np.clip(z - grad / lipschitz[:, None], -1.0, 1.0), following
    value, grad = _objective(residual, scaled, radius, u)
    bound = value - np.abs(grad).sum(-1) - (grad * u).sum(-1)
    return np.maximum(bound * (1 - MARGIN) - MARGIN * 1e-6, 0.0)
