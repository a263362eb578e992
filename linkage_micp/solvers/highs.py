"""The HiGHS back-end of the solver worker (highspy): callbacks for incumbents and bounds,
``setSolution`` for the MIP start, and a MIP-start check of its own (HiGHS 1.16's
``setSolution`` returns ``kOk`` for infeasible vectors too and silently repairs them)."""

from __future__ import annotations

import math

import numpy as np

from .protocol import Outcome, Request, Restricted
from .reporter import Reporter, finite

__all__ = ["HighsBackend"]


class HighsBackend:
    """HiGHS through highspy: callbacks for incumbents and bounds, `setSolution` for the start."""

    def __init__(self, request: Request) -> None:
        import highspy

        self.highspy = highspy
        self.h = self._new(request)
        if self.h.readModel(request["lp_path"]) == highspy.HighsStatus.kError:
            raise RuntimeError(f"HiGHS could not read {request['lp_path']}")
        lp = self.h.getLp()
        self.names = list(lp.col_names_)
        self.integer = np.array(
            [v != highspy.HighsVarType.kContinuous for v in lp.integrality_], dtype=bool
        ) if len(lp.integrality_) else np.zeros(len(self.names), dtype=bool)
        self.minimize = lp.sense_ == highspy.ObjSense.kMinimize

    def _new(self, request: Request):
        """A Highs instance with the request's options."""
        h = self.highspy.Highs()
        h.setOptionValue("output_flag", bool(request["log"]))
        h.setOptionValue("mip_rel_gap", float(request["mip_gap"]))
        # HiGHS also stops at an absolute gap of 1e-6 by default: with objectives near w * nodes
        # (about 5e-4) that is a 0.2 % relative gap, looser than mip_gap; like SCIP, use mip_gap only.
        h.setOptionValue("mip_abs_gap", 0.0)
        h.setOptionValue("threads", int(request["threads"]))
        return h

    def restricted(self, request: Request, fixed: dict[int, float], time_limit: float,
                   node_limit: int | None = None, feasibility: bool = False) -> Restricted:
        """See :meth:`Backend.restricted`."""
        h = self._new(request)
        h.setOptionValue("output_flag", False)
        lp = self.h.getLp()
        h.passModel(lp)
        if fixed:
            idx = np.array(sorted(fixed), dtype=np.int32)
            val = np.array([fixed[i] for i in idx], dtype=float)
            h.changeColsBounds(len(idx), idx, val, val)
        if feasibility:
            n = len(self.names)
            h.changeColsCost(n, np.arange(n, dtype=np.int32), np.zeros(n))
        if node_limit is not None:
            h.setOptionValue("mip_max_nodes", node_limit)
        h.setOptionValue("time_limit", max(time_limit, 0.01))
        h.run()
        if h.getModelStatus() == self.highspy.HighsModelStatus.kInfeasible:
            return "infeasible"
        if h.getInfo().primal_solution_status != 2:
            return None
        return h.getInfo().objective_function_value, np.array(h.getSolution().col_value)

    def check_start(self, values: np.ndarray) -> tuple[float | None, str]:
        """Objective of the full vector `values` if feasible, else None and its worst violation.

        HiGHS's own assessment of a MIP start: bounds and row activities within
        ``mip_feasibility_tolerance`` (integrality holds, the caller rounded integer columns).
        """
        lp = self.h.getLp()
        _, tol = self.h.getOptionValue("mip_feasibility_tolerance")
        a = lp.a_matrix_
        counts = np.diff(np.asarray(a.start_))
        cols = np.repeat(np.arange(len(values)), counts)
        activity = np.bincount(
            np.asarray(a.index_, dtype=np.int64), weights=np.asarray(a.value_) * values[cols],
            minlength=lp.num_row_,
        )
        violations = [
            (np.asarray(lp.col_lower_) - values, lp.col_names_, "below the lower bound of column"),
            (values - np.asarray(lp.col_upper_), lp.col_names_, "above the upper bound of column"),
            (np.asarray(lp.row_lower_) - activity, lp.row_names_, "below the lower side of row"),
            (activity - np.asarray(lp.row_upper_), lp.row_names_, "above the upper side of row"),
        ]
        worst = max(violations, key=lambda v: v[0].max(initial=-math.inf))
        if worst[0].max(initial=-math.inf) > tol:
            k = int(np.argmax(worst[0]))
            return None, f"{worst[0][k]:.3g} {worst[2]} {worst[1][k]!r}"
        return float(np.dot(lp.col_cost_, values) + lp.offset_), ""

    def set_start(self, values: np.ndarray) -> None:
        """Give a full solution vector as MIP start."""
        sol = self.highspy.HighsSolution()
        sol.col_value = list(values)
        sol.value_valid = True
        self.h.setSolution(sol)

    def solve(self, reporter: Reporter, time_limit: float) -> Outcome:
        """Run HiGHS under `time_limit`, streaming through `reporter`."""
        h = self.h
        h.setOptionValue("time_limit", max(time_limit, 0.01))

        def on_solution(e) -> None:
            d = e.data_out
            reporter.incumbent(d.objective_function_value, d.mip_solution, d.mip_node_count)
            reporter.dual_bound(d.mip_dual_bound, d.mip_node_count)

        def on_interrupt(e) -> None:
            reporter.dual_bound(e.data_out.mip_dual_bound, e.data_out.mip_node_count)

        h.cbMipImprovingSolution.subscribe(on_solution)
        h.cbMipInterrupt.subscribe(on_interrupt)
        h.run()
        status = h.getModelStatus()
        info = h.getInfo()
        S = self.highspy.HighsModelStatus
        has_solution = info.primal_solution_status == 2
        mip = bool(self.integer.any())
        objective = info.objective_function_value if has_solution else None
        if has_solution:
            values = np.array(h.getSolution().col_value)
            reporter.incumbent(objective, values, max(info.mip_node_count, 0))
        bound = info.mip_dual_bound if mip else objective
        named = {
            S.kOptimal: "optimal",
            S.kInfeasible: "infeasible",
            S.kUnbounded: "unbounded",
            S.kUnboundedOrInfeasible: "infeasible_or_unbounded",
        }
        limits = {
            S.kTimeLimit, S.kIterationLimit, S.kSolutionLimit, S.kInterrupt,
            S.kObjectiveBound, S.kObjectiveTarget, S.kMemoryLimit,
        }
        code = named.get(status, "limit" if status in limits else "error")
        return {
            "status": code,
            "bound": bound if finite(bound) else None,
            "nodes": max(info.mip_node_count, 0),
            "message": f"HiGHS: {h.modelStatusToString(status)}",
        }
