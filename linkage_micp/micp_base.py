"""What the MICP layer shares with code that must not import Pyomo: the solvers' names, the Python
package each needs and the one availability check, and the default node weight ``w`` of the
objective (Eq. MICP: normalized ``sum_sq`` plus ``w`` per node).

:mod:`linkage_micp.solve` and :mod:`linkage_micp.model` import these from here (and re-export
them), so that ``synthesize`` and the command line can check a solver and score candidates
without importing Pyomo: a run whose answer is exact never builds a model, and importing Pyomo
(with the part of SciPy it pulls in) costs about a second per process.
"""

from __future__ import annotations

import importlib.util

from .errors import SolverUnavailableError

__all__ = ["SOLVERS", "SOLVER_MODULES", "DEFAULT_WEIGHT", "check_available"]

SOLVERS = ("highs", "scip", "gurobi")
"""Solver names accepted by :func:`linkage_micp.solve.solve`."""

SOLVER_MODULES = {"highs": "highspy", "scip": "pyscipopt", "gurobi": "gurobipy"}
"""The Python package each solver needs (:func:`check_available`)."""

DEFAULT_WEIGHT = 1e-4
"""w, the cost of each used node in the MICP's objective: the default of
:attr:`linkage_micp.model.MICPOptions.weight` and of ``synthesize``'s ``weight``."""


def check_available(solver: str) -> None:
    """Raise SolverUnavailableError if ``solver`` cannot be imported (or, for Gurobi, licensed):
    the one check of solver availability, used by :func:`~linkage_micp.solve.solve`,
    ``synthesize`` and the CLI."""
    module = SOLVER_MODULES[solver]
    if importlib.util.find_spec(module) is None:
        raise SolverUnavailableError(
            f"solver={solver!r} needs the Python package {module!r}, which is not installed; "
            f"install it or choose another of {SOLVERS}"
        )
    if solver == "gurobi":
        import gurobipy

        try:
            env = gurobipy.Env(empty=True)
            env.setParam("OutputFlag", 0)
            env.start()
            env.dispose()
        except gurobipy.GurobiError as exc:
            raise SolverUnavailableError(
                f"gurobipy is installed but has no usable licence ({exc}); "
                "use solver='highs' or solver='scip'"
            ) from exc
