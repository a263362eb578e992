"""What the runner costs per task (the numbers behind ``docs/scaling.md``).

Three measurements, each on the serial runner and on a local Dask cluster of ``--workers``
single-threaded processes (:class:`linkage_micp.runner.Runner`):

- cluster start and stop (``Runner.__enter__`` / ``__exit__``);
- ``--trivial`` tasks that return their argument: the scheduler's cost per task;
- ``--tiny`` tiny syntheses (``synthesize(four-bar path T = 8, max_nodes=4, micp=False)``,
  exact fit in about a second, no files): a real task's overhead, with the pickled size of what
  a task returns (a sweep's summary row, and the whole ``SynthesisResult``);
- with ``--settings``, instead: what the local cluster's Dask settings
  (:data:`linkage_micp.runner.LOCAL_CLUSTER_CONFIG`) and the dashboard cost, on a cluster with
  Dask's defaults and on one with the runner's, each with and without the dashboard: the CPU
  the idle cluster burns (client process, with the scheduler and nannies, and the workers;
  cores busy over 20 s), then ``2 x workers`` tasks of fixed pure-Python work run 60 calls deep
  (as a synthesis runs inside Pyomo): the CPU of the task threads and of every process
  (``RUSAGE_SELF`` + ``RUSAGE_CHILDREN``).

    python benchmarks/runner_overhead.py [--workers 2 | --scheduler ADDR] [--trivial 400] [--tiny 8]
    python benchmarks/runner_overhead.py --settings [--workers 2]

Prints one JSON object and writes it, with a table, to ``benchmarks/results/runner_overhead/full.{md,json}``
(other options name their own variant).
"""

from __future__ import annotations

import argparse
import json
import logging
import pickle
import resource
import sys
import time

from _common import add_runner_arguments, command, finish_machine, machine, machine_line, option_suffix, table, write_results
from linkage_micp.kinematics import simulate
from linkage_micp.references import four_bar
from linkage_micp.runner import LOCAL_CLUSTER_CONFIG, Runner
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


def timed_map(workers: int | str, fn, count: int) -> dict:
    """Start a runner (``workers``: a count, or a running scheduler's address), map ``fn`` over
    ``count`` seeds, stop it; the times of each part."""
    started = time.perf_counter()
    where = {"scheduler": workers} if isinstance(workers, str) else {"workers": workers}
    with Runner(**where) as runner:
        ready = time.perf_counter()
        runner.map_ordered(fn, {i: i for i in range(count)})
        mapped = time.perf_counter()
    return {"workers": workers, "tasks": count, "start_s": ready - started, "map_s": mapped - ready,
            "stop_s": time.perf_counter() - mapped, "per_task_ms": 1e3 * (mapped - ready) / count}


def _deep(depth: int, work: int) -> int:
    if depth:
        return _deep(depth - 1, work)
    return sum(i % 7 for i in range(work))


def deep_work(work: int) -> float:
    """Fixed pure-Python work 60 calls deep; the CPU seconds of the thread that ran it."""
    start = time.thread_time()
    _deep(60, work)
    return time.thread_time() - start


def _process_cpu() -> float:
    own, children = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(resource.RUSAGE_CHILDREN)
    return own.ru_utime + own.ru_stime + children.ru_utime + children.ru_stime


def settings_cost(workers: int, tuned: bool, dashboard: bool, work: int = 15_000_000) -> dict:
    """One cluster (Dask's defaults or the runner's settings; dashboard or not) running
    ``2 * workers`` :func:`deep_work` tasks: wall to start, idle cores (:func:`idle_cores`), wall
    of the tasks, CPU of the tasks' threads and of every process, start to stop."""
    import dask
    from distributed import Client, LocalCluster

    cpu, started = _process_cpu(), time.perf_counter()
    with dask.config.set(LOCAL_CLUSTER_CONFIG if tuned else {}):
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, silence_logs=logging.ERROR,
                               dashboard_address=":0" if dashboard else None)
    client = Client(cluster)
    ready = time.perf_counter()
    idle = idle_cores(client)
    mapped = time.perf_counter()
    task_cpu = sum(client.gather(client.map(deep_work, [work] * (2 * workers), pure=False)))
    done = time.perf_counter()
    client.close()
    cluster.close()
    total = _process_cpu() - cpu
    return {"settings": "runner" if tuned else "dask defaults", "dashboard": dashboard, "start_s": ready - started,
            **idle, "tasks_wall_s": done - mapped, "task_threads_cpu_s": task_cpu, "all_processes_cpu_s": total,
            "overhead_cpu_s": total - task_cpu}


def idle_cores(client, seconds: float = 20.0) -> dict:
    """Cores the idle cluster keeps busy: this process (client, scheduler, nannies) and the workers."""
    import os

    import psutil

    def workers() -> float:
        return sum(sum(psutil.Process(pid).cpu_times()[:2]) for pid in client.run(os.getpid).values())

    me = psutil.Process()
    time.sleep(2.0)
    client_cpu, workers_cpu = sum(me.cpu_times()[:2]), workers()
    time.sleep(seconds)
    return {"idle_client_cores": (sum(me.cpu_times()[:2]) - client_cpu) / seconds,
            "idle_workers_cores": (workers() - workers_cpu) / seconds}


def main_settings(args: argparse.Namespace) -> None:
    """``--settings``: :func:`settings_cost` for each combination."""
    info = machine()
    rows = [settings_cost(args.workers, tuned, dashboard) for tuned in (False, True) for dashboard in (True, False)]
    info = finish_machine(info)
    lines = ["# What the local cluster's Dask settings and dashboard cost", "", machine_line(info), "",
             f"Command: `{command('runner_overhead.py', sys.argv[1:])}`", "",
             *table(list(rows[0]), [list(r.values()) for r in rows]), "",
             f"The runner's settings: `{LOCAL_CLUSTER_CONFIG}`. Each row runs the same {2 * args.workers} tasks; "
             "`overhead_cpu_s` is the CPU of the scheduler, client, nannies and workers beyond the tasks' threads."]
    write_results("runner_overhead", "settings" + option_suffix(workers=(args.workers, 2)), lines,
                  {"machine": info, "rows": rows})


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    add_runner_arguments(parser, default=2)   # the cluster measured against the serial runner
    parser.add_argument("--trivial", type=int, default=400)
    parser.add_argument("--tiny", type=int, default=8)
    parser.add_argument("--settings", action="store_true", help="the cost of the Dask settings and the dashboard")
    args = parser.parse_args()
    if args.settings:
        if args.scheduler:
            parser.error("--settings starts its own local clusters (it measures their settings); drop --scheduler")
        main_settings(args)
        return
    info = machine()
    one = tiny_synthesis(0)
    cluster = args.scheduler or args.workers
    out = {"trivial": [timed_map(w, identity, args.trivial) for w in (1, cluster)],
           "tiny_synthesis": [timed_map(w, tiny_row, args.tiny) for w in (1, cluster)],
           "pickled_bytes": {"summary_row": len(pickle.dumps(tiny_row(0))), "synthesis_result": len(pickle.dumps(one))}}
    info = finish_machine(info)
    print(json.dumps(out, indent=1))
    rows = [{"tasks": kind, **run} for kind in ("trivial", "tiny_synthesis") for run in out[kind]]
    lines = ["# What the runner costs per task", "", machine_line(info), "",
             f"Command: `{command('runner_overhead.py', sys.argv[1:])}`", "",
             *table(list(rows[0]), [list(r.values()) for r in rows]), "",
             f"Pickled size of a task's return: a summary row {out['pickled_bytes']['summary_row']} B, a whole "
             f"SynthesisResult {out['pickled_bytes']['synthesis_result']} B."]
    name = "full" + option_suffix(workers=(args.workers, 2), trivial=(args.trivial, 400), tiny=(args.tiny, 8)) + \
        ("_scheduler" if args.scheduler else "")
    write_results("runner_overhead", name, lines, {"machine": info, **out})


if __name__ == "__main__":
    main()
