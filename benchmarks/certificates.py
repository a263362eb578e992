"""What synthesize certifies on each gallery target: MICP and class bounds, gap, time, status.

For each gallery target, :func:`linkage_micp.synthesis.synthesize` (HiGHS, ``max_nodes=K``,
``pieces=S``) runs with a wall-time limit. The table reports, per target, the MICP rounds
(status, branch-and-bound nodes, solve time), the best verified objective (``sum_sq`` in
normalized units plus ``w`` per node, the MICP's own terms), the global lower bound of the
relaxation (:attr:`SynthesisResult.bound`) and the gap between them, and two verdicts:

- **MICP optimal**: every round ended with status ``optimal`` (the relaxation solved to
  ``mip_gap``), so the bound is the relaxation's optimum, not just a bound;
- **certified**: the verified answer's exact objective is within the pipeline's tolerance
  (``1e-6`` relative) of that bound, i.e. the answer is proven optimal for the relaxed class
  stated in :attr:`SynthesisResult.bound_statement` (written to the JSON).

A second table gives the class bounds of the run (:attr:`SynthesisResult.class_bound`): per node
count k, the proven bound of every linkage of at most k nodes, the best candidate of at most k
nodes met, and their ratio (rms_rel).

Usage::

    python benchmarks/certificates.py --quick     # 3 targets, 30 s each
    python benchmarks/certificates.py             # the whole gallery, 600 s each
    python benchmarks/certificates.py --workers 2 # the targets two at a time (linkage_micp.runner)

Writes ``benchmarks/results/certificates/<variant>.{md,json}`` (variants as in ``compare_methods.py``,
``_workers<N>`` when ``--workers`` is not 1).
"""

from __future__ import annotations

import argparse
import math
import sys

from _common import (QUICK_TARGETS, add_runner_arguments, command, finish_machine, fmt, gallery, machine,
                     machine_line, micp_rounds, option_suffix, render_results, run_tasks, score, table, timed, variant,
                     write_results)
from linkage_micp.bounds import rms_rel
from linkage_micp.synthesis import synthesize

CERTIFY_TOLERANCE = 1e-6
"""Relative objective tolerance of a certificate (``synthesize``'s default ``tolerance``)."""


def certify(name: str, points, K: int, S: int, budget: float, seed: int, anchor_cuts: str = "fixed") -> dict:
    """One synthesis and what it proves (``anchor_cuts``: ``MICPOptions.anchor_cuts``)."""
    r, wall = timed(synthesize, points, max_nodes=K, pieces=S, solver="highs", time_limit=budget, seed=seed,
                    micp_options={"anchor_cuts": anchor_cuts})
    rounds = micp_rounds(r)
    best = None if r.best is None else r.best.objective
    bound = r.bound
    certified = best is not None and bound is not None and \
        best - bound <= CERTIFY_TOLERANCE * max(1.0, abs(best))
    return {"target": name, "K": K, "S": S, "T": len(points), "wall": wall, **score(r.linkage, points),
            "class_bounds": class_rows(r),
            "best_objective": best, "bound": bound, "gap": r.gap if math.isfinite(r.gap) else None,
            "micp_optimal": bool(rounds) and all(x["status"] == "optimal" for x in rounds),
            "certified": certified, "micp_time": sum(x["wall_time"] for x in rounds),
            "micp_nodes": sum(x["nodes"] or 0 for x in rounds), "rounds": rounds,
            "statuses": [x["status"] for x in rounds], "stage_times": r.stage_times,
            "bound_statement": r.bound_statement, "settings": r.settings_record(), "log": r.log}


def class_rows(r) -> list[dict]:
    """Per node count ``k`` the class stage bounded: the proven bound of every linkage of at most
    ``k`` nodes (rms_rel), the best candidate of at most ``k`` nodes the run met (rms_rel of its
    sum_sq over the samples), their ratio, and the search's boxes, time and completeness."""
    bound = r.class_bound
    if bound is None:
        return []
    weight, samples = r.settings.options.weight, bound.statement.samples
    out = []
    for k, lower in bound.by_size().items():
        sums = [c.objective - weight * len(c.linkage.nodes) for c in r.candidates
                if c.verification.valid and len(c.linkage.nodes) <= k]
        best = rms_rel(min(sums), samples) if sums else None
        rows = [row for row in bound.rows if row.topology.size <= k]
        low = rms_rel(lower, samples)
        out.append({"k": k, "lower_bound_rms_rel": low, "best_rms_rel": best,
                    "ratio": best / low if best is not None and low > 0 else None,
                    "complete": all(row.complete for row in rows), "boxes": sum(row.boxes for row in rows)})
    return out


def progress_line(row: dict) -> str:
    """What one certificate run found, on one line."""
    return (f"{' / '.join(row['statuses']) or 'no MICP':<20} bound {fmt(row['bound'])} "
            f"gap {fmt(row['gap'])} certified {row['certified']} {row['wall']:.1f} s")


def markdown(rows: list[dict], args: argparse.Namespace, info: dict) -> list[str]:
    lines = [f"# MICP certificates ({args.time:g} s per target, HiGHS, seed {args.seed})", "", machine_line(info), "",
             f"Command: `{args.command}`", "",
             "Objective = sum_sq (normalized units: target box centred, larger side 1) + w * nodes; "
             "bound = the first MICP round's bound (`SynthesisResult.bound`: later rounds bound the class "
             "less the topologies cut before them); gap = (objective - bound) / objective.", ""]
    body = [[r["target"], r["K"], r["S"], r["T"], " / ".join(r["statuses"]) or "not run", r["micp_nodes"],
             r["micp_time"], r["wall"], r["best_objective"], r["bound"], r["gap"], r["rms_rel"],
             r["nodes"], r["micp_optimal"], r["certified"]] for r in rows]
    lines += table(["target", "K", "S", "T", "MICP status (per round)", "B&B nodes", "MICP time (s)",
                    "total (s)", "objective", "bound", "gap", "rms_rel", "nodes", "MICP optimal", "certified"], body)
    lines += ["", "Class bounds (the class-bound stage of `synthesize`, `SynthesisResult.class_bound`: every "
                  "linkage of at most k nodes in the MICP's class has at least this error; best = the best "
                  "verified candidate of at most k nodes the run met; ratio = best / bound, both rms_rel; "
                  "only the counts that could beat the answer are bounded):", ""]
    body = [[r["target"], c["k"], c["lower_bound_rms_rel"], c["best_rms_rel"], c["ratio"], c["complete"], c["boxes"]]
            for r in rows for c in r.get("class_bounds", [])]
    lines += table(["target", "k", "bound (rms_rel)", "best found (rms_rel)", "ratio", "complete", "boxes"], body)
    n_cert = sum(r["certified"] for r in rows)
    lines += ["", f"Certified optimal for the relaxation: {n_cert} of {len(rows)} targets.", "",
              "Notes:", "",
              "- MICP optimal: every round of the verify-and-cut loop ended `optimal` (HiGHS closed its gap "
              "to `mip_gap` = 1e-4). certified: the verified answer's exact objective is within a relative "
              f"{CERTIFY_TOLERANCE:g} of the bound, so it is proven optimal over the class the relaxation "
              "contains (the JSON holds the full `bound_statement`: box, minimum rod length, angle range, "
              "piecewise-linear square bounds).",
              "- The bound is a bound of the *relaxation*; an exact answer (rms_rel ~ 0) has objective "
              "w * nodes, and the bound says no linkage in the class does better on fewer nodes.",
              "- The time limit covers the whole pipeline, under the time policy of `docs/architecture.md`: "
              "the incumbent engine first, to its work budget (an exact answer ends the run); then the class "
              "bounds, the MICP with what is left (skipped when the incumbent stage used the whole clock, "
              "ended when it stalls), and the engine's passes over its leaders with the rest."]
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"targets {', '.join(QUICK_TARGETS[:3])} at 30 s")
    ap.add_argument("--time", type=float, help="seconds per target (default 30 quick, 600 full)")
    ap.add_argument("--targets", nargs="+", help="gallery names (default: quick set or all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--anchor-cuts", default="fixed", choices=("fixed", "all", "none"),
                    help="MICPOptions.anchor_cuts (default fixed); other values name their own result files")
    ap.add_argument("--render", action="store_true",
                    help="no runs: rewrite the markdown of this variant from its JSON (after a change of the tables)")
    add_runner_arguments(ap, default=1)   # serial unless asked
    args = ap.parse_args()
    default_time = 30.0 if args.quick else 600.0
    args.time = args.time or default_time
    args.command = command("certificates.py", sys.argv[1:])
    name = variant(args.quick, args.time, default_time, args.targets) + option_suffix(workers=(args.workers, 1))
    if args.anchor_cuts != "fixed":
        name += f"_anchor_{args.anchor_cuts}"
    if args.render:
        render_results("certificates", name, args, markdown)
        return
    info = machine()
    tasks = {g.name: (g.name, g.points, g.K, g.S, args.time, args.seed, args.anchor_cuts)
             for g in gallery(args.targets or (QUICK_TARGETS[:3] if args.quick else None))}
    rows = run_tasks(args, certify, tasks, describe=progress_line)
    info = finish_machine(info)
    write_results("certificates", name, markdown(rows, args, info),
                  {"machine": info, "command": args.command, "variant": name, "time_per_target": args.time,
                   "seed": args.seed, "rows": rows})


if __name__ == "__main__":
    main()
