"""The incumbent engine's topology search as a pool of tasks: same candidates whatever the task
grain and the number of workers, results taken in order, an early stop cancels the rest."""

import numpy as np
import pytest

from linkage_micp.incumbent import find_incumbents
from linkage_micp.incumbent import pool
from linkage_micp.incumbent.halving import halving_work, successive_halving, survivors
from linkage_micp.incumbent.pool import FitJob, FitTask, consume_in_order, tasks_of
from linkage_micp.kinematics import simulate
from linkage_micp.references import random_linkage
from linkage_micp.runner import Runner, dask_available
from linkage_micp.target import normalize
from linkage_micp.topology import Topology


def _target(K: int, seed: int, T: int = 12) -> np.ndarray:
    unit, _ = normalize(simulate(random_linkage(K, np.random.default_rng(seed)), T).end_effector_path)
    return unit


def _summary(found):
    return [(c.topology, c.linkage.to_json(), c.sum_sq) for c in found]


def test_tasks_cover_the_jobs_in_order_with_the_wanted_grain():
    topologies = [Topology(("motor", "fixed", "movable"), (None, None, (0, 1)), 2)] * 10
    jobs = [FitJob(i, 0, 4) for i in range(10)]
    tasks = tasks_of(jobs, topologies, 2, lambda group: group, cost=50)   # each job: 4 * 2 * 3 = 24
    assert [j for t in tasks for j in t] == jobs
    assert [len(t) for t in tasks] == [3, 3, 3, 1]


def test_survivors_keep_the_better_half_and_at_least_keep():
    rank = {0: 5, 1: 1, 2: 3, 3: 2, 4: 9}.__getitem__
    assert survivors(range(5), rank, keep=2) == [1, 3, 2]
    assert survivors(range(5), rank, keep=4) == [1, 3, 2, 0]
    assert survivors(range(2), rank, keep=4) == [1, 0]


ran: list[int] = []


def _no_fit(topology, target, **options):
    """A fit that records its call and finds nothing (module level: a task's ``fit``)."""
    ran.append(options["n_starts"])
    return []


class _NoScore:
    def candidates(self, fits, evaluate):
        return []


def test_an_early_stop_runs_no_later_task():
    ran.clear()
    topology = Topology(("motor", "fixed", "movable"), (None, None, (0, 1)), 2)
    tasks = [FitTask((FitJob(i, 0, i + 1),), (topology,), np.zeros((4, 2)), 0, _NoScore(), 1, {}, _no_fit)
             for i in range(5)]
    seen = []
    done = consume_in_order(Runner(workers=1), tasks, lambda job, c: seen.append(job.index) or job.index < 2,
                            lambda: True)
    assert not done and seen == [0, 1, 2] and ran == [1, 2, 3]


def test_the_task_grain_changes_no_candidate(monkeypatch):
    target = _target(5, 3)
    coarse = find_incumbents(target, 4, seed=2, rounds=2, work=400)
    monkeypatch.setattr(pool, "TASK_COST", 1)
    fine = find_incumbents(target, 4, seed=2, rounds=2, work=400)
    assert _summary(coarse) == _summary(fine)


@pytest.mark.skipif(not dask_available(), reason="needs dask.distributed")
def test_two_workers_give_the_serial_answer():
    """K = 5 under a work budget (no exact stop: a hidden 6-node target), on a local cluster of
    two worker processes against the serial loop."""
    target = _target(6, 11)
    options = dict(seed=1, work=500, time_budget=600.0)
    serial = find_incumbents(target, 5, **options)
    with Runner(workers=2) as runner:
        parallel = find_incumbents(target, 5, runner=runner, **options)
    assert len(serial) > 10
    assert _summary(serial) == _summary(parallel)


@pytest.mark.skipif(not dask_available(), reason="needs dask.distributed")
def test_synthesize_on_two_workers_gives_the_serial_linkage():
    from linkage_micp.synthesis import synthesize

    target = simulate(random_linkage(5, np.random.default_rng(4)), 12).end_effector_path * 40.0 + 300.0
    runs = [synthesize(target, max_nodes=4, micp=False, seed=0, incumbent_work=160, time_limit=600.0,
                       workers=workers) for workers in (1, 2)]
    assert all(r.best is not None for r in runs)
    assert runs[0].best.linkage.to_json() == runs[1].best.linkage.to_json()


def test_halving_work_counts_the_whole_schedule():
    seen = []

    def fit_round(arms, round_, starts):
        seen.append(len(arms) * starts)
        return len(arms) > 4

    successive_halving(149, fit_round, lambda arm: arm, n_starts=2, max_starts=256, keep=4, rounds=None)
    assert sum(seen) == halving_work(149, 2, 256, 4) == 2 * (149 + 2 * 75 + 4 * 38 + 8 * 19 + 16 * 10 + 32 * 5 + 64 * 4)


def test_round_zero_screens_with_fewer_starts_only_from_eight_nodes():
    """K = 7 fits its 149 topologies with 8 starts in round 0 (its whole halving fits in the
    time), K = 8 screens its 1,049 with DEEP_STARTS; the default work is that whole halving."""
    from linkage_micp.incumbent.schedule import (DEEP_STARTS, MAX_STARTS, KEEP, SCREEN_FROM, default_starts,
                                               default_work, searched_topologies)

    assert [default_starts(k) for k in (4, 6, 7)] == [8, 8, 8]
    assert default_starts(SCREEN_FROM) == DEEP_STARTS < 8 and SCREEN_FROM == 8
    assert default_work(7) == 2 * halving_work(len(searched_topologies(7)), 8, MAX_STARTS, KEEP) == 16_816
    assert default_work(8) == 2 * halving_work(len(searched_topologies(8)), DEEP_STARTS, MAX_STARTS, KEEP)


def _deep_admit(chosen, topology):
    """Topologies of up to 4 nodes and the ``chosen`` larger ones (module level: picklable)."""
    return topology.size <= 4 or topology in chosen


@pytest.mark.skipif(not dask_available(), reason="needs dask.distributed")
def test_the_deep_search_gives_the_serial_answer_on_two_workers():
    """K = 7 (the deep search): irredundant topologies only, fitted with default_starts starts,
    halved; on a two-process local cluster as serially."""
    import functools

    from linkage_micp.enumeration import redundant
    from linkage_micp.incumbent.schedule import searched_topologies

    chosen = tuple(t for t in searched_topologies(7) if t.size == 7)[:3]
    options = dict(seed=5, rounds=3, time_budget=600.0, admit=functools.partial(_deep_admit, chosen))
    target = _target(7, 8)
    serial = find_incumbents(target, 7, **options)
    with Runner(workers=2) as runner:
        parallel = find_incumbents(target, 7, runner=runner, **options)
    assert {c.topology for c in serial} == set(chosen) | {t for t in searched_topologies(4)}
    assert not any(redundant(c.topology) for c in serial)
    assert _summary(serial) == _summary(parallel)
