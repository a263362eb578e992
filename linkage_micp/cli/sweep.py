"""Subcommands that run many tasks, optionally on Dask workers: ``sweep`` and ``bound``."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..enumeration import MAX_ENUMERATED_NODES
from ..target import load_target
from ..verify import DEFAULT_MIN_TRANSMISSION_ANGLE
from .common import PROG, add_runner_arguments, integer, number, runner_keywords, runner_of, subcommand

# -- sweep -------------------------------------------------------------------------------------
def _sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """``sweep TARGETS_DIR [--grid FILE] [--max-nodes K ...] --out DIR [--workers N | --scheduler ADDR]``."""
    parser.add_argument("targets", type=Path, metavar="TARGETS_DIR", help="folder of target curves (x,y CSV)")
    parser.add_argument("--grid", type=Path, metavar="FILE",
                        help="settings to sweep: JSON list of objects or TOML [[settings]] tables, keys as "
                             "synthesize's keywords (min_angle in degrees); see linkage_micp.sweep.load_grid")
    parser.add_argument("--max-nodes", type=integer(3, MAX_ENUMERATED_NODES), metavar="K",
                        help="max_nodes of every settings")
    parser.add_argument("--pieces", type=integer(2), metavar="S", help="pieces of every settings")
    parser.add_argument("--solver", choices=("highs", "scip", "gurobi"))
    parser.add_argument("--time-limit", type=number(positive=True), metavar="SECONDS", help="time_limit of every run")
    parser.add_argument("--min-angle", type=number(0.0, 90.0), metavar="DEG", help="minimum transmission angle (degrees, [0, 90))")
    parser.add_argument("--seed", type=integer(0))
    parser.add_argument("--no-micp", action="store_true", help="incumbent engine and refinement only")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="DIR/<target>/<settings>/ per run, DIR/summary.csv, summary.md, grid.png")
    add_runner_arguments(parser)
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


@subcommand("sweep", "one synthesis per target and settings, in parallel, resumable", _sweep_arguments)
def _sweep(args: argparse.Namespace) -> int:
    """Run :func:`linkage_micp.sweep.sweep`; the command-line settings apply to every grid entry
    that does not set them. Exit 0 when every run ended (with or without a linkage), 3 when some
    raised (re-run the command to try them again)."""
    from ..sweep import load_grid, sweep

    base = {key: value for key, value in (("max_nodes", args.max_nodes), ("pieces", args.pieces),
                                          ("solver", args.solver), ("time_limit", args.time_limit),
                                          ("min_angle", args.min_angle), ("seed", args.seed))
            if value is not None}
    if args.no_micp:
        base["micp"] = False
    grid = load_grid(args.grid) if args.grid is not None else [{}]
    result = sweep(args.targets, [{**base, **entry} for entry in grid], out=args.out, quiet=args.quiet,
                   **runner_keywords(args))
    ok = sum(row["status"] == "ok" for row in result.rows)
    print(f"{len(result.rows)} run(s), {ok} with a verified linkage; wrote "
          + ", ".join(str(p) for p in result.files.values()))
    for row in result.failed:
        print(f"{PROG}: error: {row['target']}/{row['settings']} failed: {row['message']}", file=sys.stderr)
    return 3 if result.failed else 0


# -- bound -------------------------------------------------------------------------------------
def _bound_arguments(parser: argparse.ArgumentParser) -> None:
    """``bound TARGET.csv --max-nodes K [--time-limit S] [--workers N | --scheduler ADDRESS] --out DIR``."""
    parser.add_argument("target", metavar="TARGET.csv", type=Path, help="target curve (x,y CSV)")
    parser.add_argument("--max-nodes", type=integer(3, MAX_ENUMERATED_NODES), required=True, metavar="K",
                        help="the class: every linkage of 3 to K nodes")
    parser.add_argument("--time-limit", type=number(positive=True), metavar="SECONDS",
                        help="stop the search (the bound stays valid)")
    parser.add_argument("--max-boxes", type=integer(1), metavar="N", help="budget of boxes (deterministic)")
    parser.add_argument("--box", type=number(0.5), default=1.5, metavar="B", help="nodes in [-B, B]^2, normalized units")
    parser.add_argument("--min-rod", type=number(positive=True), default=0.1, metavar="L", help="shortest rod and crank, normalized units")
    parser.add_argument("--min-angle", type=number(0.0, 90.0), default=math.degrees(DEFAULT_MIN_TRANSMISSION_ANGLE), metavar="DEG",
                        help="smallest transmission angle at the samples (default 5)")
    add_runner_arguments(parser, default=1)
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="writes DIR/bound.json")


@subcommand("bound", "a proven lower bound on the error of every linkage of at most K nodes", _bound_arguments)
def _bound(args: argparse.Namespace) -> int:
    """Write :meth:`linkage_micp.bounds.ClassBound.save`'s ``bound.json`` and print its summary."""
    from ..bounds import class_bound

    target = load_target(args.target)
    options = dict(box=args.box, min_length=args.min_rod, min_sin=math.sin(math.radians(args.min_angle)),
                   time_limit=args.time_limit, max_boxes=args.max_boxes)
    with runner_of(args) as runner:
        result = class_bound(target, args.max_nodes, runner=runner, **options)
    path = result.save(args.out)
    print(f"class of <= {args.max_nodes} nodes: lower bound rms_rel {result.lower_bound_rms_rel:.4g}, best met "
          f"{result.best_rms_rel:.4g}, {'complete' if result.complete else 'stopped early'}, {result.boxes} boxes, "
          f"{result.seconds:.1f} s")
    print(f"wrote {path}")
    return 0
