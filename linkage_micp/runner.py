"""One runner for independent tasks: in-process, on a local Dask cluster, or on a running one.

A *task* is a pure function of picklable inputs (a target, options, a topology, a seed): the
runner calls ``fn(task)`` once per task and hands back ``(task_key, result)`` pairs. Seeds travel
inside the tasks, never per worker, so the results do not depend on how many workers there are
or which worker ran what.

- ``Runner(workers=1)``: a plain serial loop in this process, without Dask in the way.
- ``Runner()`` (``workers=None``) or ``Runner(workers=n)``: a :class:`distributed.LocalCluster`
  of ``n`` (default: one per core) single-threaded worker processes, started on entry and
  stopped on exit; with Dask's dashboard only when asked (``dashboard=True``: starting it
  costs the cluster's start about a second, ``docs/scaling.md``).
- ``Runner(scheduler="tcp://HOST:PORT")`` or ``Runner(scheduler="scheduler.json")``: the
  workers of a running cluster (``dask scheduler`` / ``dask worker``, dask-jobqueue,
  dask-kubernetes; ``docs/scaling.md``). The workers must import the same ``linkage_micp``.

Dask is imported only when a cluster is used. A worker lost in the middle of a task is replaced
and its tasks re-run by the scheduler; :meth:`Runner.map` yields every result once::

    with Runner(workers=2) as runner:
        for key, result in runner.map(fn, {"a": task_a, "b": task_b}):
            ...
"""

from __future__ import annotations

import importlib.util
import os
import threading
import uuid
import warnings
from contextlib import closing
from collections.abc import Callable, Hashable, Iterator, Mapping, Sequence
from pathlib import Path
from types import TracebackType
from typing import Any, TypeVar

from .errors import OptionsError

__all__ = ["Runner", "ResultCallback", "dask_available", "start_ranks", "LOCAL_CLUSTER_CONFIG"]

K = TypeVar("K", bound=Hashable)
T = TypeVar("T")
R = TypeVar("R")

ResultCallback = Callable[[Any, Any], None]
"""Progress callback of :meth:`Runner.map`: ``progress(task_key, result)`` after each task."""

CONNECT_TIMEOUT = "20s"
"""How long :class:`Runner` waits for a running scheduler to answer."""

LOCAL_CLUSTER_CONFIG: dict[str, Any] = {
    "distributed.scheduler.worker-saturation": 1.0,
    "distributed.worker.profile.enabled": False,
    "distributed.admin.tick.interval": "1s",
    "distributed.admin.system-monitor.interval": "2s",
    "distributed.worker.memory.monitor-interval": "1s",
    "distributed.nanny.pre-spawn-environ": {"OMP_NUM_THREADS": 1, "MKL_NUM_THREADS": 1, "OPENBLAS_NUM_THREADS": 1},
}
"""Dask settings of the local cluster, for tasks of seconds to minutes on single-threaded
workers (``docs/scaling.md`` has the measurements). ``worker-saturation`` 1.0: the scheduler
hands a worker its next task when it finishes one (Dask's default 1.1 gives each one-thread
worker two at once, so at the end of a sweep one worker can hold a queued run while the other
idles). No statistical profiler (a stack sample of the running task every 10 ms, which nothing
reads). The event-loop tick (20 ms), system monitor (0.5 s) and nanny memory check (0.1 s) run
less often: Dask's defaults cost an idle 2-worker cluster about a tenth of a core, these about
a fiftieth. The workers' environment keeps Dask's one BLAS/OpenMP thread but not its
``MALLOC_TRIM_THRESHOLD_=65536``: with it glibc hands freed memory back to the system at every
large ``free``, and the incumbent engine's many temporary arrays cost about 40 % more CPU (6.4 s
against 9.0 s for one four-node fit of a gallery shape). A running scheduler's workers keep their own settings (``docs/scaling.md`` shows
how to start them with these)."""


def dask_available() -> bool:
    """True when ``dask.distributed`` can be imported (the ``dask`` extra is installed)."""
    return importlib.util.find_spec("distributed") is not None


class Runner:
    """Runs ``fn(task)`` over independent tasks: serially, on a local cluster, or on a running one.

    ``workers``: ``1`` for the serial loop, ``n >= 2`` for a local cluster of ``n``
    single-threaded worker processes, ``None`` for one per core (serial when Dask is not
    installed or there is one core). ``scheduler``: the address ``tcp://HOST:PORT`` of a running
    scheduler or the path of its scheduler file (then ``workers`` must be ``None``).
    ``dashboard``: give the local cluster Dask's dashboard (a running scheduler has its own or
    none). Use it as a context manager; the cluster lives from ``__enter__`` to ``__exit__``.
    """

    def __init__(self, workers: int | None = None, scheduler: str | Path | None = None,
                 dashboard: bool = False) -> None:
        if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
            raise OptionsError(f"workers must be a positive integer or None (one per core), got {workers!r}")
        if scheduler is not None and workers is not None:
            raise OptionsError(f"give workers ({workers}) or scheduler ({scheduler!r}), not both: the workers "
                               "of a running scheduler are its own")
        self.scheduler = None if scheduler is None else str(scheduler)
        if workers is None and scheduler is None:
            cores = os.cpu_count() or 1
            workers = cores if cores > 1 and dask_available() else 1
        self.workers = workers
        self.wants_dashboard = dashboard
        if self.parallel and not dask_available():
            raise OptionsError(f"{self._wanted()} needs Dask: pip install 'linkage_micp[dask]', "
                               "or use workers=1 for a serial run")
        self._client: Any = None
        self._cluster: Any = None
        self._stopping: threading.Thread | None = None

    @property
    def parallel(self) -> bool:
        """True when tasks go to Dask workers (a local cluster or a running scheduler)."""
        return self.scheduler is not None or (self.workers or 1) > 1

    @property
    def dashboard(self) -> str | None:
        """The Dask dashboard's address, when there is a cluster with a dashboard (a local cluster
        started without one still serves Dask's HTTP routes, without the dashboard's pages)."""
        if self._client is None or (self._cluster is not None and not self.wants_dashboard):
            return None
        if "dashboard" not in self._client.scheduler_info().get("services", {}):
            return None
        return self._client.dashboard_link

    def describe(self) -> str:
        """One line: where the tasks run (and the dashboard's address when there is one)."""
        if not self.parallel:
            return "serial run in this process"
        if self._client is None:
            return self._wanted()
        count = len(self._client.scheduler_info()["workers"])
        where = f"scheduler {self.scheduler}" if self.scheduler else "a local Dask cluster"
        board = self.dashboard
        return f"{count} Dask worker(s) of {where}" + (f"; dashboard {board}" if board else "")

    def _wanted(self) -> str:
        """What was asked for, in words."""
        if self.scheduler is not None:
            return f"the Dask scheduler {self.scheduler}"
        return f"{self.workers} worker processes"

    def __enter__(self) -> Runner:
        if self.parallel:
            self._client = self._connect()
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.close()

    def close(self) -> None:
        """Disconnect from the scheduler and stop the local cluster, if any (waiting for a stop
        begun by :meth:`release`)."""
        if self._stopping is not None:
            self._stopping.join()
            self._stopping = None
        _stop(*self._held())

    def _held(self) -> tuple[Any, Any]:
        """The client and local cluster, which this runner lets go of."""
        held, self._client, self._cluster = (self._client, self._cluster), None, None
        return held

    def release(self) -> None:
        """Begin :meth:`close` in the background and return at once: the caller's last work
        (a sweep's summary and grid) overlaps the stop of the local cluster's workers (about a
        second); leaving the ``with`` block waits for it. No task may be run after this."""
        if self.parallel and self._stopping is None:
            self._stopping = threading.Thread(target=_stop, args=self._held(), name="linkage-micp-runner-stop",
                                              daemon=True)
            self._stopping.start()

    def _connect(self) -> Any:
        """A ``distributed.Client``: of a new local cluster, or of the running scheduler."""
        import logging

        import dask
        from distributed import Client, LocalCluster

        if self.scheduler is None:
            with warnings.catch_warnings(), dask.config.set(LOCAL_CLUSTER_CONFIG):
                # a busy dashboard port: another is taken, describe() names it
                warnings.filterwarnings("ignore", message="Port .* is already in use")
                board = {} if self.wants_dashboard else {"dashboard_address": None}
                self._cluster = LocalCluster(n_workers=self.workers, threads_per_worker=1, processes=True,
                                             silence_logs=logging.ERROR, **board)
            return Client(self._cluster)
        try:
            if "://" in self.scheduler:
                return Client(self.scheduler, timeout=CONNECT_TIMEOUT)
            if not Path(self.scheduler).is_file():
                raise OptionsError(f"scheduler {self.scheduler!r} is neither an address tcp://HOST:PORT nor an "
                                   "existing scheduler file (dask scheduler --scheduler-file PATH writes one)")
            return Client(scheduler_file=self.scheduler, timeout=CONNECT_TIMEOUT)
        except (OSError, TimeoutError) as exc:
            raise OptionsError(f"no Dask scheduler answers at {self.scheduler!r} ({exc}); start one with "
                               "`dask scheduler` (and `dask worker ADDRESS`) or fix the address") from None

    def map(self, fn: Callable[[T], R], tasks: Mapping[K, T], progress: ResultCallback | None = None,
            cost: Callable[[T], float] | None = None) -> Iterator[tuple[K, R]]:
        """``(key, fn(task))`` for every item of ``tasks``, in completion order (task order when
        serial); ``progress(key, result)`` after each. An exception raised by ``fn`` is raised
        here (the other tasks are cancelled): a task that may fail should return its failure.

        ``cost(task)``, when given, estimates a task's length (any unit): on a cluster the
        costliest start first (ties in task order), so that a long task does not start last and
        leave the other workers idle at the end. It changes only the order tasks start in."""
        if not self.parallel:
            for key, task in tasks.items():
                result = fn(task)
                if progress is not None:
                    progress(key, result)
                yield key, result
            return
        if self._client is None:
            raise OptionsError("Runner.map on a cluster needs the runner entered: use `with Runner(...) as runner:`")
        yield from self._map_dask(fn, tasks, progress, cost)

    def _map_dask(self, fn: Callable[[T], R], tasks: Mapping[K, T], progress: ResultCallback | None,
                  cost: Callable[[T], float] | None) -> Iterator[tuple[K, R]]:
        """:meth:`map` on the cluster: one future per task, gathered as they complete."""
        from distributed import as_completed

        batch = uuid.uuid4().hex[:8]
        keys = list(tasks)
        names = [f"{getattr(fn, '__name__', 'task')}-{batch}-{i}" for i in range(len(keys))]
        if cost is None:
            futures = self._client.map(fn, [tasks[k] for k in keys], key=names, pure=False)
        else:
            futures = [self._client.submit(fn, tasks[k], key=name, pure=False, priority=rank)
                       for k, name, rank in zip(keys, names, start_ranks([cost(tasks[k]) for k in keys]))]
        owner = {future.key: key for future, key in zip(futures, keys)}
        try:
            for future in as_completed(futures):
                result = future.result()
                key = owner[future.key]
                if progress is not None:
                    progress(key, result)
                yield key, result
                future.release()
        finally:
            self._client.cancel(futures)

    def map_in_order(self, fn: Callable[[T], R], tasks: Mapping[K, T], progress: ResultCallback | None = None,
                     cost: Callable[[T], float] | None = None) -> Iterator[tuple[K, R]]:
        """:meth:`map` in the order of ``tasks``: each result as soon as it and every earlier
        one are done (a result that finishes early is held until its turn). Closing the
        iterator cancels the tasks still queued, as :meth:`map` does."""
        keys = list(tasks)
        waiting: dict[K, R] = {}
        turn = 0
        with closing(self.map(fn, tasks, progress, cost)) as results:
            for key, result in results:
                waiting[key] = result
                while turn < len(keys) and keys[turn] in waiting:
                    yield keys[turn], waiting.pop(keys[turn])
                    turn += 1

    def map_ordered(self, fn: Callable[[T], R], tasks: Mapping[K, T], progress: ResultCallback | None = None,
                    cost: Callable[[T], float] | None = None) -> list[tuple[K, R]]:
        """:meth:`map_in_order`, as a list once every task is done."""
        return list(self.map_in_order(fn, tasks, progress, cost))


def _stop(client: Any, cluster: Any) -> None:
    """Close a client, then its local cluster (either may be None): :meth:`Runner.release`'s thread."""
    if client is not None:
        client.close()
    if cluster is not None:
        cluster.close()


def start_ranks(costs: Sequence[float]) -> list[int]:
    """Dask priorities (higher starts first) that start the costliest task first, ties in the
    given order: the longest-processing-time-first rule, which on ``m`` workers ends within
    ``4/3`` of the shortest possible finish (Graham, 1969)."""
    order = sorted(range(len(costs)), key=lambda i: (-costs[i], i))
    ranks = [0] * len(costs)
    for position, i in enumerate(order):
        ranks[i] = len(costs) - position
    return ranks
