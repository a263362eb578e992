"""A minimum transmission angle on shape targets: the pipeline against a plain multi-start fit.

For each target (``--targets``: gallery targets of ``benchmarks/targets/gallery.json``, or the
shapes of :data:`SHAPES`), minimum angle (``--angles``, degrees) and node bound K (``--nodes``)
two methods get ``--time`` seconds each:

- ``pipeline``: :func:`linkage_micp.synthesis.synthesize` with ``min_transmission_angle`` (the
  incumbent engine aims at the angle, refinement imposes it, verification checks it; the MICP
  stage unless ``--no-micp``);
- ``plain``: a multi-start least-squares fit written here, independent of the incumbent engine:
  for every topology of :func:`~linkage_micp.enumeration.topologies_up_to` in turn, a random
  pose (crank centre and every node's position at crank angle 0 uniform in the normalized box
  ``[-1, 1]^2``) is fitted by :func:`scipy.optimize.least_squares` (finite differences) to the
  residuals ``E(t_d) - target_d`` at the samples plus ``10 max(0, sin(angle + 1 deg) - |sin|)``
  at every dyad on ``4 T`` crank angles (1 where a dyad fails to assemble), until the time is
  spent; its best fit that verifies is kept.

Both answers are scored by :func:`linkage_micp.verify.verify` with the same minimum angle (dense
full cycle). ``ratio`` is the pipeline's rms_rel over the plain fit's (at most 1: no worse).

The foot path of issue #11 is ``benchmarks/targets/foot_path.csv``: the digitized drawing
``targets/digitized/foot_path.csv`` (ordered points, no timing; ``benchmarks/untimed.py``) resampled
to :data:`FOOT_PATH_ROWS` rows equally spaced in arc length along the closed curve
(:func:`~linkage_micp.target.resample_arc_length`), so row ``d`` is at crank angle ``2 pi d / T``:
a constant-speed trace. ``--make-foot-path`` writes it.

Usage::

    python benchmarks/min_angle.py --targets kidney heart foot_path --angles 20 30 --nodes 4 5 6
    python benchmarks/min_angle.py --targets heart --angles 20 --nodes 4 --time 60 --no-micp
    python benchmarks/min_angle.py --targets kidney heart --angles 30 --workers 2   # two cases at a time

``--workers N`` / ``--scheduler ADDR`` run the cases (target, angle, K) as independent tasks
(``_common.run_tasks``); both methods of a case stay in one task, one after the other, so each
gets the same share of the machine; each one's ``--time`` is its own wall clock.

Writes ``benchmarks/results/min_angle/<variant>.{md,json}``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from typing import Any

import numpy as np
from scipy.optimize import least_squares

from _common import (TARGETS, GalleryTarget, add_runner_arguments, command, finish_machine, fmt, gallery, machine,
                     machine_line, option_suffix, run_tasks, table, timed, variant, write_results)
from linkage_micp.enumeration import topologies_up_to
from linkage_micp.errors import LinkageFormatError
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage
from linkage_micp.synthesis import REFINE_MARGIN, synthesize
from linkage_micp.target import load_target, normalize, resample_arc_length
from linkage_micp.topology import Topology
from linkage_micp.verify import verify

PENALTY = 10.0
"""Weight of the plain fit's transmission-angle hinge."""

FOOT_PATH_ROWS = 20
"""Rows of the timed foot-path target (as many as ``heart``)."""

SHAPES = {"foot_path": TARGETS / "foot_path.csv"}
"""Shape targets outside the gallery: name -> timed CSV."""


def make_foot_path() -> None:
    """Write ``targets/foot_path.csv``: the digitized foot path resampled (module docstring)."""
    drawing = load_target(TARGETS / "digitized" / "foot_path.csv")
    points = resample_arc_length(drawing, FOOT_PATH_ROWS, closed=True)
    np.savetxt(SHAPES["foot_path"], points, delimiter=",", header="x,y", comments="", fmt="%.6f")


def targets(names: list[str]) -> list[GalleryTarget]:
    """The targets ``names``: shapes of :data:`SHAPES` and gallery targets, in the given order."""
    shapes = {n: GalleryTarget(n, 0, 0, 0, "shape", load_target(SHAPES[n])) for n in names if n in SHAPES}
    found = {g.name: g for g in gallery([n for n in names if n not in SHAPES])}
    return [shapes[n] if n in shapes else found[n] for n in names]


def _linkage(topology: Topology, p: np.ndarray) -> Linkage | None:
    """The linkage of parameters ``p`` (crank centre, then the pose at angle 0), or None."""
    try:
        return Linkage.from_pose(p[:2], 1, p[2:].reshape(-1, 2), topology.kinds, topology.parents,
                                 end_effector=topology.end_effector)
    except LinkageFormatError:
        return None


def _residuals(p: np.ndarray, topology: Topology, unit: np.ndarray, min_sin: float) -> np.ndarray:
    """End-effector errors at the samples and the angle hinge on ``4 T`` angles (1 where the
    linkage is no linkage or a dyad does not assemble)."""
    samples, movable = len(unit), [i for i, kind in enumerate(topology.kinds) if kind == "movable"]
    linkage = _linkage(topology, p)
    if linkage is None:
        return np.ones(2 * samples + 4 * samples * len(movable))
    sim = simulate(linkage, 4 * samples)
    error = np.nan_to_num(sim.end_effector_path[::4] - unit, nan=1.0).ravel()
    sines = np.nan_to_num(np.abs(sim.sin_angles[:, movable]), nan=0.0).ravel()
    return np.concatenate([error, PENALTY * np.maximum(0.0, min_sin - sines)])


def plain_fit(points: np.ndarray, max_nodes: int, angle: float, seconds: float, seed: int
              ) -> tuple[Linkage | None, int]:
    """The plain multi-start fit (module docstring): its best verified linkage (user units) and
    the number of starts it fitted."""
    unit, norm = normalize(points)
    rng = np.random.default_rng(seed)
    topologies = topologies_up_to(max_nodes)
    min_sin = math.sin(angle + REFINE_MARGIN)
    best, best_error, starts = None, math.inf, 0
    deadline = time.perf_counter() + seconds
    while time.perf_counter() < deadline:
        topology = topologies[starts % len(topologies)]
        start = rng.uniform(-1.0, 1.0, size=2 + 2 * topology.size)
        starts += 1
        fit = least_squares(_residuals, start, args=(topology, unit, min_sin), max_nfev=100 * len(start))
        linkage = _linkage(topology, fit.x)
        if linkage is None:
            continue
        linkage = norm.linkage_to_user(linkage)
        verdict = verify(linkage, points, min_transmission_angle=angle)
        if verdict.valid and verdict.error.rms_rel < best_error:
            best, best_error = linkage, verdict.error.rms_rel
    return best, starts


def _score(linkage: Linkage | None, points: np.ndarray, angle: float) -> dict[str, Any]:
    """rms_rel, validity, nodes and the dense-cycle transmission angle under ``angle``."""
    if linkage is None:
        return {"rms_rel": None, "valid": False, "nodes": None, "angle_deg": None}
    v = verify(linkage, points, min_transmission_angle=angle)
    return {"rms_rel": float(v.error.rms_rel) if v.valid else None, "valid": v.valid,
            "nodes": len(linkage.nodes), "angle_deg": math.degrees(v.transmission_angle)}


def run_case(points: np.ndarray, max_nodes: int, angle_deg: float, args: argparse.Namespace) -> dict[str, Any]:
    """Both methods on one target, angle and K."""
    angle = math.radians(angle_deg)
    result, seconds = timed(synthesize, points, max_nodes=max_nodes, min_transmission_angle=angle,
                            time_limit=args.time, seed=args.seed, micp=not args.no_micp)
    (plain, starts), plain_seconds = timed(plain_fit, points, max_nodes, angle, args.time, args.seed)
    pipeline, baseline = _score(result.linkage, points, angle), _score(plain, points, angle)
    ratio = None
    if pipeline["rms_rel"] is not None and baseline["rms_rel"]:
        ratio = pipeline["rms_rel"] / baseline["rms_rel"]
    return {"K": max_nodes, "angle_deg": angle_deg, "pipeline": pipeline, "pipeline_seconds": seconds,
            "plain": baseline, "plain_seconds": plain_seconds, "plain_starts": starts, "ratio": ratio}


def case_row(name: str, points: np.ndarray, max_nodes: int, angle_deg: float, args: argparse.Namespace
             ) -> dict[str, Any]:
    """The table row of one case: target ``name``, then :func:`run_case`'s fields."""
    return {"target": name, "T": len(points), **run_case(points, max_nodes, angle_deg, args)}


def progress_line(row: dict[str, Any]) -> str:
    """One finished case on one line."""
    return f"pipeline {fmt(row['pipeline']['rms_rel'])} plain {fmt(row['plain']['rms_rel'])} ratio {fmt(row['ratio'])}"


def markdown(rows: list[dict[str, Any]], args: argparse.Namespace, info: dict[str, Any]) -> list[str]:
    lines = ["# Minimum transmission angle: pipeline vs a plain multi-start fit", "",
             f"Command: `{args.command}` (seed {args.seed}).", machine_line(info), "",
             "rms_rel of the verified answer (dense cycle, angle >= the minimum); `-`: none verified.", ""]
    lines += table(["target", "T", "K", "min angle", "pipeline rms_rel", "angle", "nodes", "s",
                    "plain rms_rel", "angle", "nodes", "starts", "ratio"],
                   [[r["target"], r["T"], r["K"], r["angle_deg"], r["pipeline"]["rms_rel"], r["pipeline"]["angle_deg"],
                     r["pipeline"]["nodes"], r["pipeline_seconds"], r["plain"]["rms_rel"], r["plain"]["angle_deg"],
                     r["plain"]["nodes"], r["plain_starts"], r["ratio"]] for r in rows])
    return lines


def main(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--targets", nargs="+", default=["heart", "kidney", "jansen"])
    parser.add_argument("--angles", nargs="+", type=float, default=[20.0, 30.0])
    parser.add_argument("--nodes", nargs="+", type=int, default=[4, 5, 6])
    parser.add_argument("--time", type=float, default=120.0, help="seconds per method and case")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-micp", action="store_true", help="the pipeline without its MICP stage")
    parser.add_argument("--make-foot-path", action="store_true", help="write targets/foot_path.csv and stop")
    add_runner_arguments(parser, default=1)   # serial unless asked
    args = parser.parse_args(argv)
    if args.make_foot_path:
        make_foot_path()
        return 0
    args.command = command("min_angle.py", argv)
    info = machine()
    tasks = {f"{target.name} {angle:g} deg K={k}": (target.name, target.points, k, angle, args)
             for target in targets(args.targets) for angle in args.angles for k in args.nodes}
    rows = run_tasks(args, case_row, tasks, describe=progress_line)
    name = (variant(False, args.time, 120.0, args.targets)
            + option_suffix(angles=([f"{a:g}" for a in args.angles], ["20", "30"]), nodes=(args.nodes, [4, 5, 6]))
            + ("_nomicp" if args.no_micp else ""))
    write_results("min_angle", name, markdown(rows, args, finish_machine(info)),
                  {"command": args.command, "seed": args.seed, "machine": finish_machine(info), "rows": rows})
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
