"""Incumbent and bound of the MICP against time on three typical runs (the paper's Fig. 6).

Each run is :func:`linkage_micp.synthesis.synthesize` with HiGHS on one gallery target, with a
short incumbent stage (``--incumbent-time``, default 5 s) so that the branch-and-bound gets most of
the budget. The MICP's history (``MICPRound.history``: ``(t, objective, bound)`` each time HiGHS
reports a new incumbent or bound, ``t`` in seconds since that round's solve started) is drawn per
round, shifted by the time spent before the round, against the verified answer's exact objective.
HiGHS's per-event node counts are not in the public history (only each round's final count), so
the node axis of Fig. 6 is replaced by the final B&B node count in each panel's title.

Usage::

    python benchmarks/convergence.py --quick      # 3 targets, 30 s each
    python benchmarks/convergence.py              # 3 targets, 600 s each
    python benchmarks/convergence.py --workers 2  # the 3 runs two at a time

Writes ``benchmarks/results/convergence/<variant>.{png,json,md}`` (variants as in
``compare_methods.py``). The MICP's incumbent is drawn with its *relaxed* objective (the MICP's own
terms, piecewise-linear rod lengths), which can lie below the verified answer's exact objective.
``--workers N`` / ``--scheduler ADDR`` run the targets as independent tasks (``_common.run_tasks``);
each run's clock is its own, but runs beside each other share the cores, so their curves stretch.
"""

from __future__ import annotations

import argparse
import math
import sys

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from _common import (add_runner_arguments, command, figure_path, finish_machine, fmt, gallery,  # noqa: E402
                     machine, machine_line, micp_rounds, run_tasks, score, table, timed, variant, write_results)
from linkage_micp.synthesis import synthesize  # noqa: E402

RUNS = ("four_bar", "random5_1", "teardrop")
"""Three typical targets: a four-bar's coupler curve, a random five-node mechanism's, an analytic curve."""


def run(name: str, points, K: int, S: int, budget: float, incumbent_time: float, seed: int) -> dict:
    """One synthesis with its MICP history, times made relative to the start of the call."""
    r, wall = timed(synthesize, points, max_nodes=K, pieces=S, solver="highs", time_limit=budget,
                    incumbent_time=incumbent_time, seed=seed)
    rounds = micp_rounds(r)
    offset = r.stage_times.get("incumbent", 0.0) + r.stage_times.get("verify", 0.0) + r.stage_times.get("micp_build", 0.0)
    for x in rounds:
        x["offset"] = offset
        offset += x["wall_time"]
    return {"target": name, "K": K, "S": S, "T": len(points), "wall": wall, **score(r.linkage, points),
            "best_objective": None if r.best is None else r.best.objective, "bound": r.bound,
            "gap": r.gap if math.isfinite(r.gap) else None, "stage_times": r.stage_times, "rounds": rounds,
            "candidates": [c.to_dict() for c in r.candidates]}


def progress_line(row: dict) -> str:
    """One finished run on one line."""
    return f"rounds {len(row['rounds'])} bound {fmt(row['bound'])} gap {fmt(row['gap'])} {row['wall']:.1f} s"


def draw(rows: list[dict], path, title: str) -> None:
    """One panel per run: MICP incumbent (steps) and bound against time, verified objective dashed."""
    fig, axes = plt.subplots(1, len(rows), figsize=(5.2 * len(rows), 4.2), squeeze=False)
    for ax, row in zip(axes[0], rows):
        values = [] if row["best_objective"] is None else [row["best_objective"]]
        for x in row["rounds"]:
            ax.axvline(x["offset"], color="0.7", lw=0.8, ls=":")
            if not x["history"]:
                continue
            # the round's final objective and bound (the solver's last word) at the end of the round
            last = x["history"][-1]
            end = [x["wall_time"], last[1] if x["objective"] is None else x["objective"],
                   last[2] if x["bound"] is None else x["bound"]]
            h = x["history"] + [end]
            t = [x["offset"] + p[0] for p in h]
            obj = [math.nan if p[1] is None else p[1] for p in h]
            bnd = [math.nan if p[2] is None else p[2] for p in h]
            values += [v for v in obj + bnd if math.isfinite(v)]
            ax.step(t, obj, where="post", color="tab:red", lw=1.8,
                    label="MICP incumbent (relaxed objective)" if x["round"] == 1 else None)
            ax.step(t, bnd, where="post", color="tab:blue", lw=1.8,
                    label="MICP bound" if x["round"] == 1 else None)
        if row["best_objective"] is not None:
            ax.axhline(row["best_objective"], color="k", ls="--", lw=1,
                       label=f"verified answer ({row['nodes']} nodes, rms_rel {fmt(row['rms_rel'])})")
        if values:
            low, high = min(values), max(values)
            pad = 0.08 * (high - low) if high > low else 0.1 * abs(high) or 1e-4
            ax.set_ylim(low - pad, high + pad)
        nodes = sum(x["nodes"] or 0 for x in row["rounds"])
        status = "/".join(x["status"] for x in row["rounds"]) or "MICP not run"
        ax.set_title(f"{row['target']} (K={row['K']}, T={row['T']}): {status}\n"
                     f"{nodes} B&B nodes, gap {fmt(row['gap'])}", fontsize=9)
        ax.set_xlabel("seconds since synthesize() started (dotted: MICP round starts)")
        ax.set_ylabel("sum_sq (normalized) + w * nodes")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="best")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="30 s per run")
    ap.add_argument("--time", type=float, help="seconds per run (default 30 quick, 600 full)")
    ap.add_argument("--incumbent-time", type=float, default=5.0)
    ap.add_argument("--targets", nargs=3, default=list(RUNS))
    ap.add_argument("--seed", type=int, default=0)
    add_runner_arguments(ap, default=1)   # serial unless asked
    args = ap.parse_args()
    default_time = 30.0 if args.quick else 600.0
    args.time = args.time or default_time
    args.command = command("convergence.py", sys.argv[1:])
    name = variant(args.quick, args.time, default_time, None if args.targets == list(RUNS) else args.targets)
    info = machine()
    tasks = {g.name: (g.name, g.points, g.K, g.S, args.time, args.incumbent_time, args.seed)
             for g in gallery(args.targets)}
    rows = run_tasks(args, run, tasks, describe=progress_line)
    info = finish_machine(info)
    png = figure_path("convergence", name)
    draw(rows, png, f"MICP convergence, HiGHS, {args.time:g} s per run "
                    f"(incumbent stage {args.incumbent_time:g} s), load {info['load_at_start']}")
    lines = [f"# MICP convergence ({args.time:g} s per run, incumbent stage {args.incumbent_time:g} s)", "",
             machine_line(info), "", f"Command: `{args.command}`",
             "", f"Figure: `{png.name}`", ""]
    lines += table(["target", "K", "T", "MICP rounds", "history points", "B&B nodes", "objective", "bound", "gap",
                    "rms_rel"],
                   [[r["target"], r["K"], r["T"], len(r["rounds"]), sum(len(x["history"]) for x in r["rounds"]),
                     sum(x["nodes"] or 0 for x in r["rounds"]), r["best_objective"], r["bound"], r["gap"],
                     r["rms_rel"]] for r in rows])
    write_results("convergence", name, lines,
                  {"machine": info, "command": args.command, "variant": name, "time_per_run": args.time, "incumbent_time": args.incumbent_time,
                   "seed": args.seed, "rows": rows, "figure": png.name})


if __name__ == "__main__":
    main()
