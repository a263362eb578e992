"""Child process of :func:`linkage_micp.solve.solve`: one MIP solve of an LP file.

Run as ``python -P linkage_micp/solvers/__main__.py REQUEST`` (by path, so the child imports only
this package, the solver and numpy, not ``linkage_micp`` and its dependencies; see
``__main__.py``). ``REQUEST`` is a pickled :class:`~linkage_micp.solvers.protocol.Request` written
by the parent; the parent gives the LP writer's ``ONE_VAR_CONSTANT`` column its start value 1.

Protocol: the child moves its C-level stdout onto stderr (so every solver print is the log the
parent streams) and writes pickled messages on the original stdout, flushed one by one:

- ``("columns", names)`` once, before solving;
- ``("incumbent", t, objective, values, nodes)`` for every strictly improving solution;
- ``("bound", t, bound, nodes)`` when the dual bound improves (at most every 0.1 s);
- ``("start", accepted, message)`` after the MIP start is handled
  (:mod:`linkage_micp.solvers.starts`);
- ``("done", result)`` at the end, ``result`` a dict with ``status`` ("optimal", "limit",
  "infeasible", "unbounded", "infeasible_or_unbounded"), ``objective``, ``bound``, ``nodes``,
  ``message`` and ``values`` (best solution found or ``None``);
- ``("error", text)`` if the solve raised.

Because incumbents are streamed as they are found, the parent keeps the best one even when it
has to kill this process. The parent holds the write end of this process's stdin and never writes
to it: when it closes (the parent ended without killing this process) this process exits.
"""

from __future__ import annotations

import os
import pickle
import sys
import threading
import time
import traceback
from typing import BinaryIO

from .gurobi import GurobiBackend
from .highs import HighsBackend
from .protocol import Backend, Request
from .reporter import Reporter
from .scip import ScipBackend
from .starts import apply_start

__all__ = ["BACKENDS", "exit_with_parent", "infeasible_or_unbounded", "main", "run"]

BACKENDS: dict[str, type[Backend]] = {"highs": HighsBackend, "scip": ScipBackend, "gurobi": GurobiBackend}
"""Back-end class of each solver name of :data:`linkage_micp.solve.SOLVERS`."""

def infeasible_or_unbounded(backend: Backend, request: Request, reporter: Reporter, t0: float) -> str:
    """Tell "infeasible" from "unbounded" by solving for any feasible point.

    A feasible point of a model the solver found infeasible or unbounded proves it unbounded.
    """
    if reporter.objective is not None:
        return "unbounded"
    remaining = request["time_limit"] - (time.perf_counter() - t0)
    found = backend.restricted(request, {}, remaining, feasibility=True)
    if found is None:
        return "infeasible_or_unbounded"
    return "infeasible" if found == "infeasible" else "unbounded"


def run(request: Request, stream: BinaryIO) -> None:
    """Solve the request's LP file and stream everything to `stream`."""
    t0 = time.perf_counter()
    backend = BACKENDS[request["solver"]](request)
    if sorted(backend.names) != sorted(request["columns"]):
        raise RuntimeError(
            f"{request['solver']} read {len(backend.names)} columns from {request['lp_path']} "
            f"but the parent wrote {len(request['columns'])}; the LP file was misread"
        )
    reporter = Reporter(stream, backend.minimize, t0)
    reporter.send("columns", backend.names)
    if request["start"] is not None:
        apply_start(backend, request, reporter, t0)
    result = backend.solve(reporter, request["time_limit"] - (time.perf_counter() - t0))
    if result["status"] == "infeasible_or_unbounded":
        result["status"] = infeasible_or_unbounded(backend, request, reporter, t0)
        result["message"] += f"; a feasibility solve says: {result['status']}"
    reporter.send("done", {**result, "objective": reporter.objective, "values": reporter.values})


def exit_with_parent() -> None:
    """Thread body: end this process as soon as stdin, a pipe from the parent, closes: the parent
    died (even by SIGKILL) or gave up on the solve before it could kill this process."""
    sys.stdin.buffer.read()
    os._exit(1)


def main() -> None:
    """Entry point: watch the parent, redirect C-level stdout to stderr, then solve the request."""
    threading.Thread(target=exit_with_parent, daemon=True).start()
    stream = os.fdopen(os.dup(1), "wb")
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    with open(sys.argv[1], "rb") as f:
        request = pickle.load(f)
    try:
        run(request, stream)
    except Exception:
        pickle.dump(("error", traceback.format_exc()), stream)
        stream.flush()


if __name__ == "__main__":
    main()
