"""How the MICP (Eq. MICP) grows and how long it takes to prove, over (K, T, S), the solver and
the constant-length relaxation ("sector", the default, or the paper's "pwl") — the paper's Fig. 6.

Targets are traced by known linkages whose normalized poses fit the default box
(:mod:`linkage_micp.references`): ``four_bar`` is :func:`compact_four_bar` (4 nodes), ``five_node``
:func:`compact_five_node`, a genuine five-node target: a crank-rocker whose rocker carries a
node that, with the crank pin, drives the end effector, so that its curve is no four-bar coupler
curve. It was picked by a random search over 5-node linkages with three movable nodes and
checked as follows: transmission angle >= 28.9 degrees over the dense cycle
(:func:`linkage_micp.verify.verify`), normalized poses inside ``[-0.994, 0.994]^2`` and its start
feasible for the default options at K = 5 and 6 (and with "pwl" at K = 5); the incumbent engine at
K = 4 (:func:`linkage_micp.incumbent.find_incumbents`, seeds 0-2, 30-60 s each) fits its T = 10
samples at best with ``rms_rel`` 0.058 (a four-bar; no 3- or 4-node linkage comes closer), while
at K = 5 it recovers the linkage exactly (``rms_rel`` 5e-16) in 4 s;
``tests/test_references.py`` repeats a short version of these checks. For each run the
script builds the model, records :func:`linkage_micp.model.model_statistics` and the build
time, writes the true linkage as a MIP start (unless the run has none), solves under a time
limit and records status, objective, bound, gap, wall time, the time to the first incumbent
(from ``SolveResult.history``) and the exact error of the extracted linkage
(:func:`linkage_micp.verify.verify`, via ``_common.score``).

Solver settings: HiGHS has no quadratics and no SOS, so it gets ``quadratic="outer"`` and
``sos="log"``; SCIP gets the same (``--scip-sos native`` for its own SOS constraints), so the
two solvers see the same MILP. HiGHS runs on ``--threads`` (default 2) threads.

Usage::

    python benchmarks/micp_scaling.py --quick    # about 10 min on 2 cores
    python benchmarks/micp_scaling.py --full     # the grid plus the 10-minute no-start runs
    python benchmarks/micp_scaling.py --diagnose # why five_node at (5, 10, 9) is slow, ~12 min
    python benchmarks/micp_scaling.py --quick --workers 2 --threads 1   # two solves at a time

``--workers N`` / ``--scheduler ADDR`` run the solves (or the ``--diagnose`` sub-problems) as
independent tasks (``_common.run_tasks``); each solve times itself, so its times are then those of
one worker beside the others (HiGHS's ``--threads`` per worker: ``--threads 1`` keeps N workers
on N cores).

Writes ``benchmarks/results/micp_scaling/<grid>.{md,json,png}``, ``<grid>`` one of ``quick``,
``full``, ``no_start`` (for ``--no-start``), and ``diagnose.{md,json}`` for ``--diagnose``: the
five-node target at (5, 10, 9) restricted to 3 used nodes, to 4, and to the
four-bar-with-coupler-point topology, each with the objective cut off at the start's (5 w), so
that ``infeasible`` proves that no such mechanism beats the start (:data:`DIAGNOSE`).
"""

from __future__ import annotations

import argparse
import itertools
import math
import sys
import time
from dataclasses import asdict, dataclass

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import pyomo.environ as pyo  # noqa: E402

from _common import (add_runner_arguments, command, figure_path, finish_machine, fmt, machine,  # noqa: E402
                     machine_line, run_tasks, score, table, write_results)
from linkage_micp.extract import extract_linkage, set_start  # noqa: E402
from linkage_micp.kinematics import simulate  # noqa: E402
from linkage_micp.model import MICPOptions, build_model, model_statistics  # noqa: E402
from linkage_micp.references import compact_five_node, compact_four_bar  # noqa: E402
from linkage_micp.solve import solve  # noqa: E402

STEM = "micp_scaling"


TARGETS = {"four_bar": compact_four_bar, "five_node": compact_five_node}


@dataclass(frozen=True)
class Run:
    """One benchmark run: target, solver, relaxation, (K, T, S), MIP start or not, time limit,
    anchor cuts (``MICPOptions.anchor_cuts``)."""

    target: str
    solver: str
    relaxation: str
    K: int
    T: int
    S: int
    start: bool
    time_limit: float
    anchor: str = "fixed"


def grid(targets, solvers, relaxations, configs, start: bool, time_limit: float, anchor: str = "fixed") -> list[Run]:
    """The product of its arguments as runs (five-node targets only where K >= 5)."""
    return [Run(t, s, r, K, T, S, start, time_limit, anchor)
            for t, s, r, (K, T, S) in itertools.product(targets, solvers, relaxations, configs)
            if K >= len(TARGETS[t]().nodes)]


GOALS = [(4, 8, 9), (5, 10, 9)]
"""The speed goals' (K, T, S)."""

QUICK = (grid(["four_bar"], ["highs"], ["sector", "pwl"], [(4, 8, 5), *GOALS], True, 60)
         + grid(["five_node"], ["highs"], ["sector", "pwl"], [(5, 10, 9)], True, 60)
         + grid(TARGETS, ["highs"], ["sector"], GOALS, True, 60, anchor="none")
         + grid(["four_bar"], ["scip"], ["sector", "pwl"], [(4, 8, 5)], True, 60)
         + grid(["four_bar"], ["highs"], ["sector"], [(4, 8, 9)], False, 120))
"""About 10-12 minutes on 2 shared cores: the speed goals' configurations with a start (60 s
limit, the goal), the same without the anchor cuts (ablation), SCIP on the smallest one and one
120 s no-start run."""

FULL = (grid(TARGETS, ["highs", "scip"], ["sector", "pwl"],
             [(4, 6, 9), (4, 8, 5), (4, 8, 9), (4, 8, 17), (4, 10, 9), (4, 12, 9),
              (5, 8, 9), (5, 10, 5), (5, 10, 9), (5, 10, 17), (6, 10, 9), (6, 12, 9)], True, 600)
        + grid(TARGETS, ["highs"], ["sector", "pwl"], [(4, 8, 9), (5, 10, 9)], False, 600))
"""The scaling grid over K, T and S with a start, and the 10-minute no-start runs of the goals."""

NO_START = grid(["four_bar", "five_node"], ["highs"], ["sector"], [(4, 8, 9), (5, 10, 9)], False, 600)
"""Only the 10-minute no-start runs of the speed goals (HiGHS, default relaxation), about 30 min."""


DIAGNOSE = (("3 nodes", 3, {}, 120.0), ("4 nodes", 4, {}, 240.0),
            ("four-bar topology", 4, {"kinds": {1: "fixed", 2: "movable", 3: "unused"},
                                      "parents": {2: (0, 1), 4: (0, 2)}}, 300.0))
"""Sub-problems of ``five_node`` at (K, T, S) = (5, 10, 9) for ``--diagnose``: name, number of used
nodes, pinned partial topology (MICP numbering: node 4 the end effector on the crank pin 0 and the
rocker pin 2, a four-bar's coupler point) and time limit (s). Together they are the branches the
with-start solve must close: a proof of the start needs every 3- and 4-node branch above 5 w."""


def restricted(name: str, nodes: int, pins: dict, time_limit: float, threads: int) -> dict:
    """One :data:`DIAGNOSE` sub-problem: the default model with ``sum U = nodes``, the pins and
    the cutoff ``objective <= 5 w``, solved by HiGHS without a start."""
    linkage = compact_five_node()
    target = simulate(linkage, 10).end_effector_path
    options = MICPOptions(max_nodes=5, pieces=9, **pins)
    model = build_model(target, options)
    cutoff = options.weight * len(linkage.nodes)
    model.node_count = pyo.Constraint(expr=sum(model.state.U[i] for i in model.state.U) == nodes)
    model.cutoff = pyo.Constraint(expr=model.objective.obj.expr <= cutoff)
    result = solve(model, "highs", time_limit=time_limit, threads=threads)
    return {"subproblem": name, "nodes": nodes, "cutoff": cutoff, **model_statistics(model),
            "status": result.status, "time_limit": time_limit, "wall_s": result.wall_time,
            "bound": result.bound, "bb_nodes": result.nodes}


DIAGNOSE_COLUMNS = ("subproblem", "nodes", "binaries", "constraints", "cutoff", "status", "time_limit",
                    "wall_s", "bound", "bb_nodes")


def diagnose(argv: list[str], args: argparse.Namespace) -> None:
    """Run :data:`DIAGNOSE` (each sub-problem a task) and write ``micp_scaling/diagnose.{md,json}``."""
    info = machine()
    tasks = {name: (name, nodes, pins, time_limit, args.threads) for name, nodes, pins, time_limit in DIAGNOSE}
    rows = run_tasks(args, restricted, tasks, describe=progress_line)
    info = finish_machine(info)
    markdown = ["# MICP scaling: where the five-node proof is stuck", "",
                f"`{command('micp_scaling.py', argv)}`", "", machine_line(info), "",
                "Target `five_node` (`compact_five_node`), (K, T, S) = (5, 10, 9), default options, HiGHS "
                f"on {args.threads} threads, no start. Each row restricts the model to `nodes` used nodes (and "
                "the last one to the four-bar-with-coupler-point topology) and adds `objective <= cutoff`, "
                "the start's objective 5 w: status `infeasible` proves that no such mechanism beats the "
                "start; `bound` is the dual bound at the end (`nodes` w means the fit is still bounded "
                "by 0 only).", "",
                *table(DIAGNOSE_COLUMNS, ([r[k] for k in DIAGNOSE_COLUMNS] for r in rows))]
    write_results(STEM, "diagnose", markdown, {"machine": info, "rows": rows})


def progress_line(row: dict) -> str:
    """One finished solve on one line."""
    return f"{row['status']} in {row['wall_s']:.1f} s, bound {fmt(row['bound'])}"


def first_incumbent(history) -> float | None:
    """Seconds from the solver's start to its first incumbent (``SolveResult.history``)."""
    return next((t for t, objective, _ in history if objective is not None), None)


def measure(run: Run, threads: int, scip_sos: str) -> dict:
    """Sizes, build time, solve outcome and exact error of one run."""
    linkage = TARGETS[run.target]()
    target = simulate(linkage, run.T).end_effector_path
    options = MICPOptions(max_nodes=run.K, pieces=run.S, quadratic="outer", anchor_cuts=run.anchor,
                          sos=scip_sos if run.solver == "scip" else "log", length_relaxation=run.relaxation)
    started = time.perf_counter()
    model = build_model(target, options)
    row = {**asdict(run), "encoding": options.sos, "build_s": time.perf_counter() - started,
           **model_statistics(model)}
    row["start_feasible"] = set_start(model, linkage) if run.start else None
    result = solve(model, run.solver, time_limit=run.time_limit, warmstart=run.start,
                   threads=threads if run.solver == "highs" else None)
    row.update(status=result.status, objective=result.objective, bound=result.bound,
               gap=result.gap if math.isfinite(result.gap) else None, wall_s=result.wall_time,
               bb_nodes=result.nodes, start_accepted=result.start_accepted,
               first_incumbent_s=first_incumbent(result.history))
    found = extract_linkage(model) if result.ok else None
    exact = score(found, target)
    row.update(nodes_used=exact["nodes"], rms_rel=exact["rms_rel"], valid=exact["valid"] if found else None)
    return row


COLUMNS = ("target", "solver", "relaxation", "anchor", "K", "T", "S", "start", "binaries", "continuous", "constraints",
           "build_s", "status", "wall_s", "first_incumbent_s", "gap", "objective", "nodes_used", "rms_rel", "valid")


def label(row: dict) -> str:
    """The plot series of a row: solver, relaxation, whether it had a start and anchor cuts."""
    return (f"{row['solver']} {row['relaxation']}" + ("" if row["start"] else " (no start)")
            + ("" if row.get("anchor", "fixed") == "fixed" else f" (anchor {row['anchor']})"))


def draw(rows: list[dict], path) -> None:
    """Fig. 6-style: wall time against K, log2 S and T; filled = proven optimal, hollow = time-limited."""
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.4), sharey=True)
    series = sorted({label(r) for r in rows})
    colors = dict(zip(series, plt.rcParams["axes.prop_cycle"].by_key()["color"]))
    markers = dict(zip(TARGETS, "os"))
    for ax, (key, name) in zip(axes, (("K", "K (max nodes)"), ("S", "log2 S (pieces)"), ("T", "T (samples)"))):
        for r in rows:
            # series side by side around the true abscissa, so equal points stay visible
            x = (math.log2(r["S"]) if key == "S" else r[key]) + 0.04 * (series.index(label(r)) - len(series) / 2)
            proven = r["status"] == "optimal"
            ax.scatter(x, r["wall_s"], s=60, marker=markers[r["target"]], edgecolors=colors[label(r)],
                       facecolors=colors[label(r)] if proven else "none", linewidths=1.8, zorder=3)
            if r["status"] == "no_incumbent":
                ax.annotate("no incumbent", (x, r["wall_s"]), xytext=(6, -3), textcoords="offset points", fontsize=7)
        ticks = sorted({r[key] for r in rows})
        ax.set_xticks([math.log2(v) for v in ticks] if key == "S" else ticks,
                      [f"{math.log2(v):.2g} (S={v})" for v in ticks] if key == "S" else ticks)
        ax.set_xlabel(name)
        ax.set_yscale("log")
        ax.grid(True, which="both", alpha=0.3)
    axes[0].set_ylabel("wall time to proven optimum (s)")
    handles = [plt.Line2D([], [], ls="", marker="o", color=colors[s], label=s) for s in series]
    handles += [plt.Line2D([], [], ls="", marker=m, color="0.4", label=t) for t, m in markers.items()]
    handles.append(plt.Line2D([], [], ls="", marker="o", mfc="none", color="0.4", label="time limit (not proven)"))
    axes[2].legend(handles=handles, fontsize=8, loc="best")
    fig.suptitle("MICP solve time (HiGHS / SCIP, MIP start from the true linkage unless marked)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    mode = parser.add_mutually_exclusive_group(required=True)
    mode.add_argument("--quick", action="store_true", help="the ~10-minute grid (QUICK)")
    mode.add_argument("--full", action="store_true", help="the full grid (FULL), hours")
    mode.add_argument("--no-start", action="store_true", help="only the 10-minute no-start runs (NO_START)")
    mode.add_argument("--diagnose", action="store_true", help="the five-node sub-problems (DIAGNOSE), ~12 min")
    parser.add_argument("--solver", nargs="+", default=["highs", "scip"], choices=("highs", "scip"),
                        help="keep only runs with these solvers")
    parser.add_argument("--threads", type=int, default=2, help="HiGHS threads")
    parser.add_argument("--scip-sos", default="log", choices=("log", "native"), help="SCIP's SOS encoding")
    add_runner_arguments(parser, default=1)   # serial unless asked
    args = parser.parse_args(argv)
    if args.diagnose:
        diagnose(argv, args)
        return
    name = "quick" if args.quick else "no_start" if args.no_start else "full"
    runs = [r for r in {"quick": QUICK, "no_start": NO_START, "full": FULL}[name] if r.solver in args.solver]
    info = machine()
    tasks = {f"#{i} {r.target} {r.solver} {r.relaxation} (K, T, S) = {(r.K, r.T, r.S)} start {r.start} anchor {r.anchor}":
             (r, args.threads, args.scip_sos) for i, r in enumerate(runs)}
    rows = run_tasks(args, measure, tasks, describe=progress_line)
    info = finish_machine(info)
    figure = figure_path(STEM, name)
    draw(rows, figure)
    markdown = [f"# MICP scaling ({name.replace('_', '-')} grid)", "",
                f"`{command('micp_scaling.py', argv)}`", "", machine_line(info), "",
                "Times in seconds; `wall_s` is the solve's wall time (to the proven optimum when status is "
                "`optimal`, else the time limit), `gap` the relative gap at the end, `rms_rel` the exact "
                "error of the extracted linkage (verify, dense cycle), `first_incumbent_s` the solver's first "
                "incumbent (the MIP start when one was given and accepted).", "",
                *table(COLUMNS, ([r[k] for k in COLUMNS] for r in rows)), "",
                f"![time against K, log2 S and T]({figure.name})"]
    write_results(STEM, name, markdown, {"machine": info, "rows": rows})


if __name__ == "__main__":
    main(sys.argv[1:])
