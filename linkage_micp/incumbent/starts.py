"""Starts of the incumbent engine's fits: random linkages of a topology moved onto the target.

Random linkages come from :func:`linkage_micp.references.random_paths` (the library's one
generator) with the engine's own crank radii and one batch of placement tries; each is then
moved onto the target by the similarity, crank phase and direction that best map its
end-effector curve onto the target (Procrustes, by FFT over all ``2T`` restarts;
:func:`aligned_starts`), about the pinned point when a design constraint pins one
(:func:`pinned_nodes`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import TYPE_CHECKING

import numpy as np

from ..kinematics import crank_angles, orientation
from ..linkage import FIXED, MOVABLE
from ..references import random_paths
from ..topology import Topology

if TYPE_CHECKING:
    from .fit import FitSetup

__all__ = ["START_RADIUS", "PLACEMENT_TRIES", "orientations", "random_linkages", "alignment_scores",
           "pinned_nodes", "aligned_starts"]

START_RADIUS = (0.1, 0.6)
"""Crank radii of the random linkages the starts come from (:func:`random_linkages`; wider than
:func:`~linkage_micp.references.random_linkage`'s: the alignment rescales them anyway)."""

PLACEMENT_TRIES = 8
"""Random poses tried per movable node when drawing a random linkage (:func:`random_linkages`),
all in one batch."""

_ALIGN_ELEMENTS = 2**18
"""Curve samples (linkages times ``T``) drawn and aligned at once, at most 2048 linkages
(:func:`aligned_starts`): bounds the memory, linear in ``T``."""


def orientations(topology: Topology, x: np.ndarray) -> np.ndarray:
    """Orientation ``(B, K)`` of each movable node in the poses ``x``
    (:func:`~linkage_micp.kinematics.orientation`, +1 when flat, as in :meth:`Linkage.from_pose`;
    0 elsewhere)."""
    pose = x[:, 2:].reshape(len(x), topology.size, 2)
    out = np.zeros((len(x), topology.size))
    for i in range(topology.size):
        if topology.kinds[i] == MOVABLE:
            p1, p2 = topology.parents[i]
            out[:, i] = orientation(pose[:, p1], pose[:, p2], pose[:, i])
    return out


def random_linkages(topology: Topology, samples: int, count: int, rng: np.random.Generator,
                    min_sin: float = 0.05) -> tuple[np.ndarray, np.ndarray]:
    """``count`` random linkages of ``topology`` and their node paths ``(count, K, samples, 2)``
    at the ``samples`` crank steps, turning in direction +1.

    :func:`~linkage_micp.references.random_paths` in a box of half-side 1 (the alignment of
    :func:`aligned_starts` supplies scale and placement), crank radius in :data:`START_RADIUS`,
    each movable node the first of :data:`PLACEMENT_TRIES` poses whose dyad assembles at every
    step with ``|sin| >= max(0.05, min_sin)`` (its path is NaN when none does). Returns the
    crank centres ``(count, 2)`` and the paths.
    """
    drawn = random_paths(topology, crank_angles(samples), count, rng, min_sin=max(0.05, min_sin),
                         radius=START_RADIUS, tries=PLACEMENT_TRIES, batch=PLACEMENT_TRIES, min_rod=0.0,
                         random_direction=False)
    return drawn.centre, drawn.paths


def alignment_scores(u: np.ndarray, v: np.ndarray, directions: Sequence[int],
                      fixed: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Residuals and similarities ``(B, len(directions) * T)`` of every crank restart.

    ``u`` ``(B, T)``: each linkage's curve (complex) about its anchor; ``v`` ``(T,)`` the target
    about its anchor. Restart ``(o, s)`` reads the curve as ``u_{(s + o d) mod T}``; the best
    ``A`` in ``min_A sum_d |A u_{(s + o d)} - v_d|^2`` is ``A = n_s / |u|^2`` with
    ``n_s = sum_d conj(u_{(s + o d)}) v_d``, leaving ``|v|^2 - |n_s|^2 / |u|^2`` (Procrustes);
    with ``A`` given (``fixed`` ``(B,)``) the residual is ``|A|^2 |u|^2 + |v|^2 - 2 Re(conj(A) n_s)``.
    ``n_s`` is a circular correlation (``o = 1``) or convolution (``o = -1``), computed by FFT:
    memory ``O(B T)``, never ``B T^2``."""
    fu, fv = np.fft.fft(u, axis=1), np.fft.fft(v)
    num = np.concatenate([np.conj(np.fft.ifft(fu * np.conj(fv), axis=1)) if o == 1 else
                          np.fft.ifft(np.fft.fft(np.conj(u), axis=1) * fv, axis=1) for o in directions], axis=1)
    den, energy = np.sum(np.abs(u) ** 2, axis=1)[:, None], float(np.sum(np.abs(v) ** 2))
    if fixed is None:
        return energy - np.abs(num) ** 2 / den, num / den
    a = fixed[:, None]
    return np.abs(a) ** 2 * den + energy - 2.0 * np.real(np.conj(a) * num), np.broadcast_to(a, num.shape)


def pinned_nodes(topology: Topology, pivots: int, count: int, rng: np.random.Generator) -> np.ndarray:
    """For each of ``count`` starts, the fixed nodes ``(count, pivots)`` pinned to the pivots:
    distinct, drawn at random (every assignment equally likely)."""
    fixed = np.flatnonzero(np.asarray(topology.kinds) == FIXED)
    order = np.argsort(rng.random((count, len(fixed))), axis=1)[:, :pivots]
    return fixed[order]


def aligned_starts(topology: Topology, target: np.ndarray, count: int, directions: Sequence[int],
                    rng: np.random.Generator, setup: FitSetup | None = None, min_sin: float = 0.05
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``count`` starts: random linkages (:func:`random_linkages`, ``min_sin``) moved onto ``target``.

    Each linkage traces some curve ``z_d`` at the ``T`` samples. Restarting the crank at sample
    ``s`` and turning it in direction ``o`` (one of ``directions``) gives the curve
    ``z_{(s + o d) mod T}``; for each of these ``2T`` (or ``T``) curves the similarity
    ``w = A (z - a) + b`` (``A`` complex: rotation and scale) closest to the target in least squares
    (:func:`alignment_scores`) is found and the one with the smallest residual kept: the
    linkage's pose at sample ``s``, mapped by that similarity, with crank direction ``o``. The
    anchors ``a -> b`` are the centroids of curve and target; with pins in ``setup`` (a pinned
    crank centre, else the first pinned pivot, on a fixed node :func:`pinned_nodes` picks) the
    linkage's point and the pin, so the similarity turns and scales about the pin; with two pins
    it is the one mapping both onto theirs, and only crank phase and direction are chosen. Pinned
    parameters are then set to their pins exactly (further pins move their nodes there). A
    similarity maps a linkage to a linkage (same orientations) whose curve is the mapped curve,
    so every start already has the target's shape as far as its random geometry allows.

    Returns the parameter vectors ``(count, 2 + 2K)`` (NaN for linkages that do not assemble),
    their directions ``(count,)`` and which parameters are pinned ``(count, 2 + 2K)``.
    """
    samples, n_params = len(target), 2 + 2 * topology.size
    pins = [] if setup is None else ([setup.centre] if setup.centre is not None else []) + list(setup.pivots)
    pins = [complex(p[0], p[1]) for p in pins]
    signs = np.repeat(np.asarray(directions, dtype=float), samples)
    w = target[:, 0] + 1j * target[:, 1]
    chunk = max(1, min(2048, _ALIGN_ELEMENTS // samples))
    x, direction, frozen = [], [], []
    for size in np.diff(np.append(np.arange(0, count, chunk), count)):
        centre, paths = random_linkages(topology, samples, int(size), rng, min_sin)
        z = paths[..., 0] + 1j * paths[..., 1]                               # (B, K, T)
        rows = np.arange(len(z))
        nodes = pinned_nodes(topology, len(setup.pivots), len(z), rng) if setup and setup.pivots else None
        points = [centre[:, 0] + 1j * centre[:, 1]] if setup is not None and setup.centre is not None else []
        points += [] if nodes is None else [z[rows, nodes[:, j], 0] for j in range(nodes.shape[1])]
        curve = z[:, topology.end_effector]
        anchor, goal = (points[0], pins[0]) if pins else (curve.mean(axis=1), w.mean())
        with np.errstate(all="ignore"):
            fixed = (pins[1] - pins[0]) / (points[1] - points[0]) if len(pins) > 1 else None
            residual, scales = alignment_scores(curve - anchor[:, None], w - goal, directions, fixed)
            best = np.argmin(np.where(np.isfinite(residual), residual, np.inf), axis=1)
            scale, shift = scales[rows, best], best % samples
            pose = scale[:, None] * (z[rows, :, shift] - anchor[:, None]) + goal
            crank = scale * (centre[:, 0] + 1j * centre[:, 1] - anchor) + goal
        start = np.concatenate([np.stack([crank.real, crank.imag], axis=-1),
                                np.stack([pose.real, pose.imag], axis=-1).reshape(len(z), -1)], axis=1)
        pinned = np.zeros(start.shape, dtype=bool)
        columns = [np.zeros(len(z), dtype=int)] if setup is not None and setup.centre is not None else []
        columns += [] if nodes is None else [2 + 2 * nodes[:, j] for j in range(nodes.shape[1])]
        for column, pin in zip(columns, pins):
            for k, value in enumerate((pin.real, pin.imag)):
                start[rows, column + k] = value
                pinned[rows, column + k] = True
        x.append(start)
        direction.append(signs[best])
        frozen.append(pinned)
    return np.concatenate(x), np.concatenate(direction), np.concatenate(frozen).reshape(-1, n_params)
