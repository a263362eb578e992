"""Figures and animated GIFs of planar linkages.

A linkage is drawn the way mechanism-design texts draw it: rods as thick bars between pin joints,
rigid rod triangles (ternary links) shaded as plates, fixed pivots (and the crank centre) on
hatched ground triangles, the crank circle dashed, the end-effector path over one cycle with an
arrow for the direction of travel. A target curve (``T`` rows, row ``d`` due at crank angle
``t_d = 2*pi*d/T``, ``shared/linkage-format.md``) is drawn as numbered points, each joined by a
thin whisker to where the end effector actually is at ``t_d``: the correspondence behind the
trajectory error. With ``timing="free"`` (``docs/timing.md``) the rows are ordered samples: the
full curve they come from (``drawing``) is drawn as a polyline, and each sample is joined to the end
effector at its matched angle (:func:`~linkage_micp.timing.match_timing`); a GIF's crank then
passes every sample at its matched angle (those angles are frames) and marks it met.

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

The package: :mod:`.scene` (colours, bounds, axes shaped like the drawing), :mod:`.parts` (the
drawing primitives), :mod:`.layout` (legend, joint labels, inset), :mod:`.figure` (still figures)
and :mod:`.animation` (GIFs).
"""

from __future__ import annotations

import importlib

from .animation import _animation_scene, animate  # noqa: F401 (_animation_scene: for linkage_micp.display)
from .figure import draw_linkage, save_figure
from .scene import _bounds, _size, _target_points, _triangles  # noqa: F401 (for linkage_micp.viewer)

__all__ = ["draw_linkage", "save_figure", "animate"]


def prepare() -> None:
    """Import what :func:`save_figure` and :func:`animate` draw with (matplotlib's Agg canvas,
    figure and artists, pillow's PNG and GIF writers): what a
    :class:`linkage_micp.outputs.Preforked` writer does ahead, while the search runs, so that a
    run's files cost only their drawing. (Drawing a first figure ahead as well measured slower on
    a loaded machine: it competes with the search.)"""
    for name in _DRAWING_MODULES:
        importlib.import_module(name)


_DRAWING_MODULES = ("matplotlib.backends.backend_agg", "matplotlib.figure", "matplotlib.collections",
                    "matplotlib.patches", "matplotlib.patheffects", "PIL.Image", "PIL.PngImagePlugin",
                    "PIL.GifImagePlugin")
