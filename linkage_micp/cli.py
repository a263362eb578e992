"""The ``linkage-micp`` command line: synthesize, simulate, check, plot and animate linkages.

Linkages are ``linkage-micp/1`` JSON files and target curves are ``x,y`` CSV files, both as
``shared/linkage-format.md`` defines them. Every subcommand is one small function registered in
:data:`SUBCOMMANDS` together with the function that declares its arguments; :func:`main` builds
the parser from the registry, so a new subcommand is one decorated function::

    @subcommand("synth", "synthesize a linkage for a target curve", _synth_arguments)
    def _synth(args: argparse.Namespace) -> int: ...

Exit codes: ``0`` on success, ``1`` when an input is bad (missing file, malformed JSON or CSV,
any :class:`~linkage_micp.errors.LinkageMicpError`), ``2`` for a bad command line, ``3`` when
``synth`` finds no verified linkage in its time limit (or when runs of ``sweep`` raised), ``4``
when ``synth`` proves its design constraints infeasible (the message names the conflicting ones).
Errors are one line on stderr, ``linkage-micp: error: ...``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TextIO

import numpy as np

from .errors import LinkageMicpError
from .kinematics import Simulation, simulate, trajectory_error
from .linkage import Linkage
from .target import load_target
from .verify import DEFAULT_MIN_TRANSMISSION_ANGLE

__all__ = ["PROG", "Subcommand", "SUBCOMMANDS", "subcommand", "build_parser", "main"]

PROG = "linkage-micp"


@dataclass(frozen=True)
class Subcommand:
    """One subcommand: its name, one-line help, argument declarations and the function it runs."""

    name: str
    help: str
    arguments: Callable[[argparse.ArgumentParser], None]
    run: Callable[[argparse.Namespace], int]


SUBCOMMANDS: dict[str, Subcommand] = {}
"""The registry :func:`build_parser` reads, in the order the subcommands were registered."""


def subcommand(
    name: str, help: str, arguments: Callable[[argparse.ArgumentParser], None]
) -> Callable[[Callable[[argparse.Namespace], int]], Callable[[argparse.Namespace], int]]:
    """Register the decorated function as subcommand ``name`` (it returns the exit code)."""

    def register(run: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        SUBCOMMANDS[name] = Subcommand(name, help, arguments, run)
        return run

    return register


# -- shared argument types and helpers ---------------------------------------------------------
def _positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a positive integer, got {value}")
    return value


def _add_linkage(parser: argparse.ArgumentParser) -> None:
    """The positional LINKAGE.json argument every subcommand takes."""
    parser.add_argument("linkage", type=Path, metavar="LINKAGE.json", help="linkage file (format linkage-micp/1)")


def _warn_if_locked(sim: Simulation) -> None:
    """Report on stderr where a simulated linkage fails to assemble."""
    if sim.failure is not None:
        f = sim.failure
        print(f"{PROG}: warning: the linkage locks at t = {f.angle:.6g} rad "
              f"({math.degrees(f.angle):.2f} deg, step {f.angle_index}): node {f.node!r} does not assemble; "
              "positions are nan where the linkage is not assembled", file=sys.stderr)


def _write_csv(out: TextIO, header: Sequence[str], rows: np.ndarray) -> None:
    """CSV with a header line; each float as its ``repr`` (exact round trip), ``nan`` where not assembled."""
    out.write(",".join(header) + "\n")
    out.writelines(",".join(map(repr, row)) + "\n" for row in rows.tolist())


# -- simulate ----------------------------------------------------------------------------------
def _simulate_arguments(parser: argparse.ArgumentParser) -> None:
    """``simulate LINKAGE.json [--steps N] [--out PATH.csv]``."""
    _add_linkage(parser)
    parser.add_argument("--steps", type=_positive_int, default=360, metavar="N",
                        help="crank angles t = 2*pi*k/N over one cycle (default 360)")
    parser.add_argument("--out", type=Path, metavar="PATH.csv",
                        help="write t and every node's x, y; without it the end-effector path is "
                             "printed as an x,y target CSV")


@subcommand("simulate", "positions over one crank cycle as CSV", _simulate_arguments)
def _simulate(args: argparse.Namespace) -> int:
    """Every node's CSV to ``--out``, or the end-effector path as a target CSV on stdout."""
    linkage = Linkage.load(args.linkage)
    sim = simulate(linkage, args.steps)
    _warn_if_locked(sim)
    if args.out is None:
        _write_csv(sys.stdout, ("x", "y"), sim.end_effector_path)
        return 0
    header = ["t"] + [f"{node_id}_{axis}" for node_id in linkage.ids for axis in ("x", "y")]
    rows = np.column_stack([sim.angles, sim.positions.reshape(len(sim.angles), -1)])
    with open(args.out, "w", newline="") as out:
        _write_csv(out, header, rows)
    print(f"wrote {args.out} ({len(rows)} crank angles x {len(linkage.ids)} nodes)")
    return 0


# -- check -------------------------------------------------------------------------------------
def _check_arguments(parser: argparse.ArgumentParser) -> None:
    """``check LINKAGE.json TARGET.csv``."""
    _add_linkage(parser)
    parser.add_argument("target", type=Path, metavar="TARGET.csv", help="target curve (header x,y)")


@subcommand("check", "trajectory error of a linkage against a target, as JSON", _check_arguments)
def _check(args: argparse.Namespace) -> int:
    """Print :meth:`TrajectoryError.to_dict` (``assembles``, ``rms_rel``, ``sum_sq``, ...) as JSON."""
    report = trajectory_error(Linkage.load(args.linkage), load_target(args.target))
    print(json.dumps(report.to_dict(), indent=2))
    return 0


# -- plot --------------------------------------------------------------------------------------
def _plot_arguments(parser: argparse.ArgumentParser) -> None:
    """``plot LINKAGE.json [TARGET.csv] --out FIG.png [--t ANGLE] [--title TEXT]``."""
    _add_linkage(parser)
    parser.add_argument("target", type=Path, nargs="?", metavar="TARGET.csv", help="optional target curve")
    parser.add_argument("--out", type=Path, required=True, metavar="FIG.png", help="figure file (png, svg, pdf)")
    parser.add_argument("--t", type=float, default=0.0, metavar="ANGLE", help="crank angle of the pose (radians)")
    parser.add_argument("--title", help="figure title (default: the linkage file name and rms_rel)")


@subcommand("plot", "draw a linkage, its path and an optional target", _plot_arguments)
def _plot(args: argparse.Namespace) -> int:
    """Save :func:`linkage_micp.plotting.save_figure`'s figure; with a target, its ``rms_rel`` is in the title."""
    from .plotting import save_figure

    linkage = Linkage.load(args.linkage)
    title = args.title or args.linkage.name
    target = None
    if args.target is not None:
        target = load_target(args.target)
        rms_rel = trajectory_error(linkage, target).rms_rel
        title += f"  (rms_rel = {rms_rel:.3g})" if math.isfinite(rms_rel) else ""
    save_figure(linkage, args.out, target=target, title=title, t=args.t)
    print(f"wrote {args.out}")
    return 0


# -- animate -----------------------------------------------------------------------------------
def _animate_arguments(parser: argparse.ArgumentParser) -> None:
    """``animate LINKAGE.json --out ANIM.gif [--frames N] [--fps N] [--target T.csv] [--title TEXT]``."""
    _add_linkage(parser)
    parser.add_argument("--out", type=Path, required=True, metavar="ANIM.gif", help="animated GIF to write")
    parser.add_argument("--frames", type=_positive_int, default=72, metavar="N", help="frames per cycle (default 72)")
    parser.add_argument("--fps", type=_positive_int, default=24, metavar="N", help="frames per second (default 24)")
    parser.add_argument("--target", type=Path, metavar="T.csv", help="optional target curve")
    parser.add_argument("--title", help="title (default: the linkage file name)")


@subcommand("animate", "animated GIF of one crank cycle", _animate_arguments)
def _animate(args: argparse.Namespace) -> int:
    """Write :func:`linkage_micp.plotting.animate`'s GIF."""
    from .plotting import animate

    linkage = Linkage.load(args.linkage)
    target = load_target(args.target) if args.target is not None else None
    animate(linkage, args.out, frames=args.frames, fps=args.fps, target=target,
            title=args.title or args.linkage.name)
    print(f"wrote {args.out} ({args.frames} frames)")
    return 0


# -- entry point -------------------------------------------------------------------------------
def _synth_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", metavar="TARGET.csv", type=Path, help="target curve (x,y CSV)")
    parser.add_argument("--max-nodes", type=_positive_int, required=True, metavar="K",
                        help="most nodes: motor + fixed + movable (>= 3)")
    parser.add_argument("--pieces", type=_positive_int, default=9, metavar="S",
                        help="breakpoints of the MICP's square bounds (default 9)")
    parser.add_argument("--solver", choices=("highs", "scip", "gurobi"), default="highs")
    parser.add_argument("--time-limit", type=float, default=50.0, metavar="SECONDS",
                        help="wall-clock limit of the synthesis (default 50; writing the files adds a few seconds)")
    parser.add_argument("--min-angle", type=float, default=math.degrees(DEFAULT_MIN_TRANSMISSION_ANGLE),
                        metavar="DEG", help="smallest transmission angle over the whole cycle (default 5)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-micp", action="store_true", help="incumbent engine and refinement only")
    parser.add_argument("--fix-center", type=_point, metavar="X,Y", help="pin the crank centre (user units)")
    parser.add_argument("--fix-pivot", type=_point, action="append", default=[], metavar="X,Y",
                        help="a fixed pivot at this point (user units; repeatable)")
    parser.add_argument("--region", type=Path, metavar="POLYGON.csv",
                        help="every node but the end effector stays inside this convex polygon (x,y CSV, "
                             "counter-clockwise)")
    parser.add_argument("--forbid", type=Path, action="append", default=[], metavar="POLYGON.csv",
                        help="no node enters this convex polygon (repeatable)")
    parser.add_argument("--min-rod", type=float, metavar="LENGTH", help="shortest rod and crank (user units)")
    parser.add_argument("--max-rod", type=float, metavar="LENGTH", help="longest rod and crank (user units)")
    parser.add_argument("--nodes", type=_count, metavar="N|LO:HI",
                        help="exactly N nodes, or between LO and HI (either may be left out)")
    parser.add_argument("--rods", type=_count, metavar="N|LO:HI",
                        help="exactly N rods (crank + 2 per movable node), or between LO and HI")
    parser.add_argument("--solutions", type=_positive_int, default=1, metavar="K",
                        help="up to K verified linkages of distinct topologies, written to DIR/1, DIR/2, ...")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="writes linkage.json, report.json, figure.png, animation.gif")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


def _count(text: str) -> int | tuple[int | None, int | None]:
    """``N`` or ``LO:HI`` (either side may be empty) as a count for SizeLimits (an argparse type)."""
    try:
        if ":" not in text:
            return int(text)
        low, high = text.split(":")
        return (int(low) if low else None, int(high) if high else None)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N or LO:HI (integers), got {text!r}") from None


def _point(text: str) -> tuple[float, float]:
    """``X,Y`` as two floats (an argparse type)."""
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected X,Y (two numbers), got {text!r}") from None
    return x, y


def _design_constraints(args: argparse.Namespace) -> list:
    """The design constraints named on the command line (linkage_micp.constraints)."""
    from .constraints import BoundedRegion, FixedCentre, FixedPivot, ForbiddenRegion, RodLengthLimits, SizeLimits

    out: list = []
    if args.fix_center is not None:
        out.append(FixedCentre(*args.fix_center))
    out += [FixedPivot(*point) for point in args.fix_pivot]
    if args.region is not None:
        out.append(BoundedRegion(load_target(args.region, min_rows=3)))
    out += [ForbiddenRegion(load_target(path, min_rows=3)) for path in args.forbid]
    if args.min_rod is not None or args.max_rod is not None:
        out.append(RodLengthLimits(min_length=args.min_rod, max_length=args.max_rod))
    if args.nodes is not None or args.rods is not None:
        out.append(SizeLimits(nodes=args.nodes, rods=args.rods))
    return out


@subcommand("synth", "synthesize a verified linkage that traces a target curve", _synth_arguments)
def _synth(args: argparse.Namespace) -> int:
    from .progress import StageProgress
    from .synthesis import synthesize

    target = load_target(args.target)
    with StageProgress(args.time_limit, quiet=args.quiet) as progress:
        result = synthesize(target, max_nodes=args.max_nodes, pieces=args.pieces, solver=args.solver,
                            time_limit=args.time_limit, min_transmission_angle=math.radians(args.min_angle),
                            seed=args.seed, micp=not args.no_micp, constraints=_design_constraints(args),
                            solutions=args.solutions, progress=progress)
    written = result.save(args.out)
    print(result.summary())
    print("wrote " + ", ".join(str(p) for p in written.values()))
    if not result.ok and result.infeasible:
        named = "; ".join(repr(c) for c in result.conflict or ()) or "none: the MICP's own box and rod bounds"
        print(f"{PROG}: error: the design constraints cannot all be met (proven by the MICP); "
              f"conflicting: {named}", file=sys.stderr)
        return 4
    if not result.ok:
        print(f"{PROG}: error: no verified linkage found within {args.time_limit:g} s "
              "(raise --time-limit or --max-nodes, or lower --min-angle)", file=sys.stderr)
        return 3
    return 0


# -- sweep -------------------------------------------------------------------------------------
def _sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """``sweep TARGETS_DIR [--grid FILE] [--max-nodes K ...] --out DIR [--workers N | --scheduler ADDR]``."""
    parser.add_argument("targets", type=Path, metavar="TARGETS_DIR", help="folder of target curves (x,y CSV)")
    parser.add_argument("--grid", type=Path, metavar="FILE",
                        help="settings to sweep: JSON list of objects or TOML [[settings]] tables, keys as "
                             "synthesize's keywords (min_angle in degrees); see linkage_micp.sweep.load_grid")
    parser.add_argument("--max-nodes", type=_positive_int, metavar="K", help="max_nodes of every settings")
    parser.add_argument("--pieces", type=_positive_int, metavar="S", help="pieces of every settings")
    parser.add_argument("--solver", choices=("highs", "scip", "gurobi"))
    parser.add_argument("--time-limit", type=float, metavar="SECONDS", help="time_limit of every run")
    parser.add_argument("--min-angle", type=float, metavar="DEG", help="minimum transmission angle (degrees)")
    parser.add_argument("--seed", type=int)
    parser.add_argument("--no-micp", action="store_true", help="incumbent engine and refinement only")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="DIR/<target>/<settings>/ per run, DIR/summary.csv, summary.md, grid.png")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, metavar="N",
                       help="worker processes of a local Dask cluster (default one per core; 1: serial, no Dask)")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT|FILE",
                       help="use the workers of a running Dask scheduler (its address or scheduler file)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")


@subcommand("sweep", "one synthesis per target and settings, in parallel, resumable", _sweep_arguments)
def _sweep(args: argparse.Namespace) -> int:
    """Run :func:`linkage_micp.sweep.sweep`; the command-line settings apply to every grid entry
    that does not set them. Exit 0 when every run ended (with or without a linkage), 3 when some
    raised (re-run the command to try them again)."""
    from .sweep import load_grid, sweep

    base = {key: value for key, value in (("max_nodes", args.max_nodes), ("pieces", args.pieces),
                                          ("solver", args.solver), ("time_limit", args.time_limit),
                                          ("min_angle", args.min_angle), ("seed", args.seed))
            if value is not None}
    if args.no_micp:
        base["micp"] = False
    grid = load_grid(args.grid) if args.grid is not None else [{}]
    result = sweep(args.targets, [{**base, **entry} for entry in grid], out=args.out, workers=args.workers,
                   scheduler=args.scheduler, quiet=args.quiet)
    ok = sum(row["status"] == "ok" for row in result.rows)
    print(f"{len(result.rows)} run(s), {ok} with a verified linkage; wrote "
          + ", ".join(str(p) for p in result.files.values()))
    for row in result.failed:
        print(f"{PROG}: error: {row['target']}/{row['settings']} failed: {row['message']}", file=sys.stderr)
    return 3 if result.failed else 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of every registered subcommand."""
    parser = argparse.ArgumentParser(prog=PROG, description="Synthesize, simulate, check and draw planar linkages.")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for command in SUBCOMMANDS.values():
        sub = commands.add_parser(command.name, help=command.help, description=command.help)
        command.arguments(sub)
        sub.set_defaults(run=command.run)
    return parser


def _one_line(exc: BaseException) -> str:
    """The message of ``exc`` on one line (an OSError names the file)."""
    if isinstance(exc, OSError) and exc.filename is not None:
        text = f"{exc.strerror or exc}: {exc.filename}"
    else:
        text = str(exc) or type(exc).__name__
    return " ".join(text.split())


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``linkage-micp`` on ``argv`` (default ``sys.argv[1:]``); return the exit code."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed the usage error (or --help)
        return exc.code if isinstance(exc.code, int) else 2
    try:
        return args.run(args)
    except (LinkageMicpError, OSError) as exc:
        print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
