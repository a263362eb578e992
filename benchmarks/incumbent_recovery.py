"""Does the incumbent engine recover targets that a random linkage traces exactly?

For each number of samples ``T``, each size ``K`` and each of ``--per-size`` random linkages
(:func:`linkage_micp.references.random_linkage`), the linkage is moved to a random scale and
placement in user units, its end-effector curve is sampled at ``T`` crank steps, normalized
(:func:`linkage_micp.target.normalize`) and handed to
:func:`linkage_micp.incumbent.find_incumbents` with ``max_nodes=K``. The best candidate is
mapped back to user units and re-simulated against the user-unit target. Usage::

    python benchmarks/incumbent_recovery.py --per-size 10 --sizes 4 5 6 --T 10 12 16 --time-budget 20
    python benchmarks/incumbent_recovery.py --refine      # with the pipeline's refine hook
    python benchmarks/incumbent_recovery.py --workers 2   # the targets two at a time

``--refine`` passes ``functools.partial(linkage_micp.refine.refine, min_transmission_angle=11 deg)``
as :func:`linkage_micp.synthesis.synthesize` does. ``--workers N`` / ``--scheduler ADDR`` run
the targets as independent tasks (``_common.run_tasks``); each search's time budget is its own
wall clock, so beside other runs it fits fewer starts (compare ``cpu (s)``).

Prints a markdown table (one row per target, then a summary per size) and writes it, with the raw
rows as JSON, to ``benchmarks/results/incumbent_recovery/full.{md,json}`` (options that differ from
the defaults are appended to the variant's name, e.g. ``full_refine``). ``found K`` can be smaller
than ``K``: random linkages often trace curves that a smaller mechanism traces too.
"""

from __future__ import annotations

import argparse
import functools
import math
import time
import sys

import numpy as np

from _common import (add_runner_arguments, command, finish_machine, machine, machine_line, option_suffix, run_tasks, variant,
                     write_results)

from linkage_micp.incumbent import find_incumbents
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.references import random_linkage
from linkage_micp.target import normalize

EXACT = 1e-8
"""rms_rel below which a target counts as recovered."""

ACCEPT = 1e-4
"""rms_rel below which the product's acceptance check passes a target."""


def run_one(samples: int, n_nodes: int, index: int, args: argparse.Namespace, refine) -> dict[str, object]:
    """Recover one random target sampled at ``samples`` crank steps; returns the row of the table."""
    rng = np.random.default_rng([args.seed, n_nodes, index])
    truth = random_linkage(n_nodes, rng)
    scale = 10.0 ** rng.uniform(-1.0, 2.0)
    placed = truth.transformed(scale, rng.uniform(-100.0, 100.0, size=2))
    target = simulate(placed, samples).end_effector_path
    unit, norm = normalize(target)
    wall, cpu = time.perf_counter(), time.process_time()
    candidates = find_incumbents(unit, n_nodes, time_budget=args.time_budget, seed=args.seed, refine=refine)
    wall, cpu = time.perf_counter() - wall, time.process_time() - cpu
    best = candidates[0]
    check = trajectory_error(norm.linkage_to_user(best.linkage), target)
    return {
        "T": samples, "K": n_nodes, "i": index, "found K": best.topology.size, "rms_rel": check.rms_rel,
        "assembles": check.assembles, "min |sin|": check.min_sin_angle, "refined": best.refined,
        "t best (s)": best.time, "wall (s)": wall, "cpu (s)": cpu, "topologies": len(candidates),
    }


def progress_line(row: dict[str, object]) -> str:
    """One finished target on one line."""
    return f"rms_rel {row['rms_rel']:.2e} in {row['wall (s)']:.1f} s"


def markdown(rows: list[dict[str, object]], args: argparse.Namespace) -> list[str]:
    """The results table and a per-size summary."""
    head = list(rows[0])

    def cell(v: object) -> str:
        if isinstance(v, float):
            return f"{v:.2e}" if (v != 0 and abs(v) < 1e-2) or not math.isfinite(v) else f"{v:.2f}"
        return str(v)

    lines = [f"# Incumbent recovery (time budget {args.time_budget:g} s, seed {args.seed}, "
             f"refine {'on (11 deg)' if args.refine else 'off'})", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(cell(r[k]) for k in head) + " |" for r in rows]
    lines += ["", f"| T | K | targets | rms_rel < {EXACT:g} | rms_rel < {ACCEPT:g} | median rms_rel | worst rms_rel | "
              "median wall (s) | max wall (s) | median cpu (s) |", "|---|---|---|---|---|---|---|---|---|---|"]
    for samples, k in sorted({(r["T"], r["K"]) for r in rows}):
        group = [r for r in rows if r["K"] == k and r["T"] == samples]
        errs = [r["rms_rel"] if r["assembles"] else math.inf for r in group]
        walls = [r["wall (s)"] for r in group]
        lines.append(f"| {samples} | {k} | {len(group)} | {sum(e < EXACT for e in errs)} | "
                     f"{sum(e < ACCEPT for e in errs)} | {np.median(errs):.2e} | {max(errs):.2e} | "
                     f"{np.median(walls):.2f} | {max(walls):.2f} | {np.median([r['cpu (s)'] for r in group]):.2f} |")
    return lines


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--per-size", type=int, default=10)
    parser.add_argument("--sizes", type=int, nargs="+", default=[4, 5, 6])
    parser.add_argument("--T", type=int, nargs="+", default=[10, 12, 16])
    parser.add_argument("--time-budget", type=float, default=20.0)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--refine", action="store_true", help="refine the best fits with Ipopt (Eq. NLP), as the pipeline does")
    add_runner_arguments(parser, default=1)   # serial unless asked
    args = parser.parse_args()
    refine = None
    if args.refine:
        from linkage_micp.refine import refine as exact_refine

        refine = functools.partial(exact_refine, min_transmission_angle=math.radians(11.0))
    info = machine()
    tasks = {f"T={samples} K={n_nodes} #{index}": (samples, n_nodes, index, args, refine)
             for samples in args.T for n_nodes in args.sizes for index in range(args.per_size)}
    rows = run_tasks(args, run_one, tasks, describe=progress_line)
    info = finish_machine(info)
    name = variant(False, args.time_budget, 20.0, None) + option_suffix(
        per_size=(args.per_size, 10), sizes=(args.sizes, [4, 5, 6]), T=(args.T, [10, 12, 16]), seed=(args.seed, 0),
        refine=(args.refine, False))
    lines = markdown(rows, args) + ["", f"Command: `{command('incumbent_recovery.py', sys.argv[1:])}`", "",
                                    machine_line(info)]
    write_results("incumbent_recovery", name, lines, {"machine": info, "rows": rows})


if __name__ == "__main__":
    main()
