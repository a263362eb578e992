"""Rich display in Jupyter: the figures and summary tables behind ``_repr_png_`` / ``_repr_html_``.

:class:`~linkage_micp.linkage.Linkage` and :class:`~linkage_micp.synthesis.SynthesisResult`
delegate their ``_repr_png_`` and ``_repr_html_`` here. The HTML holds the figure (an inline
PNG) and a short table, so a notebook shows both; the PNG alone is what a front end without HTML
shows. :func:`inline_animation` is matplotlib's JavaScript animation
(``FuncAnimation.to_jshtml``) of one crank cycle, wrapped in an object Jupyter displays.

Nothing here imports IPython or Jupyter: the protocol is only the ``_repr_*_`` methods, and
matplotlib itself is imported when a figure is drawn.
"""

from __future__ import annotations

import base64
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from html import escape
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from .kinematics import trajectory_error
from .linkage import FIXED, MOVABLE, Linkage

if TYPE_CHECKING:
    from matplotlib.axes import Axes

    from .synthesis import SynthesisResult

__all__ = ["InlineAnimation", "html_table", "node_rows", "linkage_png", "linkage_html", "target_view", "result_png",
           "result_html", "inline_animation"]


def _png(ax: Axes, dpi: float = 80) -> bytes:
    """The PNG bytes of the figure that holds ``ax``."""
    buffer = io.BytesIO()
    ax.figure.savefig(buffer, format="png", dpi=dpi)
    return buffer.getvalue()


def html_table(rows: Sequence[Sequence[str]], header: Sequence[str] | None = None) -> str:
    """An HTML table of already formatted cells (escaped here)."""
    head = "" if header is None else "<tr>" + "".join(f"<th>{escape(h)}</th>" for h in header) + "</tr>"
    body = "".join("<tr>" + "".join(f"<td>{escape(c)}</td>" for c in row) + "</tr>" for row in rows)
    return f'<table class="linkage-micp">{head}{body}</table>'


def _figure_and_table(png: bytes | None, table: str) -> str:
    """The figure (inline PNG) beside the table."""
    image = "" if png is None else (f'<img src="data:image/png;base64,{base64.b64encode(png).decode()}" '
                                    f'style="max-width:520px" alt="linkage figure"/>')
    return f'<div style="display:flex;gap:1em;align-items:flex-start">{image}<div>{table}</div></div>'


def _point(p: ArrayLike) -> str:
    x, y = np.asarray(p, dtype=float)
    return f"({x:.4g}, {y:.4g})"


def node_rows(linkage: Linkage) -> list[list[str]]:
    """One row per node and one for the crank: id, kind, where it hangs from, rod lengths."""
    m = linkage.motor
    rows = [["(crank centre)", "crank", _point(m.center),
             f"radius {m.radius:.4g}, {'counter-clockwise' if m.direction == 1 else 'clockwise'}"]]
    for node in linkage.nodes:
        effector = " (end effector)" if node.id == linkage.end_effector else ""
        if node.kind == FIXED:
            rows.append([node.id, f"fixed{effector}", _point(node.position), ""])
        elif node.kind == MOVABLE:
            rows.append([node.id, f"movable{effector}", " & ".join(node.parents),
                         ", ".join(f"{length:.4g}" for length in node.lengths)])
        else:
            rows.append([node.id, f"motor{effector}", "crank pin", ""])
    return rows


def linkage_png(linkage: Linkage) -> bytes:
    """``linkage`` drawn at crank angle 0 with its path (:func:`linkage_micp.plotting.draw_linkage`)."""
    from .plotting import draw_linkage

    return _png(draw_linkage(linkage))


def linkage_html(linkage: Linkage) -> str:
    """The figure and the node table of ``linkage``."""
    table = html_table(node_rows(linkage), ("node", "kind", "position / parents", "rods"))
    return _figure_and_table(linkage_png(linkage), table)


def target_view(result: SynthesisResult) -> dict[str, Any]:
    """The keywords of :func:`~linkage_micp.plotting.draw_linkage`, ``save_figure`` and ``animate``
    that show ``result``'s target as its settings say it was scored.

    Timed: ``{"target": result.target}``. Free timing (``result.timing``, ``docs/timing.md``): the
    samples used as the target, each joined to the end effector at its matched angle, and the
    whole drawing (``result.target``) as the curve, closed as the run's ``closed`` option says:
    ``{"target": result.samples, "drawing": result.target, "timing": "free", "closed": ...}``.
    """
    if result.timing != "free":
        return {"target": result.target}
    return {"target": result.samples, "drawing": result.target, "timing": "free",
            "closed": result.settings.options.closed}


def result_png(result: SynthesisResult) -> bytes | None:
    """The best verified linkage against the target (``None`` when there is none), drawn with
    :func:`target_view`."""
    from .plotting import draw_linkage

    if result.linkage is None:
        return None
    error = result.verification.error
    return _png(draw_linkage(result.linkage, **target_view(result),
                             title=f"{len(result.linkage.nodes)} nodes, rms_rel {error.rms_rel:.2e}"))


def _number(value: float | None, form: str = ".3g") -> str:
    return "-" if value is None or not math.isfinite(value) else format(value, form)


def result_html(result: SynthesisResult) -> str:
    """The figure and a summary table: verdict, error, transmission angle, MICP bound and gap, times."""
    rows = [["verified linkage", "yes" if result.ok else ("infeasible" if result.infeasible else "none found")]]
    if result.ok:
        v = result.verification
        rows += [["nodes", str(len(result.linkage.nodes))],
                 ["rms_rel", _number(v.error.rms_rel, ".3e")],
                 ["sum_sq (user units)", _number(v.error.sum_sq, ".4g")],
                 ["min transmission angle", f"{math.degrees(v.transmission_angle):.1f} deg"]]
    rows += [["MICP rounds", str(len(result.rounds))],
             ["MICP bound", _number(result.bound, ".4g")],
             ["gap", _number(result.gap)],
             ["candidates", str(len(result.candidates))],
             ["time (s)", ", ".join(f"{k} {v:.1f}" for k, v in result.stage_times.items())]]
    return _figure_and_table(result_png(result), html_table(rows))


@dataclass(frozen=True)
class InlineAnimation:
    """An HTML/JavaScript animation (``FuncAnimation.to_jshtml``) that Jupyter shows inline."""

    html: str

    def _repr_html_(self) -> str:
        return self.html


def inline_animation(linkage: Linkage, target: ArrayLike | None = None, *, frames: int = 36, fps: int = 12,
                     title: str | None = None, dpi: float = 72, timing: str = "timed", closed: bool = True,
                     drawing: ArrayLike | None = None) -> InlineAnimation:
    """One crank cycle of ``linkage`` in ``frames`` frames as matplotlib's JavaScript animation;
    ``timing``, ``closed`` and ``drawing`` as in :func:`linkage_micp.plotting.animate` (under free
    timing the samples' matched angles are frames too)."""
    from matplotlib.animation import FuncAnimation

    from .plotting import _animation_scene

    if title is None and target is not None and timing == "timed":
        title = f"rms_rel {trajectory_error(linkage, target).rms_rel:.2e}"
    ax, draw, angles = _animation_scene(linkage, frames, target, title, labels=False, dpi=dpi, blit=False,
                                        timing=timing, closed=closed, drawing=drawing)
    draw(0)
    ax.figure.canvas.draw()   # lay the figure out once; the frames keep that layout
    ax.figure.set_layout_engine("none")
    animation = FuncAnimation(ax.figure, draw, frames=len(angles), interval=1000 / fps, blit=False, repeat=True)
    return InlineAnimation(animation.to_jshtml(fps=fps, default_mode="loop"))
