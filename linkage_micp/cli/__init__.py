"""The ``linkage-micp`` command line: synthesize, simulate, check, plot and animate linkages.

Linkages are ``linkage-micp/1`` JSON files and target curves are ``x,y`` CSV files, both as
``shared/linkage-format.md`` defines them. Every subcommand is one small function registered in
:data:`SUBCOMMANDS` together with the function that declares its arguments; :func:`main` builds
the parser from the registry, so a new subcommand is one decorated function::

    @subcommand("synth", "synthesize a linkage for a target curve", _synth_arguments)
    def _synth(args: argparse.Namespace) -> int: ...

Each subcommand's arguments and handler live together in one module: :mod:`.simulate`
(``simulate``, ``check``, ``plot``, ``animate``), :mod:`.synth`, :mod:`.export` (``export``,
``view``), :mod:`.sweep` (``sweep``, ``bound``); :mod:`.common` holds the registry, the argparse
types and the arguments several subcommands share, :mod:`.signals` the SIGINT/SIGTERM handling and
:mod:`.entry` the parser and :func:`main`.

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

from . import simulate, synth, export, sweep  # noqa: F401, I001 (each registers its subcommands: this order is --help's)
from .common import PROG, SUBCOMMANDS, Subcommand, add_runner_arguments, runner_of, subcommand
from .entry import build_parser, main

__all__ = ["PROG", "Subcommand", "SUBCOMMANDS", "subcommand", "build_parser", "main", "add_runner_arguments",
           "runner_of"]
