"""Issue #15's speed-up goal: one sweep of 8 targets at 1 and at 2 workers, same linkages.

Two cases, each sweep the command a user types, in a child process:

- ``random`` (the hard one: runs of a few seconds, so fixed costs weigh most): the paths
  (T = 10) of 8 random four-node linkages (``random_linkage(4, np.random.default_rng([4, i]))``,
  i = 0..7), which an exact fit ends at once::

    linkage-micp sweep DIR --max-nodes 4 --time-limit 60 --out OUT --workers W --quiet

- ``shapes``: 8 gallery shapes no four-node linkage traces (``SHAPES``, ``benchmarks/targets/``),
  without the MICP, so each run is bounded by the incumbent engine's work, not by time, and
  gives the same linkage on any machine::

    linkage-micp sweep DIR --max-nodes 4 --no-micp --time-limit 600 --out OUT --workers W --quiet

Per sweep: wall time; CPU time of the command and every process under it (``RUSAGE_CHILDREN``:
the client, the Dask scheduler, the worker processes, the solver processes); where that CPU went
(the process tree sampled twice a second with psutil: the client, each worker's task thread, the
rest of each worker, the solver processes; threads per process); each run's own wall and CPU
(``summary.csv``); when the runs started and ended (each ``finished.json``'s time less the run's
wall time), so the start-up before the first run and the tail after the last show. Then: the ``linkage.json`` files of both sweeps compared byte for byte; the
cluster's start-up and a worker's first import of the synthesis; what writing one run's
pictures costs (``figure.png``, ``animation.gif``). The speed-up is serial wall over parallel
wall; on a shared machine that depends on the other jobs, so the *ideal* speed-up, serial CPU
over (parallel CPU / workers), is reported too: the speed-up the sweep would have on idle cores.
The load average is recorded at the start and the end of every sweep.

    python benchmarks/sweep_speedup.py                  # both cases, 8 targets each
    python benchmarks/sweep_speedup.py --case random    # one case
    python benchmarks/sweep_speedup.py --quick          # 4 targets each, no MICP
    python benchmarks/sweep_speedup.py --pairs 2   # two pairs of sweeps, the second parallel first

Writes ``benchmarks/results/sweep_speedup/<variant>.{md,json}`` and the serial sweeps' linkages to
``results/sweep_speedup/linkages/<variant>/<case>/``.
"""

from __future__ import annotations

import argparse
import csv
import os
import resource
import shutil
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import psutil

from _common import (BENCH, command, finish_machine, linkage_dir, machine, machine_line, option_suffix, table,
                     variant, write_results)
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage
from linkage_micp.references import random_linkage
from linkage_micp.runner import Runner
from linkage_micp.target import load_target, save_target

STEM = "sweep_speedup"
GOAL = 1.7
"""The speed-up issue #15 asks of 2 workers over 1."""
SAMPLE_SECONDS = 0.5
SHAPES = ("d_shape", "ellipse", "figure_eight", "foot_path", "heart", "kidney", "rounded_square", "teardrop")
"""The ``shapes`` case's targets: gallery shapes (``benchmarks/targets/<name>.csv``)."""
CASES = ("random", "shapes")


def make_targets(folder: Path, count: int, T: int) -> Path:
    """``folder/t<i>.csv``: the paths of ``count`` random four-node linkages at ``T`` samples."""
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(count):
        linkage = random_linkage(4, np.random.default_rng([4, i]))
        save_target(folder / f"t{i}.csv", simulate(linkage, T).end_effector_path)
    return folder


def copy_shapes(folder: Path, count: int) -> Path:
    """``folder/<shape>.csv``: the first ``count`` of :data:`SHAPES`."""
    folder.mkdir(parents=True, exist_ok=True)
    for name in SHAPES[:count]:
        shutil.copyfile(BENCH / "targets" / f"{name}.csv", folder / f"{name}.csv")
    return folder


def case_options(case: str, args: argparse.Namespace) -> list[str]:
    """The ``linkage-micp sweep`` options of a case (besides the targets, ``--out`` and ``--workers``)."""
    if case == "shapes":
        return ["--max-nodes", "4", "--no-micp", "--time-limit", "600"]
    return ["--max-nodes", "4", "--time-limit", f"{args.time_limit:g}"] + (["--no-micp"] if args.no_micp else [])


def _role(proc: psutil.Process, root: int) -> str:
    """What a process of the sweep's tree is: the client, a Dask worker, a solver, or other."""
    if proc.pid == root:
        return "client"
    line = " ".join(proc.cmdline())
    if "solvers/__main__.py" in line:
        return "solver"
    return "worker" if "multiprocessing" in line and "resource_tracker" not in line else "other"


class TreeSampler:
    """Samples the CPU seconds and threads of a process and its descendants until stopped; each
    process's last sample is kept (a process's last half second before it exits is missed)."""

    def __init__(self, root: int) -> None:
        self.root = root
        self.seen: dict[int, dict[str, Any]] = {}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, daemon=True)

    def __enter__(self) -> TreeSampler:
        self._thread.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self._stop.set()
        self._thread.join()

    def _loop(self) -> None:
        while not self._stop.wait(SAMPLE_SECONDS):
            try:
                root = psutil.Process(self.root)
                procs = [root, *root.children(recursive=True)]
            except psutil.NoSuchProcess:
                return
            for proc in procs:
                self._sample(proc)

    def _sample(self, proc: psutil.Process) -> None:
        try:
            with proc.oneshot():
                entry = self.seen.setdefault(proc.pid, {"role": _role(proc, self.root), "threads": 0,
                                                        "thread_cpu": {}})
                times = proc.cpu_times()
                entry["cpu"] = times.user + times.system
                entry["threads"] = max(entry["threads"], proc.num_threads())
                entry["thread_cpu"].update({t.id: t.user_time + t.system_time for t in proc.threads()})
        except (psutil.NoSuchProcess, psutil.AccessDenied, psutil.ZombieProcess):
            pass

    def breakdown(self) -> dict[str, Any]:
        """CPU seconds by role (a worker's task thread, its busiest one, apart from its others)
        and the most threads seen in a process of each role."""
        out: dict[str, Any] = {"client": 0.0, "worker_task_threads": 0.0, "worker_other_threads": 0.0,
                               "solver": 0.0, "other": 0.0, "processes": {}, "max_threads": {}}
        for entry in self.seen.values():
            role = entry["role"]
            if role == "worker":   # threads that ended still count in the process's CPU
                busiest = max(entry["thread_cpu"].values(), default=0.0)
                out["worker_task_threads"] += busiest
                out["worker_other_threads"] += entry["cpu"] - busiest
            else:
                out[role] += entry["cpu"]
            out["processes"][role] = out["processes"].get(role, 0) + 1
            out["max_threads"][role] = max(out["max_threads"].get(role, 0), entry["threads"])
        return out


def _children_cpu() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def run_sweep(targets: Path, out: Path, workers: int, options: list[str]) -> dict[str, Any]:
    """One ``linkage-micp sweep`` in a child process: wall, CPU (every descendant), the sampled
    breakdown, the load average around it, the rows of its ``summary.csv`` and its timeline."""
    cmd = [sys.executable, "-m", "linkage_micp.cli", "sweep", str(targets), *options, "--out", str(out),
           "--workers", str(workers), "--quiet"]
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(BENCH.parent), os.environ.get("PYTHONPATH", "")])}
    load, cpu, start, epoch = os.getloadavg()[0], _children_cpu(), time.perf_counter(), time.time()
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    with TreeSampler(proc.pid) as sampler:
        _, err = proc.communicate()
    wall, cpu = time.perf_counter() - start, _children_cpu() - cpu
    if proc.returncode != 0:
        raise SystemExit(f"the sweep at {workers} worker(s) exited {proc.returncode}: {err.strip()[-400:]}")
    with open(out / "summary.csv") as handle:
        rows = [{k: row[k] for k in ("target", "status", "nodes", "rms_rel", "wall_time", "cpu_time")}
                for row in csv.DictReader(handle)]
    return {"workers": workers, "wall_s": wall, "cpu_s": cpu, "load_start": load, "load_end": os.getloadavg()[0],
            "runs_cpu_s": sum(float(r["cpu_time"] or 0.0) for r in rows),
            "breakdown": sampler.breakdown(), "rows": rows, "timeline": timeline(out, rows, epoch)}


def timeline(out: Path, rows: list[dict[str, Any]], epoch: float) -> dict[str, float]:
    """Seconds after the command started: the first run's start, the last run's end (each run
    ended when its ``finished.json`` was written, and started its ``wall_time`` earlier)."""
    ends = {row["target"]: (next(out.glob(f"{row['target']}/*/finished.json")).stat().st_mtime - epoch)
            for row in rows}
    starts = [ends[row["target"]] - float(row["wall_time"]) for row in rows]
    return {"first_start_s": min(starts), "last_end_s": max(ends.values())}


def linkages(out: Path) -> dict[str, bytes]:
    """Every ``linkage.json`` of a sweep's output, by path under it."""
    return {str(p.relative_to(out)): p.read_bytes() for p in sorted(out.glob("*/*/linkage.json"))}


def _import_synthesis(_: int) -> dict[str, float]:
    """A worker's first task: import what a sweep run needs; its wall and CPU seconds."""
    wall, cpu = time.perf_counter(), time.thread_time()
    import linkage_micp.plotting.animation  # noqa: F401
    import linkage_micp.synthesis  # noqa: F401
    import matplotlib.pyplot  # noqa: F401
    import pyomo.environ  # noqa: F401
    return {"pid": os.getpid(), "wall_s": time.perf_counter() - wall, "cpu_s": time.thread_time() - cpu}


def start_up(workers: int) -> dict[str, Any]:
    """Seconds to start and stop a local cluster of ``workers``, and each worker's first import."""
    started = time.perf_counter()
    with Runner(workers=workers) as runner:
        ready = time.perf_counter()
        imports = [r for _, r in runner.map_ordered(_import_synthesis, {i: i for i in range(workers)})]
        stopping = time.perf_counter()
    return {"start_s": ready - started, "stop_s": time.perf_counter() - stopping,
            "first_import_wall_s": [r["wall_s"] for r in imports], "first_import_cpu_s": [r["cpu_s"] for r in imports],
            "distinct_workers": len({r["pid"] for r in imports})}


def file_costs(out: Path, targets: Path) -> dict[str, float]:
    """Seconds (wall, CPU of this thread) to draw one run's ``figure.png`` and ``animation.gif``
    as ``SynthesisResult.save`` does, averaged over the sweep's answers."""
    from linkage_micp.plotting import animate, save_figure

    paths = sorted(out.glob("*/*/linkage.json"))
    times = {"figure_wall_s": 0.0, "figure_cpu_s": 0.0, "gif_wall_s": 0.0, "gif_cpu_s": 0.0}
    with tempfile.TemporaryDirectory() as scratch:
        for path in paths:
            linkage, target = Linkage.load(path), load_target(targets / f"{path.parent.parent.name}.csv")
            for kind, draw in (("figure", lambda f: save_figure(linkage, f"{f}.png", target=target)),
                               ("gif", lambda f: animate(linkage, f"{f}.gif", target=target))):
                wall, cpu = time.perf_counter(), time.thread_time()
                draw(Path(scratch) / path.parent.parent.name)
                times[f"{kind}_wall_s"] += time.perf_counter() - wall
                times[f"{kind}_cpu_s"] += time.thread_time() - cpu
    return {key: value / max(len(paths), 1) for key, value in times.items()}


def pair(targets: Path, scratch: Path, index: int, options: list[str], args: argparse.Namespace) -> dict[str, Any]:
    """A serial and a parallel sweep (the parallel first in odd pairs), compared."""
    order = (1, args.workers) if index % 2 == 0 else (args.workers, 1)
    sweeps = {w: run_sweep(targets, scratch / f"pair{index}_w{w}", w, options) for w in order}
    serial, parallel = sweeps[1], sweeps[args.workers]
    same = linkages(scratch / f"pair{index}_w1") == linkages(scratch / f"pair{index}_w{args.workers}")
    return {"pair": index, "first": order[0], "serial": serial, "parallel": parallel, "identical_linkages": same,
            "linkage_files": len(linkages(scratch / f"pair{index}_w1")),
            "speedup": serial["wall_s"] / parallel["wall_s"],
            "ideal_speedup": serial["cpu_s"] / (parallel["cpu_s"] / args.workers)}


def case_markdown(name: str, case: dict[str, Any], w: int) -> list[str]:
    """The tables of one case: the pairs, where the CPU went, the timeline and each run."""
    lines = [f"## Case `{name}`", "", f"Sweep: `linkage-micp sweep DIR {' '.join(case['options'])} --out OUT "
             f"--workers W --quiet`", ""]
    lines += table(["pair", "first", "load (1 min) serial", f"load {w} workers", "serial wall (s)", "serial CPU (s)",
                    f"{w}-worker wall (s)", f"{w}-worker CPU (s)", "speed-up", "ideal speed-up (CPU)",
                    "same linkages"],
                   [[p["pair"], p["first"], f"{p['serial']['load_start']:.1f}-{p['serial']['load_end']:.1f}",
                     f"{p['parallel']['load_start']:.1f}-{p['parallel']['load_end']:.1f}", p["serial"]["wall_s"],
                     p["serial"]["cpu_s"], p["parallel"]["wall_s"], p["parallel"]["cpu_s"], p["speedup"],
                     p["ideal_speedup"], f"{p['identical_linkages']} ({p['linkage_files']} files)"]
                    for p in case["pairs"]])
    lines += ["", "Where the CPU went (seconds, sampled twice a second; short solver processes are undercounted) "
              "and when the runs ran (seconds after the command started: the first run's start, the last run's "
              "end, the command's end):", ""]
    roles = ("client", "worker_task_threads", "worker_other_threads", "solver", "other")
    lines += table(["sweep", "total (rusage)", "runs' own (summary cpu_time)", *roles, "max threads per process",
                    "first run starts", "last run ends", "command ends"],
                   [[f"pair {p['pair']}, {s['workers']} worker(s)", s["cpu_s"], s["runs_cpu_s"],
                     *[s["breakdown"][r] for r in roles],
                     ", ".join(f"{k} {v}" for k, v in sorted(s["breakdown"]["max_threads"].items())),
                     s["timeline"]["first_start_s"], s["timeline"]["last_end_s"], s["wall_s"]]
                    for p in case["pairs"] for s in (p["serial"], p["parallel"])])
    first = case["pairs"][0]
    lines += ["", "Each run (pair 0; `wall_time`, `cpu_time` of `summary.csv`: synthesis and files):", ""]
    lines += table(["target", "status", "nodes", "rms_rel", "serial wall", "serial CPU", f"{w}-worker wall",
                    f"{w}-worker CPU"],
                   [[a["target"], a["status"], a["nodes"], a["rms_rel"], float(a["wall_time"]), float(a["cpu_time"]),
                     float(b["wall_time"]), float(b["cpu_time"])]
                    for a, b in zip(first["serial"]["rows"], first["parallel"]["rows"])])
    f = case["files"]
    lines += ["", f"Files of one run (mean of the answers): figure.png {f['figure_wall_s']:.2f} s wall / "
              f"{f['figure_cpu_s']:.2f} s CPU, animation.gif {f['gif_wall_s']:.2f} s wall / {f['gif_cpu_s']:.2f} s CPU.",
              ""]
    return lines


def markdown(data: dict[str, Any], args: argparse.Namespace) -> list[str]:
    """The tables of one run of this script."""
    w = args.workers
    lines = [f"# Sweep speed-up: {args.targets} targets, 1 against {w} workers", "", machine_line(data["machine"]), "",
             f"Command: `{data['command']}`", "",
             f"Goal (issue #15): speed-up >= {GOAL}. The ideal speed-up is serial CPU / ({w}-worker CPU / {w}): "
             "what the sweep gives on idle cores; the wall-time speed-up depends on the machine's other jobs.", ""]
    for name, case in data["cases"].items():
        lines += case_markdown(name, case, w)
    s = data["start_up"]
    lines += [f"Local cluster of {w}: {s['start_s']:.2f} s to start, {s['stop_s']:.2f} s to stop; a worker's first "
              "import of the synthesis, plotting and Pyomo: "
              + ", ".join(f"{a:.2f} s wall / {b:.2f} s CPU" for a, b in zip(s["first_import_wall_s"], s["first_import_cpu_s"]))
              + "."]
    return lines


def run_case(name: str, scratch: Path, args: argparse.Namespace, saved: Path) -> dict[str, Any]:
    """Every pair of sweeps of one case; the serial sweep's linkages copied to ``saved/<case>/``."""
    folder = scratch / name
    targets = copy_shapes(folder / "targets", args.targets) if name == "shapes" else make_targets(
        folder / "targets", args.targets, 10)
    options = case_options(name, args)
    case = {"options": options, "pairs": [pair(targets, folder, i, options, args) for i in range(args.pairs)],
            "files": file_costs(folder / "pair0_w1", targets)}
    (saved / name).mkdir(parents=True, exist_ok=True)
    for path in sorted((folder / "pair0_w1").glob("*/*/linkage.json")):
        shutil.copyfile(path, saved / name / f"{path.parent.parent.name}.json")
    return case


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="4 targets, no MICP")
    parser.add_argument("--case", choices=(*CASES, "both"), default="both")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--targets", type=int, help="number of targets (default 8, quick 4)")
    parser.add_argument("--time-limit", type=float, default=60.0, help="time limit of the random case's runs")
    parser.add_argument("--pairs", type=int, default=1, help="pairs of sweeps (1 and N workers), alternating which is first")
    args = parser.parse_args()
    args.targets = args.targets or (4 if args.quick else 8)
    args.no_micp = args.quick
    name = variant(args.quick, args.time_limit, 60.0, None) + option_suffix(
        workers=(args.workers, 2), targets=(args.targets, 4 if args.quick else 8), pairs=(args.pairs, 1),
        case=(args.case, "both"))
    info = machine()
    scratch = Path(tempfile.mkdtemp(prefix="sweep_speedup_"))
    saved = linkage_dir(STEM, name)
    try:
        cases = {case: run_case(case, scratch, args, saved) for case in (CASES if args.case == "both" else (args.case,))}
        data = {"command": command("sweep_speedup.py", sys.argv[1:]), "cases": cases, "start_up": start_up(args.workers)}
    finally:
        shutil.rmtree(scratch, ignore_errors=True)
    data["machine"] = finish_machine(info)
    write_results(STEM, name, markdown(data, args), data)


if __name__ == "__main__":
    main()
