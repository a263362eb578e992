"""Throughput of the simulated-annealing baseline: samples per second and the error it reaches.

Runs :func:`linkage_micp.baselines.simulated_annealing` with a budget of ``--samples`` candidates
(20,000 by default) on three gallery targets, each with the ``K`` of ``gallery.json``, and
prints one line per target: samples/s, acceptance rate, final ``rms_rel`` and node count.
Run from the repository root: ``python benchmarks/sa_throughput.py``. Writes
``benchmarks/results/sa_throughput/full.{md,json}`` (other options name their own variant).

``--workers N`` / ``--scheduler ADDR`` run the targets as tasks (``_common.run_tasks``), at most
one per worker process: each run times itself, so samples/s is then *per worker* (cores shared
with the other workers' runs); the errors reached are the same (a budget of samples, seeded).
"""

from __future__ import annotations

import argparse
import sys

from _common import (add_runner_arguments, command, finish_machine, fmt, gallery, machine, machine_line, option_suffix,
                     run_tasks, table, write_results)
from linkage_micp.baselines import simulated_annealing

NAMES = ("jansen", "heart", "random5_1")


def run(name: str, K: int, points, samples: int, seed: int) -> dict:
    """One SA run of ``samples`` candidates on one target: its throughput and the error reached."""
    result = simulated_annealing(points, max_nodes=K, samples=samples, seed=seed)
    return {"target": name, "K": K, "T": len(points), "samples_per_s": result.samples_per_second,
            "acceptance": result.acceptance_rate, "rms_rel": result.error.rms_rel,
            "nodes": len(result.linkage.nodes), "wall_s": result.wall_time}


def progress_line(row: dict) -> str:
    """One finished run on one line."""
    return f"{row['samples_per_s']:.0f} samples/s, rms_rel {fmt(row['rms_rel'])}, {row['nodes']} nodes"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--targets", nargs="+", default=list(NAMES))
    add_runner_arguments(parser, default=1)   # serial unless asked
    args = parser.parse_args()
    info = machine()
    tasks = {g.name: (g.name, g.K, g.points, args.samples, args.seed) for g in gallery(args.targets)}
    rows = run_tasks(args, run, tasks, describe=progress_line)
    info = finish_machine(info)
    lines = [f"# Simulated annealing throughput ({args.samples} samples per target, seed {args.seed})", "",
             machine_line(info), "", f"Command: `{command('sa_throughput.py', sys.argv[1:])}`", "",
             *table(list(rows[0]), [list(r.values()) for r in rows])]
    if args.scheduler or args.workers != 1:
        lines += ["", "The runs ran side by side, one per worker process: samples/s is per worker, on shared cores."]
    name = "full" + option_suffix(targets=(args.targets, list(NAMES)), samples=(args.samples, 20_000), seed=(args.seed, 0))
    write_results("sa_throughput", name, lines,
                  {"machine": info, "command": command("sa_throughput.py", sys.argv[1:]), "rows": rows})

if __name__ == "__main__":
    main()
