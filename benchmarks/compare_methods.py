"""The paper's method comparison (Fig. 7d), at equal wall time per target.

On each gallery target (``benchmarks/targets/gallery.json``: ``K``, ``S``), four methods get the
same wall-time budget and their answers are scored exactly by :func:`linkage_micp.verify.verify`
(re-simulated over the dense full cycle in the target's units; ``rms_rel`` as in
``shared/linkage-format.md``; a locked or singular answer is invalid):

- ``pipeline``: :func:`linkage_micp.synthesis.synthesize` with HiGHS (incumbents, MICP, refinement);
- ``incumbent``: the same call with ``micp=False`` (enumerated topologies, multi-start fits);
- ``SA``: :func:`linkage_micp.baselines.simulated_annealing` with ``time_limit`` (the paper's
  baseline, after Zhu et al. 2012), sample budget unlimited in practice;
- ``DE``: pylinkage's differential-evolution entry point
  (``pylinkage.optimization.differential_evolution_optimization``, which wraps
  ``scipy.optimize.differential_evolution``) as an outside peer. Its own synthesis functions
  return no solution on timed targets, so it optimizes the 13 parameters of a four-bar with a
  coupler point (crank centre, radius, phase and turning sense; ground pivot; the two rod
  lengths and the assembly sign of the rocker pin and of the coupler point) in the target's normalized
  frame, the error computed with *our* closed-form dyad (:func:`linkage_micp.kinematics.dyad`), so
  phase and placement are part of the search. Restarted with a new seed until the budget ends.

Usage::

    python benchmarks/compare_methods.py --quick      # 4 targets, 20 s per method and target
    python benchmarks/compare_methods.py              # the whole gallery, 120 s each
    python benchmarks/compare_methods.py --quick --render   # rewrite the tables from the JSON
    python benchmarks/compare_methods.py --workers 2        # (target, method) runs two at a time
    python benchmarks/compare_methods.py --methods pipeline incumbent   # only these columns run

Writes ``benchmarks/results/compare_methods/<variant>.{md,json}`` and every answer as a
``linkage-micp/1`` JSON under ``benchmarks/results/compare_methods/linkages/<variant>/<target>_<method>.json``
(read by ``gallery_grid.py``). The variant is ``quick`` or ``full`` (no suffix), suffixed by
``--time``, ``--targets`` and ``--methods`` when given (e.g. ``full_20s``,
``full_methodspipeline-incumbent``) and by ``--workers`` when not 1 (``full_workers2``), so no run
overwrites another's; the tables show only the methods that ran.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable

import numpy as np

from _common import (QUICK_TARGETS, GalleryTarget, add_runner_arguments, command, finish_machine, fmt, gallery,
                     linkage_dir, machine, machine_line, micp_rounds, option_suffix, relative, render_results,
                     run_tasks, score, table, timed, variant, write_results)
from linkage_micp.baselines import simulated_annealing
from linkage_micp.kinematics import crank_angles, dyad
from linkage_micp.linkage import Linkage, Motor, Node
from linkage_micp.synthesis import synthesize
from linkage_micp.target import normalize
from linkage_micp.verify import DEFAULT_MIN_TRANSMISSION_ANGLE

METHODS = ("pipeline", "incumbent", "SA", "DE")
EXACT = 1e-9
"""rms_rel below which an answer counts as exact: two exact answers tie."""
TIE = 1e-3
"""Relative difference of rms_rel below which two answers tie."""


def run_pipeline(g: GalleryTarget, budget: float, seed: int) -> tuple[Linkage | None, dict]:
    """synthesize() with HiGHS: incumbents, MICP (verify and cut), refinement."""
    r = synthesize(g.points, max_nodes=g.K, pieces=g.S, solver="highs", time_limit=budget, seed=seed)
    passes = {c.source.split(" #")[0] for c in r.candidates if c.source.startswith("incumbent")}
    return r.linkage, {"bound": r.bound, "gap": r.gap if math.isfinite(r.gap) else None,
                       "stage_times": r.stage_times, "micp_rounds": micp_rounds(r), "micp_skipped": r.micp_skipped,
                       "incumbent_passes": len(passes), "best_source": r.best.source if r.best else None}


def run_incumbent(g: GalleryTarget, budget: float, seed: int) -> tuple[Linkage | None, dict]:
    """synthesize(micp=False): the incumbent engine alone."""
    r = synthesize(g.points, max_nodes=g.K, pieces=g.S, time_limit=budget, seed=seed, micp=False)
    return r.linkage, {"stage_times": r.stage_times}


def run_sa(g: GalleryTarget, budget: float, seed: int) -> tuple[Linkage | None, dict]:
    """The SA baseline, stopped by the time limit."""
    r = simulated_annealing(g.points, max_nodes=g.K, samples=10**9, seed=seed, time_limit=budget)
    return r.linkage, {"samples": r.samples, "samples_per_second": r.samples_per_second,
                       "stopped_by": r.stopped_by}


# ---- the pylinkage DE peer -------------------------------------------------------------------

DE_BOUNDS = ([-1.5, -1.5, 0.02, 0.0, -1.0, -1.5, -1.5, 0.05, 0.05, -1.0, 0.02, 0.02, -1.0],
             [1.5, 1.5, 1.0, 2 * math.pi, 1.0, 1.5, 1.5, 3.0, 3.0, 1.0, 3.0, 3.0, 1.0])
"""Bounds of the DE vector in normalized units (target box centred, larger side 1): crank centre
x, y; radius; phase; turning sense (sign); ground pivot x, y; rocker pin rods to the motor node and
the pivot; its orientation (sign); coupler point rods to the motor node and the rocker pin; its
orientation (sign)."""
DE_CHECK = 180
"""Crank angles (besides the T samples) at which DE candidates must assemble."""
DE_MARGIN = math.radians(1.0)
"""DE asks for this much more than the minimum transmission angle, as refinement does."""


class FourBarCarrier:
    """The object pylinkage's DE wrapper optimizes: it only reads ``get_constraints()`` (one value
    per dimension; the DE bounds are given explicitly) and ``get_coords()`` (passed back to the
    objective, unused here)."""

    def get_constraints(self) -> list[float]:
        return [(lo + hi) / 2 for lo, hi in zip(*DE_BOUNDS)]

    def get_coords(self) -> list[tuple[float, float]]:
        return []


def _four_bar_paths(x: np.ndarray, angles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """End-effector paths ``(P, n, 2)`` and the smaller |sin| of the two dyads ``(P, n)`` of the DE
    vectors ``x`` ``(P, 13)`` (NaN where a four-bar does not assemble)."""
    cx, cy, r, phase, sense, fx, fy, l1, l2, o1, l3, l4, o2 = (c[:, None] for c in x.T)
    turn = phase + np.sign(sense) * angles
    motor = np.stack([cx + r * np.cos(turn), cy + r * np.sin(turn)], axis=-1)
    pivot = np.stack([fx, fy], axis=-1)
    pin, _, s1 = dyad(motor, pivot, l1, l2, np.where(o1 < 0, -1.0, 1.0))
    point, _, s2 = dyad(motor, pin, l3, l4, np.where(o2 < 0, -1.0, 1.0))
    return point, np.minimum(np.abs(s1), np.abs(s2))


def de_objective(x: np.ndarray, unit: np.ndarray, angles: np.ndarray, min_sin: float) -> np.ndarray:
    """Per DE vector (rows of ``x`` ``(P, 13)``): the mean squared error at the samples
    (``rms_rel^2``) of a valid four-bar; otherwise 10 plus the fraction of check angles where it
    fails or is too close to a singularity (so DE is led towards mechanisms that assemble)."""
    path, sin = _four_bar_paths(np.atleast_2d(x), angles)
    bad = ~(sin >= min_sin)
    err = path[:, : len(unit)] - unit
    with np.errstate(invalid="ignore"):
        mse = np.mean(np.einsum("pij,pij->pi", err, err), axis=1)
    return np.where(bad.any(axis=1), 10.0 + bad.mean(axis=1), mse)


def de_linkage(x: np.ndarray) -> Linkage:
    """The four-bar of DE vector ``x`` (normalized units)."""
    cx, cy, r, phase, sense, fx, fy, l1, l2, o1, l3, l4, o2 = (float(v) for v in x)
    nodes = (Node("crank", "motor"), Node("ground", "fixed", position=(fx, fy)),
             Node("rocker", "movable", parents=("crank", "ground"), lengths=(l1, l2),
                  orientation=int(math.copysign(1, o1))),
             Node("coupler", "movable", parents=("crank", "rocker"), lengths=(l3, l4),
                  orientation=int(math.copysign(1, o2))))
    motor = Motor(center=(cx, cy), radius=r, phase=phase % (2 * math.pi), direction=int(math.copysign(1, sense)))
    return Linkage(motor, nodes, "coupler")


def run_de(g: GalleryTarget, budget: float, seed: int) -> tuple[Linkage | None, dict]:
    """pylinkage's DE on a four-bar, restarted until ``budget`` seconds are spent."""
    from pylinkage.optimization import differential_evolution_optimization

    unit, norm = normalize(g.points)
    angles = np.concatenate([crank_angles(len(unit)), crank_angles(DE_CHECK)])
    min_sin = math.sin(DEFAULT_MIN_TRANSMISSION_ANGLE + DE_MARGIN)
    deadline = time.perf_counter() + budget
    best_x, best_f, restarts = None, math.inf, 0

    def fitness(_linkage, dims, _coords) -> np.ndarray:
        # scipy's vectorized mode hands the whole population over, one column per member.
        return de_objective(np.asarray(dims).T, unit, angles, min_sin)

    def stop(intermediate_result) -> None:
        if time.perf_counter() > deadline:
            raise StopIteration

    while time.perf_counter() < deadline - 0.5:
        ensemble = differential_evolution_optimization(
            fitness, FourBarCarrier(), bounds=DE_BOUNDS, order_relation=min, maxiter=100_000,
            popsize=15, tol=1e-10, seed=seed * 1000 + restarts, verbose=False, polish=False,
            callback=stop, init="sobol", vectorized=True, updating="deferred")
        member = ensemble[0]
        restarts += 1
        if member.scores["score"] < best_f:
            best_f, best_x = float(member.scores["score"]), np.asarray(member.dimensions, dtype=float)
    if best_x is None or best_f >= 10.0:
        return None, {"restarts": restarts, "best_objective": best_f}
    return norm.linkage_to_user(de_linkage(best_x)), {"restarts": restarts, "best_objective": best_f}


RUNNERS: dict[str, Callable[[GalleryTarget, float, int], tuple[Linkage | None, dict]]] = {
    "pipeline": run_pipeline, "incumbent": run_incumbent, "SA": run_sa, "DE": run_de}


# ---- the comparison --------------------------------------------------------------------------

def winners(row: dict) -> list[str]:
    """The methods with the least valid rms_rel on one target (ties: exact, or within TIE)."""
    errs = {m: row[m]["rms_rel"] for m in ran(row) if row[m]["valid"] and row[m]["rms_rel"] is not None}
    if not errs:
        return []
    best = min(errs.values())
    return [m for m, e in errs.items() if (e <= EXACT and best <= EXACT) or e <= best * (1 + TIE)]


def ran(row: dict) -> tuple[str, ...]:
    """The methods of :data:`METHODS` that ran on ``row``'s target (``--methods``)."""
    return tuple(m for m in METHODS if m in row)


def versus(rows: list[dict], a: str, b: str) -> tuple[int, int, int]:
    """(a better, tie, b better) over the targets, by valid rms_rel (invalid counts as infinite)."""
    counts = [0, 0, 0]
    for row in rows:
        ea, eb = (row[m]["rms_rel"] if row[m]["valid"] and row[m]["rms_rel"] is not None else math.inf for m in (a, b))
        tie = ea == eb or (ea <= EXACT and eb <= EXACT) or \
            (math.isfinite(ea) and math.isfinite(eb) and abs(ea - eb) <= TIE * max(ea, eb))
        counts[1 if tie else (0 if ea < eb else 2)] += 1
    return counts[0], counts[1], counts[2]


def cell(res: dict) -> str:
    if res["rms_rel"] is None:
        return "none"
    return fmt(res["rms_rel"]) + ("" if res["valid"] else " (invalid)")


def _pipeline_details(extra: dict) -> list:
    """The pipeline's detail cells: its MICP rounds (or why it was skipped), gap, incumbent
    passes and the source of its answer (runs before the time policy recorded neither)."""
    skipped = extra.get("micp_skipped")
    micp = "; ".join(f"{r['status']} {fmt(r['wall_time'])} s" for r in extra["micp_rounds"]) or \
        (f"skipped: {skipped.split(' (')[0]}" if skipped else "not run")
    return [micp, fmt(extra["gap"]), extra.get("incumbent_passes", "-"), extra.get("best_source", "-")]


DETAILS: dict[str, tuple[tuple[str, ...], Callable[[dict], list]]] = {
    "pipeline": (("pipeline MICP rounds", "pipeline gap", "incumbent passes", "pipeline answer from"),
                 _pipeline_details),
    "SA": (("SA samples",), lambda extra: [extra["samples"]]),
    "DE": (("DE restarts",), lambda extra: [extra["restarts"]]),
}
"""Per method: the head of its detail columns and the cells of one run's ``extra``."""


def _not_run(methods: tuple[str, ...]) -> str:
    """The results line's note on the methods of :data:`METHODS` that did not run."""
    missing = [m for m in METHODS if m not in methods]
    return f" (not re-run here: {', '.join(missing)}; see the other variants)" if missing else ""


def markdown(rows: list[dict], args: argparse.Namespace, info: dict) -> list[str]:
    methods = ran(rows[0]) if rows else METHODS
    lines = [f"# Methods at equal wall time ({args.time:g} s per method and target, seed {args.seed})", "",
             machine_line(info), "",
             f"Command: `{args.command}`", "",
             f"Methods run: {', '.join(methods)}" + _not_run(methods),
             "",
             "Exact rms_rel of the verified answer (re-simulated over the full cycle in the target's units; "
             "nodes in brackets); best per target in the last column.", ""]
    body = []
    for row in rows:
        cells = [f"{cell(row[m])} [{row[m]['nodes'] or '-'}]" for m in methods]
        body.append([row["target"], row["K"], row["T"], *cells, ", ".join(winners(row)) or "-"])
    lines += table(["target", "K", "T", *methods, "best"], body)
    lines += ["", "Wall time actually used (s) and method details:", ""]
    heads = [h for m in methods if m in DETAILS for h in DETAILS[m][0]]
    lines += table(["target", *(f"{m} (s)" for m in methods), *heads],
                   [[row["target"], *(row[m]["wall"] for m in methods),
                     *(cell_ for m in methods if m in DETAILS for cell_ in DETAILS[m][1](row[m]["extra"]))]
                    for row in rows])
    lines += ["", "Head to head (better / tie / worse, invalid = worse):", ""]
    pairs = [(a, b) for a, b in (("pipeline", "SA"), ("pipeline", "DE"), ("pipeline", "incumbent"), ("incumbent", "SA"))
             if a in methods and b in methods]
    lines += table(["comparison", "better", "tie", "worse"], [[f"{a} vs {b}", *versus(rows, a, b)] for a, b in pairs])
    lines += ["", "Notes:", "",
              f"- Ties: both rms_rel below {EXACT:g}, or within a relative {TIE:g} of each other.",
              "- pipeline: `synthesize(target, max_nodes=K, pieces=S, solver=\"highs\", time_limit=budget)`, "
              "under the time policy of `docs/architecture.md`: its incumbent stage is the "
              "incumbent engine alone, fit for fit (same work budget, the whole time limit), an exact answer "
              "ends the run (MICP 'skipped: the answer is exact'), the MICP gets the time left and stops once "
              "stalled, and what it leaves goes to further incumbent passes on the best topologies "
              "('incumbent passes' counts the first). Runs whose table has '-' there predate the policy: "
              "their incumbent stage got half of the budget.",
              "- incumbent: the same call with `micp=False` (the whole budget to the incumbent engine).",
              "- SA: `simulated_annealing(target, max_nodes=K, time_limit=budget)`; the paper gives SA "
              "1,000,000 samples, the column 'SA samples' is what the budget allowed here.",
              "- DE: pylinkage 1.3.0 `differential_evolution_optimization` (scipy's DE, popsize 15, "
              "best1bin, Sobol init, no polish, vectorized over the population), restarted with a new seed "
              "until the budget ends. pylinkage's own synthesis functions are not used (they return no "
              "solution on timed targets, as reported in the issue), so DE optimizes a **four-bar with "
              "coupler point only** (13 parameters: crank centre, radius, phase, turning sense, ground pivot, "
              "four rod lengths, two assembly signs) in the normalized frame, and the error is computed with "
              "**our** kinematics (`linkage_micp.kinematics.dyad`), not pylinkage's; candidates must assemble "
              f"with transmission angles of at least 11 deg at {DE_CHECK} crank angles plus the samples. "
              "Its answer is scored by the same exact verification as the others.",
              "- 'invalid': the returned linkage fails `verify` (locks, or transmission angle below the default 5 deg); "
              "'none': no linkage returned."]
    return lines


def measure(g: GalleryTarget, method: str, budget: float, seed: int) -> tuple[Linkage | None, dict]:
    """One method on one target (one independent run): its answer and its exact score."""
    (linkage, extra), wall = timed(RUNNERS[method], g, budget, seed)
    return linkage, {**score(linkage, g.points), "wall": wall, "extra": extra}


def progress_line(run: tuple[Linkage | None, dict]) -> str:
    """One run's score on one line."""
    res = run[1]
    return f"rms_rel {fmt(res['rms_rel']):>9} valid {res['valid']!s:<5} {res['wall']:6.1f} s"


def save_linkage(linkage: Linkage | None, name: str, target: str, method: str) -> str | None:
    """Write one answer under ``results/compare_methods/linkages/<name>/``; its path relative to
    ``benchmarks/``."""
    if linkage is None:
        return None
    path = linkage_dir("compare_methods", name) / f"{target}_{method}.json"
    linkage.save(path)
    return relative(path)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help=f"targets {', '.join(QUICK_TARGETS)} at 20 s")
    ap.add_argument("--time", type=float, help="seconds per method and target (default 20 quick, 120 full)")
    ap.add_argument("--targets", nargs="+", help="gallery names (default: quick set or all)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--methods", nargs="+", choices=METHODS,
                    help=f"methods to run (default: all of {', '.join(METHODS)})")
    ap.add_argument("--render", action="store_true",
                    help="no runs: rewrite the markdown of this variant from its JSON (after a change of the tables)")
    add_runner_arguments(ap, default=1)   # serial unless asked
    args = ap.parse_args()
    default_time = 20.0 if args.quick else 120.0
    args.time = args.time or default_time
    args.command = command("compare_methods.py", sys.argv[1:])
    targets = gallery(args.targets or (QUICK_TARGETS if args.quick else None))
    methods = tuple(m for m in METHODS if m in (args.methods or METHODS))
    name = variant(args.quick, args.time, default_time, args.targets) + \
        option_suffix(methods=(list(methods), list(METHODS)), workers=(args.workers, 1))
    if args.render:
        render_results("compare_methods", name, args, markdown)
        return
    info = machine()
    tasks = {f"{g.name} {method}": (g, method, args.time, args.seed) for g in targets for method in methods}
    runs = iter(run_tasks(args, measure, tasks, describe=progress_line))
    rows = []
    for g in targets:
        row = {"target": g.name, "K": g.K, "S": g.S, "T": g.T}
        for method in methods:
            linkage, result = next(runs)
            row[method] = {**result, "linkage": save_linkage(linkage, name, g.name, method)}
        row["best"] = winners(row)
        rows.append(row)
    info = finish_machine(info)
    write_results("compare_methods", name, markdown(rows, args, info),
                  {"machine": info, "command": args.command, "variant": name, "time_per_method": args.time,
                   "seed": args.seed, "methods": methods, "rows": rows})


if __name__ == "__main__":
    main()
