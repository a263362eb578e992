"""The runner: serial loop and Dask cluster give the same results, in the order promised."""

from __future__ import annotations

import logging
import os
import random

import numpy as np
import pytest

from linkage_micp.errors import OptionsError
from linkage_micp.runner import LOCAL_CLUSTER_CONFIG, Runner, start_ranks

distributed = pytest.importorskip("distributed")


def draw(seed: int) -> float:
    """A task whose result depends only on its seed."""
    return float(np.random.default_rng(seed).normal())


def environment(name: str) -> str | None:
    """A worker's environment variable ``name``."""
    return os.environ.get(name)


def fail_on_three(value: int) -> int:
    if value == 3:
        raise ValueError("three is not allowed")
    return value


@pytest.fixture(scope="module")
def cluster():
    """A small local cluster of two single-threaded worker processes, shared by this module."""
    with distributed.LocalCluster(processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None,
                                  silence_logs=logging.ERROR) as local:
        yield local


def test_serial_runs_in_process_in_task_order_with_progress():
    seen = []
    with Runner(workers=1) as runner:
        assert not runner.parallel and runner.dashboard is None
        out = list(runner.map(lambda x: (x, os.getpid()), {"b": 2, "a": 1}, progress=lambda k, r: seen.append(k)))
    assert [k for k, _ in out] == ["b", "a"] == seen
    assert all(pid == os.getpid() for _, (_, pid) in out)


def test_cluster_gives_the_serial_results(cluster):
    tasks = {f"seed{s}": s for s in range(12)}
    with Runner(workers=1) as serial:
        expected = serial.map_ordered(draw, tasks)
    seen = []
    with Runner(scheduler=cluster.scheduler_address) as runner:
        assert runner.parallel and "2 Dask worker(s)" in runner.describe()
        unordered = dict(runner.map(draw, tasks, progress=lambda k, r: seen.append(k)))
        ordered = runner.map_ordered(draw, tasks)
    assert ordered == expected and unordered == dict(expected)
    assert sorted(seen) == sorted(tasks)


def test_map_in_order_holds_early_results_until_their_turn(monkeypatch):
    pairs = [(i, f"r{i}") for i in range(20)]
    random.Random(0).shuffle(pairs)     # the order a cluster may finish them in
    runner = Runner(workers=1)
    monkeypatch.setattr(runner, "map", lambda fn, tasks, progress=None, cost=None: (p for p in pairs))
    assert list(runner.map_in_order(str, {i: i for i in range(20)})) == [(i, f"r{i}") for i in range(20)]


def test_map_in_order_streams_in_task_order_and_stops_when_closed(cluster):
    tasks = {f"seed{s}": s for s in range(8)}
    with Runner(workers=1) as serial:
        expected = serial.map_ordered(draw, tasks)
        ran = []
        stream = serial.map_in_order(lambda s: ran.append(s) or draw(s), tasks)
        assert next(stream) == expected[0] and next(stream) == expected[1]
        stream.close()
        assert ran == [0, 1], "a closed stream runs no later task"
    with Runner(scheduler=cluster.scheduler_address) as runner:
        assert list(runner.map_in_order(draw, tasks, cost=lambda s: -s)) == expected   # last submitted first


def test_cluster_with_costs_gives_the_serial_results(cluster):
    tasks = {f"seed{s}": s for s in range(6)}
    with Runner(workers=1) as serial:
        expected = serial.map_ordered(draw, tasks, cost=float)
    with Runner(scheduler=cluster.scheduler_address) as runner:
        assert runner.map_ordered(draw, tasks, cost=float) == expected


def test_start_ranks_put_the_costliest_first_and_keep_ties_in_order():
    ranks = start_ranks([1.0, 5.0, 1.0, 3.0])
    assert sorted(range(4), key=lambda i: -ranks[i]) == [1, 3, 0, 2]
    assert start_ranks([]) == []


def worker_settings(_: int) -> tuple[int, bool, float]:
    """A worker's process, whether its profiler runs, and the scheduler's saturation it was given."""
    import dask

    return (os.getpid(), dask.config.get("distributed.worker.profile.enabled"),
            dask.config.get("distributed.scheduler.worker-saturation"))


def test_local_cluster_runs_tasks_in_worker_processes_with_its_settings():
    with Runner(workers=2) as runner:
        seen = [result for _, result in runner.map(worker_settings, {i: i for i in range(4)})]
        saturation = runner._client.run_on_scheduler(
            lambda dask_scheduler: dask_scheduler.WORKER_SATURATION)
    assert os.getpid() not in {pid for pid, _, _ in seen}
    assert {(profiled, sat) for _, profiled, sat in seen} == {
        (LOCAL_CLUSTER_CONFIG["distributed.worker.profile.enabled"],
         LOCAL_CLUSTER_CONFIG["distributed.scheduler.worker-saturation"])}
    assert saturation == LOCAL_CLUSTER_CONFIG["distributed.scheduler.worker-saturation"]


def test_a_failing_task_raises_its_error(cluster):
    with Runner(scheduler=cluster.scheduler_address) as runner, pytest.raises(ValueError, match="three"):
        runner.map_ordered(fail_on_three, {i: i for i in range(5)})


def test_bad_options_say_what_to_do(tmp_path):
    with pytest.raises(OptionsError, match="positive integer"):
        Runner(workers=0)
    with pytest.raises(OptionsError, match="not both"):
        Runner(workers=2, scheduler="tcp://127.0.0.1:1")
    with pytest.raises(OptionsError, match="scheduler file"), Runner(scheduler=tmp_path / "missing.json"):
        pass
    with pytest.raises(OptionsError, match="runner entered"):
        next(Runner(workers=2).map(draw, {0: 0}))


def test_local_cluster_dashboard_only_when_asked_and_no_malloc_trim():
    with Runner(workers=2) as plain:
        assert plain.dashboard is None and "dashboard" not in plain.describe()
        assert plain.map_ordered(draw, {"s": 5}) == [("s", draw(5))]
        # Dask's MALLOC_TRIM_THRESHOLD_ makes the incumbent engine's fits ~40 % slower; its BLAS cap stays
        assert dict(plain.map(environment, {"trim": "MALLOC_TRIM_THRESHOLD_", "omp": "OMP_NUM_THREADS"})) == {
            "trim": os.environ.get("MALLOC_TRIM_THRESHOLD_"), "omp": "1"}
        plain.release()   # stops in the background; leaving the block waits for it
        with pytest.raises(OptionsError, match="entered"):
            plain.map_ordered(draw, {"s": 5})
    assert plain._stopping is None and plain._cluster is None
    pytest.importorskip("bokeh")
    with Runner(workers=2, dashboard=True) as watched:
        assert watched.dashboard is not None and watched.dashboard in watched.describe()
