"""Enclosures of a linkage's node positions over a box of its parameters, sample by sample.

For a box of continuous parameters (crank centre, radius and phase; fixed nodes; rod lengths)
every node ``i`` at every sample ``d`` gets a disk ``(centre, radius)`` that holds its position
``N_i(t_d)`` for every linkage of the class in the box:

* the motor node ``a_d = c + r e(phi + g t_d)`` (Eq. rotation): centre at the box's mid values,
  radius = half-diagonal of the ``c`` rectangle + half ``r``-width + ``r_max`` times the chord of
  the half ``phi``-width;
* a fixed node: the centre and half-diagonal of its rectangle;
* a movable node ``N`` on parents ``P1 in D1``, ``P2 in D2`` with rod lengths ``l1 in [l1lo,
  l1hi]``, ``l2 in [l2lo, l2hi]`` (Eq. state) and orientation ``o`` lies in the set
  ``S = A1 & A2 & H``: the annuli ``A_k = {x: l_klo - rho_k <= |x - c_k| <= l_khi + rho_k}`` and
  the half-plane ``H`` that the orientation and the class's smallest ``|sin|`` at the node
  (``o cross(P2 - P1, N - P1) = h |P2 - P1| >= min_sin l1 l2``) leave after the parents'
  uncertainty is taken off: ``o cross(u, N - c1) >= (min_sin l1lo l2lo - |c2 - c1| rho1 -
  (rho1 + rho2) l1hi) / |c2 - c1|`` with ``u = (c2 - c1) / |c2 - c1|``.

``S`` is bounded by arcs of four circles and a segment of one line, so every extreme of a
distance over ``S`` sits at a *candidate*: the nearest (or farthest) point of each circle and of
the line, and the pairwise intersections of the circles and the line. :func:`nearest_distance`
is the exact distance from a point to ``S`` (the end effector's enclosure; its square summed
over the samples is the bound of a box), :func:`dyad_disk` the disk around ``S`` that the
node's children use. Every set is enlarged by :data:`EPS` first, so rounding can only enlarge
an enclosure, never lose a tangency.
"""

from __future__ import annotations

import numpy as np

__all__ = ["EPS", "motor_disk", "fixed_disk", "dyad_set", "nearest_distance", "dyad_disk", "outside_box"]

EPS = 1e-9
"""Absolute enlargement of every set (normalized units)."""


def motor_disk(lo: np.ndarray, hi: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Disks ``(n, T, 2)``, ``(n, T)`` holding the crank pin at sample angles ``angles`` (``g
    t_d``, ``(T,)``) for boxes ``lo``, ``hi`` ``(n, 4)`` over ``(cx, cy, r, phi)``."""
    mid, half = (lo + hi) / 2, (hi - lo) / 2
    theta = mid[:, 3, None] + angles[None]
    centre = mid[:, None, :2] + mid[:, 2, None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
    rho = np.hypot(half[:, 0], half[:, 1]) + half[:, 2] + hi[:, 2] * 2.0 * np.sin(np.minimum(half[:, 3], np.pi) / 2)
    return centre, np.broadcast_to((rho + EPS)[:, None], theta.shape)


def fixed_disk(lo: np.ndarray, hi: np.ndarray, samples: int) -> tuple[np.ndarray, np.ndarray]:
    """Disks of a fixed node whose position lies in the rectangles ``lo``, ``hi`` ``(n, 2)``."""
    centre = np.broadcast_to(((lo + hi) / 2)[:, None, :], (len(lo), samples, 2))
    rho = np.hypot(*((hi - lo) / 2).T) + EPS
    return centre, np.broadcast_to(rho[:, None], centre.shape[:2])


def dyad_set(c1: np.ndarray, rho1: np.ndarray, c2: np.ndarray, rho2: np.ndarray, l1: tuple[np.ndarray, np.ndarray],
             l2: tuple[np.ndarray, np.ndarray], orientation: int, min_sin: float) -> dict[str, np.ndarray]:
    """The set ``S`` of the module docstring for parent disks ``(n, T, 2)``, ``(n, T)`` and
    length intervals ``(lo, hi)`` of shape ``(n,)``: its four circles (centres ``(n, T, 4, 2)``,
    radii ``(n, T, 4)``; inner and outer of ``A1``, then of ``A2``) and its line (a point
    ``(n, T, 2)``, unit direction ``u`` and offset ``m``, ``S`` on the side ``o cross(u, x - c1)
    >= m``)."""
    radii = np.stack([np.maximum(l1[0][:, None] - rho1, 0.0) - EPS, l1[1][:, None] + rho1 + EPS,
                      np.maximum(l2[0][:, None] - rho2, 0.0) - EPS, l2[1][:, None] + rho2 + EPS], axis=-1)
    centres = np.stack([c1, c1, c2, c2], axis=-2)
    delta = c2 - c1
    span = np.hypot(delta[..., 0], delta[..., 1])
    with np.errstate(divide="ignore", invalid="ignore"):
        u = delta / span[..., None]
        m = (min_sin * l1[0][:, None] * l2[0][:, None] - span * rho1 - (rho1 + rho2) * l1[1][:, None]) / span - EPS
    degenerate = span <= 1e3 * EPS
    u = np.where(degenerate[..., None], np.array([1.0, 0.0]), u)
    m = np.where(degenerate, -np.inf, m)
    perp = orientation * np.stack([-u[..., 1], u[..., 0]], axis=-1)
    return {"centres": centres, "radii": np.maximum(radii, 0.0), "u": u, "perp": perp, "m": m, "c1": c1}


def _inside(s: dict[str, np.ndarray], x: np.ndarray) -> np.ndarray:
    """Whether points ``x`` ``(n, T, k, 2)`` lie in ``S`` (up to :data:`EPS`)."""
    r1 = np.hypot(*(x - s["centres"][..., None, 0, :]).transpose(3, 0, 1, 2))
    r2 = np.hypot(*(x - s["centres"][..., None, 2, :]).transpose(3, 0, 1, 2))
    radii = s["radii"][..., None, :]
    side = ((x - s["c1"][..., None, :]) * s["perp"][..., None, :]).sum(-1)
    slack = 10 * EPS
    return ((r1 >= radii[..., 0] - slack) & (r1 <= radii[..., 1] + slack) & (r2 >= radii[..., 2] - slack)
            & (r2 <= radii[..., 3] + slack) & ~(side < s["m"][..., None] - slack))


def _corners(s: dict[str, np.ndarray]) -> np.ndarray:
    """Pairwise intersections ``(n, T, 16, 2)`` of the circles of ``A1`` with those of ``A2``
    and of every circle with the line (NaN where they do not meet)."""
    c, r = s["centres"], s["radii"]
    out = []
    for i in (0, 1):
        for j in (2, 3):
            delta = c[..., j, :] - c[..., i, :]
            d2 = (delta**2).sum(-1)
            with np.errstate(divide="ignore", invalid="ignore"):
                a = (r[..., i] ** 2 - r[..., j] ** 2 + d2) / (2 * d2)     # along delta, in units of |delta|
                h2 = r[..., i] ** 2 / d2 - a * a
                h = np.sqrt(np.where(h2 >= -1e-12, np.maximum(h2, 0.0), np.nan))
            base = c[..., i, :] + a[..., None] * delta
            normal = np.stack([-delta[..., 1], delta[..., 0]], axis=-1)
            out += [base + h[..., None] * normal, base - h[..., None] * normal]
    finite = np.isfinite(s["m"])
    point = np.where(finite[..., None], s["c1"] + np.where(finite, s["m"], 0.0)[..., None] * s["perp"], np.nan)
    for k in range(4):
        rel = point - c[..., k, :]
        b = (rel * s["u"]).sum(-1)
        disc = b * b - ((rel**2).sum(-1) - r[..., k] ** 2)
        root = np.sqrt(np.where(disc >= -1e-12, np.maximum(disc, 0.0), np.nan))
        out += [point + (-b + root)[..., None] * s["u"], point + (-b - root)[..., None] * s["u"]]
    return np.stack(out, axis=-2)


def _valid_norms(s: dict[str, np.ndarray], x: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """``|x - origin|`` for candidates ``x`` ``(n, T, k, 2)`` in ``S``, NaN for the others."""
    norms = np.hypot(*(x - origin[..., None, :]).transpose(3, 0, 1, 2))
    return np.where(_inside(s, x) & np.isfinite(norms), norms, np.nan)


def _on_circles(s: dict[str, np.ndarray], point: np.ndarray, sign: float) -> np.ndarray:
    """The nearest (``sign=1``) or farthest (``-1``) point of each circle from ``point``."""
    rel = point[..., None, :] - s["centres"]
    norm = np.hypot(rel[..., 0], rel[..., 1])
    direction = np.where(norm[..., None] > 0, rel / np.where(norm > 0, norm, 1.0)[..., None], np.array([1.0, 0.0]))
    return s["centres"] + sign * s["radii"][..., None] * direction


def nearest_distance(s: dict[str, np.ndarray], q: np.ndarray) -> np.ndarray:
    """Distance ``(n, T)`` from the sample ``q_d`` ``(T, 2)`` to ``S`` (inf where ``S`` is empty)."""
    point = np.broadcast_to(q[None], s["c1"].shape)
    side = ((point - s["c1"]) * s["perp"]).sum(-1)
    finite = np.isfinite(s["m"])
    on_line = np.where(finite[..., None], point + np.where(finite, s["m"] - side, 0.0)[..., None] * s["perp"], point)
    candidates = np.concatenate([point[..., None, :], on_line[..., None, :], _on_circles(s, point, 1.0), _corners(s)],
                                axis=-2)
    dist = _valid_norms(s, candidates, point)
    return np.where(np.isnan(dist), np.inf, dist).min(-1)


def dyad_disk(s: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """A disk ``(n, T, 2)``, ``(n, T)`` around ``S`` (radius inf where ``S`` is empty): centred
    at the middle of ``S``'s bounding box, radius the farthest candidate from there."""
    corners = _corners(s)
    axes = np.array([[1.0, 0.0], [-1.0, 0.0], [0.0, 1.0], [0.0, -1.0]])
    extremes = (s["centres"][..., :, None, :] + s["radii"][..., :, None, None] * axes).reshape(*corners.shape[:2], 16, 2)
    points = np.concatenate([extremes, corners], axis=-2)
    keep = _inside(s, points) & np.isfinite(points).all(-1)
    empty = ~keep.any(-1)
    low = np.where(keep[..., None], points, np.inf).min(-2)
    high = np.where(keep[..., None], points, -np.inf).max(-2)
    centre = np.where(empty[..., None], 0.0, (low + high) / 2)
    far = np.concatenate([_on_circles(s, centre, -1.0), corners], axis=-2)
    norms = _valid_norms(s, far, centre)
    radius = np.where(np.isnan(norms), -np.inf, norms).max(-1)
    return centre, np.where(empty | ~np.isfinite(radius), np.inf, radius + EPS)


def outside_box(centre: np.ndarray, radius: np.ndarray, box: float) -> np.ndarray:
    """Boxes ``(n,)`` in which some disk ``(n, T)`` lies wholly outside ``[-box, box]^2``."""
    gap = np.maximum(np.abs(centre) - box, 0.0)
    return (np.hypot(gap[..., 0], gap[..., 1]) > radius).any(-1)
