"""Solve a Pyomo mixed-integer model with HiGHS, SCIP or Gurobi under a watchdog.

The MICP of the paper (Eq. MICP) is solved by branch and bound; this module is the solver layer
and is generic over any Pyomo ``ConcreteModel``:

1. the model is written to a CPLEX LP file with symbolic labels (Pyomo's LP writer keeps SOS1/SOS2
   sets and quadratic terms, which SCIP and Gurobi read; HiGHS accepts only linear models);
2. a child process (``linkage_micp.solvers``) reads the file into the solver's own API, streams every
   improving incumbent, dual-bound improvements and the solver log back through a pipe;
3. the parent kills the child at its limit (``time_limit`` less the time step 1 took) plus a
   grace margin (SCIP was measured overrunning a 120 s limit to 250 s), keeps the best incumbent
   streamed so far, and loads the incumbent's values into the model's variables by name.

Example::

    result = solve(model, "highs", time_limit=30)
    if result.ok:
        print(result.status, result.objective, result.gap, pyo.value(model.x))
"""

from __future__ import annotations

import io
import math
import pickle
import queue
import subprocess
import sys
import tempfile
import threading
import time
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import pyomo.environ as pyo
from pyomo.core.base.var import VarData
from pyomo.core.expr.visitor import polynomial_degree
from pyomo.repn.plugins.lp_writer import LPWriter

from linkage_micp.errors import OptionsError
from linkage_micp.micp_base import SOLVER_MODULES, SOLVERS, check_available

__all__ = ["SOLVERS", "SOLVER_MODULES", "STATUSES", "DEFAULT_THREADS", "SolveResult", "solve", "check_available"]

DEFAULT_THREADS = 1
"""Threads used when ``threads=None``. On two test MILPs solved to optimality (a 100 x 20
multidimensional knapsack, a 3 x 20 market split) HiGHS took 2.8-4.4 s with one thread and
3.8-4.3 s with two, so one thread: no slower, and it leaves the second core to other work."""

STATUSES = ("optimal", "time_limit", "stalled", "no_incumbent", "infeasible", "unbounded", "error")
"""Values of :attr:`SolveResult.status`."""

_WORKER = Path(__file__).with_name("solvers") / "__main__.py"
_LOG_TAIL = 40
_EXIT_SECONDS = 5.0
"""Seconds a child may take to exit after its last message (or after being killed)."""


@dataclass(frozen=True)
class SolveResult:
    """Outcome of :func:`solve`.

    ``status`` is one of :data:`STATUSES`: ``"optimal"`` (within ``mip_gap``), ``"time_limit"``
    (stopped with an incumbent), ``"stalled"`` (stopped with an incumbent because neither it nor
    the bound improved for ``stall`` seconds), ``"no_incumbent"`` (stopped before any feasible solution),
    ``"infeasible"``, ``"unbounded"`` or ``"error"`` (``message`` says what failed).
    ``gap`` is ``|objective - bound| / max(|objective|, 1e-9)`` (``inf`` without incumbent or
    bound). ``history`` holds ``(time, objective, bound)`` triples, in seconds since the solver
    process started, one per improving incumbent or dual-bound improvement (``None`` where not
    known yet). ``start_accepted`` is ``None`` when no MIP start was requested.
    """

    status: str
    objective: float | None
    bound: float | None
    gap: float
    wall_time: float
    nodes: int
    history: tuple[tuple[float, float | None, float | None], ...]
    start_accepted: bool | None
    solver: str
    message: str

    @property
    def ok(self) -> bool:
        """Whether an incumbent was found (its values are loaded in the model)."""
        return self.objective is not None


@dataclass
class _Stream:
    """What the parent has received from the child so far."""

    names: list[str] | None = None
    objective: float | None = None
    values: object = None
    bound: float | None = None
    nodes: int = 0
    history: list[tuple[float, float | None, float | None]] = field(default_factory=list)
    start_accepted: bool | None = None
    start_message: str = ""
    done: dict | None = None
    done_at: float = math.inf
    error: str | None = None
    killed: bool = False
    stalled_after: float | None = None
    improved_at: float | None = None
    interrupted: KeyboardInterrupt | None = None
    returncode: int | None = None
    log_tail: deque = field(default_factory=lambda: deque(maxlen=_LOG_TAIL))

    def receive(self, message: tuple) -> None:
        """Apply one message of the worker protocol (see ``linkage_micp.solvers.worker``)."""
        kind = message[0]
        if kind == "columns":
            self.names = message[1]
        elif kind == "incumbent":
            _, t, self.objective, self.values, self.nodes = message
            self.history.append((t, self.objective, self.bound))
            self.improved_at = time.monotonic()
        elif kind == "bound":
            _, t, self.bound, self.nodes = message
            self.history.append((t, self.objective, self.bound))
            self.improved_at = time.monotonic()
        elif kind == "start":
            _, self.start_accepted, self.start_message = message
        elif kind == "done":
            self.done = message[1]
            self.done_at = time.monotonic()
            self.nodes = self.done["nodes"]
            if self.done["bound"] is not None:
                self.bound = self.done["bound"]
        elif kind == "error":
            self.error = message[1]


MIN_SOLVER_SHARE = 0.1
"""The least share of ``time_limit`` the solver gets, however long writing the model took."""


def _solver_limit(time_limit: float, spent: float) -> float:
    """The solver's own limit: what writing the model (``spent`` seconds) left of the call's
    ``time_limit``, at least :data:`MIN_SOLVER_SHARE` of it. (At K = 8 the LP file of 66k
    constraints took 11 s to write, which a limit given whole to the solver overran.)"""
    return max(float(time_limit) - spent, MIN_SOLVER_SHARE * float(time_limit))


def _grace_seconds(time_limit: float) -> float:
    """Seconds the child may run past `time_limit` before the watchdog kills it."""
    return 5.0 + 0.1 * time_limit


def _check_options(solver: str, time_limit: float, mip_gap: float, threads: int | None, log) -> None:
    """Raise OptionsError naming the first bad option."""
    if solver not in SOLVERS:
        raise OptionsError(f"solver={solver!r} is not one of {SOLVERS}")
    if not (isinstance(time_limit, (int, float)) and math.isfinite(time_limit) and time_limit > 0):
        raise OptionsError(f"time_limit={time_limit!r} must be a positive finite number of seconds")
    if not (isinstance(mip_gap, (int, float)) and 0 <= mip_gap < math.inf):
        raise OptionsError(f"mip_gap={mip_gap!r} must be a finite number >= 0")
    if threads is not None and (not isinstance(threads, int) or threads < 1):
        raise OptionsError(f"threads={threads!r} must be a positive integer or None")
    if not (isinstance(log, bool) or callable(log)):
        raise OptionsError(f"log={log!r} must be True, False or a callable taking one line")


def _check_linear(model: pyo.ConcreteModel) -> None:
    """Raise OptionsError naming the first SOS or nonlinear component (HiGHS is linear only)."""
    fix = (
        "HiGHS solves linear models only: build the model with quadratic='outer' and "
        "sos='log', or use solver='scip'"
    )
    for sos in model.component_data_objects(pyo.SOSConstraint, active=True, descend_into=True):
        raise OptionsError(f"SOS constraint {sos.name!r}: {fix}")
    for kind in (pyo.Objective, pyo.Constraint):
        for comp in model.component_data_objects(kind, active=True, descend_into=True):
            degree = polynomial_degree(comp.expr)
            if degree is None or degree > 1:
                raise OptionsError(f"{kind.__name__.lower()} {comp.name!r} is nonlinear: {fix}")


def _write_lp(model: pyo.ConcreteModel, path: Path) -> tuple[list[str], dict[str, VarData]]:
    """Write `model` as an LP file at `path`; return its column names and the model's variables.

    The columns include the writer's ``ONE_VAR_CONSTANT`` (fixed to 1, it carries the objective
    constant), which is no variable of the model: the only column missing from the returned
    variables.

    Pyomo writes squares as ``x ^ 2``; SCIP's LP reader needs ``x^2``, which every reader accepts.
    """
    buffer = io.StringIO()
    try:
        info = LPWriter().write(model, buffer, symbolic_solver_labels=True)
    except ValueError as exc:
        raise OptionsError(
            f"the model cannot be written as a linear/quadratic program: {exc}; "
            "only linear and quadratic expressions (and SOS constraints) are supported"
        ) from exc
    path.write_text(buffer.getvalue().replace(" ^ 2", "^2"))
    names = [name for name, obj in info.symbol_map.bySymbol.items() if obj.ctype is pyo.Var]
    variables = {
        name: info.symbol_map.bySymbol[name]
        for name in names
        if info.symbol_map.bySymbol[name].parent_block() is not None
    }
    return names, variables


def _log_sink(log: bool | Callable[[str], None]) -> Callable[[str], None] | None:
    """The function that receives solver log lines, or None to drop them."""
    if callable(log):
        return log
    if log:
        return lambda line: print(line, flush=True)
    return None


def _read_messages(pipe, sink: queue.Queue) -> None:
    """Thread body: unpickle worker messages from `pipe` into `sink` until EOF."""
    try:
        while True:
            sink.put(pickle.load(pipe))
    except (EOFError, pickle.UnpicklingError, OSError, ValueError):
        pass
    sink.put(("eof",))


def _read_log(pipe, sink: queue.Queue) -> None:
    """Thread body: forward the worker's stderr (the solver log) line by line into `sink`."""
    try:
        for raw in iter(pipe.readline, b""):
            sink.put(("log", raw.decode("utf-8", "replace").rstrip("\r\n")))
    except (OSError, ValueError):
        pass
    sink.put(("eof",))


def _stalled(stream: _Stream, stall: float | None) -> bool:
    """True when branch-and-bound has run (a bound was reported) and neither the incumbent nor
    the bound has improved for ``stall`` seconds."""
    return stall is not None and stream.bound is not None and stream.done is None \
        and time.monotonic() - stream.improved_at > stall


def _watch(request_path: Path, time_limit: float, log: Callable[[str], None] | None,
           stall: float | None = None) -> _Stream:
    """Run the worker on `request_path`, kill it after the grace margin (or once it has
    :func:`_stalled`), return what it sent."""
    stream = _Stream()
    proc = subprocess.Popen(
        [sys.executable, "-P", str(_WORKER), str(request_path)],
        stdin=subprocess.PIPE,   # never written: the child exits when it closes (we died)
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        start_new_session=True,
    )
    deadline = time.monotonic() + time_limit + _grace_seconds(time_limit)
    inbox: queue.Queue = queue.Queue()
    readers = [
        threading.Thread(target=_read_messages, args=(proc.stdout, inbox), daemon=True),
        threading.Thread(target=_read_log, args=(proc.stderr, inbox), daemon=True),
    ]
    try:
        for reader in readers:
            reader.start()
        open_pipes = len(readers)
        while open_pipes:
            remaining = deadline - time.monotonic()
            if stream.done is not None:
                deadline = min(deadline, stream.done_at + _EXIT_SECONDS)
            if remaining <= 0 and not stream.killed:
                proc.kill()
                stream.killed = True
            elif not stream.killed and _stalled(stream, stall):
                proc.kill()
                stream.killed, stream.stalled_after = True, stall
                deadline = time.monotonic()
            if remaining <= -_EXIT_SECONDS:
                break
            try:
                message = inbox.get(timeout=max(min(remaining, 0.5), 0.05))
            except queue.Empty:
                continue
            if message[0] == "eof":
                open_pipes -= 1
            elif message[0] == "log":
                stream.log_tail.append(message[1])
                if log is not None:
                    log(message[1])
            else:
                stream.receive(message)
    except KeyboardInterrupt as exc:   # solve() re-raises it once the child is gone
        stream.interrupted = exc
    finally:
        if proc.poll() is None:
            proc.kill()
        stream.returncode = proc.wait()
        for reader in readers:
            if reader.is_alive():
                reader.join(timeout=_EXIT_SECONDS)
        proc.stdin.close()
        proc.stdout.close()
        proc.stderr.close()
    return stream


def _outcome(stream: _Stream, solver: str, time_limit: float) -> tuple[str, str]:
    """Status and message of a finished or killed worker."""
    has = stream.objective is not None
    done = stream.done
    if done is not None:
        code = done["status"]
        message = done["message"]
        if code == "limit":
            code = "time_limit" if has else "no_incumbent"
        elif code == "infeasible_or_unbounded":
            code = "no_incumbent"
            message += (
                "; no feasible point was found in the time limit, so the model is infeasible or "
                "unbounded: bound every variable, or raise time_limit"
            )
        return code, message
    if stream.stalled_after is not None:
        return "stalled", (f"stopped after neither the {solver} incumbent nor its bound improved for "
                           f"{stream.stalled_after:g} s; the result is the best incumbent it reported")
    if stream.killed:
        return (
            "time_limit" if has else "no_incumbent",
            f"the {solver} process ignored its {time_limit:g} s time limit and was killed after "
            f"{time_limit + _grace_seconds(time_limit):g} s; the result is the best incumbent it "
            "reported",
        )
    if stream.error is not None:
        return "error", f"the {solver} worker raised:\n{stream.error}"
    tail = "\n".join(stream.log_tail)
    return "error", f"the {solver} process exited with code {stream.returncode}; last log lines:\n{tail}"


def _gap(objective: float | None, bound: float | None) -> float:
    """Relative gap |objective - bound| / max(|objective|, 1e-9); inf when either is unknown."""
    if objective is None or bound is None:
        return math.inf
    return abs(objective - bound) / max(abs(objective), 1e-9)


def solve(
    model: pyo.ConcreteModel,
    solver: str = "highs",
    time_limit: float = 60.0,
    mip_gap: float = 1e-4,
    log: bool | Callable[[str], None] = False,
    warmstart: bool = False,
    threads: int | None = None,
    stall: float | None = None,
) -> SolveResult:
    """Solve `model` with `solver` in a child process under a hard watchdog.

    Args:
        model: a Pyomo model with one active objective, linear or quadratic constraints and
            optionally SOS1/SOS2 constraints (HiGHS: linear only).
        solver: ``"highs"``, ``"scip"`` or ``"gurobi"``.
        time_limit: seconds for the call: the solver's limit is what writing the model
            leaves of them (at least :data:`MIN_SOLVER_SHARE` of them, :func:`_solver_limit`),
            and the child is killed 5 s + 10 % of that limit after it if still running.
        mip_gap: relative optimality gap at which the solver stops.
        log: ``True`` prints the solver log to stdout, a callable receives it line by line.
        warmstart: give the current values of the model's (unfixed) variables as MIP start.
            A start that sets every variable is checked by the solver as it is (integers
            rounded) and, if feasible, is the first incumbent; the rest is then re-solved with
            its integer variables fixed, which may give a better second incumbent. Partial or
            infeasible starts are completed: the given integer variables are fixed to their
            rounded values and the rest is solved for. Each re-solve takes at most 500 nodes and
            a tenth (polish) or a quarter (completion) of the time limit. ``start_accepted`` is True when the start (as
            given or completed) is the solver's first incumbent; ``message`` says which.
        threads: solver threads (default :data:`DEFAULT_THREADS`); SCIP always uses one.
        stall: seconds (or None: no such stop) after which, once branch-and-bound has reported a
            bound, a solve whose incumbent and bound have both stopped improving is ended with
            status ``"stalled"`` (a bound that has not moved for a while rarely moves later:
            the time is better spent elsewhere).

    Returns:
        A :class:`SolveResult`. When it is ``ok``, the incumbent's values are loaded into the
        model's variables. Limits, infeasibility and a killed solver are statuses, not errors.

    Raises:
        KeyboardInterrupt: (or :class:`~linkage_micp.errors.Interrupted`, a signal) during the
            solve, re-raised once the solver process is killed and reaped and its temporary
            directory (``linkage_micp_*``: ``model.lp``, ``request.pkl``) removed; the best
            incumbent it reported is loaded into the model's variables first.
        OptionsError: a bad option, a nonlinear non-quadratic model, or an SOS/quadratic model
            given to HiGHS.
        SolverUnavailableError: the solver package is missing (or Gurobi has no licence).
    """
    started = time.perf_counter()
    _check_options(solver, time_limit, mip_gap, threads, log)
    if stall is not None and not (isinstance(stall, (int, float)) and stall > 0):
        raise OptionsError(f"solve: stall must be a positive number of seconds or None, got {stall!r}")
    check_available(solver)
    if solver == "highs":
        _check_linear(model)
    with tempfile.TemporaryDirectory(prefix="linkage_micp_") as tmp:
        lp_path = Path(tmp) / "model.lp"
        names, columns = _write_lp(model, lp_path)
        start = None
        if warmstart:
            start = {name: float(var.value) for name, var in columns.items() if var.value is not None}
            start.update({name: 1.0 for name in names if name not in columns})
        solver_limit = _solver_limit(time_limit, time.perf_counter() - started)
        request = {
            "lp_path": str(lp_path),
            "columns": names,
            "solver": solver,
            "time_limit": solver_limit,
            "mip_gap": float(mip_gap),
            "log": log is not False,
            "threads": DEFAULT_THREADS if threads is None else threads,
            "start": start,
        }
        request_path = Path(tmp) / "request.pkl"
        request_path.write_bytes(pickle.dumps(request))
        stream = _watch(request_path, solver_limit, _log_sink(log), stall)
    status, message = _outcome(stream, solver, solver_limit)
    objective = stream.objective
    if objective is not None and stream.names is not None:
        for name, value in zip(stream.names, stream.values):
            var = columns.get(name)
            if var is not None:
                var.set_value(float(value), skip_validation=True)
    if stream.interrupted is not None:
        raise stream.interrupted
    if stream.start_message:
        message = f"{message}; {stream.start_message}"
    return SolveResult(
        status=status,
        objective=objective,
        bound=stream.bound,
        gap=_gap(objective, stream.bound),
        wall_time=time.perf_counter() - started,
        nodes=stream.nodes,
        history=tuple(stream.history),
        start_accepted=stream.start_accepted if warmstart else None,
        solver=solver,
        message=message,
    )
