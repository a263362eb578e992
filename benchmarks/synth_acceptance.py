"""Acceptance run of `linkage-micp synth` on targets traced by random linkages.

For each K in 4, 5, 6 and several seeds: a random K-node linkage (`references.random_linkage`)
placed at an arbitrary scale (1 to 300) and position (up to 1e4 from the origin), sampled at
T in 10..16 equal crank steps, is written as a target CSV; then the command
`linkage-micp synth TARGET.csv --max-nodes K --out DIR [--time-limit S]` (run as
`python -m linkage_micp.cli` by this script's interpreter) runs in a subprocess (default: the
command's own time limit), and its `linkage.json` is
re-simulated by the independent simulator of `tests/independent_sim.py` (written only from
shared/linkage-format.md). Goal: every run returns within 60 s with a linkage that assembles over
the full cycle with rms_rel < 1e-4. The target CSV holds every coordinate to ``--digits``
significant digits (default :data:`DIGITS` = 9, as issue #13 states its goal; ``--digits 0``:
each float's ``repr``, 17 digits), the answer is scored against what the CSV holds, and the
exactness tolerance follows the written precision (:func:`linkage_micp.target.exact_tolerance`;
at 17 digits its floor, rms_rel 1e-10), so an exact answer should end the run early: each row records the wall time to exit, the CPU time of the run (its work, which a
loaded machine stretches far less), the MICP's round statuses or why it was skipped
(`report.json`), and the summary gives the medians and the median seconds of each stage. The cases run as tasks of `linkage_micp.runner.Runner`
(`--workers N` runs N at once; their time limits then share the machine's cores).

    .venv/bin/python benchmarks/synth_acceptance.py [--seeds 5] [--workers 2] [--time-limit 60]

Writes ``benchmarks/results/synth_acceptance/full.{md,json}`` (``full_seeds<N>`` for other ``--seeds``,
``_time-limit<S>`` appended for ``--time-limit``, ``_<LABEL>`` for ``--label``).
"""

from __future__ import annotations

import argparse
import json
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from _common import (add_runner_arguments, command, finish_machine, machine, machine_line, option_suffix, run_tasks,
                     tests_module, write_results)
from linkage_micp.references import random_linkage
from linkage_micp.target import save_target

STEM = "synth_acceptance"
DIGITS = 9
"""Significant digits of the target CSVs by default (issue #13: "9-digit CSVs")."""


def rounded(points: np.ndarray, digits: int | None) -> np.ndarray:
    """``points`` to ``digits`` significant digits (None: as they are), as a CSV written with that
    precision holds them."""
    if digits is None:
        return points
    return np.array([[float(f"{v:.{digits}g}") for v in row] for row in points])


def case(k: int, seed: int, folder: Path, time_limit: float | None = None, digits: int | None = DIGITS) -> dict:
    """One random K-node target through ``linkage-micp synth``, scored by the independent simulator."""
    sim = tests_module("independent_sim")
    rng = np.random.default_rng([k, seed])
    scale = float(10 ** rng.uniform(0, np.log10(300)))
    offset = rng.uniform(-1e4, 1e4, size=2)
    samples = int(rng.integers(10, 17))
    linkage = random_linkage(k, rng).transformed(scale, offset)
    doc = linkage.to_dict()
    target = rounded(sim.end_effector_path(doc, samples), digits)   # what the CSV holds
    csv = save_target(folder / f"k{k}_s{seed}.csv", target)
    out = folder / f"k{k}_s{seed}"
    limit = [] if time_limit is None else ["--time-limit", f"{time_limit:g}"]
    cpu = _children_cpu()
    started = time.perf_counter()
    run = subprocess.run([sys.executable, "-m", "linkage_micp.cli", "synth", str(csv), "--max-nodes", str(k),
                          "--out", str(out), *limit], capture_output=True, text=True)
    wall = time.perf_counter() - started
    row = {"K": k, "seed": seed, "T": samples, "scale": scale, "exit": run.returncode, "wall_s": wall,
           "cpu_s": _children_cpu() - cpu}
    if run.returncode == 0:
        found = json.loads((out / "linkage.json").read_text())
        path = sim.end_effector_path(found, samples)
        dense = sim.simulate_document(found, 3600)
        assembles = all(np.isfinite(v).all() for v in dense.values())
        side = float(np.max(target.max(axis=0) - target.min(axis=0)))
        rms = float(np.sqrt(np.mean(np.sum((path - target) ** 2, axis=1))))
        row.update(nodes=len(found["nodes"]), rms_rel=rms / side, assembles=assembles, **_pipeline(out))
    else:
        row.update(stderr=run.stderr.strip().splitlines()[-1:])
    return row


def _children_cpu() -> float:
    """User + system CPU seconds of this process's finished children (the synth run and its solver
    processes): the run's work, which a loaded machine stretches far less than its wall time."""
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def _pipeline(out: Path) -> dict:
    """What the run's ``report.json`` says of its stages: the MICP's round statuses (or why it
    was skipped) and the seconds per stage."""
    report = json.loads((out / "report.json").read_text())
    rounds = [r["status"] for r in report["micp_rounds"]]
    micp = ", ".join(rounds) if rounds else f"skipped: {report['settings'].get('micp_skipped') or '-'}"
    return {"micp": micp, "stage_times": report["stage_times"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--time-limit", type=float, help="--time-limit of every synth run (default: synth's own)")
    parser.add_argument("--label", help="appended to the variant name (e.g. 'before' and 'after' a change)")
    parser.add_argument("--digits", type=int, default=DIGITS,
                        help=f"significant digits of the target CSVs (default {DIGITS}; 0: repr, 17 digits)")
    add_runner_arguments(parser, default=1)   # serial unless asked
    args = parser.parse_args()
    info = machine()
    with tempfile.TemporaryDirectory() as tmp:
        tasks = {f"k{k}_s{seed}": (k, seed, Path(tmp), args.time_limit, args.digits or None)
                 for k in (4, 5, 6) for seed in range(args.seeds)}
        rows = run_tasks(args, case, tasks, describe=json.dumps)
    ok = [r for r in rows if r["exit"] == 0 and r["assembles"] and r["rms_rel"] < 1e-4 and r["wall_s"] < 60]
    limit = "default time limit" if args.time_limit is None else f"--time-limit {args.time_limit:g}"
    lines = [f"# `linkage-micp synth` acceptance (random K-node targets, {limit})", "",
             f"command: `{command('synth_acceptance.py', sys.argv[1:])}`", "",
             "| K | seed | T | scale | exit | nodes | rms_rel | assembles | wall (s) | CPU (s) | MICP |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['K']} | {r['seed']} | {r['T']} | {r['scale']:.1f} | {r['exit']} | {r.get('nodes', '-')} | "
                     f"{r.get('rms_rel', float('nan')):.2e} | {r.get('assembles', '-')} | {r['wall_s']:.1f} | "
                     f"{r['cpu_s']:.1f} | "
                     f"{r.get('micp', '-')} |")
    info = finish_machine(info)
    median = float(np.median([r["wall_s"] for r in rows]))
    median_cpu = float(np.median([r["cpu_s"] for r in rows]))
    stages = _median_stages(rows)
    lines += ["", f"**{len(ok)} of {len(rows)}** within 60 s, assembling, rms_rel < 1e-4; median wall time to exit "
              f"{median:.1f} s (CPU time: median {median_cpu:.1f} s).", "",
              "Median seconds per stage (the reports' `stage_times`; the rest of the wall time is starting Python, "
              "imports, reading the target and writing the files): "
              + (", ".join(f"{k} {v:.2f}" for k, v in stages.items()) or "-") + ".", "", machine_line(info)]
    name = "full" + option_suffix(seeds=(args.seeds, 5), **{"time-limit": (args.time_limit, None)},
                                  digits=(args.digits, DIGITS))
    name += f"_{args.label}" if args.label else ""
    write_results(STEM, name, lines, {"machine": info, "rows": rows, "median_wall_s": median, "median_cpu_s": median_cpu,
                                      "median_stage_s": stages})


def _median_stages(rows: list[dict]) -> dict[str, float]:
    """The median over the runs of each stage's seconds (a stage a run lacks counts as 0 there),
    and of their sum as ``total``."""
    times = [r.get("stage_times", {}) for r in rows if r["exit"] == 0]
    names = sorted({name for t in times for name in t})
    stages = {name: float(np.median([t.get(name, 0.0) for t in times])) for name in names}
    if times:
        stages["total"] = float(np.median([sum(t.values()) for t in times]))
    return stages


if __name__ == "__main__":
    main()
