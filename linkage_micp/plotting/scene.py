"""What every drawing of :mod:`linkage_micp.plotting` starts from: the colours, the simulated
motion checked for locking, the drawing's bounds and the axes shaped like it."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from ..errors import TargetCurveError
from ..kinematics import DENSE_STEPS, Simulation, crank_angles, simulate
from ..linkage import Linkage
from ..timing import check_timing, match_timing

if TYPE_CHECKING:
    from matplotlib.axes import Axes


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


@dataclass(frozen=True)
class _Samples:
    """A target as a drawing shows it: its rows, the crank angle of each and the end effector there.

    ``angles`` are ``t_d = 2*pi*d/T`` (timed) or the matched angles of
    :func:`~linkage_micp.timing.match_timing` (``free``: the rows are ordered points, ``docs/timing.md``);
    ``reached`` is ``E(t_d)`` ``(T, 2)``, NaN where the linkage does not assemble. ``drawing`` is
    the full curve drawn as a polyline (closed when ``closed``): under free timing the drawing the
    samples were taken from, the samples themselves when none is given.
    """

    points: np.ndarray
    angles: np.ndarray
    reached: np.ndarray
    free: bool
    closed: bool
    drawing: np.ndarray | None

    @property
    def in_turn(self) -> np.ndarray:
        """``angles`` modulo ``2*pi``: where in one turn from ``t = 0`` each row is met."""
        return np.mod(self.angles, 2 * math.pi)

    @property
    def extent(self) -> np.ndarray:
        """Every drawn target point: the samples and the drawing."""
        return self.points if self.drawing is None else np.vstack([self.points, self.drawing])


def _samples(linkage: Linkage, target: ArrayLike | None, timing: str = "timed", closed: bool = True,
             drawing: ArrayLike | None = None) -> _Samples | None:
    """``target`` with the crank angle and end-effector position of each row (``None`` without target)."""
    check_timing(timing)
    points = _target_points(target)
    curve = _target_points(drawing)
    if points is None:
        if curve is not None:
            raise TargetCurveError("a drawing is drawn with the samples taken from it; pass target= as well")
        return None
    free = timing == "free"
    angles = match_timing(linkage, points, closed=closed).angles if free else crank_angles(len(points))
    reached = simulate(linkage, angles).end_effector_path
    if free and curve is None:
        curve = points
    return _Samples(points, angles, reached, free, bool(closed), curve)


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
