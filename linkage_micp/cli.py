"""The ``linkage-micp`` command line: synthesize, simulate, check, plot and animate linkages.

Linkages are ``linkage-micp/1`` JSON files and target curves are ``x,y`` CSV files, both as
``shared/linkage-format.md`` defines them. Every subcommand is one small function registered in
:data:`SUBCOMMANDS` together with the function that declares its arguments; :func:`main` builds
the parser from the registry, so a new subcommand is one decorated function::

    @subcommand("synth", "synthesize a linkage for a target curve", _synth_arguments)
    def _synth(args: argparse.Namespace) -> int: ...

Exit codes: ``0`` on success, ``1`` when an input is bad (missing file, malformed JSON or CSV,
any :class:`~linkage_micp.errors.LinkageMicpError`), ``2`` for a bad command line, ``3`` when
``synth`` finds no verified linkage in its time limit, ``4`` when ``synth`` proves its design
constraints infeasible (the message names the conflicting ones). Errors are one line on stderr,
``linkage-micp: error: ...``.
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


class _ProgressLine:
    """The live progress line of ``synth`` on stderr (redrawn in place on a terminal)."""

    def __init__(self, stream: TextIO) -> None:
        self.stream = stream
        self.live = stream.isatty()

    def __call__(self, stage: str, info: dict) -> None:
        best = info.get("best_rms_rel")
        bound, gap = info.get("bound"), info.get("gap")
        text = (f"[{info['elapsed']:6.1f}s] {stage:<9} best verified rms_rel "
                f"{'-' if best is None else f'{best:.3e}'}  MICP bound {'-' if bound is None else f'{bound:.4g}'}"
                f"  gap {'-' if gap is None or not math.isfinite(gap) else f'{gap:.3g}'}")
        if self.live:
            self.stream.write("\r" + text[:120].ljust(120))
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.live:
            self.stream.write("\n")


@subcommand("synth", "synthesize a verified linkage that traces a target curve", _synth_arguments)
def _synth(args: argparse.Namespace) -> int:
    from .synthesis import synthesize

    target = load_target(args.target)
    progress = _ProgressLine(sys.stderr)
    try:
        result = synthesize(target, max_nodes=args.max_nodes, pieces=args.pieces, solver=args.solver,
                            time_limit=args.time_limit, min_transmission_angle=math.radians(args.min_angle),
                            seed=args.seed, micp=not args.no_micp, constraints=_design_constraints(args),
                            solutions=args.solutions, progress=progress)
    finally:
        progress.close()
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


# -- bound -------------------------------------------------------------------------------------
def _bound_arguments(parser: argparse.ArgumentParser) -> None:
    """``bound TARGET.csv --max-nodes K [--time-limit S] [--workers N | --scheduler ADDRESS] --out DIR``."""
    parser.add_argument("target", metavar="TARGET.csv", type=Path, help="target curve (x,y CSV)")
    parser.add_argument("--max-nodes", type=_positive_int, required=True, metavar="K",
                        help="the class: every linkage of 3 to K nodes")
    parser.add_argument("--time-limit", type=float, metavar="SECONDS", help="stop the search (the bound stays valid)")
    parser.add_argument("--max-boxes", type=_positive_int, metavar="N", help="budget of boxes (deterministic)")
    parser.add_argument("--box", type=float, default=1.5, metavar="B", help="nodes in [-B, B]^2, normalized units")
    parser.add_argument("--min-rod", type=float, default=0.1, metavar="L", help="shortest rod and crank, normalized units")
    parser.add_argument("--min-angle", type=float, default=math.degrees(DEFAULT_MIN_TRANSMISSION_ANGLE), metavar="DEG",
                        help="smallest transmission angle at the samples (default 5)")
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_positive_int, metavar="N", help="run on a local dask cluster of N workers")
    where.add_argument("--scheduler", metavar="ADDRESS", help="run on this dask scheduler")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="writes DIR/bound.json")


@subcommand("bound", "a proven lower bound on the error of every linkage of at most K nodes", _bound_arguments)
def _bound(args: argparse.Namespace) -> int:
    """Write :meth:`linkage_micp.bounds.ClassBound.save`'s ``bound.json`` and print its summary."""
    from .bounds import class_bound
    from .errors import OptionsError

    target = load_target(args.target)
    if not 0 <= args.min_angle < 90:
        raise OptionsError(f"--min-angle must be in [0, 90) degrees, got {args.min_angle!r}")
    options = dict(box=args.box, min_length=args.min_rod, min_sin=math.sin(math.radians(args.min_angle)),
                   time_limit=args.time_limit, max_boxes=args.max_boxes)
    if args.workers is None and args.scheduler is None:
        result = class_bound(target, args.max_nodes, **options)
    else:
        try:
            from distributed import Client, LocalCluster
        except ImportError:
            raise OptionsError("--workers and --scheduler need dask.distributed: pip install 'linkage_micp[dask]'") from None
        if args.scheduler is not None:
            with Client(args.scheduler) as client:
                result = class_bound(target, args.max_nodes, client=client, **options)
        else:
            with LocalCluster(n_workers=args.workers, threads_per_worker=1, processes=True) as cluster, \
                    Client(cluster) as client:
                result = class_bound(target, args.max_nodes, client=client, **options)
    path = result.save(args.out)
    print(f"class of <= {args.max_nodes} nodes: lower bound rms_rel {result.lower_bound_rms_rel:.4g}, best met "
          f"{result.best_rms_rel:.4g}, {'complete' if result.complete else 'stopped early'}, {result.boxes} boxes, "
          f"{result.seconds:.1f} s")
    print(f"wrote {path}")
    return 0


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
