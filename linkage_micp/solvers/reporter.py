"""The worker's half of the message protocol: streams incumbents and dual bounds to the parent.

Messages are pickled tuples written on the worker's original stdout (see
:mod:`linkage_micp.solvers.worker` for the whole protocol); :class:`Reporter` writes them and keeps
the best solution, so that a back-end only calls :meth:`Reporter.incumbent` and
:meth:`Reporter.dual_bound` from its callbacks.
"""

from __future__ import annotations

import math
import pickle
import time

import numpy as np

__all__ = ["BOUND_REPORT_INTERVAL", "INFINITY", "Reporter", "finite"]

BOUND_REPORT_INTERVAL = 0.1
"""Seconds between two streamed dual-bound improvements."""

INFINITY = 1e20
"""Values at least this large in magnitude mean "no bound" (SCIP's and HiGHS's infinity)."""


def finite(value: float | None) -> bool:
    """Whether `value` is a real number below the solvers' infinity."""
    return value is not None and math.isfinite(value) and abs(value) < INFINITY


class Reporter:
    """Streams improving incumbents and dual bounds to the parent and keeps the best solution."""

    def __init__(self, stream, minimize: bool, t0: float) -> None:
        self.stream = stream
        self.minimize = minimize
        self.t0 = t0
        self.objective: float | None = None
        self.values: np.ndarray | None = None
        self.bound = -math.inf if minimize else math.inf
        self.last_bound_time = -math.inf

    def send(self, *message) -> None:
        """Write one pickled message and flush it."""
        pickle.dump(message, self.stream, protocol=pickle.HIGHEST_PROTOCOL)
        self.stream.flush()

    def improves(self, objective: float) -> bool:
        """Whether `objective` is strictly better than the best incumbent so far."""
        if self.objective is None:
            return True
        return objective < self.objective if self.minimize else objective > self.objective

    def incumbent(self, objective: float, values, nodes: int) -> None:
        """Record a feasible solution; stream it if it improves on the best one."""
        if not finite(objective) or not self.improves(objective):
            return
        self.objective = float(objective)
        self.values = np.array(values, dtype=float)
        self.send("incumbent", time.perf_counter() - self.t0, self.objective, self.values, nodes)

    def dual_bound(self, bound: float, nodes: int) -> None:
        """Record a dual bound; stream it if it improved and the last report is old enough."""
        better = bound > self.bound if self.minimize else bound < self.bound
        if not finite(bound) or not better:
            return
        self.bound = float(bound)
        now = time.perf_counter() - self.t0
        if now - self.last_bound_time >= BOUND_REPORT_INTERVAL:
            self.last_bound_time = now
            self.send("bound", now, self.bound, nodes)

