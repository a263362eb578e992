"""Console progress of long work: synthesis stages, sweeps and benchmark runs (tqdm).

Two adapters, one per callback the library offers:

- :class:`StageProgress` is a ``progress(stage, info)`` callback of
  :func:`linkage_micp.synthesis.synthesize`: elapsed time against the time limit, the stage,
  the best verified ``rms_rel``, the MICP's bound and gap;
- :class:`TaskProgress` is a ``progress(key, result)`` callback of
  :meth:`linkage_micp.runner.Runner.map`: tasks done of the total and the best score so far.

On a terminal each is a tqdm bar redrawn in place; otherwise (a log file, a pipe, a notebook's
captured stream) each update is one line; with ``quiet=True`` nothing is written.
"""

from __future__ import annotations

import math
import sys
from collections.abc import Callable, Mapping
from types import TracebackType
from typing import Any, TextIO

__all__ = ["StageProgress", "TaskProgress"]


class _Display:
    """A tqdm bar on a terminal, one line per update elsewhere, nothing when quiet
    (``keep_lines``: on a terminal too, each update's line is written above the bar)."""

    def __init__(self, total: float, *, initial: float = 0, unit: str, stream: TextIO | None, quiet: bool,
                 keep_lines: bool = False) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.quiet = quiet
        self.keep_lines = keep_lines
        self.bar = None
        if not quiet and self.stream.isatty():
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, unit=unit, file=self.stream, dynamic_ncols=True,
                            bar_format="{l_bar}{bar}| {n_fmt}/{total_fmt} {unit} [{elapsed}] {postfix}")

    def show(self, position: float, postfix: str, line: str) -> None:
        """Move the bar to ``position`` with ``postfix`` (writing ``line`` above it when lines
        are kept), or write ``line``."""
        if self.quiet:
            return
        if self.bar is None:
            self.stream.write(line + "\n")
            self.stream.flush()
            return
        if self.keep_lines:
            self.bar.write(line, file=self.stream)
        self.bar.n = min(position, self.bar.total)
        self.bar.set_postfix_str(postfix, refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        """End the bar (a terminal gets its final state on a line of its own)."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None

    def __enter__(self):
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()


def _number(value: float | None, spec: str) -> str:
    """``value`` formatted by ``spec``, or a dash when unknown or not finite."""
    return "-" if value is None or not math.isfinite(value) else format(value, spec)


class StageProgress(_Display):
    """``progress(stage, info)`` for :func:`~linkage_micp.synthesis.synthesize`: the bar runs
    over ``time_limit`` seconds; ``info`` holds ``elapsed``, ``best_rms_rel``, ``bound``, ``gap``."""

    def __init__(self, time_limit: float, *, stream: TextIO | None = None, quiet: bool = False) -> None:
        super().__init__(round(time_limit, 1), unit="s", stream=stream, quiet=quiet)

    def __call__(self, stage: str, info: Mapping[str, Any]) -> None:
        text = (f"{stage:<9} best verified rms_rel {_number(info.get('best_rms_rel'), '.3e')}  "
                f"MICP bound {_number(info.get('bound'), '.4g')}  gap {_number(info.get('gap'), '.3g')}")
        self.show(round(info["elapsed"], 1), text, f"[{info['elapsed']:6.1f}s] {text}")


class TaskProgress(_Display):
    """``progress(key, result)`` for :meth:`~linkage_micp.runner.Runner.map`: tasks done of
    ``total`` (``done`` of them before the first update, e.g. runs resumed from disk), each
    result described by ``describe(result)`` on a line of its own, and the least
    ``score(result)`` so far (None: no score) named ``score_name``."""

    def __init__(self, total: int, *, done: int = 0, label: str = "tasks",
                 describe: Callable[[Any], str] = str, score: Callable[[Any], float | None] | None = None,
                 score_name: str = "score", stream: TextIO | None = None, quiet: bool = False) -> None:
        super().__init__(total, initial=done, unit=label, stream=stream, quiet=quiet, keep_lines=True)
        self.total, self.done = total, done
        self.label = label
        self.describe, self.score, self.score_name = describe, score, score_name
        self.best: tuple[float, Any] | None = None

    def __call__(self, key: Any, result: Any) -> None:
        self.done += 1
        value = None if self.score is None else self.score(result)
        if value is not None and math.isfinite(value) and (self.best is None or value < self.best[0]):
            self.best = (value, key)
        best = "" if self.best is None else f"best {self.score_name} {self.best[0]:.3e} ({self.best[1]})"
        self.show(self.done, best, f"[{self.done}/{self.total} {self.label}] {key}: {self.describe(result)}"
                                   + (f"; {best}" if best else ""))
