"""Class bounds (issue #13) on the five-node target and two gallery shapes, and serial = dask.

Runs :func:`linkage_micp.bounds.class_bound` with the box and minimum rod length that
``synthesis.size_micp_options`` gives the five-node start at K = 5, on: the four-bar topology of
``compact_five_node`` (T = 10) in the MICP's angle class (``|sin| >= sin(2 pi / M)``) with the
cutoff ``w = 1e-4``; the class K <= 4 with 5 degree transmission angles on the same target and on
the gallery's heart and ellipse. Prints one JSON line per run and writes them all to
``benchmarks/results/class_bounds/full.{md,json}`` (``full_seconds<S>`` for another time per run).

``--cell`` measures the box bound itself, the enclosures alone against the enclosures with the
centred (mean-value) bound (:mod:`linkage_micp.bounds.centred`): one subtree, a cell of
``2 * fraction`` of every parameter range around the best four-bar of ``compact_five_node``
(T = 10, 5 degree angles) that local fits from random four-bars reach, searched to the same
budget of boxes (``results/class_bounds/cell.{md,json}``).

``--tasks`` runs each subtree of that four-bar (MICP angles, cutoff ``w``) alone to a budget of
boxes: which complete, in how many boxes and seconds (``results/class_bounds/tasks.{md,json}``).

``--speedup`` runs one bound computation (the four-bar of ``compact_five_node``, T = 10, MICP
angles, cutoff ``w``, a budget of BOXES per subtree, so the work is fixed) on a local Dask cluster of
1 worker and of 2: both wall times, the boxes, and whether the two results agree
(``results/class_bounds/speedup.{md,json}``).

``--shape NAME`` asks the factor-2 question on a gallery shape: the incumbent engine's best
four-node linkage (30 s, 5 degree angles) gives the samples' sum of squares ``best``, and the
4-node class bound (5 degree angles) runs on 2 workers with ``rel_tol = 3`` and ``cutoff = best /
4``: complete means no linkage of at most 4 nodes comes within a factor 2 (rms_rel) of ``best``
(``results/class_bounds/shape_<NAME>_seconds<S>.{md,json}``).

Each row gives the boxes bounded per second (of the whole run, workers together). ``--workers
N`` runs the subtrees on a local Dask cluster of N workers (``full_seconds<S>_workers<N>``),
``--scheduler ADDR`` on a running cluster; ``--shape`` runs on 2 local workers unless told.

Usage::

    python benchmarks/class_bounds.py [SECONDS per run, default 120] [--workers N | --scheduler ADDR]
    python benchmarks/class_bounds.py --cell [BOXES per run, default 30000]
    python benchmarks/class_bounds.py --tasks [BOXES per subtree, default 200000]
    python benchmarks/class_bounds.py --speedup [BOXES per subtree, default 1000000]
    python benchmarks/class_bounds.py --shape NAME [SECONDS, default 600] [--workers N | --scheduler ADDR]
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from dataclasses import replace

import numpy as np

from _common import (TARGETS, add_runner_arguments, command, finish_machine, machine, machine_line, option_suffix,
                     runner_of, serial_only, table, write_results)
from linkage_micp.bounds import class_bound, class_tasks
from linkage_micp.bounds.search import Layout, Task, _polish, evaluate, run_task
from linkage_micp.enumeration import enumerate_topologies
from linkage_micp.incumbent import find_incumbents
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.references import compact_five_node
from linkage_micp.runner import Runner
from linkage_micp.synthesis import size_micp_options
from linkage_micp.target import load_target, normalize

COLUMNS = ("lower_bound", "lower_bound_rms_rel", "best_sum_sq", "best_rms_rel", "complete", "boxes", "seconds")


def _best_four_bar(q: np.ndarray, min_sin: float) -> tuple[Task, np.ndarray]:
    """The whole four-bar subtree (direction +1, orientations drawn with seed 11, as the tests'
    cell) and the best of 40 local fits from random members of it."""
    rng = np.random.default_rng(11)
    topology = enumerate_topologies(4)[0]
    lo, hi = Layout(topology).initial_box(1.5, 0.1)
    orientations = tuple(int(v) for v in rng.choice((1, -1), 2))
    task = Task(topology, int(rng.choice((1, -1))), orientations, lo, hi, q, 1.5, min_sin, math.inf, 0.1, 1e-12, 0,
                None)
    x = lo + rng.random((200_000, len(lo))) * (hi - lo)
    fits = [_polish(task, start) for start in x[np.isfinite(evaluate(task, x))][:40]]
    return task, min(fits, key=lambda pair: pair[0])


def cell(boxes: int) -> None:
    q = normalize(simulate(compact_five_node(), 10).end_effector_path)[0]
    task, (fit, best) = _best_four_bar(q, math.sin(math.radians(5)))
    info, rows = machine(), []
    for fraction in (0.001, 0.003):
        half = fraction * (task.hi - task.lo)
        for centred in (False, True):
            started = time.time()
            result = run_task(replace(task, lo=best - half, hi=best + half, max_boxes=boxes, centred=centred))
            rows.append({"cell_fraction": fraction, "bound": "enclosures + centred" if centred else "enclosures",
                         "lower": result.lower, "upper": result.upper, "boxes": result.boxes,
                         "complete": result.complete, "seconds": time.time() - started})
            print(json.dumps(rows[-1]), flush=True)
    info = finish_machine(info)
    lines = [f"# Box bounds on a four-bar cell of compact_five_node ({boxes} boxes per run)", "", machine_line(info),
             "", f"Cell centre: the best local four-bar fit met, sum_sq {fit:.6g} (normalized); rel_tol 0.1.", "", f"Command: `{command('class_bounds.py', ['--cell', *argv])}`", "",
             *table(list(rows[0]), [list(r.values()) for r in rows])]
    write_results("class_bounds", "cell" + option_suffix(boxes=(boxes, 30_000)), lines,
                  {"machine": info, "centre_sum_sq": fit, "rows": rows})


def _five_node_four_bar() -> tuple[np.ndarray, dict]:
    """The target of ``compact_five_node`` (T = 10, user units) and the class keywords of its
    four-bar in the MICP's class at K = 5."""
    five = simulate(compact_five_node(), 10).end_effector_path
    options = size_micp_options(normalize(five)[1], compact_five_node(), max_nodes=5)
    return five, dict(box=options.box, min_length=options.min_length, min_sin=math.sin(2 * math.pi / options.sectors))


def speedup(per_task: int) -> None:
    """The module docstring's ``--speedup``: 1 worker against 2 on the same bound."""
    target, keywords = _five_node_four_bar()
    topology = enumerate_topologies(4)[0]
    subtrees = len(class_tasks(normalize(target)[0], topology, rel_tol=1.0, abs_tol=1e-12, max_boxes=1,
                               deadline=None, **keywords))
    info, rows, records = machine(), [], []
    for workers in (1, 2):
        with Runner(workers=workers) as runner:
            started = time.time()
            result = class_bound(target, topology, cutoff=1e-4, max_boxes=per_task * subtrees, runner=runner, **keywords)
            wall = time.time() - started
        records.append({k: v for k, v in result.to_dict().items() if k != "seconds"})
        rows.append({"workers": workers, "wall_s": wall, "boxes": result.boxes, "lower_bound": result.lower_bound,
                     "best_sum_sq": result.best_sum_sq, "complete": result.complete})
        print(json.dumps(rows[-1]), flush=True)
    info = finish_machine(info)
    agree, ratio = records[0] == records[1], rows[0]["wall_s"] / rows[1]["wall_s"]
    lines = [f"# Class bound on 1 and 2 workers: the four-bar of compact_five_node, cutoff 1e-4, {per_task} boxes "
             "per subtree", "", machine_line(info), "", f"Command: `{command('class_bounds.py', ['--speedup', *argv])}`",
             "", *table(list(rows[0]), [list(r.values()) for r in rows]), "",
             f"Speed-up (1-worker wall / 2-worker wall): {ratio:.2f}; the two results agree: {'yes' if agree else 'NO'}."]
    write_results("class_bounds", "speedup" + option_suffix(boxes=(per_task, 1_000_000)), lines,
                  {"machine": info, "rows": rows, "speedup": ratio, "agree": agree, "records": records})


def shape(name: str, limit: float, args: argparse.Namespace) -> None:
    """The module docstring's ``--shape``, its subtrees on the runner of ``args``."""
    target = load_target(TARGETS / f"{name}.csv")
    q = normalize(target)[0]
    min_sin = math.sin(math.radians(5))
    info = machine()
    found = find_incumbents(q, 4, time_budget=30.0, required_sin=min_sin)
    best = min(trajectory_error(c.linkage, q, dense=len(q)).sum_sq for c in found if c.assembles)
    with runner_of(args) as runner:
        result = class_bound(target, 4, min_sin=min_sin, rel_tol=3.0, cutoff=best / 4, time_limit=limit, runner=runner)
    record = result.to_dict()
    row = {"target": name, "incumbent_sum_sq": best, "cutoff": best / 4, **{k: record[k] for k in COLUMNS}}
    print(json.dumps(row), flush=True)
    info = finish_machine(info)
    lines = [f"# The 4-node class of {name} at a factor 2 of the incumbent (rel_tol 3, cutoff best/4, {limit:g} s, "
             "2 workers)", "", machine_line(info), "", f"Command: `{command('class_bounds.py', ['--shape', *argv])}`", "",
             *table(list(row), [list(row.values())])]
    write_results("class_bounds", f"shape_{name}" + option_suffix(seconds=(limit, 600.0)), lines,
                  {"machine": info, "row": row, "record": record})


def tasks(boxes: int) -> None:
    """Every subtree of the four-bar of ``compact_five_node`` (T = 10, MICP angles, cutoff 1e-4)
    run alone to a budget of boxes: which complete, in how many boxes and seconds."""
    five, keywords = _five_node_four_bar()
    subtrees = class_tasks(normalize(five)[0], enumerate_topologies(4)[0], rel_tol=1.0, abs_tol=1e-12,
                           max_boxes=boxes, deadline=None, **keywords)
    info, rows = machine(), []
    for k, task in enumerate(subtrees):
        started = time.time()
        result = run_task(replace(task, cutoff=1e-4))
        seconds = time.time() - started
        rows.append({"task": k, "direction": task.direction, "orientations": str(task.orientations),
                     "phase_cell": f"[{task.lo[3]:.3f}, {task.hi[3]:.3f}]", "complete": result.complete,
                     "lower": result.lower, "upper": result.upper, "boxes": result.boxes, "seconds": seconds,
                     "boxes_per_s": result.boxes / seconds})
        print(json.dumps(rows[-1]), flush=True)
    info = finish_machine(info)
    lines = [f"# The four-bar subtrees of compact_five_node, cutoff 1e-4 ({boxes} boxes each at most)", "",
             machine_line(info), "", f"Command: `{command('class_bounds.py', ['--tasks', *argv])}`", "",
             *table(list(rows[0]), [list(r.values()) for r in rows])]
    write_results("class_bounds", "tasks" + option_suffix(boxes=(boxes, 200_000)), lines, {"machine": info, "rows": rows})


def _arguments(argv: list[str]) -> tuple[argparse.ArgumentParser, argparse.Namespace]:
    """The modes of the module docstring; ``--workers N`` / ``--scheduler ADDR`` run the subtrees
    of the four runs (default: serially) or of ``--shape`` (default: a local cluster of 2)."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    mode = ap.add_mutually_exclusive_group()
    mode.add_argument("--cell", type=int, nargs="?", const=30_000, metavar="BOXES",
                      help="the box bound on one cell (default 30000 boxes per run)")
    mode.add_argument("--tasks", type=int, nargs="?", const=200_000, metavar="BOXES",
                      help="every four-bar subtree alone (default 200000 boxes per subtree)")
    mode.add_argument("--speedup", type=int, nargs="?", const=1_000_000, metavar="BOXES",
                      help="one bound on 1 and on 2 local workers (default 1000000 boxes per subtree)")
    mode.add_argument("--shape", metavar="NAME", help="the factor-2 question on a gallery shape")
    ap.add_argument("seconds", type=float, nargs="?", default=None,
                    help="seconds per run (default 120; --shape: 600)")
    add_runner_arguments(ap, default=None)
    return ap, ap.parse_args(argv)


def main(argv: list[str]) -> None:
    ap, args = _arguments(argv)
    if args.cell is not None or args.tasks is not None or args.speedup is not None:
        args.workers = args.workers or 1
        serial_only(ap, args, "--cell and --tasks time one subtree alone, --speedup starts its own clusters of 1 and 2")
        return cell(args.cell) if args.cell is not None else tasks(args.tasks) if args.tasks is not None \
            else speedup(args.speedup)
    if args.shape is not None:
        args.workers = args.workers or 2
        return shape(args.shape, 600.0 if args.seconds is None else args.seconds, args)
    args.workers = args.workers or 1
    limit = 120.0 if args.seconds is None else args.seconds
    workers = args.workers
    distributed = args.scheduler is not None or workers > 1
    with runner_of(args) if distributed else contextlib.nullcontext() as runner:
        rows, info = _runs(limit, runner)
    where = f"scheduler {args.scheduler}" if args.scheduler else f"{workers} worker{'s' * (workers > 1)}"
    lines = [f"# Class bounds ({limit:g} s per run, {where})", "", machine_line(info), "",
             f"Command: `{command('class_bounds.py', argv)}`", "",
             *table(["run", *COLUMNS, "boxes_per_s"], [list(r.values()) for r in rows])]
    write_results("class_bounds", "full" + option_suffix(seconds=(limit, 120.0), workers=(workers, 1)), lines,
                  {"machine": info, "workers": workers, "scheduler": args.scheduler, "rows": rows})


def _runs(limit: float, runner: Runner | None) -> tuple[list[dict], dict]:
    """The four runs of the module docstring, each stopped at ``limit`` seconds."""
    five = simulate(compact_five_node(), 10).end_effector_path
    options = size_micp_options(normalize(five)[1], compact_five_node(), max_nodes=5)
    micp_sin, five_degrees = math.sin(2 * math.pi / options.sectors), math.sin(math.radians(5))
    runs = [("five_node four-bar, MICP angles, cutoff 1e-4", five, enumerate_topologies(4)[0], 1e-4, micp_sin),
            ("five_node K<=4, 5 deg", five, 4, None, five_degrees),
            ("heart K<=4, 5 deg", load_target(TARGETS / "heart.csv"), 4, None, five_degrees),
            ("ellipse K<=4, 5 deg", load_target(TARGETS / "ellipse.csv"), 4, None, five_degrees)]
    info, rows = machine(), []
    for name, target, topologies, cutoff, min_sin in runs:
        result = class_bound(target, topologies, box=options.box, min_length=options.min_length, min_sin=min_sin,
                             cutoff=cutoff, time_limit=limit, runner=runner)
        record = result.to_dict()
        rows.append({"run": name, **{k: record[k] for k in COLUMNS}, "boxes_per_s": result.boxes / result.seconds})
        print(json.dumps(rows[-1]), flush=True)
    return rows, finish_machine(info)


if __name__ == "__main__":
    main(sys.argv[1:])
