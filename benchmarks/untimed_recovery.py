"""Recovery of hidden linkages without timing (issue #14's acceptance measurement).

Each case is a target traced by a hidden random K-node linkage (``references.random_linkage``,
K = 4, 5, 6) at *uneven, unknown* crank angles (T = 12 to 20 samples, gaps drawn in [0.3, 1.7]
of the mean, a random phase), scaled and moved off the origin (user units). Only
*non-degenerate* hidden linkages are kept: the end effector hangs on a coupler (neither of its
parents is a fixed pivot), so its path is not a circle arc that three nodes trace exactly.
Each target is synthesized by the CLI, as a user would::

    linkage-micp synth TARGET.csv --timing free --max-nodes K --time-limit 60 --out DIR

and the answer is scored by the test suite's independent simulator with its own ordered
matching (``tests/independent_sim.py``'s ``ordered_rms_rel``, an upper bound of the
exact error on a grid of 230,400 crank steps). The goal is rms_rel < 1e-4 on every case.

Usage::

    python benchmarks/untimed_recovery.py               # 3 cases per K, 60 s each
    python benchmarks/untimed_recovery.py --cases 5 --time 120
    python benchmarks/untimed_recovery.py --workers 2   # the cases two at a time

``--workers N`` / ``--scheduler ADDR`` run the cases as independent tasks (``_common.run_tasks``),
each a ``synth`` process of its own (serial inside: ``synth``'s own default is one worker); each
one's time limit is its own clock, so beside other cases a run gets less of the machine.

Writes ``benchmarks/results/untimed_recovery/<variant>.{md,json}`` and the targets and answers
to ``results/untimed_recovery/linkages/<variant>/``.
"""

from __future__ import annotations

import argparse
import json
import math
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import (add_runner_arguments, command, finish_machine, fmt, linkage_dir, machine, machine_line,
                     option_suffix, run_tasks, table, tests_module, variant, write_results)
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import FIXED, Linkage
from linkage_micp.references import random_linkage
from linkage_micp.target import save_target

STEM = "untimed_recovery"
KS = (4, 5, 6)
GOAL = 1e-4
"""rms_rel the acceptance asks for, at the best ordered angles (independent checker)."""


def _coupler_driven(linkage: Linkage) -> bool:
    """Whether neither parent of the end effector is a fixed pivot (a non-degenerate case)."""
    parents = linkage.parent_indices[linkage.end_effector_index]
    return parents is not None and all(linkage.nodes[p].kind != FIXED for p in parents)


def hidden_case(K: int, case: int) -> tuple[Linkage, np.ndarray]:
    """The hidden linkage of case ``case`` of size ``K`` (the first non-degenerate draw of its
    seed) and its target ``(T, 2)`` at uneven angles, in user units."""
    rng = np.random.default_rng(1000 * K + case)
    hidden = random_linkage(K, rng)
    while not _coupler_driven(hidden):
        hidden = random_linkage(K, rng)
    T = int(rng.integers(12, 21))
    gaps = rng.uniform(0.3, 1.7, T)
    angles = rng.uniform(0, 2 * math.pi) + 2 * math.pi * (np.cumsum(gaps) - gaps[0]) / gaps.sum()
    scale, offset = rng.uniform(10, 300), rng.uniform(-1e3, 1e3, 2)
    return hidden, simulate(hidden, angles).end_effector_path * scale + offset


def run_case(K: int, case: int, budget: float, folder: Path) -> dict[str, Any]:
    """Synthesize one case through the CLI and score its answer independently."""
    checker = tests_module("independent_sim").ordered_rms_rel
    hidden, target = hidden_case(K, case)
    csv = save_target(folder / f"K{K}_case{case}.csv", target)
    out = folder / f"K{K}_case{case}"
    cmd = [sys.executable, "-m", "linkage_micp.cli", "synth", str(csv), "--timing", "free", "--max-nodes", str(K),
           "--time-limit", f"{budget:g}", "--quiet", "--out", str(out)]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    row: dict[str, Any] = dict(K=K, case=case, T=len(target), exit=done.returncode,
                               wall_s=time.perf_counter() - start)
    if done.returncode != 0:
        return {**row, "error": done.stderr.strip().splitlines()[-1:] or [""], "pass": False}
    report = json.loads((out / "report.json").read_text())
    answer = Linkage.load(out / "linkage.json")
    rms = checker(answer.to_dict(), target)
    return {**row, "nodes": len(answer.nodes), "library_rms_rel": report["verification"]["rms_rel"],
            "independent_rms_rel": rms, "micp": [r["status"] for r in report["micp_rounds"]],
            "pass": bool(rms < GOAL)}


def progress_line(row: dict[str, Any]) -> str:
    """One finished case on one line (its row as JSON, the MICP statuses left out)."""
    return json.dumps({k: v for k, v in row.items() if k != "micp"}, default=str)


def markdown(rows: list[dict[str, Any]], budget: float) -> list[str]:
    """The table of every case and the count that meets :data:`GOAL`, per K."""
    body = table(["K", "case", "T", "nodes", "independent rms_rel", "library rms_rel", "MICP rounds", "wall (s)",
                  f"< {GOAL:g}"],
                 [[r["K"], r["case"], r["T"], r.get("nodes", "-"), fmt(r.get("independent_rms_rel")),
                   fmt(r.get("library_rms_rel")), ", ".join(r.get("micp", [])) or r.get("error", "-"),
                   fmt(r["wall_s"]), "yes" if r["pass"] else "no"] for r in rows])
    counts = [f"K = {K}: {sum(r['pass'] for r in rows if r['K'] == K)} of {sum(r['K'] == K for r in rows)}"
              for K in KS]
    return [f"`synth --timing free --max-nodes K --time-limit {budget:g}` on hidden coupler-driven linkages at "
            "uneven crank angles; rms_rel at the best ordered angles by the independent checker "
            "(an upper bound on its grid of 230,400 steps, so about 3e-6 at best).", "", *body, "",
            "Meeting the goal: " + "; ".join(counts) + "."]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=3, help="hidden linkages per K (default 3)")
    ap.add_argument("--time", type=float, default=60.0, help="synth --time-limit in seconds (default 60)")
    add_runner_arguments(ap, default=1)   # serial unless asked
    args = ap.parse_args()
    name = variant(False, args.time, 60.0, None) + option_suffix(cases=(args.cases, 3))
    folder = linkage_dir(STEM, name)
    folder.mkdir(parents=True, exist_ok=True)
    info = machine()
    tasks = {f"K{K}_case{case}": (K, case, args.time, folder) for K in KS for case in range(1, args.cases + 1)}
    rows = run_tasks(args, run_case, tasks, describe=progress_line)
    info = finish_machine(info)
    lines = ["# Hidden linkages without timing, recovered", "", machine_line(info), "",
             f"Command: `{command('untimed_recovery.py', sys.argv[1:])}`", "", *markdown(rows, args.time)]
    write_results(STEM, name, lines, {"command": command("untimed_recovery.py", sys.argv[1:]), "variant": name,
                                      "time": args.time, "rows": rows, "machine": info})


if __name__ == "__main__":
    main()
