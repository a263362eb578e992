"""The library's exceptions: one base class, one subclass per kind of mistake.

Every message names the bad value and says how to fix it, so a notebook user can act on it
without reading the source.
"""

from __future__ import annotations

__all__ = [
    "LinkageMicpError",
    "LinkageFormatError",
    "TargetCurveError",
    "OptionsError",
    "SolverUnavailableError",
    "SolverError",
    "BudgetExceeded",
    "DependencyError",
    "OutputBusyError",
    "Interrupted",
    "interruption",
    "interrupting_signal",
]


class LinkageMicpError(Exception):
    """Base class of every error raised by linkage_micp."""


class LinkageFormatError(LinkageMicpError, ValueError):
    """A linkage (or its JSON document) is malformed; the message names the node and field."""


class TargetCurveError(LinkageMicpError, ValueError):
    """A target curve is malformed, non-finite, too short or degenerate."""


class OptionsError(LinkageMicpError, ValueError):
    """Options are impossible or inconsistent; the message names the option to change."""


class SolverUnavailableError(LinkageMicpError, RuntimeError):
    """The requested solver is not installed or has no licence."""


class SolverError(LinkageMicpError, RuntimeError):
    """A solver crashed or returned a status the library cannot interpret."""


class BudgetExceeded(LinkageMicpError, TimeoutError):
    """A stage could not finish within the wall-clock time it was given (e.g. building a MICP
    too large for the time left); the message names the stage and the time it had."""


class DependencyError(LinkageMicpError, ImportError):
    """An optional package a feature needs is not installed; the message names the pip extra."""


class OutputBusyError(LinkageMicpError, RuntimeError):
    """Another run is writing to the same output directory (:mod:`linkage_micp.outputs`)."""


class Interrupted(KeyboardInterrupt):
    """A run stopped by a signal; ``signal`` names it (``"SIGINT"``, ``"SIGTERM"``).

    A :class:`KeyboardInterrupt`, not a :class:`LinkageMicpError`, so that no ``except
    Exception`` on the way swallows it; the ``linkage-micp`` command raises it from its signal
    handlers and :func:`linkage_micp.synthesis.synthesize` turns it (or a plain Ctrl-C in a
    notebook) into a partial result marked interrupted."""

    def __init__(self, signal: str = "SIGINT") -> None:
        super().__init__(signal)
        self.signal = signal


def interruption(exc: BaseException) -> KeyboardInterrupt | None:
    """The :class:`KeyboardInterrupt` (e.g. :class:`Interrupted`) that ``exc`` is or that caused
    it, else None. A signal handler's exception raised while compiled code has called back into
    Python (numba's dispatcher boxing the fits' kernel's arrays) reaches the caller as a
    ``SystemError`` chained to it; it is still the interruption."""
    seen: set[int] = set()
    while exc is not None and id(exc) not in seen:
        if isinstance(exc, KeyboardInterrupt):
            return exc
        seen.add(id(exc))
        exc = exc.__cause__ or exc.__context__
    return None


def interrupting_signal(exc: BaseException) -> str | None:
    """The name of the signal whose interruption ``exc`` is (:func:`interruption`): that of an
    :class:`Interrupted`, ``"SIGINT"`` for a plain Ctrl-C; None when ``exc`` is no interruption."""
    stop = interruption(exc)
    return None if stop is None else getattr(stop, "signal", "SIGINT")
