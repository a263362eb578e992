"""MICP time against K, log S and T on gallery targets (the paper's Fig. 5), HiGHS and SCIP.

One-factor-at-a-time sweeps around a base point ``(K, S, T) = (5, 9, 10)``: K in {4, 5, 6, 7},
S in {3, 5, 9, 17}, T in {6, 8, 10, 14, 20}, each solved by HiGHS and by SCIP. Every MICP is
started from the incumbent engine's best verified linkage for that ``(K, T)`` and built the way
:func:`linkage_micp.synthesis.synthesize` builds it:

1. the target is the gallery curve at ``T`` samples, re-generated from its generator in
   ``make_gallery.py`` (crank-timed curves: the generating mechanism simulated at ``T`` crank
   angles; analytic curves: ``T`` equal steps of their parameter, or of arc length through
   :func:`linkage_micp.target.resample_arc_length` for the ``arc_length`` ones), so the curve
   keeps its timing and, for mechanisms, stays exactly traceable (checked: at the gallery's own
   ``T`` it equals the CSV);
2. ``synthesize(points, max_nodes=K, micp=False, time_limit=--incumbent-time)`` gives the
   incumbent (cached per ``(target, K, T)``);
3. the options are sized from it by the pipeline's own sizing (``synthesis.size_micp_options``:
   box, minimum length and sectors such that the incumbent is feasible; log SOS for HiGHS, native
   SOS for SCIP, tangent-cut squares), then ``build_model``, ``set_start``, ``solve`` (with the
   start, ``mip_gap`` 1e-4, the solver's default threads), ``extract_linkage``, ``refine`` (the
   pipeline's minimum angle plus margin, keeping the better of refined and unrefined when Ipopt
   fails) and the exact score of ``_common.score`` (dense full-cycle ``verify``).

The pipeline's default rod-length relaxation ("sector") does not use S at all (same model for
every S), so the **S sweep uses the paper's relaxation** ``length_relaxation="pwl"`` (squared
lengths under S-breakpoint piecewise-linear bounds); the K and T sweeps use the default. Every
solve is bounded by ``--time``; a run stopped by it (status ``time_limit`` / ``no_incumbent``) gives
a *lower bound* of the time to prove optimality.

Usage::

    python benchmarks/gallery_scaling.py --quick           # four_bar, 3 points per axis, 30 s limit
    python benchmarks/gallery_scaling.py                   # four_bar, ellipse, random5_1, 60 s limit
    python benchmarks/gallery_scaling.py --quick --render  # re-draw table and figure from the JSON
    python benchmarks/gallery_scaling.py --quick --workers 2   # two at a time

Writes ``benchmarks/results/gallery_scaling/<variant>.{md,json,png}`` (variants as in
``compare_methods.py``: ``quick``, or ``full`` without suffix, suffixed by ``--time`` and
``--targets`` when given). The JSON is rewritten after every run, so an interrupted run keeps
what it measured. ``--workers N`` / ``--scheduler ADDR`` run the incumbents, then the solves, as
independent tasks (``_common.iter_tasks``); each solve times itself, so its time is then that of
one worker beside the others (each solver on its default threads).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from dataclasses import asdict, dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import make_gallery  # noqa: E402
from _common import (TARGETS, GalleryTarget, add_runner_arguments, command, figure_path, finish_machine,  # noqa: E402
                     fmt, gallery, iter_tasks, machine, machine_line, result_paths, run_tasks, score, table, variant,
                     write_results)
from linkage_micp import references  # noqa: E402
from linkage_micp.errors import LinkageMicpError  # noqa: E402
from linkage_micp.extract import extract_linkage, set_start  # noqa: E402
from linkage_micp.linkage import Linkage  # noqa: E402
from linkage_micp.model import build_model, model_statistics  # noqa: E402
from linkage_micp.refine import refine  # noqa: E402
from linkage_micp.solve import solve  # noqa: E402
from linkage_micp.synthesis import REFINE_MARGIN, size_micp_options, synthesize  # noqa: E402
from linkage_micp.verify import DEFAULT_MIN_TRANSMISSION_ANGLE  # noqa: E402

STEM = "gallery_scaling"
SOLVERS = ("highs", "scip")
BASE = {"K": 5, "S": 9, "T": 10}
FULL = {"K": (4, 5, 6, 7), "S": (3, 5, 9, 17), "T": (6, 8, 10, 14, 20)}
QUICK = {"K": (4, 5, 6), "S": (3, 9, 17), "T": (6, 10, 14)}
FULL_TARGETS = ("four_bar", "ellipse", "random5_1")
"""A four-bar's coupler curve (exact at K >= 4), an analytic curve no small linkage traces
exactly, and a random five-node mechanism's curve (exact at K >= 5)."""
QUICK_TARGETS = ("four_bar",)
RELAXATION = {"K": "sector", "S": "pwl", "T": "sector"}
"""Rod-length relaxation of each sweep: the default except on the S axis, which only "pwl" uses."""
EXACT = 1e-9
"""rms_rel below which two errors are the same (both exact)."""
TIE = 1e-3
"""Relative difference of rms_rel below which the answer is as good as its start."""
STOPPED = ("time_limit", "no_incumbent")
"""Statuses of a solve stopped by its time limit: its wall time is a lower bound."""


@dataclass(frozen=True)
class Cell:
    """One MICP solve of the sweeps."""

    target: str
    solver: str
    relaxation: str
    K: int
    S: int
    T: int


def cells(targets: list[str], sweeps: dict[str, tuple[int, ...]]) -> list[Cell]:
    """The one-factor-at-a-time sweeps around :data:`BASE`, each point once, solvers side by side."""
    out: list[Cell] = []
    for target in targets:
        for axis, values in sweeps.items():
            for value in values:
                point = {**BASE, axis: value}
                for solver in SOLVERS:
                    cell = Cell(target, solver, RELAXATION[axis], point["K"], point["S"], point["T"])
                    if cell not in out:
                        out.append(cell)
    return out


def on_axis(row: dict, axis: str) -> bool:
    """Whether a result row is a point of the sweep along ``axis``."""
    others = [a for a in BASE if a != axis]
    return row["relaxation"] == RELAXATION[axis] and all(row[a] == BASE[a] for a in others)


def curve_at(g: GalleryTarget, T: int) -> np.ndarray:
    """The gallery curve ``g`` at ``T`` samples, from its generator in ``make_gallery.py``."""
    row = next(r for r in json.loads((TARGETS / "gallery.json").read_text()) if r["name"] == g.name)
    kind = row["parameterization"]
    if kind == "crank":
        linkage = (Linkage.load(TARGETS / row["linkage"]) if "linkage" in row
                   else getattr(references, g.name)())
        return make_gallery.coupler_curve(linkage, T)
    generator = make_gallery.natural if kind == "natural" else make_gallery.arc_length
    return generator(getattr(make_gallery, g.name), T)


def check_generators(targets: list[GalleryTarget]) -> None:
    """Stop unless every generator reproduces its gallery CSV at the gallery's own T."""
    for g in targets:
        if not np.allclose(curve_at(g, g.T), g.points, rtol=0, atol=1e-9 * float(np.abs(g.points).max())):
            raise SystemExit(f"{g.name}: make_gallery.py no longer generates {g.name}.csv; "
                             f"run python benchmarks/make_gallery.py first")


def incumbent(points: np.ndarray, K: int, budget: float, seed: int) -> dict:
    """The incumbent engine's best verified linkage (``synthesize(micp=False)``) and its score."""
    started = time.perf_counter()
    result = synthesize(points, max_nodes=K, time_limit=budget, seed=seed, micp=False)
    return {"result": result, "wall_s": time.perf_counter() - started, **score(result.linkage, points)}


def refined(answer: Linkage, points: np.ndarray) -> Linkage:
    """The pipeline's refinement of an extracted answer (minimum angle plus margin); the better
    of refined and unrefined when Ipopt does not converge, the answer itself when it fails."""
    try:
        out = refine(answer, points, min_transmission_angle=DEFAULT_MIN_TRANSMISSION_ANGLE + REFINE_MARGIN)
    except LinkageMicpError:
        return answer
    return out.linkage if out.success or out.error_after <= out.error_before else answer


def measure(cell: Cell, points: np.ndarray, start: dict, time_limit: float) -> dict:
    """Build, start, solve, extract, refine and score one cell's MICP."""
    linkage = start["result"].linkage
    options = size_micp_options(start["result"].normalization, linkage, max_nodes=cell.K, pieces=cell.S,
                                solver=cell.solver, length_relaxation=cell.relaxation)
    row = {**asdict(cell), "load_1min": round(os.getloadavg()[0], 2),
           "incumbent_rms_rel": start["rms_rel"], "incumbent_nodes": start["nodes"],
           "incumbent_s": start["wall_s"], "box": options.box, "min_length": options.min_length,
           "sectors": options.sectors, "sos": options.sos}
    built = time.perf_counter()
    model = build_model(points, options)
    row["start_mapped"] = linkage is not None and set_start(model, linkage)
    row.update(model_statistics(model), build_s=time.perf_counter() - built)
    result = solve(model, cell.solver, time_limit=time_limit, warmstart=row["start_mapped"])
    row.update(status=result.status, solve_s=result.wall_time, objective=result.objective, bound=result.bound,
               gap=result.gap if math.isfinite(result.gap) else None, bb_nodes=result.nodes,
               start_accepted=result.start_accepted, at_limit=result.status in STOPPED, message=result.message)
    answer, row["extraction"] = None, "no incumbent"
    if result.ok:
        try:
            answer, row["extraction"] = refined(extract_linkage(model), points), "ok"
        except LinkageMicpError as err:
            row["extraction"] = f"failed: {err}"
    exact = score(answer, points)
    row.update(rms_rel=exact["rms_rel"], valid=exact["valid"] if answer else None, nodes=exact["nodes"])
    return row


def start_line(start: dict) -> str:
    """One finished incumbent on one line."""
    return f"incumbent rms_rel {fmt(start['rms_rel'])}, {start['nodes']} nodes, {start['wall_s']:.1f} s"


def row_line(row: dict) -> str:
    """One finished solve on one line: its row's :data:`COLUMNS`."""
    return " ".join(f"{k}={fmt(row[k])}" for k in COLUMNS)


def worse(row: dict) -> bool:
    """Whether the MICP's refined answer is exactly worse than its start (or invalid)."""
    if row["incumbent_rms_rel"] is None or row["status"] == "no_incumbent":
        return False
    if row["rms_rel"] is None or not row["valid"]:
        return True
    return row["rms_rel"] > row["incumbent_rms_rel"] * (1 + TIE) + EXACT


def time_cell(row: dict) -> str:
    """Solve time, as a lower bound (with the gap) when the time limit stopped the solve; a dagger
    with the answer's error when the answer is worse than the start."""
    if row["status"] == "no_incumbent":
        mapped = "" if row["start_mapped"] else ", start not mapped"
        return f"≥ {fmt(row['solve_s'])} (no incumbent{mapped})"
    if row["at_limit"]:
        text = f"≥ {fmt(row['solve_s'])} (gap {fmt(row['gap'])})"
    else:
        text = fmt(row["solve_s"]) if row["status"] == "optimal" else f"{fmt(row['solve_s'])} ({row['status']})"
    return text + (f" † {fmt(row['rms_rel'])}" if worse(row) else "")


def pivot(rows: list[dict], axis: str) -> list[str]:
    """One line per target and solver, the solve time at each value of ``axis``."""
    values = sorted({r[axis] for r in rows if on_axis(r, axis)})
    body = []
    for target in dict.fromkeys(r["target"] for r in rows):
        for solver in SOLVERS:
            line = {r[axis]: r for r in rows if r["target"] == target and r["solver"] == solver and on_axis(r, axis)}
            if line:
                body.append([target, solver, *(time_cell(line[v]) if v in line else "-" for v in values)])
    return table(["target", "solver", *(f"{axis} = {v}" for v in values)], body)


COLUMNS = ("target", "solver", "relaxation", "K", "S", "T", "binaries", "continuous", "constraints", "build_s",
           "solve_s", "status", "gap", "bb_nodes", "start_accepted", "incumbent_rms_rel", "rms_rel", "nodes",
           "valid", "load_1min")


def markdown(data: dict) -> list[str]:
    """The result file: machine, command, the three sweeps as Fig. 5 tables, every run, notes."""
    rows, limit = data["rows"], data["time_limit"]
    lines = [f"# MICP time against K, log S and T on the gallery ({limit:g} s per solve)", "",
             machine_line(data["machine"]), "", f"Command: `{data['command']}`", "",
             f"Figure: `{data['figure']}`", "",
             f"Base point (K, S, T) = ({BASE['K']}, {BASE['S']}, {BASE['T']}); targets "
             f"{', '.join(data['targets'])}; every MICP started from the incumbent engine's best verified "
             f"linkage for its (K, T) (`synthesize(micp=False, time_limit={data['incumbent_time']:g})`, seed "
             f"{data['seed']}). Solve wall time in seconds; `≥` marks a solve stopped by the {limit:g} s "
             "limit, whose time is a lower bound of the time to prove optimality (its final gap in brackets); "
             "`†` marks a run whose answer (extracted and refined) is exactly worse than its start, with the "
             "answer's rms_rel; `start not mapped`: the incumbent is not a feasible point of the sized model, so "
             "the solve had no start (as in the pipeline). The solve time includes writing the LP file and starting "
             "the solver's process.", ""]
    for axis, title in (("K", "K (max nodes), sector relaxation"), ("S", "S (breakpoints), pwl relaxation"),
                        ("T", "T (samples), sector relaxation")):
        lines += [f"## Time against {title}", "", *pivot(rows, axis), ""]
    lines += ["## Every run", "", *table(COLUMNS, ([r[k] for k in COLUMNS] for r in rows)), "",
              "Notes:", "",
              "- Targets: the gallery curve re-generated at T samples by its generator in `make_gallery.py` "
              "(crank-timed mechanism curves stay exactly traceable at every T).",
              "- Options sized as the pipeline sizes them (`synthesis.size_micp_options`: box, minimum rod length "
              "and sectors such that the incumbent is feasible); HiGHS: log SOS encoding, one thread; SCIP: "
              "native SOS, one thread; both with tangent-cut squares (`quadratic=\"outer\"`), `mip_gap` 1e-4.",
              "- The default `sector` rod-length relaxation does not use S (the model is the same for every S), "
              "so the S sweep uses the paper's `pwl` relaxation; the K and T sweeps the default.",
              "- `start_accepted`: the solver took the incumbent as its first incumbent. `incumbent_rms_rel`: "
              "the start's exact error; `rms_rel`: exact error (dense full-cycle `verify`) of the MICP's "
              "answer after extraction and the pipeline's refinement; `nodes`: its node count.",
              "- `load_1min`: the 1-minute load average when the run started (2 cores, shared).",
              ]
    return lines


def label(row: dict) -> tuple[str, str]:
    """The plot line of a row: target and solver."""
    return row["target"], row["solver"]


def draw(data: dict, path) -> None:
    """Fig. 5-style: solve time against K, log2 S and T; one line per target and solver, hollow
    markers where the time limit stopped the solve (lower bounds)."""
    rows, limit = data["rows"], data["time_limit"]
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6), sharey=True)
    colors = dict(zip(dict.fromkeys(r["target"] for r in rows), plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    styles = {"highs": ("-", "o"), "scip": ("--", "s")}
    for ax, (axis, name) in zip(axes, (("K", "K (max nodes)"), ("S", "log2 S (breakpoints; pwl relaxation)"),
                                       ("T", "T (samples)"))):
        for target, solver in dict.fromkeys(label(r) for r in rows):
            line = sorted((r for r in rows if label(r) == (target, solver) and on_axis(r, axis)), key=lambda r: r[axis])
            if not line:
                continue
            x = [math.log2(r[axis]) if axis == "S" else r[axis] for r in line]
            y = [r["solve_s"] for r in line]
            style, marker = styles[solver]
            ax.plot(x, y, style, color=colors[target], lw=1.5, label=f"{target} {solver}")
            for xi, r in zip(x, line):
                ax.plot(xi, r["solve_s"], marker, ms=8, color=colors[target],
                        mfc="none" if r["at_limit"] else colors[target], mew=1.8)
                if worse(r):
                    ax.annotate("†", (xi, r["solve_s"]), xytext=(5, 3), textcoords="offset points",
                                color=colors[target], fontsize=11)
        ticks = sorted({r[axis] for r in rows if on_axis(r, axis)})
        ax.set_xticks([math.log2(v) for v in ticks] if axis == "S" else ticks,
                      [f"{math.log2(v):.2g}\n(S={v})" for v in ticks] if axis == "S" else ticks)
        ax.axhline(limit, color="0.5", ls=":", lw=1)
        ax.set_xlabel(name)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("MICP solve wall time (s)")
    handles, _ = axes[0].get_legend_handles_labels()
    handles.append(plt.Line2D([], [], ls="", marker="o", mfc="none", color="0.4",
                              label=f"stopped at the {limit:g} s limit (lower bound)"))
    handles.append(plt.Line2D([], [], ls="", marker="$†$", color="0.4", label="answer worse than its start"))
    axes[2].legend(handles=handles, fontsize=8, loc="best")
    fig.suptitle(f"MICP time from the incumbent start, gallery targets, base (K, S, T) = "
                 f"({BASE['K']}, {BASE['S']}, {BASE['T']}), HiGHS and SCIP")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write(name: str, data: dict) -> None:
    """Figure, markdown and JSON of a run (finished or not)."""
    draw(data, figure_path(STEM, name))
    write_results(STEM, name, markdown(data), data)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help=f"target {', '.join(QUICK_TARGETS)}, axes {QUICK}, 30 s per solve (about 10 min)")
    ap.add_argument("--time", type=float, help="seconds per MICP solve (default 30 quick, 60 full)")
    ap.add_argument("--targets", nargs="+", help="gallery names (default: quick or full set)")
    ap.add_argument("--incumbent-time", type=float, default=20.0, help="seconds for each incumbent (default 20)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--render", action="store_true", help="no runs: re-draw table and figure from this variant's JSON")
    add_runner_arguments(ap, default=1)   # serial unless asked
    args = ap.parse_args()
    default_time = 30.0 if args.quick else 60.0
    time_limit = args.time or default_time
    name = variant(args.quick, time_limit, default_time, args.targets)
    if args.render:
        write(name, json.loads(result_paths(STEM, name)[1].read_text()))
        return
    targets = gallery(args.targets or (QUICK_TARGETS if args.quick else FULL_TARGETS))
    check_generators(targets)
    plan = cells([g.name for g in targets], QUICK if args.quick else FULL)
    print(f"{len(plan)} solves x {time_limit:g} s limit: at most about {len(plan) * (time_limit + 10) / 60:.0f} min "
          f"of solving, plus incumbents", flush=True)
    data = {"machine": machine(), "command": command("gallery_scaling.py", sys.argv[1:]), "variant": name,
            "time_limit": time_limit, "incumbent_time": args.incumbent_time, "seed": args.seed,
            "targets": [g.name for g in targets], "base": BASE, "figure": figure_path(STEM, name).name,
            "rows": []}
    by_name = {g.name: g for g in targets}
    points = {(c.target, c.K, c.T): curve_at(by_name[c.target], c.T) for c in plan}
    incumbents = {key: (p, key[1], args.incumbent_time, args.seed) for key, p in points.items()}
    starts = dict(zip(incumbents, run_tasks(args, incumbent, incumbents, describe=start_line)))
    solves = {i: (c, points[c.target, c.K, c.T], starts[c.target, c.K, c.T], time_limit) for i, c in enumerate(plan)}
    for row in iter_tasks(args, measure, solves, describe=row_line):
        data["rows"].append(row)
        result_paths(STEM, name)[1].write_text(json.dumps(data, indent=1) + "\n")
    data["machine"] = finish_machine(data["machine"])
    write(name, data)


if __name__ == "__main__":
    main()
