"""What every subcommand module of the ``linkage-micp`` command line shares: the subcommand
registry, argparse types that check a value and say what was expected, and the arguments several
subcommands declare (``LINKAGE.json``, ``--timing``/``--open``, ``--workers``/``--scheduler``)."""

from __future__ import annotations

import argparse
import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

from ..errors import OptionsError

if TYPE_CHECKING:
    from ..runner import Runner

__all__ = ["PROG", "Subcommand", "SUBCOMMANDS", "subcommand", "integer", "number", "figure_path", "gif_path",
           "writable_file", "add_linkage", "add_timing", "closed_path", "add_runner_arguments", "runner_keywords",
           "runner_of", "WRITE_RESERVE", "synthesis_time"]

PROG = "linkage-micp"

WRITE_RESERVE = (0.05, 5.0)
"""Seconds a ``--time-limit`` keeps for writing a synthesis's files and leaving: this share of the
limit, at most this many. A figure and a 72-frame GIF written at once take 1.5-2 s on a quiet
core; at K = 8, two Dask workers busy to the end, ``synth --time-limit 300`` with 3 s kept
ended 296.6 and 300.3 s after it started (its interpreter's start-up, before
:func:`~linkage_micp.cli.main`, included)."""


def synthesis_time(limit: float, started: float) -> float:
    """The seconds a synthesis gets of a command's ``--time-limit`` ``limit``: what is left since
    the command ``started`` (``time.perf_counter()``; :func:`~linkage_micp.cli.main` records it
    as ``args.started``), less :data:`WRITE_RESERVE`, so that the whole command (reading, search,
    files) ends within about ``limit`` (the synthesis gets at least a tenth of it)."""
    share, most = WRITE_RESERVE
    left = limit - (time.perf_counter() - started) - min(most, share * limit)
    return max(0.1 * limit, left)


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
def integer(low: int, high: int | None = None) -> Callable[[str], int]:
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


def number(low: float = -math.inf, high: float = math.inf, *, positive: bool = False) -> Callable[[str], float]:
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


def figure_path(text: str) -> Path:
    """argparse type: a figure file whose extension matplotlib writes (png, svg, pdf, ...)."""
    from matplotlib.backend_bases import FigureCanvasBase

    path = Path(text)
    kinds = FigureCanvasBase.get_supported_filetypes()
    if path.suffix[1:].lower() not in kinds:
        got = f"extension {path.suffix!r}" if path.suffix else "no extension"
        raise argparse.ArgumentTypeError(f"{text!r} has {got}; name the figure FIG.png, or one of "
                                         f"{', '.join(sorted('.' + k for k in kinds))}")
    return path


def gif_path(text: str) -> Path:
    """argparse type: a ``.gif`` file name (the animation is written as GIF only)."""
    path = Path(text)
    if path.suffix.lower() != ".gif":
        raise argparse.ArgumentTypeError(f"{text!r}: animations are written as GIF only; name the file ANIM.gif")
    return path


def writable_file(path: Path) -> Path:
    """``path`` when a file can be written there (its folder exists, it is no directory);
    checked before the work that produces the file."""
    if path.is_dir():
        raise OptionsError(f"cannot write {str(path)!r}: it is a directory; give a file name")
    if not path.parent.is_dir():
        raise OptionsError(f"cannot write {str(path)!r}: folder {str(path.parent)!r} does not exist; create it first")
    return path


def add_linkage(parser: argparse.ArgumentParser) -> None:
    """The positional LINKAGE.json argument every subcommand takes."""
    parser.add_argument("linkage", type=Path, metavar="LINKAGE.json", help="linkage file (format linkage-micp/1)")


def add_timing(parser: argparse.ArgumentParser) -> None:
    """``--timing timed|free`` and ``--open`` (docs/timing.md)."""
    parser.add_argument("--timing", choices=("timed", "free"), default="timed",
                        help="timed (default): row d at crank angle 2*pi*d/T; free: ordered rows, "
                             "at the crank angles that fit best (docs/timing.md)")
    parser.add_argument("--open", action="store_true",
                        help="with --timing free: the rows are an open path, covering part of a turn")


def closed_path(args: argparse.Namespace) -> bool:
    """Whether the target of :func:`add_timing`'s options closes (no ``--open``); an
    OptionsError when ``--open`` comes without ``--timing free``."""
    if args.open and args.timing == "timed":
        raise OptionsError("--open describes a path without timing; add --timing free")
    return not args.open


def add_runner_arguments(parser: argparse.ArgumentParser, default: int | None = None) -> None:
    """``--workers N`` or ``--scheduler ADDR`` (one or the other): where independent tasks run
    (:class:`linkage_micp.runner.Runner`); ``default`` workers when neither is given (None: one
    worker process per core; 1: serially, in this process, without Dask)."""
    where = parser.add_mutually_exclusive_group()
    where.add_argument("--workers", type=integer(1), default=default, metavar="N",
                       help="worker processes of a local Dask cluster (1: serial, no Dask; default "
                            f"{'one per core' if default is None else default})")
    where.add_argument("--scheduler", metavar="tcp://HOST:PORT|FILE",
                       help="use the workers of a running Dask scheduler (its address or scheduler file)")
    parser.add_argument("--dashboard", action="store_true",
                        help="give the local Dask cluster its dashboard (its address is printed; ~1 s more to start)")


def runner_keywords(args: argparse.Namespace) -> dict[str, object]:
    """``workers``, ``scheduler`` and ``dashboard`` of :func:`add_runner_arguments`' options, as
    :class:`~linkage_micp.runner.Runner` (and ``synthesize``) take them."""
    return dict(workers=None if args.scheduler else args.workers, scheduler=args.scheduler, dashboard=args.dashboard)


def runner_of(args: argparse.Namespace) -> Runner:
    """The :class:`~linkage_micp.runner.Runner` of :func:`add_runner_arguments`' options."""
    from ..runner import Runner

    return Runner(**runner_keywords(args))
