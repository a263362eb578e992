"""Layout of a figure: the legend under the axes, joint labels placed where they cover least, and
the inset that zooms on a curve much smaller than the mechanism."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from ..kinematics import Simulation
from ..linkage import Linkage
from .parts import _draw_path, _draw_target
from .scene import _FAINT, _INSET_BELOW, _JOINT_ZORDER, _LABEL_OFFSETS, _ROD, _Samples, _size

if TYPE_CHECKING:
    from matplotlib.artist import Artist
    from matplotlib.axes import Axes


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


def _draw_inset(ax: Axes, sim: Simulation, closed: bool | None, samples: _Samples | None) -> Axes:
    """An inset zoomed on the end-effector path (unless ``closed`` is None) and the target.

    ``ax.indicate_inset_zoom`` frames the zoomed region in the main drawing and links it to the inset.
    """
    path = sim.end_effector_path
    curve = _curve(sim, None if samples is None else samples.extent, closed is not None)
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
    if samples is not None:
        _draw_target(inset, samples)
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
