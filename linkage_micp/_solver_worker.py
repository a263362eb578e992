"""Child process of :func:`linkage_micp.solve.solve`: one MIP solve of an LP file.

Run as ``python -P _solver_worker.py REQUEST`` (by path, so the child imports only the solver and
numpy, not this package). ``REQUEST`` is a pickled dict written by the parent:
``lp_path, columns, solver, time_limit, mip_gap, log, threads, start`` where ``columns`` lists
the column names the parent wrote (checked against what the solver read) and ``start`` maps
column names to MIP-start values (possibly only some columns; the parent gives the LP writer's
``ONE_VAR_CONSTANT`` column its value 1) or is ``None``.

Protocol: the child moves its C-level stdout onto stderr (so every solver print is the log the
parent streams) and writes pickled messages on the original stdout, flushed one by one:

- ``("columns", names)`` once, before solving;
- ``("incumbent", t, objective, values, nodes)`` for every strictly improving solution;
- ``("bound", t, bound, nodes)`` when the dual bound improves (at most every 0.1 s);
- ``("start", accepted, message)`` after the MIP start is handled;
- ``("done", result)`` at the end, ``result`` a dict with ``status`` ("optimal", "limit",
  "infeasible", "unbounded", "infeasible_or_unbounded"), ``objective``, ``bound``, ``nodes``,
  ``message`` and ``values`` (best solution found or ``None``);
- ``("error", text)`` if the solve raised.

Because incumbents are streamed as they are found, the parent keeps the best one even when it
has to kill this process. The parent holds the write end of this process's stdin and never writes
to it: when it closes (the parent ended without killing this process) this process exits.

A MIP start that gives every column is first handed to the solver as it is (integer columns
rounded) and checked by the solver's own test: SCIP's ``checkSol`` then ``addSol``, for HiGHS the
row activities and bounds of the model it read against its ``mip_feasibility_tolerance`` (HiGHS
1.16's ``setSolution`` returns ``kOk`` for infeasible vectors too and silently repairs them),
for Gurobi a copy with every column fixed. A feasible full start is the first incumbent.
Then its integer columns (if any) are fixed and the rest re-solved (at most ``START_NODES``
nodes and ``POLISH_TIME_SHARE`` of the time limit; not seeded with the start, since SCIP takes a
solution less than 1e-6 better than its incumbent for a tie), and a strictly better result is
the second incumbent: a start written from a mechanism carries its exact errors, the re-solve
the relaxation's best fit for the same integer choices, and on the four-bar MICP (objective
4e-4) only the latter let SCIP close a 1e-4 gap. A partial or rejected start is completed the
same way for every solver: the given integer columns are fixed to their rounded values and the
restricted problem is solved (at most ``START_NODES`` nodes and ``START_TIME_SHARE`` of the time
limit). A feasible completion is the first incumbent and is passed to the main solve as a full
start.
"""

from __future__ import annotations

import math
import os
import pickle
import sys
import threading
import time
import traceback

import numpy as np

START_NODES = 500
"""Node limit of the restricted solve that completes a partial MIP start."""

START_TIME_SHARE = 0.25
"""Largest share of the time limit the MIP-start completion may use."""

POLISH_TIME_SHARE = 0.1
"""Largest share of the time limit the re-solve of an accepted full start may use. On the four-bar
MICP (K = 4, T = 6) it took 0.3 s where it helps (sector lengths; with "pwl" lengths and SOS
constraints "log") and found nothing in 15 s with "pwl" lengths and native SOS2 (one node: 8 s)."""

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


class HighsBackend:
    """HiGHS through highspy: callbacks for incumbents and bounds, `setSolution` for the start."""

    def __init__(self, request: dict) -> None:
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

    def _new(self, request: dict):
        """A Highs instance with the request's options."""
        h = self.highspy.Highs()
        h.setOptionValue("output_flag", bool(request["log"]))
        h.setOptionValue("mip_rel_gap", float(request["mip_gap"]))
        # HiGHS also stops at an absolute gap of 1e-6 by default: with objectives near w * nodes
        # (about 5e-4) that is a 0.2 % relative gap, looser than mip_gap; like SCIP, use mip_gap only.
        h.setOptionValue("mip_abs_gap", 0.0)
        h.setOptionValue("threads", int(request["threads"]))
        return h

    def restricted(self, request: dict, fixed: dict[int, float], time_limit: float,
                   node_limit: int | None = None, feasibility: bool = False):
        """Solve a copy with the columns in `fixed` fixed (and a zero objective if `feasibility`).

        Returns (objective, values), or None when the copy found no feasible solution, or
        "infeasible" when it proved there is none.
        """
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

    def solve(self, reporter: Reporter, time_limit: float) -> dict:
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


class ScipBackend:
    """SCIP through pyscipopt: an event handler for incumbents and bounds, `addSol` for the start."""

    def __init__(self, request: dict) -> None:
        import pyscipopt

        self.pyscipopt = pyscipopt
        self.m = self._new(request)
        self.vars = self.m.getVars()
        self.names = [v.name for v in self.vars]
        self.integer = np.array([v.vtype() != "CONTINUOUS" for v in self.vars], dtype=bool)
        self.minimize = self.m.getObjectiveSense() == "minimize"

    def _new(self, request: dict):
        """A SCIP model read from the LP file, with the request's options."""
        m = self.pyscipopt.Model()
        if not request["log"]:
            m.hideOutput()
        m.readProblem(request["lp_path"])
        m.setParam("limits/gap", float(request["mip_gap"]))
        return m

    def restricted(self, request: dict, fixed: dict[int, float], time_limit: float,
                   node_limit: int | None = None, feasibility: bool = False):
        """Solve a copy with the columns in `fixed` fixed (and a zero objective if `feasibility`).

        Returns (objective, values), or None when the copy found no feasible solution, or
        "infeasible" when it proved there is none.
        """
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

    def solve(self, reporter: Reporter, time_limit: float) -> dict:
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


class GurobiBackend:
    """Gurobi through gurobipy: a MIPSOL/MIP callback for incumbents and bounds, `Start`."""

    def __init__(self, request: dict) -> None:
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

    def _new(self, request: dict):
        """A Gurobi model read from the LP file, with the request's options."""
        m = self.gp.read(request["lp_path"], env=self.env)
        m.Params.MIPGap = float(request["mip_gap"])
        m.Params.Threads = int(request["threads"])
        return m

    def restricted(self, request: dict, fixed: dict[int, float], time_limit: float,
                   node_limit: int | None = None, feasibility: bool = False):
        """Solve a copy with the columns in `fixed` fixed (and a zero objective if `feasibility`).

        Returns (objective, values), or None when the copy found no feasible solution, or
        "infeasible" when it proved there is none.
        """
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

    def solve(self, reporter: Reporter, time_limit: float) -> dict:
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


BACKENDS = {"highs": HighsBackend, "scip": ScipBackend, "gurobi": GurobiBackend}


def start_fixings(backend, start: dict[str, float]) -> dict[int, float]:
    """Column index -> rounded value for the integer columns the MIP start gives."""
    fixed = {}
    for i, name in enumerate(backend.names):
        if backend.integer[i] and name in start:
            fixed[i] = float(round(start[name]))
    return fixed


def full_start(backend, start: dict[str, float]) -> np.ndarray | None:
    """The MIP start as one value per column, integers rounded; None if a column has no value."""
    if any(name not in start for name in backend.names):
        return None
    values = np.array([start[name] for name in backend.names], dtype=float)
    values[backend.integer] = np.round(values[backend.integer])
    return values


def restricted_start(backend, request: dict, fixed: dict[int, float], t0: float, share: float):
    """The restricted solve of a MIP start (see ``restricted``) until `share` of the time limit."""
    budget = share * request["time_limit"] - (time.perf_counter() - t0)
    return backend.restricted(request, fixed, budget, node_limit=START_NODES)


def apply_full_start(backend, request: dict, reporter: Reporter, t0: float) -> str | None:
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


def apply_start(backend, request: dict, reporter: Reporter, t0: float) -> None:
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


def infeasible_or_unbounded(backend, request: dict, reporter: Reporter, t0: float) -> str:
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


def run(request: dict, stream) -> None:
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
    result["objective"] = reporter.objective
    result["values"] = reporter.values
    reporter.send("done", result)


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
