"""The ``linkage-micp`` command line: synthesize, simulate, check, plot and animate linkages.

Linkages are ``linkage-micp/1`` JSON files and target curves are ``x,y`` CSV files, both as
``shared/linkage-format.md`` defines them. Every subcommand is one small function registered in
:data:`SUBCOMMANDS` together with the function that declares its arguments; :func:`main` builds
the parser from the registry, so a new subcommand is one decorated function::

    @subcommand("synth", "synthesize a linkage for a target curve", _synth_arguments)
    def _synth(args: argparse.Namespace) -> int: ...

Exit codes:

- ``0`` success;
- ``1`` a bad input (missing, binary or malformed JSON or CSV file, an output path that cannot be
  written, a solver that is not installed, another ``synth`` writing to the same ``--out``: any
  :class:`~linkage_micp.errors.LinkageMicpError` or OSError);
- ``2`` a bad command line (unknown option, a value out of its range, a figure name whose
  extension matplotlib cannot write);
- ``3`` ``synth`` found no verified linkage in its time limit, ``check``'s linkage does not
  assemble over the whole cycle (its JSON is still printed), or runs of ``sweep`` raised (re-run
  it to try them again);
- ``4`` ``synth`` proved its design constraints infeasible (the message names the conflicting ones);
- ``130`` / ``143`` stopped by SIGINT (Ctrl-C) / SIGTERM. ``synth`` then stops its search at once
  (the solver process is killed, its temporary files removed) and still writes ``--out``, with the
  best verified linkage found so far and ``"interrupted": "SIGINT"`` (or ``"SIGTERM"``) in
  ``report.json``. A signal while the files are being written lets the writing finish.

Errors are one line on stderr, ``linkage-micp: error: ...``; no traceback. Every option and
output path is checked before any work starts. Files are written whole or not at all
(:mod:`linkage_micp.outputs`): ``synth`` writes ``--out`` as a temporary directory beside it that
replaces the previous output directory only when complete (so a failed run never leaves an older
run's ``linkage.json`` beside its ``report.json``), and holds a lock (``.DIR.lock`` beside it) from
before the search, so a second ``synth`` into the same ``--out`` is refused at once.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, TextIO

import numpy as np

from .enumeration import MAX_ENUMERATED_NODES
from .errors import Interrupted, LinkageMicpError, OptionsError, SolverUnavailableError
from .kinematics import Simulation, simulate, trajectory_error
from .linkage import Linkage
from .outputs import atomic_path, reserve
from .target import load_target
from .verify import DEFAULT_MIN_TRANSMISSION_ANGLE

if TYPE_CHECKING:
    from .runner import Runner

__all__ = ["PROG", "Subcommand", "SUBCOMMANDS", "subcommand", "build_parser", "main", "add_runner_arguments",
           "runner_of"]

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
def _integer(low: int, high: int | None = None) -> Callable[[str], int]:
    """argparse type: an integer from ``low`` to ``high`` (no upper end when None)."""
    wanted = f"an integer >= {low}" if high is None else f"an integer from {low} to {high}"

    def parse(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if value < low or (high is not None and value > high):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {value}")
        return value

    return parse


def add_runner_arguments(parser: argparse.ArgumentParser, default: int | None = None) -> None:
    """``--workers N`` or ``--scheduler ADDR`` (one or the other): where independent tasks run
    (:class:`linkage_micp.runner.Runner`); ``default`` workers when neither is given (None: one
    worker process per core; 1: serially, in this process, without Dask)."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=_integer(1), default=default, metavar="N",
                       help="worker processes of a local Dask cluster (1: serial, no Dask; default "
                            f"{'one per core' if default is None else default})")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT|FILE",
                       help="use the workers of a running Dask scheduler (its address or scheduler file)")


def runner_of(args: argparse.Namespace) -> Runner:
    """The :class:`~linkage_micp.runner.Runner` of :func:`add_runner_arguments`' options."""
    from .runner import Runner

    return Runner(workers=None if args.scheduler else args.workers, scheduler=args.scheduler)


def _number(low: float = -math.inf, high: float = math.inf, *, positive: bool = False) -> Callable[[str], float]:
    """argparse type: a finite number in ``[low, high)`` (``> 0`` when ``positive``)."""
    wanted = "a positive number" if positive else "a finite number" if low == -math.inf else \
        f"a number >= {low:g} and < {high:g}"

    def parse(text: str) -> float:
        try:
            value = float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text!r}") from None
        if not (math.isfinite(value) and low <= value < high) or (positive and value <= 0):
            raise argparse.ArgumentTypeError(f"expected {wanted}, got {text}")
        return value

    return parse


def _figure_path(text: str) -> Path:
    """argparse type: a figure file whose extension matplotlib writes (png, svg, pdf, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = Path(text)
    kinds = FigureCanvasBase.get_supported_filetypes()
    if path.suffix[1:].lower() not in kinds:
        got = f"extension {path.suffix!r}" if path.suffix else "no extension"
        raise argparse.ArgumentTypeError(f"{text!r} has {got}; name the figure FIG.png, or one of "
                                         f"{', '.join(sorted('.' + k for k in kinds))}")
    return path


def _gif_path(text: str) -> Path:
    """argparse type: a ``.gif`` file name (the animation is written as GIF only)."""
    path = Path(text)
    if path.suffix.lower() != ".gif":
        raise argparse.ArgumentTypeError(f"{text!r}: animations are written as GIF only; name the file ANIM.gif")
    return path


def _writable_file(path: Path) -> Path:
    """``path`` when a file can be written there (its folder exists, it is no directory);
    checked before the work that produces the file."""
    if path.is_dir():
        raise OptionsError(f"cannot write {str(path)!r}: it is a directory; give a file name")
    if not path.parent.is_dir():
        raise OptionsError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist; create it first")
    return path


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
    parser.add_argument("--steps", type=_integer(1), default=360, metavar="N",
                        help="crank angles t = 2*pi*k/N over one cycle (default 360)")
    parser.add_argument("--out", type=Path, metavar="PATH.csv",
                        help="write t and every node's x, y; without it the end-effector path is "
                             "printed as an x,y target CSV")


@subcommand("simulate", "positions over one crank cycle as CSV", _simulate_arguments)
def _simulate(args: argparse.Namespace) -> int:
    """Every node's CSV to ``--out``, or the end-effector path as a target CSV on stdout."""
    if args.out is not None:
        _writable_file(args.out)
    linkage = Linkage.load(args.linkage)
    sim = simulate(linkage, args.steps)
    _warn_if_locked(sim)
    if args.out is None:
        _write_csv(sys.stdout, ("x", "y"), sim.end_effector_path)
        return 0
    header = ["t"] + [f"{node_id}_{axis}" for node_id in linkage.ids for axis in ("x", "y")]
    rows = np.column_stack([sim.angles, sim.positions.reshape(len(sim.angles), -1)])
    with atomic_path(args.out) as tmp, open(tmp, "w", newline="") as out:
        _write_csv(out, header, rows)
    print(f"wrote {args.out} ({len(rows)} crank angles x {len(linkage.ids)} nodes)")
    return 0


# -- check -------------------------------------------------------------------------------------
def _check_arguments(parser: argparse.ArgumentParser) -> None:
    """``check LINKAGE.json TARGET.csv [--timing timed|free] [--open]``."""
    _add_linkage(parser)
    parser.add_argument("target", type=Path, metavar="TARGET.csv", help="target curve (header x,y)")
    _add_timing(parser)


def _add_timing(parser: argparse.ArgumentParser) -> None:
    """``--timing timed|free`` and ``--open`` (docs/timing.md)."""
    parser.add_argument("--timing", choices=("timed", "free"), default="timed",
                        help="timed (default): row d at crank angle 2*pi*d/T; free: ordered rows, "
                             "at the crank angles that fit best (docs/timing.md)")
    parser.add_argument("--open", action="store_true",
                        help="with --timing free: the rows are an open path, covering part of a turn")


@subcommand("check", "trajectory error of a linkage against a target, as JSON (exit 3 if it locks)",
            _check_arguments)
def _check(args: argparse.Namespace) -> int:
    """Print :meth:`TrajectoryError.to_dict` (``assembles``, ``rms_rel``, ``sum_sq``, ...) as JSON;
    with ``--timing free``, :meth:`~linkage_micp.timing.MatchedTiming.to_dict` (matched angles,
    ``order_holds``, ``chamfer``, ``hausdorff`` besides). Exit 3 (with a line on stderr) when the
    linkage does not assemble over the whole cycle."""
    from .timing import match_timing, ordered_target

    linkage, target = Linkage.load(args.linkage), load_target(args.target)
    if args.timing == "timed":
        if args.open:
            raise OptionsError("--open describes a path without timing; add --timing free")
        report = trajectory_error(linkage, target).to_dict()
    else:
        ordered_target(target, closed=not args.open)
        report = match_timing(linkage, target, closed=not args.open).to_dict()
    print(json.dumps(report, indent=2))
    if not report["assembles"]:
        failure = report["failure"] or {}
        print(f"{PROG}: error: the linkage does not assemble: node {failure.get('node')!r} at "
              f"t = {failure.get('angle', math.nan):.6g} rad (exit 3)", file=sys.stderr)
        return 3
    return 0


# -- plot --------------------------------------------------------------------------------------
def _plot_arguments(parser: argparse.ArgumentParser) -> None:
    """``plot LINKAGE.json [TARGET.csv] --out FIG.png [--t ANGLE] [--title TEXT]``."""
    _add_linkage(parser)
    parser.add_argument("target", type=Path, nargs="?", metavar="TARGET.csv", help="optional target curve")
    parser.add_argument("--out", type=_figure_path, required=True, metavar="FIG.png",
                        help="figure file; its extension picks the format (png, svg, pdf, ...)")
    parser.add_argument("--t", type=_number(), default=0.0, metavar="ANGLE", help="crank angle of the pose (radians)")
    parser.add_argument("--title", help="figure title (default: the linkage file name and rms_rel)")


@subcommand("plot", "draw a linkage, its path and an optional target", _plot_arguments)
def _plot(args: argparse.Namespace) -> int:
    """Save :func:`linkage_micp.plotting.save_figure`'s figure; with a target, its ``rms_rel`` is in the title."""
    from .plotting import save_figure

    _writable_file(args.out)
    linkage = Linkage.load(args.linkage)
    title = args.title or args.linkage.name
    target = None
    if args.target is not None:
        target = load_target(args.target)
        rms_rel = trajectory_error(linkage, target).rms_rel
        title += f"  (rms_rel = {rms_rel:.3g})" if math.isfinite(rms_rel) else ""
    with atomic_path(args.out) as tmp:
        save_figure(linkage, tmp, target=target, title=title, t=args.t)
    print(f"wrote {args.out}")
    return 0


# -- animate -----------------------------------------------------------------------------------
def _animate_arguments(parser: argparse.ArgumentParser) -> None:
    """``animate LINKAGE.json --out ANIM.gif [--frames N] [--fps N] [--target T.csv] [--title TEXT]``."""
    _add_linkage(parser)
    parser.add_argument("--out", type=_gif_path, required=True, metavar="ANIM.gif", help="animated GIF to write")
    parser.add_argument("--frames", type=_integer(1), default=72, metavar="N", help="frames per cycle (default 72)")
    parser.add_argument("--fps", type=_integer(1), default=24, metavar="N", help="frames per second (default 24)")
    parser.add_argument("--target", type=Path, metavar="T.csv", help="optional target curve")
    parser.add_argument("--title", help="title (default: the linkage file name)")


@subcommand("animate", "animated GIF of one crank cycle", _animate_arguments)
def _animate(args: argparse.Namespace) -> int:
    """Write :func:`linkage_micp.plotting.animate`'s GIF."""
    from .plotting import animate

    _writable_file(args.out)
    linkage = Linkage.load(args.linkage)
    target = load_target(args.target) if args.target is not None else None
    with atomic_path(args.out) as tmp:
        animate(linkage, tmp, frames=args.frames, fps=args.fps, target=target, title=args.title or args.linkage.name)
    print(f"wrote {args.out} ({args.frames} frames)")
    return 0


# -- entry point -------------------------------------------------------------------------------
def _synth_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", metavar="TARGET.csv", type=Path, help="target curve (x,y CSV)")
    parser.add_argument("--max-nodes", type=_integer(3, MAX_ENUMERATED_NODES), required=True, metavar="K",
                        help=f"most nodes: motor + fixed + movable, 3 to {MAX_ENUMERATED_NODES}")
    parser.add_argument("--pieces", type=_integer(2), default=9, metavar="S",
                        help="breakpoints of the MICP's square bounds, >= 2 (default 9)")
    parser.add_argument("--solver", choices=("highs", "scip", "gurobi"), default="highs")
    parser.add_argument("--time-limit", type=_number(positive=True), default=50.0, metavar="SECONDS",
                        help="wall-clock limit of the synthesis (default 50; writing the files adds a few seconds)")
    parser.add_argument("--min-angle", type=_number(0.0, 90.0), default=math.degrees(DEFAULT_MIN_TRANSMISSION_ANGLE),
                        metavar="DEG", help="smallest transmission angle over the whole cycle, "
                                            "in [0, 90) degrees (default 5)")
    parser.add_argument("--seed", type=_integer(0), default=0, metavar="N", help="seed of the random starts, >= 0")
    parser.add_argument("--no-micp", action="store_true", help="incumbent engine and refinement only")
    parser.add_argument("--fix-center", type=_point, metavar="X,Y", help="pin the crank centre (user units)")
    parser.add_argument("--fix-pivot", type=_point, action="append", default=[], metavar="X,Y",
                        help="a fixed pivot at this point (user units; repeatable)")
    parser.add_argument("--region", type=Path, metavar="POLYGON.csv",
                        help="every node but the end effector stays inside this convex polygon (x,y CSV, "
                             "counter-clockwise)")
    parser.add_argument("--forbid", type=Path, action="append", default=[], metavar="POLYGON.csv",
                        help="no node enters this convex polygon (repeatable)")
    parser.add_argument("--min-rod", type=_number(positive=True), metavar="LENGTH",
                        help="shortest rod and crank (user units)")
    parser.add_argument("--max-rod", type=_number(positive=True), metavar="LENGTH",
                        help="longest rod and crank (user units)")
    parser.add_argument("--nodes", type=_count, metavar="N|LO:HI",
                        help="exactly N nodes, or between LO and HI (either may be left out)")
    parser.add_argument("--rods", type=_count, metavar="N|LO:HI",
                        help="exactly N rods (crank + 2 per movable node), or between LO and HI")
    parser.add_argument("--samples", type=_integer(4), metavar="T",
                        help="target rows the fits and the MICP use: every k-th row, so T must divide the row "
                             "count (default: all rows up to 24, else the largest divisor of the row count up to 24); "
                             "verification scores every row")
    parser.add_argument("--solutions", type=_integer(1), default=1, metavar="K",
                        help="up to K verified linkages of distinct topologies, written to DIR/1, DIR/2, ...")
    parser.add_argument("--out", type=Path, required=True, metavar="DIR",
                        help="writes linkage.json, report.json, figure.png, animation.gif; a new directory or "
                             "one a previous synth wrote (replaced whole when the run ends)")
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


def _solver_ready(args: argparse.Namespace) -> None:
    """An OptionsError in CLI terms, before any search, when ``--solver`` cannot run."""
    from .solve import _MODULES, _check_available

    if args.no_micp:
        return
    try:
        _check_available(args.solver)
    except SolverUnavailableError as exc:
        why = f"has no usable licence ({exc.__cause__})" if exc.__cause__ is not None else \
            f"needs the Python package {_MODULES[args.solver]!r}, which is not installed"
        raise OptionsError(f"--solver {args.solver} {why}; use --solver highs or --solver scip, "
                           "or --no-micp for the incumbent engine only") from None


@subcommand("synth", "synthesize a verified linkage that traces a target curve", _synth_arguments)
def _synth(args: argparse.Namespace) -> int:
    """Check everything, hold ``--out``, search, then write ``--out`` whole (see the module docstring)."""
    from .progress import StageProgress
    from .synthesis import synthesize

    _solver_ready(args)
    target = load_target(args.target)
    constraints = _design_constraints(args)
    with reserve(args.out):
        with StageProgress(args.time_limit, quiet=args.quiet) as progress:
            result = synthesize(target, max_nodes=args.max_nodes, pieces=args.pieces, solver=args.solver,
                                time_limit=args.time_limit, min_transmission_angle=math.radians(args.min_angle),
                                seed=args.seed, micp=not args.no_micp, constraints=constraints,
                                solutions=args.solutions, samples=args.samples, progress=progress)
        with _SIGNALS.deferred():
            written = result.save(args.out)
    print(result.summary())
    print("wrote " + ", ".join(str(p) for p in written.values()))
    if result.interrupted is not None:
        kept = "the best verified linkage found before it" if result.ok else "the report (no verified linkage yet)"
        print(f"{PROG}: error: interrupted by {result.interrupted}; {args.out} holds {kept}", file=sys.stderr)
        return _signal_exit(result.interrupted)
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


class _Signals:
    """SIGINT and SIGTERM as :class:`~linkage_micp.errors.Interrupted`, raised at the first signal
    only; later signals, and any inside :meth:`deferred`, are recorded in :attr:`received`, so
    that killing the solver, removing temporary files and writing the outputs finish."""

    def __init__(self) -> None:
        self.received: str | None = None
        self.defer = False

    def __call__(self, number: int, frame) -> None:
        first = self.received is None
        self.received = self.received or signal.Signals(number).name
        if first and not self.defer:
            # Pyomo logs an exception that interrupts a model's construction as an ERROR (several
            # lines) before it propagates; once stopping, its log says nothing the user needs.
            logging.getLogger("pyomo").setLevel(logging.CRITICAL)
            raise Interrupted(self.received)

    @contextlib.contextmanager
    def installed(self):
        """These handlers for the block (from the main thread only: elsewhere Python has none)."""
        self.received, self.defer = None, False
        if threading.current_thread() is not threading.main_thread():
            yield self
            return
        previous = {number: signal.signal(number, self) for number in (signal.SIGINT, signal.SIGTERM)}
        level = logging.getLogger("pyomo").level
        try:
            yield self
        finally:
            for number, handler in previous.items():
                signal.signal(number, handler)
            logging.getLogger("pyomo").setLevel(level)

    @contextlib.contextmanager
    def deferred(self):
        """Signals in the block are recorded, not raised."""
        self.defer = True
        try:
            yield
        finally:
            self.defer = False


_SIGNALS = _Signals()


def _signal_exit(name: str) -> int:
    """The shell's exit code of a process stopped by signal ``name``: 128 + its number."""
    return 128 + signal.Signals[name].value


# -- export ------------------------------------------------------------------------------------
def _export_arguments(parser: argparse.ArgumentParser) -> None:
    """``export LINKAGE.json [--format dxf|svg] [--angle DEG] [--rod-width W] --out FILE``."""
    _add_linkage(parser)
    parser.add_argument("--format", choices=("dxf", "svg"), help="drawing format (default: from the --out suffix)")
    parser.add_argument("--angle", type=float, default=0.0, metavar="DEG", help="crank angle of the pose, degrees (default 0)")
    parser.add_argument("--rod-width", type=float, metavar="W",
                        help="width of the slotted links, in the linkage's units (default a quarter of the shortest link)")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="drawing to write (.dxf or .svg)")


@subcommand("export", "CAD drawing (DXF or SVG) of a linkage at one crank angle", _export_arguments)
def _export(args: argparse.Namespace) -> int:
    """Write :func:`linkage_micp.cad.export_dxf` or :func:`~linkage_micp.cad.export_svg`'s drawing."""
    from .cad import export_dxf, export_svg

    kind = args.format or args.out.suffix.lower().lstrip(".")
    if kind not in ("dxf", "svg"):
        raise OptionsError(f"cannot tell the drawing format from {str(args.out)!r}; "
                           "give --format dxf or --format svg")
    write = export_dxf if kind == "dxf" else export_svg
    write(Linkage.load(args.linkage), args.out, math.radians(args.angle), args.rod_width)
    print(f"wrote {args.out} ({kind}, crank angle {args.angle:g} deg)")
    return 0


# -- view --------------------------------------------------------------------------------------
def _view_arguments(parser: argparse.ArgumentParser) -> None:
    """``view LINKAGE.json [TARGET.csv] --out VIEW.html``."""
    _add_linkage(parser)
    parser.add_argument("target", type=Path, nargs="?", metavar="TARGET.csv", help="optional target curve")
    parser.add_argument("--out", type=Path, required=True, metavar="VIEW.html", help="HTML page to write")


@subcommand("view", "self-contained HTML page: the linkage animated, a crank-angle slider, its rods", _view_arguments)
def _view(args: argparse.Namespace) -> int:
    """Write :func:`linkage_micp.viewer.write_viewer`'s page."""
    from .viewer import write_viewer

    target = load_target(args.target) if args.target is not None else None
    write_viewer(Linkage.load(args.linkage), args.out, target=target, title=args.linkage.name)
    print(f"wrote {args.out}")
    return 0


# -- sweep -------------------------------------------------------------------------------------
def _sweep_arguments(parser: argparse.ArgumentParser) -> None:
    """``sweep TARGETS_DIR [--grid FILE] [--max-nodes K ...] --out DIR [--workers N | --scheduler ADDR]``."""
    parser.add_argument("targets", type=Path, metavar="TARGETS_DIR", help="folder of target curves (x,y CSV)")
    parser.add_argument("--grid", type=Path, metavar="FILE",
                        help="settings to sweep: JSON list of objects or TOML [[settings]] tables, keys as "
                             "synthesize's keywords (min_angle in degrees); see linkage_micp.sweep.load_grid")
    parser.add_argument("--max-nodes", type=_integer(3, MAX_ENUMERATED_NODES), metavar="K",
                        help="max_nodes of every settings")
    parser.add_argument("--pieces", type=_integer(2), metavar="S", help="pieces of every settings")
    parser.add_argument("--solver", choices=("highs", "scip", "gurobi"))
    parser.add_argument("--time-limit", type=_number(positive=True), metavar="SECONDS", help="time_limit of every run")
    parser.add_argument("--min-angle", type=_number(0.0, 90.0), metavar="DEG", help="minimum transmission angle (degrees, [0, 90))")
    parser.add_argument("--seed", type=_integer(0))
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


# -- bound -------------------------------------------------------------------------------------
def _bound_arguments(parser: argparse.ArgumentParser) -> None:
    """``bound TARGET.csv --max-nodes K [--time-limit S] [--workers N | --scheduler ADDRESS] --out DIR``."""
    parser.add_argument("target", metavar="TARGET.csv", type=Path, help="target curve (x,y CSV)")
    parser.add_argument("--max-nodes", type=_integer(3, MAX_ENUMERATED_NODES), required=True, metavar="K",
                        help="the class: every linkage of 3 to K nodes")
    parser.add_argument("--time-limit", type=_number(positive=True), metavar="SECONDS",
                        help="stop the search (the bound stays valid)")
    parser.add_argument("--max-boxes", type=_integer(1), metavar="N", help="budget of boxes (deterministic)")
    parser.add_argument("--box", type=_number(0.5), default=1.5, metavar="B", help="nodes in [-B, B]^2, normalized units")
    parser.add_argument("--min-rod", type=_number(positive=True), default=0.1, metavar="L", help="shortest rod and crank, normalized units")
    parser.add_argument("--min-angle", type=_number(0.0, 90.0), default=math.degrees(DEFAULT_MIN_TRANSMISSION_ANGLE), metavar="DEG",
                        help="smallest transmission angle at the samples (default 5)")
    add_runner_arguments(parser, default=1)
    parser.add_argument("--out", type=Path, required=True, metavar="DIR", help="writes DIR/bound.json")


@subcommand("bound", "a proven lower bound on the error of every linkage of at most K nodes", _bound_arguments)
def _bound(args: argparse.Namespace) -> int:
    """Write :meth:`linkage_micp.bounds.ClassBound.save`'s ``bound.json`` and print its summary."""
    from .bounds import class_bound

    target = load_target(args.target)
    options = dict(box=args.box, min_length=args.min_rod, min_sin=math.sin(math.radians(args.min_angle)),
                   time_limit=args.time_limit, max_boxes=args.max_boxes)
    with runner_of(args) as runner:
        result = class_bound(target, args.max_nodes, runner=runner if runner.parallel else None, **options)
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
    with _SIGNALS.installed() as signals:
        try:
            code = args.run(args)
        except KeyboardInterrupt as exc:   # errors.Interrupted from the handlers, or a Ctrl-C before they are in
            name = getattr(exc, "signal", "SIGINT")
            print(f"{PROG}: error: interrupted by {name}; nothing was written", file=sys.stderr)
            return _signal_exit(name)
        except (LinkageMicpError, OSError) as exc:
            print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
            code = 1
    if signals.received is not None and code < 128:   # a signal while the files were written
        print(f"{PROG}: error: {signals.received} received while the files were written; they are complete",
              file=sys.stderr)
        return _signal_exit(signals.received)
    return code


if __name__ == "__main__":
    sys.exit(main())
