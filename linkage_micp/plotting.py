"""Figures and animated GIFs of planar linkages.

A linkage is drawn the way mechanism-design texts draw it: rods as thick bars between pin joints,
rigid rod triangles (ternary links) shaded as plates, fixed pivots (and the crank centre) on
hatched ground triangles, the crank circle dashed, the end-effector path over one cycle with an
arrow for the direction of travel. A target curve (``T`` rows, row ``d`` due at crank angle
``t_d = 2*pi*d/T``, ``shared/linkage-format.md``) is drawn as numbered points, each joined by a
thin whisker to where the end effector actually is at ``t_d``: the correspondence behind the
trajectory error.

Figures read well whatever the mechanism's shape: the figure follows the drawing's aspect ratio,
the legend sits under the axes in as many columns as fit (constrained layout reserves its room),
each joint label goes where it covers least (eight directions, two distances, scored against the
joints, the other labels, the target numbers and the axes' edge), and when the curve is much
smaller than the mechanism an inset zooms on it (``Axes.inset_axes`` in the corner that hides
least, linked by ``indicate_inset_zoom``), with the target numbers drawn there.

A mechanism that locks is drawn as far as it assembles: where the drawn pose fails, the failing
node's two rod circles are drawn in red (they do not meet); the last assembled pose before the
lock is ghosted with the failing node crossed out; the title says ``locks at t = ... (node ...)``.

matplotlib is imported inside the functions and draws on an Agg canvas without ``pyplot``, so
``import linkage_micp`` stays light and no GUI backend is ever selected.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .errors import OptionsError, TargetCurveError
from .kinematics import DENSE_STEPS, Simulation, crank_angles, simulate
from .linkage import FIXED, Linkage

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes
    from matplotlib.transforms import Bbox

__all__ = ["draw_linkage", "save_figure", "animate"]

_ROD = "#2c3e50"
_CRANK = "#d35400"
_PATH = "#1f6fb2"
_TARGET = "#c0392b"
_GROUND = "#5d6d7e"
_FAIL = "#e3242b"
_FAINT = "#7f8c8d"
_PLATE = "#d6dbdf"
_MAX_TARGET_LABELS = 12
_INSET_BELOW = 0.3  # an inset zooms on the curve when its box is below this fraction of the drawing's
# joint-label offsets (points): the eight directions, near then far, up-right first
_LABEL_OFFSETS = [(r * dx, r * dy) for r in (5.0, 13.0)
                  for dx, dy in ((1, 1), (-1, 1), (1, -1), (-1, -1), (1, 0), (-1, 0), (0, 1), (0, -1))]
_PATH_ZORDER, _ROD_ZORDER, _JOINT_ZORDER = 2, 4, 5


# -- helpers ----------------------------------------------------------------------------------
def _target_points(target: ArrayLike | None) -> np.ndarray | None:
    """``target`` as a finite ``(T, 2)`` float array (or ``None``)."""
    if target is None:
        return None
    points = np.asarray(target, dtype=float)
    if points.ndim != 2 or points.shape[1] != 2 or len(points) == 0:
        raise TargetCurveError(f"a target to draw must have shape (T, 2) with T >= 1, got shape {points.shape}")
    if not np.all(np.isfinite(points)):
        raise TargetCurveError("a target to draw must be finite; remove the NaN/inf rows")
    return points


def _bounds(linkage: Linkage, sim: Simulation, target: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Lower-left and upper-right corners of everything that moves or is drawn, with a margin."""
    centre = np.asarray(linkage.motor.center)
    radius = linkage.motor.radius
    parts = [sim.positions.reshape(-1, 2), centre - radius, centre + radius]
    if target is not None:
        parts.append(target)
    points = np.vstack([np.atleast_2d(p) for p in parts])
    points = points[np.all(np.isfinite(points), axis=1)]
    low, high = points.min(axis=0), points.max(axis=0)
    margin = 0.08 * max(float(np.max(high - low)), 1e-9)
    return low - margin, high + margin


def _size(low: np.ndarray, high: np.ndarray) -> float:
    """The drawing's characteristic length: the larger side of its bounding box."""
    return float(np.max(high - low))


def _new_axes(low: np.ndarray, high: np.ndarray, dpi: float = 100) -> Axes:
    """A fresh Agg figure shaped like the box ``[low, high]``, with room for title and legend.

    The drawing area follows the box's aspect ratio within 4.2-10.8 in wide and 3-7.2 in high,
    so a very wide or very tall mechanism gets a wide or tall figure, not a band of white.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    ratio = float((high[0] - low[0]) / max(high[1] - low[1], 1e-12))
    width = float(np.clip(6.0 * ratio, 4.2, 10.8))
    height = float(np.clip(width / ratio, 3.0, 7.2))
    fig = Figure(figsize=(width + 0.6, height + 0.9), dpi=dpi, layout="constrained")
    FigureCanvasAgg(fig)
    return fig.add_subplot()


def _style_axes(ax: Axes, low: np.ndarray, high: np.ndarray) -> None:
    """Equal aspect, fixed limits, a light grid."""
    ax.set_xlim(low[0], high[0])
    ax.set_ylim(low[1], high[1])
    ax.set_aspect("equal", adjustable="box")
    ax.grid(True, color="#d5d8dc", linewidth=0.6, alpha=0.7)
    ax.set_axisbelow(True)
    ax.tick_params(labelsize=8, colors="#566573")
    for spine in ax.spines.values():
        spine.set_color("#aab7b8")


def _lock_message(sim: Simulation) -> str | None:
    """``locks at t = ... (node ...)`` for a simulation that fails to assemble, else ``None``."""
    failure = sim.failure
    if failure is None:
        return None
    degrees = math.degrees(failure.angle)
    return f"locks at t = {failure.angle:.3f} rad = {degrees:.1f}\N{DEGREE SIGN} (node {failure.node})"


def _dense(linkage: Linkage, sim: Simulation) -> Simulation:
    """``sim`` if it is at least as fine as the dense check, else a dense full-cycle simulation.

    Locking is judged on the dense grid so a lock between two drawn path samples is not missed.
    """
    return sim if len(sim.angles) >= DENSE_STEPS else simulate(linkage, DENSE_STEPS)


def _failing_node(linkage: Linkage, pose: np.ndarray) -> int | None:
    """The first movable node of ``pose`` that is missing although both of its parents are placed."""
    placed = np.all(np.isfinite(pose), axis=1)
    for i, pair in enumerate(linkage.parent_indices):
        if pair is not None and not placed[i] and placed[pair[0]] and placed[pair[1]]:
            return i
    return None


def _triangles(linkage: Linkage) -> list[tuple[int, int, int]]:
    """Rigid triangles of rods (ternary links): a movable node whose two parents share a rod."""
    rods = {frozenset(rod) for rod in linkage.rods}
    return [(pair[0], pair[1], child) for child, pair in enumerate(linkage.parent_indices)
            if pair is not None and frozenset(pair) in rods]


def _closed(path: np.ndarray) -> np.ndarray:
    """``path`` with its first point appended, so a full cycle draws as a closed curve."""
    return np.vstack([path, path[:1]])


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


def _draw_target(ax: Axes, target: np.ndarray, reached: np.ndarray | None,
                 numbered: bool = True) -> None:
    """Target points, numbered lightly (``numbered``); whiskers to ``reached`` (``E(t_d)``) when given."""
    from matplotlib.collections import LineCollection

    if reached is not None:
        ok = np.all(np.isfinite(reached), axis=1)
        ax.add_collection(LineCollection(np.stack([reached[ok], target[ok]], axis=1), colors=_FAINT,
                                         linewidths=0.8, zorder=_PATH_ZORDER + 1))
        ax.plot(reached[ok, 0], reached[ok, 1], "o", markersize=3.2, color=_PATH, zorder=_PATH_ZORDER + 1,
                label=r"end effector at $t_d = 2\pi d/T$")
    ax.plot(target[:, 0], target[:, 1], "o", markersize=5, markerfacecolor="white", markeredgecolor=_TARGET,
            markeredgewidth=1.3, zorder=_PATH_ZORDER + 2, label=f"target ({len(target)} points)")
    if not numbered:
        return
    centroid = target.mean(axis=0)
    step = max(1, math.ceil(len(target) / _MAX_TARGET_LABELS))
    for d in range(0, len(target), step):
        away = target[d] - centroid
        away = away / max(float(np.hypot(*away)), 1e-12) * 9.0  # points, away from the curve's centre
        ax.annotate(str(d), target[d], xytext=away, textcoords="offset points", fontsize=7, color=_TARGET,
                    alpha=0.75, ha="center", va="center", zorder=_PATH_ZORDER + 2)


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
                           markeredgewidth=1.2, zorder=_JOINT_ZORDER + 1)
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


# -- layout: legend, joint labels, inset -----------------------------------------------------
def _legend(ax: Axes) -> None:
    """The legend under the axes, in as many columns (at most 3) as fit in the axes' column.

    The column is the figure's width over the axes' share of its subplot grid (all of it for a
    lone axes), so neighbours' legends do not collide. Under constrained layout the space the
    legend takes is reserved, so it is never clipped.
    """
    handles, names = ax.get_legend_handles_labels()
    if not handles:
        return
    spec = ax.get_subplotspec()
    share = 1.0 if spec is None else len(spec.colspan) / spec.get_gridspec().ncols
    width = share * ax.figure.bbox.width
    for ncol in range(min(3, len(handles)), 0, -1):
        legend = ax.legend(handles, names, loc="upper center", bbox_to_anchor=(0.5, -0.06), ncol=ncol,
                           fontsize=7.5, frameon=False)
        if legend.get_window_extent().width <= 0.96 * width:
            return


def _overlap(a: Bbox, b: Bbox) -> float:
    """Area (square pixels) of the intersection of two display boxes."""
    dx = min(a.x1, b.x1) - max(a.x0, b.x0)
    dy = min(a.y1, b.y1) - max(a.y0, b.y0)
    return max(dx, 0.0) * max(dy, 0.0)


def _outside(box: Bbox, frame: Bbox) -> float:
    """Area of ``box`` that lies outside ``frame``."""
    return box.width * box.height - _overlap(box, frame)


def _label_joints(ax: Axes, linkage: Linkage, pose: np.ndarray, avoid: list[Bbox]) -> list[Artist]:
    """Name every placed joint, each label at the offset where it covers the least.

    Candidates are eight directions at two distances (points); a label is scored by how much it
    covers the joints, the labels already placed, ``avoid`` (display boxes: target numbers, an
    inset) and the outside of the axes, and the first candidate of least score is kept. Needs the
    figure's layout done (:meth:`~matplotlib.figure.Figure.draw_without_rendering`): extents are
    measured in display units. The labels stay out of the layout, so placing them moves nothing.
    """
    from matplotlib.patheffects import withStroke
    from matplotlib.transforms import Bbox

    placed = np.flatnonzero(np.all(np.isfinite(pose), axis=1))
    points = ax.transData.transform(np.vstack([pose[placed], linkage.motor.center]))
    radius = 5.0 * ax.figure.dpi / 72  # a joint marker's radius, pixels
    taken = [Bbox.from_extents(x - radius, y - radius, x + radius, y + radius) for x, y in points]
    taken += avoid
    frame = ax.get_window_extent()
    halo = [withStroke(linewidth=2.5, foreground="white")]
    labels: list[Artist] = []
    for i in placed:
        label = ax.annotate(linkage.nodes[i].id, pose[i], xytext=(0, 0), textcoords="offset points", fontsize=8,
                            color=_ROD, zorder=_JOINT_ZORDER + 1, path_effects=halo, annotation_clip=False)
        label.set_in_layout(False)
        best = None
        for dx, dy in _LABEL_OFFSETS:
            label.xyann = (dx, dy)
            label.set_horizontalalignment("left" if dx > 0 else "right" if dx < 0 else "center")
            label.set_verticalalignment("bottom" if dy > 0 else "top" if dy < 0 else "center")
            box = label.get_window_extent()
            score = sum(_overlap(box, other) for other in taken) + 10 * _outside(box, frame)
            if best is None or score < best[0]:
                best = (score, (dx, dy), label.get_horizontalalignment(), label.get_verticalalignment(), box)
            if score == 0:
                break
        _, label.xyann, ha, va, box = best
        label.set_horizontalalignment(ha)
        label.set_verticalalignment(va)
        taken.append(box)
        labels.append(label)
    return labels


def _curve_box(points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Corners of ``points`` (finite, ``(n, 2)``) with a 20 % margin (the inset's view, room for numbers)."""
    low, high = points.min(axis=0), points.max(axis=0)
    margin = 0.2 * max(float(np.max(high - low)), 1e-9)
    return low - margin, high + margin


def _inset_bounds(ax: Axes, motion: np.ndarray, curve: np.ndarray) -> list[float]:
    """``[x, y, w, h]`` (axes fraction) of a square inset in the corner that hides least.

    The inset's side is 42 % of the axes' shorter side; a corner's cost is how many points of the
    motion (every node over the cycle) and of the curve it would cover, the curve counting most.
    """
    frame = ax.get_window_extent()
    side = 0.42 * min(frame.width, frame.height)
    w, h = side / frame.width, side / frame.height
    pad = 0.02
    fractions = {name: ax.transAxes.inverted().transform(ax.transData.transform(p))
                 for name, p in (("motion", motion), ("curve", curve))}

    def cost(x: float, y: float) -> float:
        def inside(p: np.ndarray) -> int:
            return int(np.sum((p[:, 0] > x) & (p[:, 0] < x + w) & (p[:, 1] > y) & (p[:, 1] < y + h)))
        return inside(fractions["motion"]) + 100 * inside(fractions["curve"])

    corners = [(x, y) for y in (1 - pad - h, pad) for x in (1 - pad - w, pad)]
    x, y = min(corners, key=lambda c: cost(*c))
    return [x, y, w, h]


def _draw_inset(ax: Axes, sim: Simulation, closed: bool | None, target: np.ndarray | None,
                reached: np.ndarray | None) -> Axes:
    """An inset zoomed on the end-effector path (unless ``closed`` is None) and the target.

    ``ax.indicate_inset_zoom`` frames the zoomed region in the main drawing and links it to the inset.
    """
    path = sim.end_effector_path
    curve = _curve(sim, target, closed is not None)
    low, high = _curve_box(curve)
    motion = sim.positions.reshape(-1, 2)
    inset = ax.inset_axes(_inset_bounds(ax, motion[np.all(np.isfinite(motion), axis=1)], curve),
                          zorder=_JOINT_ZORDER + 3)
    inset.set_in_layout(False)
    size = _size(low, high)
    centre, half = (low + high) / 2, size / 2  # a square view for a square inset
    inset.set_xlim(centre[0] - half, centre[0] + half)
    inset.set_ylim(centre[1] - half, centre[1] + half)
    inset.set_aspect("equal", adjustable="box")
    inset.set_xticks([])
    inset.set_yticks([])
    inset.set_facecolor("white")
    for spine in inset.spines.values():
        spine.set_color(_FAINT)
    if closed is not None:
        _draw_path(inset, path, size, closed=closed)
    if target is not None:
        _draw_target(inset, target, reached)
    ax.indicate_inset_zoom(inset, edgecolor=_FAINT, alpha=0.8)
    return inset


def _curve(sim: Simulation, target: np.ndarray | None, with_path: bool) -> np.ndarray | None:
    """The finite points of the drawn curve: the end-effector path (``with_path``) and the target."""
    parts = ([sim.end_effector_path] if with_path else []) + ([] if target is None else [target])
    if not parts:
        return None
    points = np.vstack(parts)
    points = points[np.all(np.isfinite(points), axis=1)]
    return points if len(points) else None


def _needs_inset(low: np.ndarray, high: np.ndarray, curve: np.ndarray) -> bool:
    """True when the curve (path and target) is much smaller than the whole drawing."""
    curve_low, curve_high = _curve_box(curve)
    return _size(curve_low, curve_high) < _INSET_BELOW * _size(low, high)


def _title(text: str | None, lock: str | None) -> str:
    """The figure title: the caller's text and, for a locked mechanism, the lock message."""
    return "\n".join(part for part in (text, lock) if part)


# -- public API -------------------------------------------------------------------------------
def draw_linkage(
    linkage: Linkage,
    t: float = 0.0,
    *,
    ax: Axes | None = None,
    target: ArrayLike | None = None,
    path_steps: int = 360,
    show_path: bool = True,
    labels: bool = True,
    title: str | None = None,
) -> Axes:
    """Draw ``linkage`` at crank angle ``t`` (radians) with its end-effector path; return the axes.

    ``target`` (``(T, 2)``) is drawn as numbered points, each joined to the end effector's position
    at its sample time ``t_d = 2*pi*d/T``. The path is simulated at ``path_steps`` crank angles;
    a linkage that locks (checked at ``DENSE_STEPS`` crank angles) gets the failure drawn and
    ``locks at t = ... (node ...)`` in the title. When the path and target span less than
    ``_INSET_BELOW`` (0.3) of the drawing, an inset (``ax.child_axes[0]``) zooms on them.
    Without ``ax`` a new figure (Agg canvas, constrained layout) is made, shaped like the drawing.
    Joint labels are placed by their extents, so the figure's layout is run
    (``draw_without_rendering``) before they are added.
    """
    points = _target_points(target)
    sim = simulate(linkage, path_steps)
    check = _dense(linkage, sim)
    low, high = _bounds(linkage, sim, points)
    size = _size(low, high)
    if ax is None:
        ax = _new_axes(low, high)
    _style_axes(ax, low, high)
    _draw_frame(ax, linkage, size)
    curve = _curve(sim, points, show_path)
    zoom = curve is not None and _needs_inset(low, high, curve)
    if show_path:
        _draw_path(ax, sim.end_effector_path, size, closed=check.assembles)
    reached = None if points is None else simulate(linkage, crank_angles(len(points))).end_effector_path
    if points is not None:
        _draw_target(ax, points, reached, numbered=not zoom)
    _mark_last_assembled(ax, linkage, check)
    pose = simulate(linkage, [t]).positions[0]
    _draw_pose(ax, linkage, pose)
    full_title = _title(title, _lock_message(check))
    if full_title:
        ax.set_title(full_title, fontsize=10, color=_FAIL if check.failure else "black", wrap=True)
    if show_path or points is not None:
        _legend(ax)
    ax.figure.draw_without_rendering()  # the layout, so that what follows is placed by its extent
    avoid = [text.get_window_extent() for text in ax.texts]
    if zoom:
        inset = _draw_inset(ax, sim, check.assembles if show_path else None, points, reached)
        avoid.append(inset.get_window_extent())
    if labels:
        _label_joints(ax, linkage, pose, avoid)
    return ax


def save_figure(
    linkage: Linkage,
    path: str | Path,
    target: ArrayLike | None = None,
    title: str | None = None,
    *,
    t: float = 0.0,
    dpi: float = 150,
) -> Path:
    """Draw ``linkage`` (see :func:`draw_linkage`) and save the figure to ``path`` (PNG, SVG, PDF)."""
    ax = draw_linkage(linkage, t, target=target, title=title)
    path = Path(path)
    ax.figure.savefig(path, dpi=dpi)
    return path


def _animation_scene(
    linkage: Linkage, frames: int, target: ArrayLike | None, title: str | None, labels: bool, dpi: float,
    blit: bool,
) -> tuple[Axes, Callable[[int], list[Artist]]]:
    """The static figure of a one-cycle animation and ``draw(i)``, which puts frame ``i`` on it.

    Frame ``i`` shows crank angle ``2*pi*i/frames`` with the path traced so far; ``draw`` removes
    the previous frame's pose and returns every moving artist. With ``blit`` the moving artists
    are marked animated (a normal draw skips them; the caller blits them onto the background).
    """
    if frames < 1:
        raise OptionsError(f"animate: frames must be at least 1, got {frames}")
    points = _target_points(target)
    substeps = max(1, math.ceil(360 / frames))
    dense = simulate(linkage, frames * substeps)
    low, high = _bounds(linkage, dense, points)
    size = _size(low, high)
    ax = _new_axes(low, high, dpi=dpi)
    _style_axes(ax, low, high)
    _draw_frame(ax, linkage, size)
    if points is not None:
        _draw_target(ax, points, reached=None)
    check = _dense(linkage, dense)
    full_title = _title(title, _lock_message(check))
    if full_title:
        ax.set_title(full_title, fontsize=10, color=_FAIL if check.failure else "black")
    path = dense.end_effector_path
    (traced,) = ax.plot([], [], color=_PATH, linewidth=1.8, zorder=_PATH_ZORDER, animated=blit)
    clock = ax.text(0.02, 0.97, "", transform=ax.transAxes, fontsize=9, va="top", color="#34495e", animated=blit,
                    bbox={"facecolor": "white", "edgecolor": "none", "alpha": 0.8, "pad": 1.5})
    shown: list[Artist] = []
    avoid: list[Bbox] = []   # the static texts, which joint labels keep clear of (measured once)

    def draw(frame: int) -> list[Artist]:
        for artist in shown:
            artist.remove()
        k = frame * substeps
        traced.set_data(path[: k + 1, 0], path[: k + 1, 1])
        clock.set_text(f"t = {math.degrees(dense.angles[k]):5.1f}\N{DEGREE SIGN}")
        shown[:] = _draw_pose(ax, linkage, dense.positions[k])
        if labels:
            if not avoid:
                avoid.extend(text.get_window_extent() for text in ax.texts if text is not clock)
            shown.extend(_label_joints(ax, linkage, dense.positions[k], avoid))
        for artist in shown:
            artist.set_animated(blit)
        return [traced, *shown, clock]

    return ax, draw


def animate(
    linkage: Linkage,
    path_gif: str | Path,
    *,
    frames: int = 72,
    fps: int = 24,
    target: ArrayLike | None = None,
    title: str | None = None,
    labels: bool = False,
    dpi: float = 80,
) -> Path:
    """Write an animated GIF of one crank cycle in ``frames`` frames, tracing the path as it goes.

    The axis limits are fixed to cover the whole motion (and ``target``); frame ``i`` shows crank
    angle ``2*pi*i/frames``. A linkage that locks is drawn as far as it assembles in every frame.
    The static parts are rendered once and the moving ones blitted onto them (what matplotlib's
    ``PillowWriter`` does, without redrawing the axes every frame); pillow writes the looping GIF.
    """
    from PIL import Image

    ax, draw = _animation_scene(linkage, frames, target, title, labels, dpi, blit=True)
    canvas = ax.figure.canvas
    canvas.draw()  # the static parts once; each frame blits the moving artists onto a copy of them
    background = canvas.copy_from_bbox(ax.figure.bbox)
    images = []
    for frame in range(frames):
        artists = draw(frame)
        canvas.restore_region(background)
        for artist in sorted(artists, key=lambda a: a.get_zorder()):
            ax.draw_artist(artist)
        images.append(Image.frombuffer("RGBA", canvas.get_width_height(), canvas.buffer_rgba()).convert("RGB"))
    path_gif = Path(path_gif)
    images[0].save(path_gif, format="GIF", save_all=True, append_images=images[1:],
                   duration=round(1000 / fps), loop=0)
    return path_gif
