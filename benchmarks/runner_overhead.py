"""What the runner costs per task (the numbers behind ``docs/scaling.md``).

Three measurements, each on the serial runner and on a local Dask cluster of ``--workers``
single-threaded processes (:class:`linkage_micp.runner.Runner`):

- cluster start and stop (``Runner.__enter__`` / ``__exit__``);
- ``--trivial`` tasks that return their argument: the scheduler's cost per task;
- ``--tiny`` tiny syntheses (``synthesize(four-bar path T = 8, max_nodes=4, micp=False)``,
  exact fit in about a second, no files): a real task's overhead, with the pickled size of what
  a task returns (a sweep's summary row, and the whole ``SynthesisResult``).

    python benchmarks/runner_overhead.py [--workers 2] [--trivial 400] [--tiny 8]

Prints one JSON object and writes it, with a table, to ``benchmarks/results/runner_overhead/full.{md,json}``
(other options name their own variant).
"""

from __future__ import annotations

import argparse
import json
import pickle
import sys
import time

from _common import command, finish_machine, machine, machine_line, option_suffix, table, write_results
from linkage_micp.kinematics import simulate
from linkage_micp.references import four_bar
from linkage_micp.runner import Runner
from linkage_micp.synthesis import synthesize


def identity(value: int) -> int:
    return value


def tiny_synthesis(seed: int):
    """A synthesis that ends on an exact fit long before its time limit."""
    return synthesize(simulate(four_bar(), 8).end_effector_path, max_nodes=4, micp=False, time_limit=30, seed=seed)


def tiny_row(seed: int) -> dict:
    """What a sweep task returns for a tiny synthesis: its summary numbers only."""
    result = tiny_synthesis(seed)
    return {"seed": seed, "ok": result.ok, "rms_rel": result.verification.error.rms_rel, "bound": result.bound}


def timed_map(workers: int, fn, count: int) -> dict:
    """Start a runner, map ``fn`` over ``count`` seeds, stop it; the times of each part."""
    started = time.perf_counter()
    with Runner(workers=workers) as runner:
        ready = time.perf_counter()
        runner.map_ordered(fn, {i: i for i in range(count)})
        mapped = time.perf_counter()
    return {"workers": workers, "tasks": count, "start_s": ready - started, "map_s": mapped - ready,
            "stop_s": time.perf_counter() - mapped, "per_task_ms": 1e3 * (mapped - ready) / count}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--trivial", type=int, default=400)
    parser.add_argument("--tiny", type=int, default=8)
    args = parser.parse_args()
    info = machine()
    one = tiny_synthesis(0)
    out = {"trivial": [timed_map(w, identity, args.trivial) for w in (1, args.workers)],
           "tiny_synthesis": [timed_map(w, tiny_row, args.tiny) for w in (1, args.workers)],
           "pickled_bytes": {"summary_row": len(pickle.dumps(tiny_row(0))), "synthesis_result": len(pickle.dumps(one))}}
    info = finish_machine(info)
    print(json.dumps(out, indent=1))
    rows = [{"tasks": kind, **run} for kind in ("trivial", "tiny_synthesis") for run in out[kind]]
    lines = ["# What the runner costs per task", "", machine_line(info), "",
             f"Command: `{command('runner_overhead.py', sys.argv[1:])}`", "",
             *table(list(rows[0]), [list(r.values()) for r in rows]), "",
             f"Pickled size of a task's return: a summary row {out['pickled_bytes']['summary_row']} B, a whole "
             f"SynthesisResult {out['pickled_bytes']['synthesis_result']} B."]
    name = "full" + option_suffix(workers=(args.workers, 2), trivial=(args.trivial, 400), tiny=(args.tiny, 8))
    write_results("runner_overhead", name, lines, {"machine": info, **out})


if __name__ == "__main__":
    main()
