"""Throughput of the simulated-annealing baseline: samples per second and the error it reaches.

Runs :func:`linkage_micp.baselines.simulated_annealing` with a budget of ``--samples`` candidates
(20,000 by default) on three gallery targets, each with the ``K`` of ``gallery.json``, and
prints one line per target: samples/s, acceptance rate, final ``rms_rel`` and node count.
Run from the repository root: ``python benchmarks/sa_throughput.py``. Writes
``benchmarks/results/sa_throughput/full.{md,json}`` (other options name their own variant).
"""

from __future__ import annotations

import argparse
import sys

from _common import command, finish_machine, gallery, machine, machine_line, option_suffix, table, write_results
from linkage_micp.baselines import simulated_annealing

NAMES = ("jansen", "heart", "random5_1")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--samples", type=int, default=20_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--targets", nargs="+", default=list(NAMES))
    args = parser.parse_args()
    info = machine()
    rows = []
    for g in gallery(args.targets):
        result = simulated_annealing(g.points, max_nodes=g.K, samples=args.samples, seed=args.seed)
        rows.append({"target": g.name, "K": g.K, "T": g.T, "samples_per_s": result.samples_per_second,
                     "acceptance": result.acceptance_rate, "rms_rel": result.error.rms_rel,
                     "nodes": len(result.linkage.nodes), "wall_s": result.wall_time})
        print(rows[-1], flush=True)
    info = finish_machine(info)
    lines = [f"# Simulated annealing throughput ({args.samples} samples per target, seed {args.seed})", "",
             machine_line(info), "", f"Command: `{command('sa_throughput.py', sys.argv[1:])}`", "",
             *table(list(rows[0]), [list(r.values()) for r in rows])]
    name = "full" + option_suffix(targets=(args.targets, list(NAMES)), samples=(args.samples, 20_000), seed=(args.seed, 0))
    write_results("sa_throughput", name, lines,
                  {"machine": info, "command": command("sa_throughput.py", sys.argv[1:]), "rows": rows})

if __name__ == "__main__":
    main()
