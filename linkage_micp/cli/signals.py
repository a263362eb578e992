"""SIGINT and SIGTERM in the command line: the first one stops the work as
:class:`~linkage_micp.errors.Interrupted`, later ones (and any while files are written) wait."""

from __future__ import annotations

import contextlib
import logging
import signal
import threading

from ..errors import Interrupted

__all__ = ["SIGNALS", "Signals", "signal_exit"]


class Signals:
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


SIGNALS = Signals()


def signal_exit(name: str) -> int:
    """The shell's exit code of a process stopped by signal ``name``: 128 + its number."""
    return 128 + signal.Signals[name].value
