"""The SCIP back-end of the solver worker (pyscipopt): an event handler for incumbents and
bounds, ``checkSol`` then ``addSol`` for the MIP start."""

from __future__ import annotations

import numpy as np

from .protocol import Outcome, Request, Restricted
from .reporter import Reporter, finite

__all__ = ["ScipBackend"]


class ScipBackend:
    """SCIP through pyscipopt: an event handler for incumbents and bounds, `addSol` for the start."""

    def __init__(self, request: Request) -> None:
        import pyscipopt

        self.pyscipopt = pyscipopt
        self.m = self._new(request)
        self.vars = self.m.getVars()
        self.names = [v.name for v in self.vars]
        self.integer = np.array([v.vtype() != "CONTINUOUS" for v in self.vars], dtype=bool)
        self.minimize = self.m.getObjectiveSense() == "minimize"

    def _new(self, request: Request):
        """A SCIP model read from the LP file, with the request's options."""
        m = self.pyscipopt.Model()
        if not request["log"]:
            m.hideOutput()
        m.readProblem(request["lp_path"])
        m.setParam("limits/gap", float(request["mip_gap"]))
        return m

    def restricted(self, request: Request, fixed: dict[int, float], time_limit: float,
                   node_limit: int | None = None, feasibility: bool = False) -> Restricted:
        """See :meth:`Backend.restricted`."""
        m = self._new(request)
        m.hideOutput()
        by_name = {v.name: v for v in m.getVars()}
        for i, value in fixed.items():
            m.fixVar(by_name[self.names[i]], value)
        if feasibility:
            m.setObjective(self.pyscipopt.Expr(), "minimize")
        if node_limit is not None:
            m.setParam("limits/nodes", node_limit)
        m.setParam("limits/time", max(time_limit, 0.01))
        m.optimize()
        if m.getStatus() == "infeasible":
            return "infeasible"
        if m.getNSols() == 0:
            return None
        sol = m.getBestSol()
        return m.getSolObjVal(sol), np.array([m.getSolVal(sol, by_name[n]) for n in self.names])

    def _solution(self, values: np.ndarray):
        """A SCIP solution holding `values`, one per column."""
        sol = self.m.createSol()
        for var, value in zip(self.vars, values):
            self.m.setSolVal(sol, var, float(value))
        return sol

    def check_start(self, values: np.ndarray) -> tuple[float | None, str]:
        """Objective of the full vector `values` if SCIP's ``checkSol`` accepts it, else None."""
        sol = self._solution(values)
        feasible = self.m.checkSol(sol, printreason=True, completely=True)
        objective = self.m.getSolObjVal(sol)
        self.m.freeSol(sol)
        if not feasible:
            return None, "SCIP's checkSol found a violated constraint (log=True shows which)"
        return objective, ""

    def set_start(self, values: np.ndarray) -> None:
        """Give a full solution vector as MIP start."""
        self.m.addSol(self._solution(values))

    def solve(self, reporter: Reporter, time_limit: float) -> Outcome:
        """Run SCIP under `time_limit`, streaming through `reporter`."""
        m = self.m
        m.setParam("limits/time", max(time_limit, 0.01))
        E = self.pyscipopt.SCIP_EVENTTYPE

        def on_event(model, event) -> None:
            nodes = model.getNNodes()
            if event.getType() == E.BESTSOLFOUND:
                sol = model.getBestSol()
                values = [model.getSolVal(sol, v) for v in self.vars]
                reporter.incumbent(model.getSolObjVal(sol), values, nodes)
            reporter.dual_bound(model.getDualbound(), nodes)

        m.attachEventHandlerCallback(on_event, [E.BESTSOLFOUND, E.DUALBOUNDIMPROVED])
        m.optimize()
        status = m.getStatus()
        if m.getNSols() > 0:
            sol = m.getBestSol()
            values = [m.getSolVal(sol, v) for v in self.vars]
            reporter.incumbent(m.getSolObjVal(sol), values, m.getNNodes())
        named = {
            "optimal": "optimal",
            "gaplimit": "optimal",
            "infeasible": "infeasible",
            "unbounded": "unbounded",
            "inforunbd": "infeasible_or_unbounded",
        }
        code = named.get(status, "error" if status == "unknown" else "limit")
        bound = m.getDualbound()
        return {
            "status": code,
            "bound": bound if finite(bound) else None,
            "nodes": m.getNNodes(),
            "message": f"SCIP: {status}",
        }
