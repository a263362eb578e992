"""The ``synth`` subcommand: its arguments, the design constraints they name, and its handler."""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

from ..enumeration import MAX_ENUMERATED_NODES
from ..errors import OptionsError, SolverUnavailableError
from ..outputs import Preforked, reserve
from ..plotting import prepare
from ..target import load_target
from ..verify import DEFAULT_MIN_TRANSMISSION_ANGLE
from .common import (PROG, add_runner_arguments, add_timing, closed_path, integer, number, runner_keywords, subcommand,
                     synthesis_time)
from .signals import SIGNALS, signal_exit

# -- synth -------------------------------------------------------------------------------------
def _synth_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", metavar="TARGET.csv", type=Path, help="target curve (x,y CSV)")
    parser.add_argument("--max-nodes", type=integer(3, MAX_ENUMERATED_NODES), required=True, metavar="K",
                        help=f"most nodes: motor + fixed + movable, 3 to {MAX_ENUMERATED_NODES}")
    parser.add_argument("--pieces", type=integer(2), default=9, metavar="S",
                        help="breakpoints of the MICP's square bounds, >= 2 (default 9)")
    parser.add_argument("--solver", choices=("highs", "scip", "gurobi"), default="highs")
    parser.add_argument("--time-limit", type=number(positive=True), default=50.0, metavar="SECONDS",
                        help="wall-clock limit of the whole command, start-up and writing the files included "
                             "(default 50; the synthesis gets what is left, less 5 %% of it, at most 5 s, for the files)")
    parser.add_argument("--min-angle", type=number(0.0, 90.0), default=math.degrees(DEFAULT_MIN_TRANSMISSION_ANGLE),
                        metavar="DEG", help="smallest transmission angle over the whole cycle, "
                                            "in [0, 90) degrees (default 5)")
    parser.add_argument("--seed", type=integer(0), default=0, metavar="N", help="seed of the random starts, >= 0")
    parser.add_argument("--no-micp", action="store_true", help="incumbent engine and refinement only")
    parser.add_argument("--exact-rms-rel", type=number(0.0, 1.0), metavar="E",
                        help="rms_rel at which an answer is exact: the search stops and the MICP is skipped "
                             "(default: from the precision the target CSV is written with, at least 1e-10); "
                             "0 has the MICP try to prove an exact answer optimal")
    parser.add_argument("--proof-time", type=number(0.0), metavar="SECONDS",
                        help="seconds the class bounds may spend proving an exact answer optimal (default 30; "
                             "0: an exact answer ends the run at once)")
    parser.add_argument("--class-boxes", type=integer(0), metavar="N",
                        help="work budget of the class bounds of the 3- and 4-node linkages, in boxes "
                             "(default 50000; 0: none)")
    parser.add_argument("--fix-center", type=_point, metavar="X,Y", help="pin the crank centre (user units)")
    parser.add_argument("--fix-pivot", type=_point, action="append", default=[], metavar="X,Y",
                        help="a fixed pivot at this point (user units; repeatable)")
    parser.add_argument("--region", type=Path, metavar="POLYGON.csv",
                        help="every node but the end effector stays inside this convex polygon (x,y CSV, "
                             "counter-clockwise)")
    parser.add_argument("--forbid", type=Path, action="append", default=[], metavar="POLYGON.csv",
                        help="no node enters this convex polygon (repeatable)")
    parser.add_argument("--min-rod", type=number(positive=True), metavar="LENGTH",
                        help="shortest rod and crank (user units)")
    parser.add_argument("--max-rod", type=number(positive=True), metavar="LENGTH",
                        help="longest rod and crank (user units)")
    parser.add_argument("--nodes", type=_count, metavar="N|LO:HI",
                        help="exactly N nodes, or between LO and HI (either may be left out)")
    parser.add_argument("--rods", type=_count, metavar="N|LO:HI",
                        help="exactly N rods (crank + 2 per movable node), or between LO and HI")
    add_timing(parser)
    parser.add_argument("--samples", type=integer(4), metavar="T",
                        help="timed: target rows the fits and the MICP use, every k-th row, so T must divide the "
                             "row count (default: all rows up to 24, else the largest divisor of the row count up "
                             "to 24), verification scores every row; --timing free: the drawing resampled to T "
                             "points equally spaced in arc length (default: its points up to 24, else 24)")
    parser.add_argument("--solutions", type=integer(1), default=1, metavar="K",
                        help="up to K verified linkages of distinct topologies, written to DIR/1, DIR/2, ...")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="writes linkage.json, report.json, figure.png, animation.gif; a new directory or "
                             "one a previous synth wrote (replaced whole when the run ends)")
    parser.add_argument("--quiet", action="store_true", help="no progress on stderr")
    add_runner_arguments(parser, default=1)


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


def _class_keywords(args: argparse.Namespace) -> dict:
    """``proof_time`` and ``class_boxes`` when given (else synthesize's defaults)."""
    given = {"proof_time": args.proof_time, "class_boxes": args.class_boxes}
    return {key: value for key, value in given.items() if value is not None}


def _design_constraints(args: argparse.Namespace) -> list:
    """The design constraints named on the command line (linkage_micp.constraints, which imports
    Pyomo: only when one is named)."""
    named = (args.fix_center, args.region, args.min_rod, args.max_rod, args.nodes, args.rods)
    if all(value is None for value in named) and not args.fix_pivot and not args.forbid:
        return []
    from ..constraints import BoundedRegion, FixedCentre, FixedPivot, ForbiddenRegion, RodLengthLimits, SizeLimits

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


def _solver_ready(args: argparse.Namespace) -> None:
    """An OptionsError in CLI terms, before any search, when ``--solver`` cannot run."""
    from ..micp_base import SOLVER_MODULES, check_available

    if args.no_micp:
        return
    try:
        check_available(args.solver)
    except SolverUnavailableError as exc:
        why = f"has no usable licence ({exc.__cause__})" if exc.__cause__ is not None else \
            f"needs the Python package {SOLVER_MODULES[args.solver]!r}, which is not installed"
        raise OptionsError(f"--solver {args.solver} {why}; use --solver highs or --solver scip, "
                           "or --no-micp for the incumbent engine only") from None


@subcommand("synth", "synthesize a verified linkage that traces a target curve", _synth_arguments)
def _synth(args: argparse.Namespace) -> int:
    """Check everything, hold ``--out``, search, then write ``--out`` whole (see the module docstring)."""
    from ..progress import StageProgress
    from ..synthesis import synthesize

    closed = closed_path(args)
    _solver_ready(args)
    target = load_target(args.target)
    constraints = _design_constraints(args)
    with Preforked(prepare), reserve(args.out):   # the files' writer imports matplotlib during the search
        with StageProgress(args.time_limit, quiet=args.quiet) as progress:
            result = synthesize(target, max_nodes=args.max_nodes, pieces=args.pieces, solver=args.solver,
                                time_limit=synthesis_time(args.time_limit, args.started),
                                min_transmission_angle=math.radians(args.min_angle),
                                seed=args.seed, micp=not args.no_micp, constraints=constraints,
                                solutions=args.solutions, samples=args.samples, timing=args.timing, closed=closed,
                                exact_rms_rel=args.exact_rms_rel, **_class_keywords(args),
                                progress=progress, **runner_keywords(args))
        with SIGNALS.deferred():
            written = result.save(args.out)
    print(result.summary())
    print("wrote " + ", ".join(str(p) for p in written.values()))
    if result.interrupted is not None:
        kept = "the best verified linkage found before it" if result.ok else "the report (no verified linkage yet)"
        print(f"{PROG}: error: interrupted by {result.interrupted}; {args.out} holds {kept}", file=sys.stderr)
        return signal_exit(result.interrupted)
    if not result.ok and result.infeasible:
        named = "; ".join(repr(c) for c in result.conflict or ()) or "none: the MICP's own box and rod bounds"
        how = "proven by the MICP" if result.rounds else f"no topology of at most {args.max_nodes} nodes meets them"
        print(f"{PROG}: error: the design constraints cannot all be met ({how}); "
              f"conflicting: {named}", file=sys.stderr)
        return 4
    if not result.ok:
        print(f"{PROG}: error: no verified linkage found within {args.time_limit:g} s "
              "(raise --time-limit or --max-nodes, or lower --min-angle)", file=sys.stderr)
        return 3
    return 0
