"""Design constraints on gallery targets (the paper's Fig. 8): no constraint, a fixed crank
centre, a bounded region, a forbidden region.

For each target (``benchmarks/targets/gallery.json``: ``K``, ``S``) four syntheses
(:func:`linkage_micp.synthesis.synthesize`, HiGHS, ``--time`` seconds each) are run:

- ``none``: no constraint;
- ``fixed centre``: :class:`~linkage_micp.constraints.FixedCentre` at a point half the target's
  larger side ``s`` below the target's bounding box, on its vertical centre line;
- ``bounded region``: :class:`~linkage_micp.constraints.BoundedRegion`, the box ``3 s`` wide
  centred on the target, from the target's top edge down to ``1.5 s`` below its bottom edge
  (every node but the end effector, and the crank centre, must stay in it);
- ``forbidden region``: :class:`~linkage_micp.constraints.ForbiddenRegion`, a square of side
  ``0.5 s`` centred where the unconstrained answer put its crank centre (an obstacle there; right
  of the target's box when the unconstrained run returned nothing), that no node (end effector
  included) and not the crank centre may enter.

The geometry is stated relative to the target's bounding box (and the unconstrained answer) so the
same rule serves every target; the JSON records every polygon and point. Each answer is scored by :func:`linkage_micp.verify.verify` (``result.ok``,
``result.verification``) and checked again here, independently of the library's own check:
the crank centre's distance to the fixed point, and every node's path over ``DENSE_STEPS``
crank angles (:func:`linkage_micp.kinematics.simulate`) against the polygon's half-planes
(inside the bounded region for every node but the end effector; outside the forbidden region
for every node). The unconstrained answer is checked against every case's constraint too, to
show whether the constraint changes anything.

Usage::

    python benchmarks/constraints_gallery.py --quick           # four_bar, 60 s per case (~3 min)
    python benchmarks/constraints_gallery.py                   # four_bar, ellipse, teardrop (~10 min)
    python benchmarks/constraints_gallery.py --quick --render  # redraw figure and table from the JSON
    python benchmarks/constraints_gallery.py --workers 2       # two cases at a time

``--workers N`` / ``--scheduler ADDR`` run every target's unconstrained case, then every
constrained case, as independent tasks (``_common.run_tasks``); each synthesis's ``--time`` is
its own wall clock, so beside another run it gets half the machine.

Writes ``benchmarks/results/constraints_gallery/<variant>.{md,json,png}`` and every answer as a
``linkage-micp/1`` JSON under ``benchmarks/results/constraints_gallery/linkages/<variant>/``
(``<target>_<case>.json``; when no verified linkage is returned, the best rejected candidate as
``<target>_<case>_rejected.json``, drawn in the figure with its rejection).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from _common import (BENCH, GalleryTarget, add_runner_arguments, command, figure_path, finish_machine,  # noqa: E402
                     fmt, gallery, linkage_dir, machine, machine_line, relative, result_paths, run_tasks, table, timed,
                     variant, write_results)
from linkage_micp.constraints import BoundedRegion, DesignConstraint, FixedCentre, ForbiddenRegion  # noqa: E402
from linkage_micp.kinematics import DENSE_STEPS, simulate  # noqa: E402
from linkage_micp.linkage import Linkage  # noqa: E402
from linkage_micp.plotting import draw_linkage  # noqa: E402
from linkage_micp.synthesis import synthesize  # noqa: E402

STEM = "constraints_gallery"
QUICK = ("four_bar",)
FULL = ("four_bar", "ellipse", "teardrop")
CASES = ("none", "fixed centre", "bounded region", "forbidden region")
PASS_TOLERANCE = 1e-6
"""A check passes when its violation (user units) is at most this fraction of the target's side."""

_REGION, _FORBID, _NODES = "#27ae60", "#c0392b", "#95a5a6"


# -- the constraints of each case -------------------------------------------------------------
def side_of(g: GalleryTarget) -> float:
    """The larger side of the target's bounding box (user units), the scale of every check."""
    return float(np.max(np.ptp(g.points, axis=0)))


def _box(x0: float, y0: float, x1: float, y1: float) -> list[list[float]]:
    """Counter-clockwise corners of an axis-aligned box."""
    return [[float(x), float(y)] for x, y in ((x0, y0), (x1, y0), (x1, y1), (x0, y1))]


def case_specs(g: GalleryTarget, base: Linkage | None) -> dict[str, dict[str, Any]]:
    """JSON-ready description of every constrained case, placed relative to the target's box and
    to ``base``, the unconstrained answer (None when there is none)."""
    lo, hi = g.points.min(axis=0), g.points.max(axis=0)
    cx, s = float(lo[0] + hi[0]) / 2, side_of(g)
    if base is None:
        x, y = float(hi[0] + 0.3 * s), float(lo[1] + hi[1]) / 2
    else:
        x, y = (float(v) for v in base.motor.center)
    forbid = _box(x - 0.25 * s, y - 0.25 * s, x + 0.25 * s, y + 0.25 * s)
    return {"fixed centre": {"kind": "FixedCentre", "point": [cx, float(lo[1] - 0.5 * s)]},
            "bounded region": {"kind": "BoundedRegion",
                               "polygon": _box(cx - 1.5 * s, lo[1] - 1.5 * s, cx + 1.5 * s, hi[1])},
            "forbidden region": {"kind": "ForbiddenRegion", "polygon": forbid}}


def build(spec: dict[str, Any] | None) -> list[DesignConstraint]:
    """The library's constraint objects of one case's description."""
    if spec is None:
        return []
    if spec["kind"] == "FixedCentre":
        return [FixedCentre(*spec["point"])]
    return [{"BoundedRegion": BoundedRegion, "ForbiddenRegion": ForbiddenRegion}[spec["kind"]](spec["polygon"])]


def describe(spec: dict[str, Any] | None) -> str:
    """One table cell naming a case's constraint and its geometry."""
    if spec is None:
        return "-"
    if spec["kind"] == "FixedCentre":
        return "centre at ({:.3g}, {:.3g})".format(*spec["point"])
    xs, ys = zip(*spec["polygon"])
    return f"{spec['kind']} x [{min(xs):.3g}, {max(xs):.3g}], y [{min(ys):.3g}, {max(ys):.3g}]"


# -- the independent checks -------------------------------------------------------------------
def excess(points: np.ndarray, polygon: list[list[float]]) -> np.ndarray:
    """``max_e (n_e . p - b_e)`` per point of a convex counter-clockwise polygon: > 0 outside,
    <= 0 inside (minus the distance to the nearest edge's line)."""
    v = np.asarray(polygon, dtype=float)
    edges = np.roll(v, -1, axis=0) - v
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1) / np.linalg.norm(edges, axis=1)[:, None]
    return (points @ normals.T - np.einsum("ek,ek->e", normals, v)).max(axis=1)


def constraint_check(linkage: Linkage, spec: dict[str, Any] | None, side: float) -> dict[str, Any] | None:
    """How far ``linkage`` is from satisfying ``spec`` over the dense cycle (user units), and
    whether that is within ``PASS_TOLERANCE * side``."""
    if spec is None:
        return None
    centre = np.asarray(linkage.motor.center, dtype=float)
    if spec["kind"] == "FixedCentre":
        off = float(np.linalg.norm(centre - np.asarray(spec["point"])))
        return {"what": "centre offset", "value": off, "positions": int(off > PASS_TOLERANCE * side),
                "passes": off <= PASS_TOLERANCE * side}
    sim = simulate(linkage, DENSE_STEPS)
    inside = spec["kind"] == "BoundedRegion"
    keep = [i for i in range(len(linkage.nodes)) if not (inside and i == linkage.end_effector_index)]
    points = np.vstack([sim.positions[:, keep].reshape(-1, 2), centre[None]])
    points = points[np.all(np.isfinite(points), axis=1)]
    signed = excess(points, spec["polygon"]) * (1 if inside else -1)
    worst = float(signed.max())
    return {"what": "max outside region" if inside else "max depth inside forbidden", "value": worst,
            "positions": int((signed > PASS_TOLERANCE * side).sum()), "of": len(points),
            "passes": worst <= PASS_TOLERANCE * side and sim.assembles}


# -- the runs ---------------------------------------------------------------------------------
def save_linkage(linkage: Linkage, name: str, target: str, case: str, suffix: str = "") -> str:
    """Write one linkage under ``results/constraints_gallery/linkages/<name>/``; path relative to
    ``benchmarks/``."""
    path = linkage_dir(STEM, name) / f"{target}_{case.replace(' ', '_')}{suffix}.json"
    linkage.save(path)
    return relative(path)


def run_case(g: GalleryTarget, case: str, spec: dict[str, Any] | None, args: argparse.Namespace,
             name: str) -> dict[str, Any]:
    """One synthesis with the case's constraint, its verdict and the independent check."""
    load = [round(v, 2) for v in os.getloadavg()]
    result, wall = timed(synthesize, g.points, max_nodes=g.K, pieces=g.S, time_limit=args.time,
                         seed=args.seed, constraints=build(spec))
    side = side_of(g)
    row: dict[str, Any] = {"target": g.name, "K": g.K, "S": g.S, "T": g.T, "case": case, "spec": spec,
                           "ok": result.ok, "wall": wall, "load_at_start": load,
                           "rounds": [f"{r.status} {r.wall_time:.1f} s" for r in result.rounds],
                           "stage_times": result.stage_times, "log": result.log}
    if result.ok:
        v = result.verification
        row.update(linkage=save_linkage(result.linkage, name, g.name, case), nodes=len(result.linkage.nodes),
                   rms_rel=v.error.rms_rel, valid=v.valid, reasons=list(v.reasons),
                   check=constraint_check(result.linkage, spec, side))
        return row
    rejected = min(result.candidates, default=None, key=lambda c: (
        0.0 if spec is None else constraint_check(c.linkage, spec, side)["value"], c.verification.error.rms_rel))
    row.update(linkage=None, nodes=None, rms_rel=None, valid=False, check=None)
    if rejected is not None:
        row["rejected"] = {"linkage": save_linkage(rejected.linkage, name, g.name, case, "_rejected"),
                           "source": rejected.source, "nodes": rejected.nodes,
                           "rms_rel": rejected.verification.error.rms_rel,
                           "reasons": list(rejected.verification.reasons),
                           "check": constraint_check(rejected.linkage, spec, side)}
    return row


def constrained_case(g: GalleryTarget, case: str, spec: dict[str, Any], base: Linkage | None,
                     args: argparse.Namespace, name: str) -> dict[str, Any]:
    """One constrained case of one target (:func:`run_case`), with ``base``, the unconstrained
    answer, checked against its constraint too."""
    row = run_case(g, case, spec, args, name)
    row["unconstrained_check"] = None if base is None else constraint_check(base, spec, side_of(g))
    return row


def run_targets(targets: list[GalleryTarget], args: argparse.Namespace, name: str) -> list[dict[str, Any]]:
    """Every case of every target, target by target: the unconstrained runs first (as tasks; the
    forbidden square is put where each one's crank centre is), then every constrained run (as
    tasks) with its target's unconstrained answer checked against its constraint too."""
    plain = run_tasks(args, run_case, {f"{g.name} none": (g, "none", None, args, name) for g in targets}, describe=progress)
    bases = {r["target"]: None if r["linkage"] is None else Linkage.load(BENCH / r["linkage"]) for r in plain}
    tasks = {f"{g.name} {case}": (g, case, spec, bases[g.name], args, name)
             for g in targets for case, spec in case_specs(g, bases[g.name]).items()}
    constrained = run_tasks(args, constrained_case, tasks, describe=progress)
    return [row for r in plain for row in (r, *(c for c in constrained if c["target"] == r["target"]))]


def progress(r: dict[str, Any]) -> str:
    """One finished case on one line."""
    return (f"ok {r['ok']!s:<5} nodes {fmt(r['nodes']):>2} rms_rel {fmt(r['rms_rel']):>9} "
            f"check {check_cell(r['check'])} {r['wall']:5.1f} s load {r['load_at_start']}")


# -- the figure -------------------------------------------------------------------------------
def draw_node_paths(ax, linkage: Linkage) -> None:
    """Every node's path over ``DENSE_STEPS`` crank angles, thin (the end effector's is drawn by
    :func:`draw_linkage`)."""
    sim = simulate(linkage, DENSE_STEPS)
    for i, node in enumerate(linkage.nodes):
        if i != linkage.end_effector_index and node.kind == "movable":
            ax.plot(*sim.positions[:, i].T, color=_NODES, linewidth=0.9, zorder=1.5)


def draw_spec(ax, spec: dict[str, Any] | None) -> list[np.ndarray]:
    """The constraint of a case: the fixed point as a cross-hair, the bounded region shaded, the
    forbidden region hatched; returns the points the axes must show."""
    from matplotlib.patches import Polygon

    if spec is None:
        return []
    if spec["kind"] == "FixedCentre":
        ax.plot(*spec["point"], marker="+", markersize=16, markeredgewidth=2.0, color=_FORBID, zorder=7)
        ax.plot(*spec["point"], marker="o", markersize=11, fillstyle="none", markeredgewidth=1.4,
                color=_FORBID, zorder=7)
        return [np.atleast_2d(spec["point"])]
    poly = np.asarray(spec["polygon"])
    if spec["kind"] == "BoundedRegion":
        ax.add_patch(Polygon(poly, closed=True, facecolor=_REGION, alpha=0.12, edgecolor=_REGION,
                             linewidth=1.6, zorder=0.5))
    else:
        ax.add_patch(Polygon(poly, closed=True, facecolor="none", edgecolor=_FORBID, hatch="////",
                             linewidth=1.6, zorder=0.5))
    return [poly]


def fit_limits(ax, extra: list[np.ndarray]) -> None:
    """Widen the axes' limits (set by :func:`draw_linkage`) to show ``extra`` points too, square."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    pts = np.vstack([[[x0, y0], [x1, y1]], *extra])
    low, high = pts.min(axis=0), pts.max(axis=0)
    centre, half = (low + high) / 2, 0.54 * float(np.max(high - low))
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)


def panel(ax, row: dict[str, Any], points: np.ndarray) -> None:
    """One case of one target: linkage at crank angle 0, every node's path, target, constraint."""
    head = f"{row['target']}: {row['case']}"
    shown = row if row["linkage"] is not None else row.get("rejected")
    if shown is None:
        ax.scatter(*points.T, s=12, color=_FORBID)
        ax.set_aspect("equal")
        title = f"{head}\nno linkage at all"
    else:
        linkage = Linkage.load(BENCH / shown["linkage"])
        check = shown["check"]
        verdict = "" if check is None else (" check ok" if check["passes"] else " CHECK FAILS")
        if row["linkage"] is None:
            title = f"{head}\nNO VERIFIED LINKAGE; best rejected: {shown['nodes']} nodes, rms_rel {fmt(shown['rms_rel'])}"
        else:
            title = f"{head}\n{row['nodes']} nodes, rms_rel {fmt(row['rms_rel'])}{verdict}"
        draw_linkage(linkage, ax=ax, target=points, labels=False, path_steps=DENSE_STEPS)
        draw_node_paths(ax, linkage)
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    fit_limits(ax, draw_spec(ax, row["spec"]))
    ax.set_title(title, fontsize=8.5, color="black" if row["linkage"] is not None else _FORBID)


def figure(data: dict[str, Any], png) -> None:
    """Rows: targets; columns: cases."""
    targets = list(dict.fromkeys(r["target"] for r in data["rows"]))
    points = {g.name: g.points for g in gallery(targets)}
    fig, axes = plt.subplots(len(targets), len(CASES), figsize=(4.2 * len(CASES), 4.8 * len(targets)),
                             squeeze=False)
    for r in data["rows"]:
        panel(axes[targets.index(r["target"]), CASES.index(r["case"])], r, points[r["target"]])
    m = data["machine"]
    fig.suptitle(f"Design constraints (Fig. 8): {data['time']:g} s per synthesis, HiGHS, seed {data['seed']} "
                 f"({m['nproc']} cores, load {m['load_at_start']})\nopen red circles: target samples; blue: "
                 "end-effector path; grey: other nodes' paths; green: bounded region; hatched: forbidden "
                 "region; red cross-hair: fixed centre", fontsize=9.5)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.55 / fig.get_figheight()))
    fig.savefig(png, dpi=100)
    plt.close(fig)
    print(f"wrote {png.relative_to(BENCH.parent)}")


# -- the table --------------------------------------------------------------------------------
def check_cell(check: dict[str, Any] | None) -> str:
    """``ok``/``FAILS`` with the violation (user units) and, for paths, how many positions."""
    if check is None:
        return "-"
    where = f", {check['positions']} of {check['of']} positions" if "of" in check and check["positions"] else ""
    return f"{'ok' if check['passes'] else 'FAILS'} ({check['what']} {check['value']:.3g}{where})"


def markdown(data: dict[str, Any]) -> list[str]:
    rows = data["rows"]
    lines = [f"### Design constraints (Fig. 8; {data['time']:g} s per synthesis, HiGHS, seed {data['seed']})", "",
             machine_line(data["machine"]), "", f"Command: `{data['command']}`", "",
             f"Figure: `{figure_path(STEM, data['variant']).name}`", ""]
    lines += table(["target", "case", "constraint", "nodes", "rms_rel", "valid", "check (dense)",
                    "unconstrained answer against it", "wall (s)", "load (1 min) at start", "MICP rounds"],
                   [[r["target"], r["case"], describe(r["spec"]), r["nodes"], r["rms_rel"],
                     r["valid"], check_cell(r["check"]), check_cell(r.get("unconstrained_check")),
                     r["wall"], r["load_at_start"][0], "; ".join(r["rounds"]) or "not run"] for r in rows])
    failed = [r for r in rows if not r["ok"]]
    lines += ["", "Notes:", "",
              "- Every case is `synthesize(target, max_nodes=K, pieces=S, solver=\"highs\", time_limit=TIME, "
              "constraints=[...])`; valid = `result.ok` and `result.verification.valid` (dense re-simulation, "
              "transmission angle, and the library's own check of the constraints).",
              f"- check (dense): this script's own check over {DENSE_STEPS} crank angles: the crank centre's "
              "distance to the fixed point; the largest distance outside the bounded region of any node but the "
              "end effector (and the crank centre); the largest depth inside the forbidden region of any node. "
              f"ok = at most {PASS_TOLERANCE:g} times the target's larger side (user units).",
              "- unconstrained answer against it: the same check on the `none` case's answer (FAILS = the "
              "constraint rules out the unconstrained answer)."]
    for r in failed:
        rej = r.get("rejected")
        lines.append(f"- {r['target']} / {r['case']}: no verified linkage." + (
            "" if rej is None else f" Best rejected candidate ({rej['source']}, {rej['nodes']} nodes, rms_rel "
                                   f"{fmt(rej['rms_rel'])}): " + "; ".join(rej["reasons"])))
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"target {', '.join(QUICK)} only")
    ap.add_argument("--time", type=float, default=60.0, help="seconds per synthesis (default 60)")
    ap.add_argument("--targets", nargs="+", help=f"gallery names (default {' '.join(FULL)})")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--render", action="store_true", help="no runs: redraw figure and table from the JSON")
    add_runner_arguments(ap, default=1)   # serial unless asked
    args = ap.parse_args()
    name = variant(args.quick, args.time, 60.0, args.targets)
    raw = result_paths(STEM, name)[1]
    png = figure_path(STEM, name)
    if args.render:
        data = json.loads(raw.read_text())
        write_results(STEM, name, markdown(data), data)
        figure(data, png)
        return
    for stale in linkage_dir(STEM, name).glob("*.json"):  # a case may now return nothing
        stale.unlink()
    info = machine()
    rows = run_targets(gallery(args.targets or (QUICK if args.quick else FULL)), args, name)
    data = {"machine": finish_machine(info), "command": command("constraints_gallery.py", sys.argv[1:]),
            "variant": name, "time": args.time, "seed": args.seed, "rows": rows}
    write_results(STEM, name, markdown(data), data)
    figure(data, png)


if __name__ == "__main__":
    main()
