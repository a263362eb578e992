"""The Gurobi back-end of the solver worker (gurobipy): a MIPSOL/MIP callback for incumbents
and bounds, the ``Start`` attribute for the MIP start, checked by solving a copy with every
column fixed."""

from __future__ import annotations

import numpy as np

from .protocol import Outcome, Request, Restricted
from .reporter import Reporter, finite
from .starts import START_TIME_SHARE

__all__ = ["GurobiBackend"]


class GurobiBackend:
    """Gurobi through gurobipy: a MIPSOL/MIP callback for incumbents and bounds, `Start`."""

    def __init__(self, request: Request) -> None:
        import gurobipy

        self.gp = gurobipy
        self.env = gurobipy.Env(empty=True)
        self.env.setParam("OutputFlag", 1 if request["log"] else 0)
        self.env.start()
        self.request = request
        self.m = self._new(request)
        self.vars = self.m.getVars()
        self.names = [v.VarName for v in self.vars]
        self.integer = np.array([v.VType != "C" for v in self.vars], dtype=bool)
        self.minimize = self.m.ModelSense == gurobipy.GRB.MINIMIZE

    def _new(self, request: Request):
        """A Gurobi model read from the LP file, with the request's options."""
        m = self.gp.read(request["lp_path"], env=self.env)
        m.Params.MIPGap = float(request["mip_gap"])
        m.Params.Threads = int(request["threads"])
        return m

    def restricted(self, request: Request, fixed: dict[int, float], time_limit: float,
                   node_limit: int | None = None, feasibility: bool = False) -> Restricted:
        """See :meth:`Backend.restricted`."""
        m = self._new(request)
        m.Params.OutputFlag = 0
        mv = m.getVars()
        for i, value in fixed.items():
            mv[i].LB = mv[i].UB = value
        if feasibility:
            m.setObjective(self.gp.LinExpr())
        if node_limit is not None:
            m.Params.NodeLimit = node_limit
        m.Params.TimeLimit = max(time_limit, 0.01)
        m.optimize()
        if m.Status == self.gp.GRB.INFEASIBLE:
            return "infeasible"
        if m.SolCount == 0:
            return None
        return m.ObjVal, np.array(m.getAttr("X", mv))

    def check_start(self, values: np.ndarray) -> tuple[float | None, str]:
        """Objective of the full vector `values` if Gurobi finds a copy with it fixed feasible."""
        fixed = {i: float(v) for i, v in enumerate(values)}
        budget = START_TIME_SHARE * self.request["time_limit"]
        checked = self.restricted(self.request, fixed, budget)
        if isinstance(checked, tuple):
            return checked[0], ""
        return None, "Gurobi finds the model with every column fixed to it infeasible"

    def set_start(self, values: np.ndarray) -> None:
        """Give a full solution vector as MIP start."""
        self.m.setAttr("Start", self.vars, [float(v) for v in values])

    def solve(self, reporter: Reporter, time_limit: float) -> Outcome:
        """Run Gurobi under `time_limit`, streaming through `reporter`."""
        GRB = self.gp.GRB
        m = self.m
        m.Params.TimeLimit = max(time_limit, 0.01)

        def on_callback(model, where) -> None:
            if where == GRB.Callback.MIPSOL:
                nodes = int(model.cbGet(GRB.Callback.MIPSOL_NODCNT))
                values = model.cbGetSolution(self.vars)
                reporter.incumbent(model.cbGet(GRB.Callback.MIPSOL_OBJ), values, nodes)
                reporter.dual_bound(model.cbGet(GRB.Callback.MIPSOL_OBJBND), nodes)
            elif where == GRB.Callback.MIP:
                nodes = int(model.cbGet(GRB.Callback.MIP_NODCNT))
                reporter.dual_bound(model.cbGet(GRB.Callback.MIP_OBJBND), nodes)

        m.optimize(on_callback)
        if m.SolCount > 0:
            reporter.incumbent(m.ObjVal, m.getAttr("X", self.vars), int(m.NodeCount))
        named = {
            GRB.OPTIMAL: "optimal",
            GRB.INFEASIBLE: "infeasible",
            GRB.UNBOUNDED: "unbounded",
            GRB.INF_OR_UNBD: "infeasible_or_unbounded",
        }
        code = named.get(m.Status, "error" if m.Status == GRB.NUMERIC else "limit")
        if m.IsMIP:
            bound = m.ObjBound if code in ("optimal", "limit") else None
        else:
            bound = m.ObjVal if code == "optimal" else None
        return {
            "status": code,
            "bound": bound if finite(bound) else None,
            "nodes": int(m.NodeCount) if m.IsMIP else 0,
            "message": f"Gurobi: status {m.Status}",
        }
