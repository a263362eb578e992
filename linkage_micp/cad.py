"""CAD drawings of a linkage at one crank angle: DXF (through ``ezdxf``) and SVG.

The mechanism is drawn as it would be cut: every rod, and the crank, as a slotted link (a
stadium outline of a chosen width around the segment between its two joints) with a pin hole
(a circle) centred on each joint, at the pose :func:`linkage_micp.kinematics.simulate` gives at
crank angle ``t``. Coordinates are the linkage's own units (the drawing is unitless), so a
reader finds each joint centre exactly where the kinematics puts it. One layer per kind of part:

- ``GROUND_PIVOTS``: the crank centre and the fixed pivots (pin hole and ground triangle);
- ``CRANK``: the crank link, from the crank centre to the motor node;
- ``RODS``: every rod of the linkage (``Linkage.rods``);
- ``END_EFFECTOR_PATH``: the end effector's path over the dense cycle (``DENSE_STEPS`` angles), a
  closed polyline when the mechanism assembles over the whole cycle;
- ``ANNOTATIONS``: an aligned dimension per link giving its length, and the node ids.

Every pin hole and link carries the ids of its nodes: in DXF as XDATA of the application
``LINKAGE_MICP`` (``node, ID`` for a hole, ``crank_centre`` for the crank centre's, ``crank, ID``
for the crank, ``rod, PARENT, CHILD`` for a rod), in SVG as ``data-node`` (holes, absent on the
crank centre's) and ``data-link`` (links) attributes. The SVG flips its y axis
with one ``scale(1,-1)`` group so its coordinates are the linkage's too.

``ezdxf`` is imported only when a DXF is written (``pip install 'linkage_micp[cad]'``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any
from xml.sax.saxutils import quoteattr

import numpy as np

from .errors import DependencyError, OptionsError
from .kinematics import DENSE_STEPS, simulate
from .linkage import FIXED, Linkage

if TYPE_CHECKING:
    from ezdxf.layouts import Modelspace

__all__ = ["LAYERS", "APP_ID", "HOLE_RATIO", "CadDrawing", "cad_drawing", "export_dxf", "export_svg", "svg_document",
           "Hole", "Slot", "Polyline", "Dimension", "Label"]

APP_ID = "LINKAGE_MICP"
"""The DXF application id of the XDATA naming each part's nodes."""

GROUND, CRANK, RODS, PATH, ANNOTATIONS = "GROUND_PIVOTS", "CRANK", "RODS", "END_EFFECTOR_PATH", "ANNOTATIONS"

LAYERS: dict[str, tuple[int, str]] = {
    GROUND: (8, "#5d6d7e"),
    CRANK: (30, "#d35400"),
    RODS: (5, "#2c3e50"),
    PATH: (3, "#1f6fb2"),
    ANNOTATIONS: (7, "#566573"),
}
"""Each layer's DXF colour (AutoCAD colour index) and SVG colour."""

HOLE_RATIO = 0.5
"""Pin-hole diameter as a fraction of the link width."""

DEFAULT_WIDTH_RATIO = 0.25
"""Default link width as a fraction of the shortest link (rod or crank)."""


def _num(value: float) -> str:
    """A coordinate as text that reads back to the same float."""
    return repr(float(value))


def _xy(point: np.ndarray) -> str:
    return f"{_num(point[0])},{_num(point[1])}"


# -- parts: each one states itself in DXF and in SVG ------------------------------------------
@dataclass(frozen=True)
class Hole:
    """A pin hole centred on a joint; ``node`` is the node id, ``None`` for the crank centre."""

    layer: str
    centre: np.ndarray
    radius: float
    node: str | None

    def to_dxf(self, msp: Modelspace) -> None:
        circle = msp.add_circle(tuple(self.centre), self.radius, dxfattribs={"layer": self.layer})
        circle.set_xdata(APP_ID, [(1000, "crank_centre")] if self.node is None else [(1000, "node"), (1000, self.node)])

    def to_svg(self) -> str:
        tag = 'data-crank-centre="1"' if self.node is None else f"data-node={quoteattr(self.node)}"
        return (f'<circle class="hole" cx="{_num(self.centre[0])}" cy="{_num(self.centre[1])}" '
                f'r="{_num(self.radius)}" {tag}/>')


@dataclass(frozen=True)
class Slot:
    """A slotted link: the stadium of half-width ``width / 2`` around the segment ``start``-``end``;
    ``tags`` are ``("crank", MOTOR_ID)`` or ``("rod", PARENT_ID, CHILD_ID)``."""

    layer: str
    start: np.ndarray
    end: np.ndarray
    width: float
    tags: tuple[str, ...]

    def corners(self) -> np.ndarray:
        """The outline's four tangent points, counter-clockwise: each straight side, then a half circle."""
        u = (self.end - self.start) / np.hypot(*(self.end - self.start))
        n = 0.5 * self.width * np.array([-u[1], u[0]])
        return np.array([self.start - n, self.end - n, self.end + n, self.start + n])

    def to_dxf(self, msp: Modelspace) -> None:
        # bulge 1: the segment from that vertex to the next is a counter-clockwise half circle
        points = [(*p, bulge) for p, bulge in zip(self.corners(), (0.0, 1.0, 0.0, 1.0))]
        outline = msp.add_lwpolyline(points, format="xyb", close=True, dxfattribs={"layer": self.layer})
        outline.set_xdata(APP_ID, [(1000, tag) for tag in self.tags])

    def to_svg(self) -> str:
        a, b, c, d = self.corners()
        r = _num(0.5 * self.width)
        arc = f"A{r},{r} 0 0 1"
        return (f'<path class="link" d="M{_xy(a)} L{_xy(b)} {arc} {_xy(c)} L{_xy(d)} {arc} {_xy(a)} Z" '
                f'data-link={quoteattr(" ".join(self.tags))}/>')


@dataclass(frozen=True)
class Polyline:
    """An open or closed polyline (the end-effector path, a ground triangle)."""

    layer: str
    points: np.ndarray
    closed: bool

    def to_dxf(self, msp: Modelspace) -> None:
        msp.add_lwpolyline([tuple(p) for p in self.points], format="xy", close=self.closed,
                           dxfattribs={"layer": self.layer})

    def to_svg(self) -> str:
        element = "polygon" if self.closed else "polyline"
        return f'<{element} points="{" ".join(_xy(p) for p in self.points)}"/>'


def _upright(direction: np.ndarray) -> float:
    """The angle (degrees) of ``direction``, turned by half a turn if needed so text reads upright."""
    angle = math.degrees(math.atan2(direction[1], direction[0]))
    return angle - 180.0 if angle > 90.0 else angle + 180.0 if angle <= -90.0 else angle


@dataclass(frozen=True)
class Dimension:
    """The aligned dimension of one link's length, its line ``offset`` to the left of ``start``-``end``
    (listed left to right, so the text reads upright)."""

    layer: str
    start: np.ndarray
    end: np.ndarray
    offset: float
    text_height: float

    @property
    def length(self) -> float:
        return float(np.hypot(*(self.end - self.start)))

    def to_dxf(self, msp: Modelspace) -> None:
        h = self.text_height
        override = {"dimtxt": h, "dimasz": 0.7 * h, "dimexo": 0.5 * h, "dimexe": 0.4 * h, "dimgap": 0.3 * h,
                    "dimdec": 3, "dimlfac": 1.0, "dimclrd": LAYERS[self.layer][0], "dimclre": LAYERS[self.layer][0]}
        msp.add_aligned_dim(p1=tuple(self.start), p2=tuple(self.end), distance=self.offset, override=override,
                            dxfattribs={"layer": self.layer}).render()

    def to_svg(self) -> str:
        u = (self.end - self.start) / self.length
        shift = self.offset * np.array([-u[1], u[0]])
        a, b = self.start + shift, self.end + shift
        mid = 0.5 * (a + b) + 0.4 * self.text_height * shift / abs(self.offset)
        lines = "".join(f'<line x1="{_num(p[0])}" y1="{_num(p[1])}" x2="{_num(q[0])}" y2="{_num(q[1])}"/>'
                        for p, q in ((self.start, a), (self.end, b), (a, b)))
        return f'<g class="dimension">{lines}{_svg_text(mid, f"{self.length:.3f}", self.text_height, _upright(u))}</g>'


@dataclass(frozen=True)
class Label:
    """A node id written next to its joint."""

    layer: str
    position: np.ndarray
    text: str
    height: float

    def to_dxf(self, msp: Modelspace) -> None:
        msp.add_text(self.text, height=self.height, dxfattribs={"layer": self.layer, "insert": tuple(self.position)})

    def to_svg(self) -> str:
        return _svg_text(self.position, self.text, self.height, 0.0)


def _svg_text(position: np.ndarray, text: str, height: float, angle: float) -> str:
    """Upright text at ``position`` (inside the y-flipped group), turned ``angle`` degrees counter-clockwise."""
    from xml.sax.saxutils import escape

    return (f'<text transform="translate({_num(position[0])} {_num(position[1])}) scale(1 -1) rotate({-angle:.6g})" '
            f'font-size="{_num(height)}" text-anchor="middle" stroke="none" fill="currentColor">{escape(text)}</text>')


# -- the drawing ------------------------------------------------------------------------------
@dataclass(frozen=True)
class CadDrawing:
    """The parts of a linkage's drawing at crank angle ``t`` and the box that holds them."""

    linkage: Linkage
    t: float
    rod_width: float
    parts: tuple[Hole | Slot | Polyline | Dimension | Label, ...]
    low: np.ndarray
    high: np.ndarray


def _path_parts(linkage: Linkage) -> list[Polyline]:
    """The end-effector path over the dense cycle: one closed polyline, or one per assembled run."""
    path = simulate(linkage, DENSE_STEPS).end_effector_path
    placed = np.all(np.isfinite(path), axis=1)
    if placed.all():
        return [Polyline(PATH, path, closed=True)]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], placed.astype(int), [0]])))
    return [Polyline(PATH, path[a:b], closed=False) for a, b in zip(edges[::2], edges[1::2]) if b - a > 1]


def _ground_triangle(xy: np.ndarray, size: float) -> Polyline:
    """The ground symbol under a pivot: a triangle standing below it."""
    return Polyline(GROUND, xy + size * np.array([[0.0, 0.0], [-1.0, -1.7], [1.0, -1.7]]), closed=True)


def _link_parts(layer: str, a: np.ndarray, b: np.ndarray, nodes: tuple[str | None, str], width: float
                ) -> list[Hole | Slot | Dimension]:
    """One slotted link from ``a`` to ``b`` (the crank when ``nodes[0]`` is ``None``, the crank
    centre): its outline, a pin hole at each end, its dimension."""
    hole = 0.5 * HOLE_RATIO * width
    tags = ("crank", nodes[1]) if nodes[0] is None else ("rod", *nodes)
    return [Slot(layer, a, b, width, tags), Hole(layer, a, hole, nodes[0]), Hole(layer, b, hole, nodes[1]),
            Dimension(ANNOTATIONS, *((a, b) if a[0] <= b[0] else (b, a)), 1.2 * width, 0.6 * width)]


def _shortest_link(linkage: Linkage) -> float:
    return min([linkage.motor.radius, *(length for node in linkage.nodes for length in node.lengths or ())])


def cad_drawing(linkage: Linkage, t: float = 0.0, rod_width: float | None = None) -> CadDrawing:
    """The parts of ``linkage``'s CAD drawing at crank angle ``t`` (radians).

    ``rod_width`` is the links' width in the linkage's units (default a quarter of the shortest
    link); pin holes are ``HOLE_RATIO`` of it across.
    """
    width = DEFAULT_WIDTH_RATIO * _shortest_link(linkage) if rod_width is None else rod_width
    if not (isinstance(width, (int, float)) and math.isfinite(width) and width > 0):
        raise OptionsError(f"rod_width must be a positive number in the linkage's units, got {rod_width!r}")
    sim = simulate(linkage, [t])
    if sim.failure is not None:
        raise OptionsError(f"the linkage does not assemble at t = {t:.6g} rad ({math.degrees(t):.2f} deg): node "
                           f"{sim.failure.node!r} cannot be placed; draw it at another crank angle")
    pose = sim.positions[0]
    centre = np.asarray(linkage.motor.center, dtype=float)
    ids = linkage.ids
    parts: list[Any] = _path_parts(linkage)
    for xy, node in [(centre, None), *((pose[i], n.id) for i, n in enumerate(linkage.nodes) if n.kind == FIXED)]:
        parts += [_ground_triangle(xy, width), Hole(GROUND, xy, 0.5 * HOLE_RATIO * width, node)]
    parts += _link_parts(CRANK, centre, pose[linkage.motor_index], (None, ids[linkage.motor_index]), float(width))
    for parent, child in linkage.rods:
        parts += _link_parts(RODS, pose[parent], pose[child], (ids[parent], ids[child]), float(width))
    parts += [Label(ANNOTATIONS, pose[i] + 0.7 * width, node_id, 0.6 * width) for i, node_id in enumerate(ids)]
    corners = np.vstack([pose, centre, *(p.points for p in parts if isinstance(p, Polyline))])
    return CadDrawing(linkage, float(t), float(width), tuple(parts),
                      corners.min(axis=0) - 2.5 * width, corners.max(axis=0) + 2.5 * width)


# -- writers ----------------------------------------------------------------------------------
def export_dxf(linkage: Linkage, path: str | Path, t: float = 0.0, rod_width: float | None = None) -> Path:
    """Write ``linkage``'s drawing at crank angle ``t`` (see :func:`cad_drawing`) as a DXF (R2010) file."""
    try:
        import ezdxf
    except ImportError:
        raise DependencyError("DXF export needs ezdxf: pip install 'linkage_micp[cad]' (or pip install ezdxf), "
                              "or export SVG instead") from None
    drawing = cad_drawing(linkage, t, rod_width)
    doc = ezdxf.new("R2010", setup=True)
    doc.units = ezdxf.units.InsertUnits.Unitless
    doc.appids.add(APP_ID)
    for name, (colour, _) in LAYERS.items():
        doc.layers.add(name, color=colour)
    msp = doc.modelspace()
    for part in drawing.parts:
        part.to_dxf(msp)
    path = Path(path)
    doc.saveas(path)
    return path


def svg_document(drawing: CadDrawing) -> str:
    """The SVG text of ``drawing``: one group (an Inkscape layer) per layer, in the linkage's units."""
    (x0, y0), (x1, y1) = drawing.low, drawing.high
    stroke = drawing.rod_width / 15
    groups = []
    for name, (_, colour) in LAYERS.items():
        body = "\n    ".join(p.to_svg() for p in drawing.parts if p.layer == name)
        groups.append(f'  <g id="{name}" class="layer" inkscape:groupmode="layer" inkscape:label="{name}" '
                      f'fill="none" stroke="{colour}" color="{colour}" stroke-width="{_num(stroke)}">'
                      f'\n    {body}\n  </g>')
    body = "\n".join(groups)
    return (f'<svg xmlns="http://www.w3.org/2000/svg" xmlns:inkscape="http://www.inkscape.org/namespaces/inkscape" '
            f'viewBox="{_num(x0)} {_num(-y1)} {_num(x1 - x0)} {_num(y1 - y0)}" data-t="{_num(drawing.t)}">\n'
            f"<title>linkage at crank angle {math.degrees(drawing.t):.6g} deg (linkage units)</title>\n"
            f'<g transform="scale(1,-1)">\n{body}\n</g>\n</svg>\n')


def export_svg(linkage: Linkage, path: str | Path, t: float = 0.0, rod_width: float | None = None) -> Path:
    """Write ``linkage``'s drawing at crank angle ``t`` (see :func:`cad_drawing`) as an SVG file."""
    path = Path(path)
    path.write_text(svg_document(cad_drawing(linkage, t, rod_width)))
    return path
