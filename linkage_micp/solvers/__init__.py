"""The solver worker: the child process that runs one MIP solve for :func:`linkage_micp.solve.solve`.

- :mod:`.protocol`: the :class:`Backend` interface every solver implements, the request and the
  outcome it returns;
- :mod:`.highs`, :mod:`.scip`, :mod:`.gurobi`: one back-end per solver;
- :mod:`.reporter`: the stream of incumbents and dual bounds to the parent;
- :mod:`.starts`: handing a MIP start (full, partial or infeasible) to any back-end;
- :mod:`.worker`: the worker loop and its entry point, ``__main__.py`` the script the parent runs.

This package imports only numpy and, on first use of a back-end, that solver's own module: the
child never imports ``linkage_micp`` itself (nor Pyomo, nor matplotlib).
"""

from __future__ import annotations

from .gurobi import GurobiBackend
from .highs import HighsBackend
from .protocol import Backend, Outcome, Request, Restricted
from .reporter import Reporter
from .scip import ScipBackend
from .worker import BACKENDS, main, run

__all__ = [
    "BACKENDS", "Backend", "GurobiBackend", "HighsBackend", "Outcome", "Reporter", "Request",
    "Restricted", "ScipBackend", "main", "run",
]
