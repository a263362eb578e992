"""Drawing primitives: the ground, the frame (fixed pivots, crank circle), the path, the target
with its whiskers, and the moving pose (rods, plates, joints), with the failure of a locked one."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..kinematics import Simulation
from ..linkage import FIXED, Linkage
from .scene import (_CRANK, _FAIL, _FAINT, _GROUND, _JOINT_ZORDER, _MAX_TARGET_LABELS, _PATH, _PATH_ZORDER, _PLATE,
                    _ROD, _ROD_ZORDER, _TARGET, _Samples, _closed, _failing_node, _triangles)

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes


_EFFECTOR_GID = "end-effector"
"""The ``gid`` of the end effector's marker in a pose, by which a figure or frame can be read back."""


# -- static parts -----------------------------------------------------------------------------
def _draw_ground(ax: Axes, xy: np.ndarray, size: float) -> None:
    """A ground symbol under the pivot ``xy``: a hatched triangle standing on a hatched bar."""
    from matplotlib.patches import Polygon, Rectangle

    s = 0.028 * size
    x, y = float(xy[0]), float(xy[1])
    ax.add_patch(Polygon([(x, y), (x - s, y - 1.7 * s), (x + s, y - 1.7 * s)], closed=True,
                         facecolor="#eaeded", edgecolor=_GROUND, linewidth=1.0, zorder=_ROD_ZORDER - 1))
    ax.add_patch(Rectangle((x - 1.6 * s, y - 2.3 * s), 3.2 * s, 0.6 * s, facecolor="none",
                           edgecolor=_GROUND, hatch="//////", linewidth=0.0, zorder=_ROD_ZORDER - 1))
    ax.plot([x - 1.6 * s, x + 1.6 * s], [y - 1.7 * s] * 2, color=_GROUND, linewidth=1.4,
            zorder=_ROD_ZORDER - 1)


def _draw_frame(ax: Axes, linkage: Linkage, size: float) -> None:
    """The parts that never move: crank circle, crank centre and fixed pivots on the ground."""
    from matplotlib.patches import Circle

    centre = np.asarray(linkage.motor.center)
    ax.add_patch(Circle(centre, linkage.motor.radius, fill=False, linestyle=(0, (4, 3)), linewidth=1.0,
                        edgecolor=_CRANK, alpha=0.7, zorder=_PATH_ZORDER))
    _draw_ground(ax, centre, size)
    for node in linkage.nodes:
        if node.kind == FIXED:
            _draw_ground(ax, np.asarray(node.position), size)


def _draw_path(ax: Axes, path: np.ndarray, size: float, closed: bool) -> None:
    """The end-effector path, with an arrowhead showing the direction of travel."""
    line = _closed(path) if closed else path
    ax.plot(line[:, 0], line[:, 1], color=_PATH, linewidth=1.8, zorder=_PATH_ZORDER,
            label="end-effector path")
    finite = np.flatnonzero(np.all(np.isfinite(path), axis=1))
    if len(finite) < 3:
        return
    i = finite[len(finite) // 8]
    j = next((k for k in finite if k > i and np.hypot(*(path[k] - path[i])) > 0.02 * size), None)
    if j is not None:
        ax.annotate("", xy=path[j], xytext=path[i], zorder=_PATH_ZORDER,
                    arrowprops={"arrowstyle": "-|>", "color": _PATH, "lw": 1.8, "mutation_scale": 14})


def _draw_target(ax: Axes, samples: _Samples, whiskers: bool = True, numbered: bool = True) -> None:
    """The target: the drawing as a polyline (when there is one), the rows as points, numbered
    lightly (``numbered``), and with ``whiskers`` each row joined to the end effector at its
    crank angle (``samples.reached``)."""
    target = samples.points
    if samples.drawing is not None:
        line = _closed(samples.drawing) if samples.closed else samples.drawing
        ax.plot(line[:, 0], line[:, 1], color=_TARGET, linewidth=1.0, alpha=0.55, zorder=_PATH_ZORDER + 1,
                label=f"drawing ({len(samples.drawing)} points)")
    if whiskers:
        _draw_whiskers(ax, samples, np.ones(len(target), dtype=bool), label=True)
    ax.plot(target[:, 0], target[:, 1], "o", markersize=5, markerfacecolor="white", markeredgecolor=_TARGET,
            markeredgewidth=1.3, zorder=_PATH_ZORDER + 2,
            label=f"{'samples' if samples.free else 'target'} ({len(target)} points)")
    if not numbered:
        return
    centroid = target.mean(axis=0)
    step = max(1, math.ceil(len(target) / _MAX_TARGET_LABELS))
    for d in range(0, len(target), step):
        away = target[d] - centroid
        away = away / max(float(np.hypot(*away)), 1e-12) * 9.0  # points, away from the curve's centre
        ax.annotate(str(d), target[d], xytext=away, textcoords="offset points", fontsize=7, color=_TARGET,
                    alpha=0.75, ha="center", va="center", zorder=_PATH_ZORDER + 2)


def _draw_whiskers(ax: Axes, samples: _Samples, rows: np.ndarray, label: bool = False) -> list[Artist]:
    """Whiskers from ``E(t_d)`` to row ``d`` and a dot at ``E(t_d)``, for the ``rows`` (a mask) that assemble."""
    from matplotlib.collections import LineCollection

    reached, target = samples.reached, samples.points
    ok = rows & np.all(np.isfinite(reached), axis=1)
    if not ok.any():
        return []
    where = "the matched angles $t_d$" if samples.free else r"$t_d = 2\pi d/T$"
    lines = ax.add_collection(LineCollection(np.stack([reached[ok], target[ok]], axis=1), colors=_FAINT,
                                             linewidths=0.8, zorder=_PATH_ZORDER + 1))
    dots = ax.plot(reached[ok, 0], reached[ok, 1], "o", markersize=3.2, color=_PATH, zorder=_PATH_ZORDER + 1,
                   label=f"end effector at {where}" if label else None)
    return [lines, *dots]


def _draw_met(ax: Axes, samples: _Samples, met: np.ndarray, now: np.ndarray) -> list[Artist]:
    """The rows the end effector has met so far in an animation (``met``, a mask): their whiskers,
    the rows filled, and a ring round the rows met at this very frame (``now``)."""
    artists = _draw_whiskers(ax, samples, met)
    for rows, size, face in ((met, 5, _TARGET), (now, 11, "none")):
        if rows.any():
            artists += ax.plot(samples.points[rows, 0], samples.points[rows, 1], "o", markersize=size,
                               markerfacecolor=face, markeredgecolor=_TARGET, markeredgewidth=1.3,
                               zorder=_PATH_ZORDER + 3)
    return artists


# -- the moving part --------------------------------------------------------------------------
def _draw_pose(ax: Axes, linkage: Linkage, pose: np.ndarray) -> list[Artist]:
    """Rods, crank rod and joints at one crank angle; ``pose`` is ``(N, 2)``, NaN where unplaced.

    Returns the artists so an animation can remove them before drawing the next frame.
    """
    from matplotlib.collections import LineCollection, PolyCollection
    from matplotlib.patches import Circle

    artists: list[Artist] = []
    placed = np.all(np.isfinite(pose), axis=1)
    plates = [pose[list(tri)] for tri in _triangles(linkage) if placed[list(tri)].all()]
    if plates:
        artists.append(ax.add_collection(PolyCollection(plates, facecolors=_PLATE, edgecolors="none",
                                                        zorder=_ROD_ZORDER - 0.5)))
    rods = [(pose[p], pose[c]) for p, c in linkage.rods if placed[p] and placed[c]]
    if rods:
        artists.append(ax.add_collection(LineCollection(rods, colors=_ROD, linewidths=3.2, capstyle="round",
                                                        zorder=_ROD_ZORDER)))
    centre, motor = np.asarray(linkage.motor.center), pose[linkage.motor_index]
    artists += ax.plot([centre[0], motor[0]], [centre[1], motor[1]], color=_CRANK, linewidth=3.6,
                       solid_capstyle="round", zorder=_ROD_ZORDER)
    joints = np.vstack([pose[placed], centre])
    artists += ax.plot(joints[:, 0], joints[:, 1], "o", markersize=6.5, markerfacecolor="white",
                       markeredgecolor=_ROD, markeredgewidth=1.6, zorder=_JOINT_ZORDER)
    effector = linkage.end_effector_index
    if placed[effector]:
        artists += ax.plot(*pose[effector], "o", markersize=7.5, markerfacecolor=_PATH, markeredgecolor=_ROD,
                           markeredgewidth=1.2, zorder=_JOINT_ZORDER + 1, gid=_EFFECTOR_GID)
    failing = _failing_node(linkage, pose)
    if failing is not None:
        node = linkage.nodes[failing]
        for n, (parent, length) in enumerate(zip(linkage.parent_indices[failing], node.lengths)):
            label = f"rods of {node.id}: circles do not meet" if n == 0 else None
            artists.append(ax.add_patch(Circle(pose[parent], length, fill=False, edgecolor=_FAIL, linewidth=1.1,
                                               linestyle=(0, (2, 2)), zorder=_ROD_ZORDER, label=label)))
    return artists


def _mark_last_assembled(ax: Axes, linkage: Linkage, sim: Simulation) -> None:
    """Ghost the last pose before the mechanism locks and cross out the node that fails next."""
    failure = sim.failure
    if failure is None or failure.angle_index == 0:
        return
    last = failure.angle_index - 1
    ghost = _draw_pose(ax, linkage, sim.positions[last])
    for artist in ghost:
        artist.set_alpha(0.22)
    x, y = sim.positions[last, linkage.index(failure.node)]
    degrees = math.degrees(sim.angles[last])
    ax.plot(x, y, "x", color=_FAIL, markersize=11, markeredgewidth=2.4, zorder=_JOINT_ZORDER + 2,
            label=f"{failure.node} at the last assembled angle, t = {degrees:.1f}\N{DEGREE SIGN}")
