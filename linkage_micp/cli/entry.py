"""The ``linkage-micp`` parser, built from the subcommand registry, and :func:`main`, which runs one
subcommand and turns its errors and signals into one line on stderr and an exit code."""

from __future__ import annotations

import argparse
import sys
import time
from collections.abc import Sequence

from ..errors import LinkageMicpError, interrupting_signal
from .common import PROG, SUBCOMMANDS
from .signals import SIGNALS, signal_exit

__all__ = ["build_parser", "main"]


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
    """Run ``linkage-micp`` on ``argv`` (default ``sys.argv[1:]``); return the exit code. The
    command's clock starts here (``args.started``: a ``synth --time-limit`` counts from it)."""
    started = time.perf_counter()
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as exc:  # argparse has printed the usage error (or --help)
        return exc.code if isinstance(exc.code, int) else 2
    args.started = started
    with SIGNALS.installed() as signals:
        try:
            code = args.run(args)
        except (KeyboardInterrupt, SystemError) as exc:   # errors.Interrupted, or a Ctrl-C before they are in
            name = interrupting_signal(exc)
            if name is None:
                raise
            print(f"{PROG}: error: interrupted by {name}; nothing was written", file=sys.stderr)
            return signal_exit(name)
        except (LinkageMicpError, OSError) as exc:
            print(f"{PROG}: error: {_one_line(exc)}", file=sys.stderr)
            code = 1
    if signals.received is not None and code < 128:   # a signal while the files were written
        print(f"{PROG}: error: {signals.received} received while the files were written; they are complete",
              file=sys.stderr)
        return signal_exit(signals.received)
    return code
