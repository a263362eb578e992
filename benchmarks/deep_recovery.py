"""Recovery of hidden 7- and 8-node linkages (issue #15's goal for the distributed topology search).

Each case is a target traced by a hidden random K-node linkage (``references.random_linkage``,
K = 7, 8), timed (row ``d`` at crank angle ``2*pi*d/T``, T = 12 to 16), scaled and moved off the
origin (user units). Only *non-degenerate* hidden linkages are kept (:func:`deep`): the end
effector hangs on a dyad neither of whose parents is a fixed pivot, and no node is a rigid point
of a link that only its own link uses (a smaller linkage would trace the same path), so the
path depends on the deep part of the chain (``random_linkage`` already assembles over the whole
turn). Each target is synthesized by the
CLI, as a user would::

    linkage-micp synth TARGET.csv --max-nodes K --time-limit 300 --workers 2 --out DIR

and the answer is scored by the test suite's independent simulator (``tests/independent_sim.py``,
rms_rel at the target's own crank angles). The goal is rms_rel < 1e-4 on every case. Besides
the score, each row says whether the hidden topology was ever fitted (``hidden index``: its
position among the engine's topologies; ``fitted``: the number of topologies the report counts).

Usage::

    python benchmarks/deep_recovery.py                           # 3 cases per K, 300 s, 2 workers
    python benchmarks/deep_recovery.py --quick                   # 2 cases per K, 120 s
    python benchmarks/deep_recovery.py --quick --workers 1
    python benchmarks/deep_recovery.py --scheduler tcp://127.0.0.1:8786   # a running Dask cluster
    python benchmarks/deep_recovery.py --quick --time 300 --first 3   # cases 3 and 4: other seeds

Writes ``benchmarks/results/deep_recovery/<variant>.{md,json}`` and the targets and answers to
``results/deep_recovery/linkages/<variant>/``.
"""

from __future__ import annotations

import argparse
import json
import math
import re
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import (add_runner_arguments, command, finish_machine, fmt, linkage_dir, machine, machine_line, option_suffix, table,
                     tests_module, variant, write_results)
from linkage_micp.enumeration import redundant, topologies_up_to
from linkage_micp.kinematics import crank_angles, simulate
from linkage_micp.linkage import FIXED, Linkage
from linkage_micp.references import random_linkage
from linkage_micp.target import save_target
from linkage_micp.topology import Topology, canonical_form

STEM = "deep_recovery"
KS = (7, 8)
GOAL = 1e-4
"""rms_rel the goal asks for (independent simulator)."""


def deep(linkage: Linkage) -> bool:
    """Whether the end effector's path needs the whole chain: it hangs on a dyad neither of whose
    parents is a fixed pivot, and its topology is not
    :func:`~linkage_micp.enumeration.redundant` (a smaller linkage would trace the same path)."""
    parents = linkage.parent_indices[linkage.end_effector_index]
    if parents is None or any(linkage.nodes[p].kind == FIXED for p in parents):
        return False
    return not redundant(Topology.of(linkage))


def hidden_case(K: int, case: int) -> tuple[Linkage, np.ndarray]:
    """The hidden linkage of case ``case`` of size ``K`` (the first non-degenerate draw of its
    seed) and its timed target ``(T, 2)`` in user units."""
    rng = np.random.default_rng([15, K, case])
    hidden = random_linkage(K, rng)
    while not deep(hidden):
        hidden = random_linkage(K, rng)
    T = int(rng.integers(12, 17))
    scale, offset = rng.uniform(10, 300), rng.uniform(-1e3, 1e3, 2)
    return hidden, simulate(hidden, crank_angles(T)).end_effector_path * scale + offset


def run_case(K: int, case: int, budget: float, where: list[str], folder: Path) -> dict[str, Any]:
    """Synthesize one case through the CLI (``where``: its ``--workers N`` or ``--scheduler
    ADDR``) and score its answer independently."""
    hidden, target = hidden_case(K, case)
    index = topologies_up_to(K).index(canonical_form(Topology.of(hidden)))
    csv = save_target(folder / f"K{K}_case{case}.csv", target)
    out = folder / f"K{K}_case{case}"
    cmd = [sys.executable, "-m", "linkage_micp.cli", "synth", str(csv), "--max-nodes", str(K),
           "--time-limit", f"{budget:g}", *where, "--quiet", "--out", str(out)]
    start = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True)
    row: dict[str, Any] = dict(K=K, case=case, T=len(target), hidden_index=index, exit=done.returncode,
                               wall_s=time.perf_counter() - start)
    if not (out / "report.json").is_file():
        return {**row, "error": done.stderr.strip().splitlines()[-1:] or [""], "pass": False}
    report = json.loads((out / "report.json").read_text())
    notes = " ".join(str(n) for n in report.get("notes", report.get("log", [])))
    fitted = re.search(r"(\d+) topologies fitted", notes)
    answer = Linkage.load(out / "linkage.json") if (out / "linkage.json").is_file() else None
    rms = tests_module("independent_sim").timed_rms_rel(answer.to_dict(), target) if answer else math.inf
    return {**row, "nodes": len(answer.nodes) if answer else None, "fitted": int(fitted.group(1)) if fitted else None,
            "library_rms_rel": (report.get("verification") or {}).get("rms_rel"), "independent_rms_rel": rms,
            "pass": bool(rms < GOAL)}


def markdown(rows: list[dict[str, Any]], budget: float, where: list[str]) -> list[str]:
    """The table of every case and the count that meets :data:`GOAL`, per K."""
    body = table(["K", "case", "T", "hidden index", "topologies fitted", "nodes", "independent rms_rel",
                  "library rms_rel", "wall (s)", f"< {GOAL:g}"],
                 [[r["K"], r["case"], r["T"], r["hidden_index"], r.get("fitted", "-"), r.get("nodes", "-"),
                   fmt(r.get("independent_rms_rel")), fmt(r.get("library_rms_rel")), fmt(r["wall_s"]),
                   "yes" if r["pass"] else "no"] for r in rows])
    counts = [f"K = {K}: {sum(r['pass'] for r in rows if r['K'] == K)} of {sum(r['K'] == K for r in rows)}"
              for K in sorted({r["K"] for r in rows})]
    return [f"`synth --max-nodes K --time-limit {budget:g} {' '.join(where)}` on hidden non-degenerate "
            "linkages, timed; rms_rel by the independent simulator at the target's crank angles. "
            "`hidden index`: the hidden topology's position among all topologies of up to K nodes "
            "(`topologies_up_to`, smallest first; the deep search fits only the irredundant ones); "
            "`topologies fitted`: how many the incumbent engine fitted before it stopped.", "", *body, "",
            "Meeting the goal: " + "; ".join(counts) + "."]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="2 cases per K, 120 s each")
    ap.add_argument("--cases", type=int, default=None, help="hidden linkages per K (default 3, quick 2)")
    ap.add_argument("--first", type=int, default=1, help="number of the first case (default 1; other seeds)")
    ap.add_argument("--time", type=float, default=None, help="synth --time-limit in seconds (default 300, quick 120)")
    add_runner_arguments(ap, default=2)   # passed on to synth: each case uses every worker
    ap.add_argument("--ks", type=int, nargs="+", default=list(KS), help="node counts (default 7 8)")
    args = ap.parse_args()
    default_time, default_cases = (120.0, 2) if args.quick else (300.0, 3)
    budget = default_time if args.time is None else args.time
    cases = default_cases if args.cases is None else args.cases
    where = ["--scheduler", args.scheduler] if args.scheduler else ["--workers", str(args.workers)]
    name = variant(args.quick, budget, default_time, None) + option_suffix(
        cases=(cases, default_cases), first=(args.first, 1), workers=(args.workers, 2), K=(args.ks, list(KS)))
    folder = linkage_dir(STEM, name)
    info = machine()
    rows = []
    for K in args.ks:
        for case in range(args.first, args.first + cases):
            rows.append(run_case(K, case, budget, where, folder))
            print(json.dumps(rows[-1], default=str), flush=True)
    info = finish_machine(info)
    lines = ["# Hidden 7- and 8-node linkages, recovered", "", machine_line(info), "",
             f"Command: `{command('deep_recovery.py', sys.argv[1:])}`", "", *markdown(rows, budget, where)]
    write_results(STEM, name, lines, {"command": command("deep_recovery.py", sys.argv[1:]), "variant": name,
                                      "time": budget, "workers": args.workers, "rows": rows, "machine": info})


if __name__ == "__main__":
    main()
