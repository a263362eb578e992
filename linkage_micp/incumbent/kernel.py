"""The incumbent engine's forward kinematics, compiled: every node's path on the fitting grid,
the dyad sines and their exact derivatives for ``B`` parameter vectors of one topology in one
call (numba, ``@njit(cache=True)``).

This is the compiled form of :mod:`linkage_micp.kinematics.core`'s formulas, which stay the
reference (simulation, and the tests this kernel is checked against to ~1e-12): the crank pin
``c + R(theta) (N_m(0) - c)`` (Eq. rotation, :func:`~linkage_micp.kinematics.core.crank_pin`)
and its derivative, incl. ``perp(N_m - c) dtheta`` under free timing; the dyad's circle
intersection ``N = P1 + a u + o h perp(u)`` with its orientation, NaN where the circles do not
meet (Eq. dyad, :func:`~linkage_micp.kinematics.core.dyad`); the implicit derivative of the
circle equations by Cramer's rule (:func:`~linkage_micp.kinematics.core.dyad_derivative`); the
transmission sine ``o h d / (r1 r2)`` and its derivative
(:func:`~linkage_micp.kinematics.core.transmission_sine_derivative`); the rod lengths and their
unit-vector gradients (:func:`~linkage_micp.kinematics.core.rod`). Every determinant is the
core's :func:`~linkage_micp.kinematics.core.signed_area`, compiled as it is (a cross product
``cross(a, b)`` is ``signed_area(a, b, 0)``).

Why: the fits batch only a few starts of one topology (arrays ``(B~4-16, G~16, 2, P~18)``), so
numpy's per-call overhead, not arithmetic, was most of a fit's time. Parameters ``x`` ``(B, P)``
are :mod:`~linkage_micp.incumbent.problem`'s: the crank centre, then each node's position at
crank angle 0 (the gap logits, if any, after them only enter through ``d_angles``).

The compiled code is cached on first use next to this module (``__pycache__``; numba's user
cache directory where that is not writable, ``NUMBA_CACHE_DIR`` where set): compiling takes
about 5.5 s once (2 cores under load 3), a later process loads it in about 0.6 s, most of which
is numba's own start-up; processes compiling at once (Dask workers) are safe (tested). Numba
keys the cache on this file only, so after a change of ``signed_area`` in the core delete the
cache files (``__pycache__/kernel.*.nbi``/``.nbc``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from numba import njit

from ..errors import OptionsError
from ..kinematics.core import signed_area
from ..linkage import FIXED, MOTOR, MOVABLE
from ..topology import Topology

__all__ = ["Kinematics", "compiled_topology", "kinematics"]

_KIND_CODES = {MOTOR: 0, FIXED: 1, MOVABLE: 2}
_MOTOR, _FIXED, _MOVABLE = (_KIND_CODES[k] for k in (MOTOR, FIXED, MOVABLE))

_area = njit(error_model="numpy")(signed_area)
_ORIGIN = (0.0, 0.0)


@dataclass(frozen=True)
class Kinematics:
    """The kernel's output for ``B`` parameter vectors on ``G`` crank angles, stacked by node:
    ``paths`` ``(K, B, G, 2)`` (a fixed node repeated over the grid), ``sines`` ``(M, B, G)`` of
    the ``M`` movable nodes in node order, ``lengths`` ``(B, 1 + 2M)`` the crank radius, then
    both rods of every movable node in node order (:class:`~linkage_micp.incumbent.FitView`'s),
    and their derivatives ``d_paths`` ``(K, B, G, 2, P)``, ``d_sines`` ``(M, B, G, P)`` and
    ``d_lengths`` ``(B, 1 + 2M, P)`` (None when not asked for)."""

    paths: np.ndarray
    sines: np.ndarray
    lengths: np.ndarray
    d_paths: np.ndarray | None
    d_sines: np.ndarray | None
    d_lengths: np.ndarray | None


@lru_cache(maxsize=4096)
def compiled_topology(topology: Topology) -> tuple[np.ndarray, np.ndarray]:
    """The kernel's description of ``topology``: node kind codes ``(K,)`` (motor 0, fixed 1,
    movable 2) and parents ``(K, 2)`` (-1 for a node without)."""
    kinds = np.array([_KIND_CODES[k] for k in topology.kinds], dtype=np.int64)
    parents = np.array([p if p is not None else (-1, -1) for p in topology.parents], dtype=np.int64)
    kinds.flags.writeable = parents.flags.writeable = False
    return kinds, parents


def kinematics(topology: Topology, x: np.ndarray, direction: np.ndarray, orientation: np.ndarray,
               angles: np.ndarray, jacobian: bool, sine_derivative: bool,
               d_angles: np.ndarray | None = None) -> Kinematics:
    """Paths, dyad sines and (with ``jacobian``) their derivatives of the parameters ``x``
    ``(B, P)`` with crank directions ``direction`` ``(B,)`` and orientations ``orientation``
    ``(B, K)``, at the crank angles ``angles`` ``(G,)`` or ``(B, G)``; ``d_angles`` ``(B, G, P)``
    their derivatives when they depend on ``x`` (free timing). The sines' derivatives only when
    ``sine_derivative`` (and ``jacobian``)."""
    kinds, parents = compiled_topology(topology)
    x = np.ascontiguousarray(x, dtype=np.float64)
    direction = np.ascontiguousarray(direction, dtype=np.float64)
    orientation = np.ascontiguousarray(orientation, dtype=np.float64)
    angles = np.ascontiguousarray(angles, dtype=np.float64).reshape(-1, np.shape(angles)[-1])
    jacobian, sine_derivative = bool(jacobian), bool(jacobian and sine_derivative)
    free = d_angles is not None and jacobian
    d_angles = np.ascontiguousarray(d_angles, dtype=np.float64) if free else np.empty((0, 0, 0))
    _check_shapes(len(kinds), x, direction, orientation, angles, d_angles if free else None)
    paths, sines, lengths, d_paths, d_sines, d_lengths = _forward(kinds, parents, x, direction, orientation, angles,
                                                                  d_angles, free, jacobian, sine_derivative)
    return Kinematics(paths, sines, lengths, d_paths if jacobian else None, d_sines if sine_derivative else None,
                      d_lengths if jacobian else None)


def _check_shapes(nodes: int, x: np.ndarray, direction: np.ndarray, orientation: np.ndarray, angles: np.ndarray,
                  d_angles: np.ndarray | None) -> None:
    """The kernel reads without bounds checks: every array must have the shape
    :func:`kinematics` documents, else :class:`~linkage_micp.errors.OptionsError` names it."""
    count, size = len(x), 2 + 2 * nodes
    checks = [("x", x.shape, x.ndim == 2 and x.shape[1] >= size, f"(B, >= {size})")]
    if checks[0][2]:
        grid, width = angles.shape[1], x.shape[1]
        checks += [("direction", direction.shape, direction.shape == (count,), f"({count},)"),
                   ("orientation", orientation.shape, orientation.shape == (count, nodes), f"({count}, {nodes})"),
                   ("angles", angles.shape, angles.shape[0] in (1, count), f"(G,) or ({count}, G)")]
        if d_angles is not None:
            checks.append(("d_angles", d_angles.shape, d_angles.shape == (count, grid, width),
                           f"({count}, {grid}, {width})"))
    for name, shape, good, wanted in checks:
        if not good:
            raise OptionsError(f"kinematics: {name} has shape {shape}, expected {wanted} for {count} parameter "
                               f"vectors of a {nodes}-node topology; give arrays of those shapes")


@njit(cache=True, error_model="numpy")
def _rod(x, b, a, c, slot, lengths, d_lengths, jacobian):
    """The rod ``lengths[slot] = |N - M|`` between the pose columns ``a`` and ``c`` of row ``b``
    and, with ``jacobian``, its gradient ``d_lengths[slot]`` ``(P,)``: the unit vector
    ``+-(N - M) / |N - M|`` at both points' columns (core ``rod``)."""
    vx, vy = x[b, a] - x[b, c], x[b, a + 1] - x[b, c + 1]
    length = math.hypot(vx, vy)
    lengths[slot] = length
    if jacobian:
        d_lengths[slot, :] = 0.0
        d_lengths[slot, a] += vx / length
        d_lengths[slot, a + 1] += vy / length
        d_lengths[slot, c] -= vx / length
        d_lengths[slot, c + 1] -= vy / length


@njit(cache=True, error_model="numpy")
def _rods(kinds, parents, movable, x, b, lengths, d_lengths, jacobian):
    """Every rod of the pose of row ``b`` (:class:`Kinematics`' ``lengths``: the crank radius
    ``|N_m - c|``, then both rods ``|N_i - N_pj|`` of each movable node in node order) and, with
    ``jacobian``, their gradients."""
    for i in range(len(kinds)):
        if kinds[i] == _MOTOR:
            _rod(x, b, 2 + 2 * i, 0, 0, lengths, d_lengths, jacobian)
        elif kinds[i] == _MOVABLE:
            for j in range(2):
                _rod(x, b, 2 + 2 * i, 2 + 2 * parents[i, j], 1 + 2 * movable[i] + j, lengths, d_lengths, jacobian)


@njit(cache=True, error_model="numpy")
def _crank(x, b, col, theta, d_theta, free, path, d_path, jacobian):
    """The motor node (pose column ``col``) of row ``b`` turned by ``theta`` about the crank
    centre (Eq. rotation, core ``crank_pin``) into ``path`` ``(2,)``, and its derivative
    ``d_path`` ``(2, P)``: ``R`` for the node's pose, ``I - R`` for the centre, plus
    ``perp(N_m - c) d_theta`` when ``free``."""
    cx, cy = x[b, 0], x[b, 1]
    ax, ay = x[b, col] - cx, x[b, col + 1] - cy
    cos, sin = math.cos(theta), math.sin(theta)
    path[0] = cx + (cos * ax - sin * ay)
    path[1] = cy + (sin * ax + cos * ay)
    if not jacobian:
        return
    d_path[:, :] = 0.0
    d_path[0, col], d_path[0, col + 1], d_path[1, col], d_path[1, col + 1] = cos, -sin, sin, cos
    d_path[0, 0], d_path[0, 1], d_path[1, 0], d_path[1, 1] = 1.0 - cos, sin, -sin, 1.0 - cos
    if free:
        arm_x, arm_y = path[0] - cx, path[1] - cy
        for p in range(d_path.shape[1]):
            d_path[0, p] += -arm_y * d_theta[p]
            d_path[1, p] += arm_x * d_theta[p]


@njit(cache=True, error_model="numpy")
def _dyad(p1, p2, r1, r2, o, node):
    """The dyad node of parents ``p1``, ``p2`` ``(2,)`` with rods ``r1``, ``r2`` and orientation
    ``o`` into ``node`` (Eq. dyad, core ``dyad``: NaN where the circles do not meet, also where
    the parents coincide); returns its transmission sine ``o h d / (r1 r2)``."""
    dx, dy = p2[0] - p1[0], p2[1] - p1[1]
    d2 = dx * dx + dy * dy
    d = math.sqrt(d2)
    a = (r1 * r1 - r2 * r2 + d2) / (2.0 * d)
    h2 = r1 * r1 - a * a if d2 > 0.0 else -1.0
    h = math.sqrt(h2) if h2 >= 0.0 else math.nan
    ux, uy = dx / d, dy / d
    node[0] = p1[0] + a * ux + (o * h) * -uy
    node[1] = p1[1] + a * uy + (o * h) * ux
    return o * h * d / (r1 * r2)


@njit(cache=True, error_model="numpy")
def _dyad_derivative(node, p1, p2, r1, r2, d_p1, d_p2, d_r1, d_r2, d_node):
    """The dyad node's derivative ``d_node`` ``(2, P)`` from its parents' ``d_p1``, ``d_p2``
    ``(2, P)`` and its rods' ``d_r1``, ``d_r2`` ``(P,)`` (core ``dyad_derivative``: Cramer's rule
    on ``(N - P_j) . dN = (N - P_j) . dP_j + r_j dr_j`` with determinant ``cross(N - P1, N - P2)``,
    the core's ``signed_area(P1, P2, N)``)."""
    v1x, v1y, v2x, v2y = node[0] - p1[0], node[1] - p1[1], node[0] - p2[0], node[1] - p2[1]
    det = _area((p1[0], p1[1]), (p2[0], p2[1]), (node[0], node[1]))
    for p in range(d_node.shape[1]):
        rhs1 = v1x * d_p1[0, p] + v1y * d_p1[1, p] + r1 * d_r1[p]
        rhs2 = v2x * d_p2[0, p] + v2y * d_p2[1, p] + r2 * d_r2[p]
        d_node[0, p] = (v2y * rhs1 - v1y * rhs2) / det
        d_node[1, p] = (v1x * rhs2 - v2x * rhs1) / det


@njit(cache=True, error_model="numpy")
def _sine_derivative(node, p1, p2, r1, r2, sine, d_node, d_p1, d_p2, d_r1, d_r2, d_sine):
    """The transmission sine's derivative ``d_sine`` ``(P,)`` (core
    ``transmission_sine_derivative``): ``d cross(N - P1, N - P2) / (r1 r2) - sine (dr1 / r1 +
    dr2 / r2)``, the cross product's derivative ``cross(dv1, v2) + cross(v1, dv2)`` summed in the
    core's order, ``((dv1x v2y - dv1y v2x) + v1x dv2y) - v1y dv2x``, so that the fits are the
    numpy core's bit for bit (a second ``_area`` call would sum in another order)."""
    v1 = (node[0] - p1[0], node[1] - p1[1])
    v2 = (node[0] - p2[0], node[1] - p2[1])
    for p in range(d_sine.shape[0]):
        dv1 = (d_node[0, p] - d_p1[0, p], d_node[1, p] - d_p1[1, p])
        dv2 = (d_node[0, p] - d_p2[0, p], d_node[1, p] - d_p2[1, p])
        d_det = _area(dv1, v2, _ORIGIN) + v1[0] * dv2[1] - v1[1] * dv2[0]
        d_sine[p] = d_det / (r1 * r2) - sine * (d_r1[p] / r1 + d_r2[p] / r2)


@njit(cache=True, error_model="numpy")
def _forward(kinds, parents, x, direction, orientation, angles, d_angles, free, jacobian, sine_derivative):
    """The kernel: every row ``b``, grid angle ``g`` and node in order (parents before children),
    at the angles ``angles`` ``(B, G)`` (or ``(1, G)``, the same for every row), into freshly
    allocated ``paths``, ``sines``, ``lengths`` and their derivatives (:class:`Kinematics`; the
    derivatives have a last axis of length 0 when not asked for)."""
    count, grid, nodes, size = x.shape[0], angles.shape[1], len(kinds), x.shape[1]
    width = size if jacobian else 0
    movable = np.empty(nodes, dtype=np.int64)
    n_sines = 0
    for i in range(nodes):
        movable[i] = n_sines
        n_sines += kinds[i] == _MOVABLE
    paths = np.empty((nodes, count, grid, 2))
    sines = np.empty((n_sines, count, grid))
    d_paths = np.empty((nodes, count, grid, 2, width))
    d_sines = np.empty((n_sines, count, grid, width if sine_derivative else 0))
    lengths = np.empty((count, 1 + 2 * n_sines))
    d_lengths = np.empty((count, 1 + 2 * n_sines, width))
    d_theta = np.empty(width)
    for b in range(count):
        rods, d_rods = lengths[b], d_lengths[b]
        _rods(kinds, parents, movable, x, b, rods, d_rods, jacobian)
        for g in range(grid):
            theta = direction[b] * angles[b if angles.shape[0] > 1 else 0, g]
            if free:
                for p in range(width):
                    d_theta[p] = direction[b] * d_angles[b, g, p]
            for i in range(nodes):
                path, d_path = paths[i, b, g], d_paths[i, b, g]
                col = 2 + 2 * i
                if kinds[i] == _MOTOR:
                    _crank(x, b, col, theta, d_theta, free, path, d_path, jacobian)
                elif kinds[i] == _FIXED:
                    path[0], path[1] = x[b, col], x[b, col + 1]
                    if jacobian:
                        d_path[:, :] = 0.0
                        d_path[0, col] = d_path[1, col + 1] = 1.0
                else:
                    q1, q2, m = parents[i, 0], parents[i, 1], movable[i]
                    r1, r2, d_r1, d_r2 = rods[1 + 2 * m], rods[2 + 2 * m], d_rods[1 + 2 * m], d_rods[2 + 2 * m]
                    sine = _dyad(paths[q1, b, g], paths[q2, b, g], r1, r2, orientation[b, i], path)
                    sines[m, b, g] = sine
                    if jacobian:
                        _dyad_derivative(path, paths[q1, b, g], paths[q2, b, g], r1, r2, d_paths[q1, b, g],
                                         d_paths[q2, b, g], d_r1, d_r2, d_path)
                    if sine_derivative:
                        _sine_derivative(path, paths[q1, b, g], paths[q2, b, g], r1, r2, sine, d_path,
                                         d_paths[q1, b, g], d_paths[q2, b, g], d_r1, d_r2,
                                         d_sines[m, b, g])
    return paths, sines, lengths, d_paths, d_sines, d_lengths
