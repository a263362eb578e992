"""MIP starts: hand a start the parent wrote from a mechanism to any :class:`Backend`.

A MIP start that gives every column is first handed to the solver as it is (integer columns
rounded) and checked by the solver's own test (:meth:`Backend.check_start`: SCIP's ``checkSol``,
for HiGHS the row activities and bounds against its ``mip_feasibility_tolerance``, for Gurobi a
copy with every column fixed). A feasible full start is the first incumbent. Then its integer
columns (if any) are fixed and the rest re-solved (at most ``START_NODES`` nodes and
``POLISH_TIME_SHARE`` of the time limit; not seeded with the start, since SCIP takes a solution
less than 1e-6 better than its incumbent for a tie), and a strictly better result is the second
incumbent: a start written from a mechanism carries its exact errors, the re-solve the
relaxation's best fit for the same integer choices, and on the four-bar MICP (objective 4e-4)
only the latter let SCIP close a 1e-4 gap. A partial or rejected start is completed the same way
for every solver: the given integer columns are fixed to their rounded values and the restricted
problem is solved (at most ``START_NODES`` nodes and ``START_TIME_SHARE`` of the time limit). A
feasible completion is the first incumbent and is passed to the main solve as a full start.
"""

from __future__ import annotations

import time

import numpy as np

from .protocol import Backend, Request, Restricted
from .reporter import Reporter

__all__ = [
    "POLISH_TIME_SHARE", "START_NODES", "START_TIME_SHARE",
    "apply_full_start", "apply_start", "full_start", "restricted_start", "start_fixings",
]

START_NODES = 500
"""Node limit of the restricted solve that completes a partial MIP start."""

START_TIME_SHARE = 0.25
"""Largest share of the time limit the MIP-start completion may use."""

POLISH_TIME_SHARE = 0.1
"""Largest share of the time limit the re-solve of an accepted full start may use. On the four-bar
MICP (K = 4, T = 6) it took 0.3 s where it helps (sector lengths; with "pwl" lengths and SOS
constraints "log") and found nothing in 15 s with "pwl" lengths and native SOS2 (one node: 8 s)."""



def start_fixings(backend: Backend, start: dict[str, float]) -> dict[int, float]:
    """Column index -> rounded value for the integer columns the MIP start gives."""
    fixed = {}
    for i, name in enumerate(backend.names):
        if backend.integer[i] and name in start:
            fixed[i] = float(round(start[name]))
    return fixed


def full_start(backend: Backend, start: dict[str, float]) -> np.ndarray | None:
    """The MIP start as one value per column, integers rounded; None if a column has no value."""
    if any(name not in start for name in backend.names):
        return None
    values = np.array([start[name] for name in backend.names], dtype=float)
    values[backend.integer] = np.round(values[backend.integer])
    return values


def restricted_start(backend: Backend, request: Request, fixed: dict[int, float], t0: float,
                     share: float) -> Restricted:
    """The restricted solve of a MIP start (see :meth:`Backend.restricted`) until `share` of the time limit."""
    budget = share * request["time_limit"] - (time.perf_counter() - t0)
    return backend.restricted(request, fixed, budget, node_limit=START_NODES)


def apply_full_start(backend: Backend, request: Request, reporter: Reporter, t0: float) -> str | None:
    """Hand a start that gives every column to the solver if its check accepts it, then polish it
    by re-solving with its integer columns fixed (if there are any: else that is the main solve).

    Returns None when the start is the solver's first incumbent, else why it was not used.
    """
    values = full_start(backend, request["start"])
    if values is None:
        missing = sum(name not in request["start"] for name in backend.names)
        return f"the MIP start gives no value to {missing} of {len(backend.names)} columns"
    objective, reason = backend.check_start(values)
    if objective is None:
        return f"the full MIP start is infeasible: {reason}"
    reporter.incumbent(objective, values, 0)
    backend.set_start(values)
    message = f"MIP start accepted as given, objective {objective:.9g}"
    fixed = {i: values[i] for i in np.flatnonzero(backend.integer)}
    polished = restricted_start(backend, request, fixed, t0, POLISH_TIME_SHARE) if fixed else None
    if isinstance(polished, tuple) and reporter.improves(polished[0]):
        reporter.incumbent(polished[0], polished[1], 0)
        backend.set_start(polished[1])
        message += f", re-solved with its integers fixed to {polished[0]:.9g}"
    reporter.send("start", True, message)
    return None


def apply_start(backend: Backend, request: Request, reporter: Reporter, t0: float) -> None:
    """Give the MIP start (completed if partial or infeasible) to the solver as first incumbent."""
    why = apply_full_start(backend, request, reporter, t0)
    if why is None:
        return
    fixed = start_fixings(backend, request["start"])
    if not fixed:
        reporter.send(
            "start", False,
            f"MIP start ignored: {why}, and no integer variable of the model has a value; "
            "set them first",
        )
        return
    completed = restricted_start(backend, request, fixed, t0, START_TIME_SHARE)
    if completed == "infeasible":
        reporter.send(
            "start", False,
            f"MIP start rejected: {why}, and its {len(fixed)} integer values admit no feasible "
            "solution",
        )
        return
    if completed is None:
        reporter.send(
            "start", False,
            f"MIP start rejected: {why}, and no feasible completion of its {len(fixed)} "
            f"integer values was found within {START_NODES} nodes",
        )
        return
    objective, values = completed
    reporter.incumbent(objective, values, 0)
    backend.set_start(values)
    reporter.send("start", True, f"MIP start completed ({why}), objective {objective:.9g}")
