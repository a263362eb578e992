"""The pipeline on large and inexact targets, with its MICP bound and gap next to each answer.

Targets: 7- and 8-node mechanisms' curves (Jansen's foot path from the gallery, a random 7-node
and a random 8-node linkage placed in millimetres) and curves no small linkage traces exactly
(the gallery's heart and rounded square). Each gets one `synthesize` run (HiGHS) with the same
time limit; the table gives the verified answer's exact rms_rel, its nodes, the MICP's status,
bound and gap (SynthesisResult.bound: a bound of the relaxed class in the MICP's terms).

    .venv/bin/python benchmarks/hard_targets.py [--time 60] [--workers 2]

``--workers N`` / ``--scheduler ADDR`` run the targets as independent tasks (``_common.run_tasks``);
each run's time limit is its own, so on a loaded machine a parallel run's answers can differ.
"""

from __future__ import annotations

import argparse
import sys

import numpy as np

from _common import (add_runner_arguments, command, finish_machine, fmt, gallery, machine, machine_line, run_tasks, score,
                     table, timed, variant, write_results)
from linkage_micp.kinematics import simulate
from linkage_micp.references import random_linkage
from linkage_micp.synthesis import synthesize


def targets() -> list[tuple[str, int, np.ndarray]]:
    """(name, K, points): gallery curves plus random 7- and 8-node linkages' curves (T = 16)."""
    named = {g.name: g for g in gallery(["jansen", "heart", "rounded_square"])}
    out = [(name, named[name].K, named[name].points) for name in ("jansen", "heart", "rounded_square")]
    for k in (7, 8):
        linkage = random_linkage(k, np.random.default_rng([k, 2026])).transformed(25.0, (400.0, -150.0))
        out.append((f"random{k}", k, simulate(linkage, 16).end_effector_path))
    return out


def run(name: str, k: int, points: np.ndarray, time_limit: float) -> dict:
    """One ``synthesize`` run (seed 0) on one target: its exact verdict, bound and gap."""
    result, wall = timed(synthesize, points, max_nodes=k, time_limit=time_limit, seed=0)
    last = result.rounds[-1] if result.rounds else None
    return {"target": name, "K": k, "T": len(points), "wall_s": wall, **score(result.linkage, points),
            "status": last.status if last else "not run", "bound": result.bound, "gap": result.gap,
            "rounds": [r.to_dict() for r in result.rounds], "bound_statement": result.bound_statement}


def progress_line(run: dict) -> str:
    """One finished run on one line."""
    return (f"rms_rel {fmt(run['rms_rel'])} nodes {run['nodes']} {run['status']} bound {fmt(run['bound'])} "
            f"gap {fmt(run['gap'])} {run['wall_s']:.1f} s")


def main(argv: list[str]) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--time", type=float, default=60.0, help="time limit per target (s)")
    add_runner_arguments(parser, default=1)   # serial unless asked
    args = parser.parse_args(argv)
    info = machine()
    tasks = {name: (name, k, points, args.time) for name, k, points in targets()}
    data = run_tasks(args, run, tasks, describe=progress_line)
    rows = [[d["target"], d["K"], d["T"], d["rms_rel"], d["nodes"], d["valid"], d["status"], d["bound"],
             d["gap"], round(d["wall_s"], 1)] for d in data]
    info = finish_machine(info)
    markdown = [f"# The pipeline on large and inexact targets ({args.time:g} s each, HiGHS, seed 0)", "",
                machine_line(info), "", f"Command: `{command('hard_targets.py', argv)}`", "",
                *table(["target", "K", "T", "rms_rel", "nodes", "valid", "MICP status", "bound", "gap", "wall (s)"],
                       rows),
                "", "bound and gap are in the MICP's terms (sum_sq in normalized units + w per node); "
                    "see each run's bound_statement in the JSON for the class it bounds."]
    write_results("hard_targets", variant(False, args.time, 60.0, None), markdown,
                  {"machine": info, "runs": data})


if __name__ == "__main__":
    main(sys.argv[1:])
