"""A still figure of a linkage: :func:`draw_linkage` onto axes, :func:`save_figure` to a file."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from numpy.typing import ArrayLike

from ..kinematics import simulate
from ..linkage import Linkage
from .layout import _curve, _draw_inset, _label_joints, _legend, _needs_inset, _title
from .parts import _draw_frame, _draw_path, _draw_pose, _draw_target, _mark_last_assembled
from .scene import _FAIL, _bounds, _dense, _lock_message, _new_axes, _samples, _size, _style_axes

if TYPE_CHECKING:
    from matplotlib.axes import Axes

__all__ = ["draw_linkage", "save_figure"]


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
    timing: str = "timed",
    closed: bool = True,
    drawing: ArrayLike | None = None,
) -> Axes:
    """Draw ``linkage`` at crank angle ``t`` (radians) with its end-effector path; return the axes.

    ``target`` (``(T, 2)``) is drawn as numbered points, each joined to the end effector's position
    at its sample time ``t_d = 2*pi*d/T``. With ``timing="free"`` (``docs/timing.md``) the rows are
    ordered samples: each is joined to the end effector at its matched angle
    (:func:`~linkage_micp.timing.match_timing`, ``closed`` as there), and the full target curve
    ``drawing`` (the samples when not given) is drawn as a polyline, closed when ``closed``. The
    path is simulated at ``path_steps`` crank angles; a linkage that locks (checked at
    ``DENSE_STEPS`` crank angles) gets the failure drawn and ``locks at t = ... (node ...)`` in the
    title. When the path and target span less than ``_INSET_BELOW`` (0.3) of the drawing, an inset
    (``ax.child_axes[0]``) zooms on them. Without ``ax`` a new figure (Agg canvas, constrained
    layout) is made, shaped like the drawing. Joint labels are placed by their extents, so the
    figure's layout is run (``draw_without_rendering``) before they are added.
    """
    samples = _samples(linkage, target, timing, closed, drawing)
    extent = None if samples is None else samples.extent
    sim = simulate(linkage, path_steps)
    check = _dense(linkage, sim)
    low, high = _bounds(linkage, sim, extent)
    size = _size(low, high)
    if ax is None:
        ax = _new_axes(low, high)
    _style_axes(ax, low, high)
    _draw_frame(ax, linkage, size)
    curve = _curve(sim, extent, show_path)
    zoom = curve is not None and _needs_inset(low, high, curve)
    if show_path:
        _draw_path(ax, sim.end_effector_path, size, closed=check.assembles)
    if samples is not None:
        _draw_target(ax, samples, numbered=not zoom)
    _mark_last_assembled(ax, linkage, check)
    pose = simulate(linkage, [t]).positions[0]
    _draw_pose(ax, linkage, pose)
    full_title = _title(title, _lock_message(check))
    if full_title:
        ax.set_title(full_title, fontsize=10, color=_FAIL if check.failure else "black", wrap=True)
    if show_path or samples is not None:
        _legend(ax)
    ax.figure.draw_without_rendering()  # the layout, so that what follows is placed by its extent
    avoid = [text.get_window_extent() for text in ax.texts]
    if zoom:
        inset = _draw_inset(ax, sim, check.assembles if show_path else None, samples)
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
    timing: str = "timed",
    closed: bool = True,
    drawing: ArrayLike | None = None,
) -> Path:
    """Draw ``linkage`` (see :func:`draw_linkage`, which takes ``timing``, ``closed`` and
    ``drawing``) and save the figure to ``path`` (PNG, SVG, PDF)."""
    ax = draw_linkage(linkage, t, target=target, title=title, timing=timing, closed=closed, drawing=drawing)
    path = Path(path)
    ax.figure.savefig(path, dpi=dpi)
    return path
