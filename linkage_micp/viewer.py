"""A self-contained HTML viewer of a linkage: the mechanism in SVG, animated over the crank cycle.

:func:`write_viewer` writes one HTML file that needs no server and no network: the mechanism drawn
with SVG, a play/pause button and a slider for the crank angle, the target samples and the traced
end-effector path, and tables of the pivots and rods. The kinematics is not written again in
JavaScript: the node positions of ``steps`` equal crank steps (:func:`linkage_micp.kinematics.simulate`)
are embedded as JSON, and the page shows, at slider angle ``t``, the precomputed pose at step
``t * steps / 360`` when that is a whole step, else the linear interpolation between the two
poses around it. The default ``steps = 720`` puts a pose on every half degree, so every half-degree
setting of the slider (its step is a tenth of a degree) is exactly ``simulate`` at that angle.

A node that does not assemble at a pose is left out of that pose (JSON ``null``) and hidden.
The SVG keeps the linkage's units: one ``scale(1,-1)`` group flips the y axis, so a joint's
``cx``, ``cy`` are its coordinates; each joint circle carries ``data-node`` (its id) and the end
effector's circle has the id ``end-effector``.
"""

from __future__ import annotations

import json
import math
from html import escape
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .display import html_table
from .errors import OptionsError
from .kinematics import simulate, trajectory_error
from .linkage import FIXED, Linkage
from .plotting import _bounds, _size, _target_points, _triangles

__all__ = ["VIEW_STEPS", "viewer_data", "viewer_html", "write_viewer"]

VIEW_STEPS = 720
"""Precomputed poses per crank cycle: one every half degree."""


def _points(array: np.ndarray) -> list[list[float] | None]:
    """Rows ``(x, y)`` as JSON lists, ``None`` where not assembled (NaN)."""
    return [[float(x), float(y)] if math.isfinite(x) and math.isfinite(y) else None for x, y in array]


def viewer_data(linkage: Linkage, target: ArrayLike | None = None, steps: int = VIEW_STEPS) -> dict:
    """What the page draws: structure, the poses of ``steps`` crank steps, target, view box and sizes."""
    if int(steps) != steps or steps < 2:
        raise OptionsError(f"viewer: steps must be an integer >= 2, got {steps!r}")
    points = _target_points(target)
    sim = simulate(linkage, int(steps))
    low, high = _bounds(linkage, sim, points)
    size = _size(low, high)
    return {
        "ids": list(linkage.ids),
        "end_effector": linkage.end_effector_index,
        "motor": linkage.motor_index,
        "fixed": [i for i, node in enumerate(linkage.nodes) if node.kind == FIXED],
        "centre": list(linkage.motor.center),
        "radius": linkage.motor.radius,
        "rods": [list(rod) for rod in linkage.rods],
        "plates": [list(tri) for tri in _triangles(linkage)],
        "steps": int(steps),
        "poses": [_points(pose) for pose in sim.positions],
        "target": None if points is None else _points(points),
        "box": [float(low[0]), float(low[1]), float(high[0]), float(high[1])],
        "unit": size / 100.0,
    }


def _rows(linkage: Linkage) -> tuple[list[list[str]], list[list[str]]]:
    """The pivot table (crank centre, fixed pivots) and the rod table (crank, every rod)."""
    centre = linkage.motor.center
    pivots = [["crank centre", f"{centre[0]:.6g}", f"{centre[1]:.6g}"]]
    pivots += [[node.id, f"{node.position[0]:.6g}", f"{node.position[1]:.6g}"]
               for node in linkage.nodes if node.kind == FIXED]
    ids = linkage.ids
    rods = [["crank", "crank centre", ids[linkage.motor_index], f"{linkage.motor.radius:.6g}"]]
    for child, node in enumerate(linkage.nodes):
        for parent, length in zip(node.parents or (), node.lengths or ()):
            rods.append(["rod", parent, ids[child], f"{length:.6g}"])
    return pivots, rods


def viewer_html(linkage: Linkage, target: ArrayLike | None = None, *, steps: int = VIEW_STEPS,
                title: str | None = None) -> str:
    """The viewer page of ``linkage`` (and ``target``) as one HTML document."""
    data = viewer_data(linkage, target, steps)
    pivots, rods = _rows(linkage)
    heading = title or "linkage"
    notes = [f"{len(linkage.nodes)} nodes, end effector {linkage.end_effector}"]
    sim = simulate(linkage, int(steps))
    if sim.failure is not None:
        notes.append(f"locks at t = {math.degrees(sim.failure.angle):.1f} deg (node {sim.failure.node})")
    if target is not None:
        notes.append(f"rms_rel {trajectory_error(linkage, target).rms_rel:.3e} against {len(data['target'])} "
                     "target samples")
    x0, y0, x1, y1 = data["box"]
    payload = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")
    return _PAGE.format(
        title=escape(heading),
        notes=escape("; ".join(notes)),
        viewbox=f"{x0!r} {-y1!r} {x1 - x0!r} {y1 - y0!r}",
        step=360 / int(steps),
        pivots=html_table(pivots, ("pivot", "x", "y")),
        rods=html_table(rods, ("link", "from", "to", "length")),
        data=payload,
        script=_SCRIPT,
    )


def write_viewer(linkage: Linkage, path: str | Path, target: ArrayLike | None = None, *,
                 steps: int = VIEW_STEPS, title: str | None = None) -> Path:
    """Write :func:`viewer_html`'s page to ``path``."""
    path = Path(path)
    path.write_text(viewer_html(linkage, target, steps=steps, title=title), encoding="utf-8")
    return path


_PAGE = """<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<title>{title}</title>
<style>
  body {{ font: 14px/1.4 system-ui, sans-serif; color: #2c3e50; margin: 1.5em; max-width: 1100px; }}
  h1 {{ font-size: 1.3em; margin: 0 0 .2em; }}
  .notes {{ color: #566573; margin: 0 0 1em; }}
  .main {{ display: flex; gap: 2em; flex-wrap: wrap; align-items: flex-start; }}
  svg {{ width: 640px; max-width: 100%; height: auto; border: 1px solid #d5d8dc; background: #fdfefe; }}
  .controls {{ display: flex; gap: .8em; align-items: center; margin: .6em 0; }}
  #angle {{ flex: 1; }}
  #readout {{ font-variant-numeric: tabular-nums; min-width: 17em; }}
  table {{ border-collapse: collapse; margin-bottom: 1em; }}
  th, td {{ border-bottom: 1px solid #d5d8dc; padding: .2em .7em; text-align: left; }}
  th {{ background: #f4f6f6; }}
  .rod {{ stroke: #2c3e50; stroke-linecap: round; }}
  .crank {{ stroke: #d35400; stroke-linecap: round; }}
  .plate {{ fill: #d6dbdf; }}
  .joint {{ fill: white; stroke: #2c3e50; }}
  #end-effector {{ fill: #1f6fb2; stroke: #2c3e50; }}
  .path {{ fill: none; stroke: #1f6fb2; opacity: .35; }}
  .traced {{ fill: none; stroke: #1f6fb2; }}
  .target {{ fill: white; stroke: #c0392b; }}
  .ground {{ fill: #eaeded; stroke: #5d6d7e; }}
  .crank-circle {{ fill: none; stroke: #d35400; opacity: .6; }}
</style>
</head>
<body>
<h1>{title}</h1>
<p class="notes">{notes}</p>
<div class="main">
<div>
<svg id="view" xmlns="http://www.w3.org/2000/svg" viewBox="{viewbox}">
  <g id="scene" transform="scale(1,-1)"></g>
</svg>
<div class="controls">
  <button id="play" type="button">Pause</button>
  <input id="angle" type="range" min="0" max="360" step="0.1" value="0" aria-label="crank angle (degrees)">
  <output id="readout" for="angle"></output>
</div>
<p class="notes">The slider sets the crank angle; poses are precomputed every {step:g} deg and interpolated between.</p>
</div>
<div>
<h2>Pivots</h2>
{pivots}
<h2>Links</h2>
{rods}
</div>
</div>
<script type="application/json" id="linkage-data">{data}</script>
<script>
{script}
</script>
</body>
</html>
"""

_SCRIPT = """
"use strict";
const data = JSON.parse(document.getElementById("linkage-data").textContent);
const SVG = "http://www.w3.org/2000/svg";
const scene = document.getElementById("scene");
const slider = document.getElementById("angle");
const readout = document.getElementById("readout");
const button = document.getElementById("play");
const u = data.unit;

function add(name, attrs) {
  const node = document.createElementNS(SVG, name);
  for (const [key, value] of Object.entries(attrs)) node.setAttribute(key, value);
  scene.appendChild(node);
  return node;
}
const list = (points) => points.filter((p) => p !== null).map((p) => p[0] + "," + p[1]).join(" ");

// the parts that never move
add("circle", {class: "crank-circle", cx: data.centre[0], cy: data.centre[1], r: data.radius,
               "stroke-width": 0.25 * u, "stroke-dasharray": 1.5 * u + " " + u});
for (const xy of [data.centre, ...data.fixed.map((i) => data.poses[0][i])]) {
  const [x, y] = xy;
  add("polygon", {class: "ground", "stroke-width": 0.25 * u,
                  points: [[x, y], [x - 2.5 * u, y - 4 * u], [x + 2.5 * u, y - 4 * u]].join(" ")});
}
const effectorPath = data.poses.map((pose) => pose[data.end_effector]);
add("polyline", {class: "path", points: list(effectorPath), "stroke-width": 0.5 * u});
const traced = add("polyline", {class: "traced", points: "", "stroke-width": 0.5 * u});
for (const p of data.target || []) {
  add("circle", {class: "target", cx: p[0], cy: p[1], r: 1.1 * u, "stroke-width": 0.3 * u});
}

// the moving parts
const plates = data.plates.map(() => add("polygon", {class: "plate"}));
const rods = data.rods.map(() => add("line", {class: "rod", "stroke-width": 0.9 * u}));
const crank = add("line", {class: "crank", "stroke-width": 1.0 * u});
add("circle", {class: "joint", cx: data.centre[0], cy: data.centre[1], r: 1.3 * u, "stroke-width": 0.35 * u});
const joints = data.ids.map((id, i) => add("circle", i === data.end_effector
  ? {id: "end-effector", "data-node": id, r: 1.6 * u, "stroke-width": 0.3 * u}
  : {class: "joint", "data-node": id, r: 1.3 * u, "stroke-width": 0.35 * u}));

// the pose at `degrees`: the precomputed step itself, or the interpolation between two steps
function poseAt(degrees) {
  const x = (((degrees % 360) + 360) % 360) * data.steps / 360;
  const i = Math.floor(x) % data.steps, f = x - Math.floor(x);
  const a = data.poses[i], b = data.poses[(i + 1) % data.steps];
  if (f === 0) return {pose: a, index: i};
  return {index: i, pose: a.map((p, k) => (p === null || b[k] === null) ? null
    : [p[0] + f * (b[k][0] - p[0]), p[1] + f * (b[k][1] - p[1])])};
}

function place(node, p, cx, cy) {
  node.style.display = p === null ? "none" : "";
  if (p !== null) { node.setAttribute(cx, p[0]); node.setAttribute(cy, p[1]); }
}

function show(degrees) {
  const {pose, index} = poseAt(degrees);
  data.plates.forEach((tri, k) => {
    const ok = tri.every((i) => pose[i] !== null);
    plates[k].style.display = ok ? "" : "none";
    if (ok) plates[k].setAttribute("points", list(tri.map((i) => pose[i])));
  });
  data.rods.forEach(([p, c], k) => {
    const ok = pose[p] !== null && pose[c] !== null;
    rods[k].style.display = ok ? "" : "none";
    if (ok) {
      rods[k].setAttribute("x1", pose[p][0]); rods[k].setAttribute("y1", pose[p][1]);
      rods[k].setAttribute("x2", pose[c][0]); rods[k].setAttribute("y2", pose[c][1]);
    }
  });
  crank.setAttribute("x1", data.centre[0]); crank.setAttribute("y1", data.centre[1]);
  place(crank, pose[data.motor], "x2", "y2");
  joints.forEach((joint, i) => place(joint, pose[i], "cx", "cy"));
  traced.setAttribute("points", list(effectorPath.slice(0, index + 1)));
  const e = pose[data.end_effector];
  readout.textContent = "t = " + degrees.toFixed(1) + "\\u00b0   end effector " +
    (e === null ? "not assembled" : "(" + e[0].toPrecision(6) + ", " + e[1].toPrecision(6) + ")");
}

let angle = 0, last = null, request = null;
function frame(now) {
  if (last !== null) angle = (angle + (now - last) * 0.06) % 360;  // one turn in 6 s
  last = now;
  slider.value = angle.toFixed(1);
  show(angle);
  request = requestAnimationFrame(frame);
}
function setPlaying(on) {
  if (request !== null) cancelAnimationFrame(request);
  last = null;
  request = on ? requestAnimationFrame(frame) : null;
  button.textContent = on ? "Pause" : "Play";
}
button.addEventListener("click", () => setPlaying(request === null));
slider.addEventListener("input", () => { setPlaying(false); angle = Number(slider.value); show(angle); });
show(0);
setPlaying(true);
"""
