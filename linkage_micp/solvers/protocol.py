"""The interface every solver back-end of the worker implements, as a :class:`typing.Protocol`.

A back-end wraps one solver's own Python API (highspy, pyscipopt, gurobipy) around the LP file the
parent wrote. The worker (:mod:`linkage_micp.solvers.worker`) and the MIP-start logic
(:mod:`linkage_micp.solvers.starts`) use nothing but what :class:`Backend` declares, so a new
solver is one module implementing it plus one entry in ``worker.BACKENDS``.
"""

from __future__ import annotations

from typing import Literal, Protocol, TypedDict, Union

import numpy as np

from .reporter import Reporter

__all__ = ["Backend", "Outcome", "Request", "Restricted", "STATUSES"]

STATUSES = ("optimal", "limit", "infeasible", "unbounded", "infeasible_or_unbounded", "error")
"""Values of :attr:`Outcome.status` a back-end's :meth:`Backend.solve` returns."""


class Request(TypedDict):
    """What the parent asks the worker to do (pickled to the file named on the command line).

    ``columns`` lists the column names the parent wrote (checked against what the solver read);
    ``start`` maps column names to MIP-start values (possibly only some columns) or is ``None``.
    """

    lp_path: str
    columns: list[str]
    solver: str
    time_limit: float
    mip_gap: float
    log: bool
    threads: int
    start: dict[str, float] | None


class Outcome(TypedDict):
    """What :meth:`Backend.solve` returns: ``status`` is one of :data:`STATUSES`, ``bound`` the
    final dual bound (``None`` unless finite), ``nodes`` the branch-and-bound nodes explored and
    ``message`` the solver's own status, prefixed with its name."""

    status: str
    bound: float | None
    nodes: int
    message: str


Restricted = Union[tuple[float, np.ndarray], Literal["infeasible"], None]
"""Result of :meth:`Backend.restricted`: ``(objective, values)`` of the best solution found,
``"infeasible"`` when the solver proved there is none, ``None`` when it found none in its limits."""


class Backend(Protocol):
    """One solver holding the model read from ``request["lp_path"]``.

    Constructed as ``Backend(request)``: reads the LP file with the request's ``log``,
    ``mip_gap`` (relative only: no absolute gap stops the solve) and ``threads``, or raises
    ``RuntimeError`` naming the file when the solver cannot read it.
    """

    names: list[str]
    """Column names in the solver's column order; every vector of values follows this order."""

    integer: np.ndarray
    """Boolean mask over :attr:`names`: which columns are integer (binary included)."""

    minimize: bool
    """Whether the objective is minimized (else maximized)."""

    def restricted(self, request: Request, fixed: dict[int, float], time_limit: float,
                   node_limit: int | None = None, feasibility: bool = False) -> Restricted:
        """Solve a fresh, silent copy of the model with the columns in `fixed` (column index ->
        value) fixed, under `time_limit` seconds and at most `node_limit` nodes, with a zero
        objective when `feasibility` (any feasible point). The model held for :meth:`solve` is
        left unchanged."""
        ...

    def check_start(self, values: np.ndarray) -> tuple[float | None, str]:
        """The solver's own verdict on the full vector `values` (one per column, integer columns
        already rounded): ``(objective, "")`` when it is feasible, else ``(None, reason)``, the
        reason naming the violation when the solver tells it."""
        ...

    def set_start(self, values: np.ndarray) -> None:
        """Hand the full vector `values` to the held model as its MIP start."""
        ...

    def solve(self, reporter: Reporter, time_limit: float) -> Outcome:
        """Solve the held model under `time_limit` seconds, calling ``reporter.incumbent`` for
        every solution the solver finds (the final best one included) and ``reporter.dual_bound``
        for every bound it reports, from the solver's callbacks."""
        ...
