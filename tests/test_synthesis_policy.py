"""The pipeline's time policy (docs/architecture.md): the incumbent stage does what the incumbent
engine alone does, an exact answer ends the run, and the time the MICP leaves goes back to the
incumbent engine. Assertions are on the recorded stages and candidates, never on seconds."""

import math

import numpy as np
import pytest

from linkage_micp.kinematics import simulate
from linkage_micp.references import four_bar
from linkage_micp.synthesis import synthesize
from linkage_micp.synthesis import api
from linkage_micp.synthesis.incumbents import LEADERS, pass_seed
from linkage_micp.synthesis.micp_stage import skip_micp
from linkage_micp.topology import Topology

WORK = 32
"""A work budget (starts fitted) small enough that no stage is cut short by its time."""


@pytest.fixture(scope="module")
def ellipse():
    """An ellipse at 8 crank steps: no four-bar traces it exactly."""
    t = np.linspace(0.0, 2 * math.pi, 8, endpoint=False)
    return np.column_stack([3.0 * np.cos(t) + 10.0, 1.2 * np.sin(t) - 4.0])


def _quick_stall(run):
    """A MICP that stalls at once: the stage records it and leaves all its time."""
    skip_micp(run, "stalled (test)")


def _sources(result, prefix):
    return [c.source for c in result.candidates if c.source.startswith(prefix)]


def test_the_pipeline_is_never_worse_than_the_incumbent_engine_alone(ellipse, monkeypatch):
    monkeypatch.setattr(api, "micp_stage", _quick_stall)
    alone = synthesize(ellipse, max_nodes=4, seed=3, micp=False, incumbent_work=WORK, time_limit=60)
    piped = synthesize(ellipse, max_nodes=4, seed=3, incumbent_work=WORK, time_limit=12, class_boxes=0)
    first = {c.source: c.linkage for c in piped.candidates}
    for report in alone.candidates:   # the same fits, fit for fit: the same linkages, in order
        assert first[report.source].to_dict() == report.linkage.to_dict()
    assert piped.best.objective <= alone.best.objective
    assert piped.micp_skipped == "stalled (test)"
    assert _sources(piped, "incumbent pass 2 #"), "the time the MICP left went back to the incumbent engine"
    assert not _sources(alone, "incumbent pass"), "micp=False keeps the work budget as it is"


def test_later_passes_refit_the_leaders_with_their_own_seeds(ellipse, monkeypatch):
    monkeypatch.setattr(api, "micp_stage", _quick_stall)
    runs = [synthesize(ellipse, max_nodes=4, seed=3, incumbent_work=WORK, time_limit=300, class_boxes=0)
            for _ in range(2)]
    passes = [{c.source: c.linkage.to_dict() for c in r.candidates if c.source.startswith("incumbent pass")}
              for r in runs]
    assert passes[0] and passes[0] == passes[1], "passes are deterministic"
    assert runs[0].linkage.to_dict() == runs[1].linkage.to_dict()
    numbers = {int(source.split()[2]) for source in passes[0]}
    assert numbers == set(range(2, 2 + runs[0].settings.options.incumbent_passes)), \
        "the passes are counted (incumbent_passes), not as many as the time allows"
    refitted = {Topology.of(c.linkage) for c in runs[0].candidates if c.source.startswith("incumbent pass")}
    assert len(refitted) <= LEADERS, "later passes fit the first pass's leaders only"
    assert len({pass_seed(3, n) for n in range(1, 6)} | {3}) == 6


def test_an_exact_answer_ends_the_run_before_the_micp():
    target = simulate(four_bar(), 10).end_effector_path * 40.0 + np.array([500.0, -200.0])
    result = synthesize(target, max_nodes=5, time_limit=60)
    assert result.ok and result.verification.error.rms_rel <= result.settings.options.exact_rms_rel
    assert result.rounds == [] and result.micp_skipped.startswith("the answer is exact")
    assert "micp_build" not in result.stage_times and "micp_solve" not in result.stage_times
    assert not _sources(result, "incumbent pass"), "no further passes after an exact answer"
    assert result.to_dict()["settings"]["micp_skipped"] == result.micp_skipped


def test_exact_rms_rel_zero_asks_the_micp_to_prove_an_exact_answer(monkeypatch):
    reached = []
    monkeypatch.setattr(api, "micp_stage", lambda run: reached.append(run.exact()) or skip_micp(run, "test"))
    target = simulate(four_bar(), 10).end_effector_path
    result = synthesize(target, max_nodes=4, time_limit=20, exact_rms_rel=0.0, incumbent_work=WORK, class_boxes=0)
    assert reached == [False] and result.micp_skipped == "test"


def test_an_exact_linkage_behind_a_smaller_inexact_answer_does_not_end_the_run():
    """Run.exact judges the answers the run would return (by objective), not any candidate."""
    from types import SimpleNamespace

    from linkage_micp.references import random_linkage
    from linkage_micp.synthesis.run import Run

    def candidate(linkage, rms_rel, objective):
        verification = SimpleNamespace(valid=True, error=SimpleNamespace(rms_rel=rms_rel))
        return SimpleNamespace(linkage=linkage, verification=verification, objective=objective)

    six = random_linkage(6, np.random.default_rng(0))
    options = SimpleNamespace(exact_rms_rel=1e-10)
    run = SimpleNamespace(settings=SimpleNamespace(options=options, solutions=1),
                          candidates=[candidate(four_bar(), 2.6e-3, 5e-4), candidate(six, 1e-14, 6e-4)])
    assert not Run.exact(run)
    run.candidates[0].objective = 7e-4   # now the exact one is the answer
    assert Run.exact(run)
    run.settings.solutions = 2            # both answers must be exact
    assert not Run.exact(run)


def test_no_micp_is_built_after_the_clock_stopped_the_incumbent_stage(ellipse, monkeypatch):
    """The incumbent engine's search says the time limit stopped it with work left: the MICP is
    skipped (the report says why) and its time goes to the engine's own passes."""
    import linkage_micp.incumbent as engine
    from linkage_micp.incumbent import Incumbents

    real = engine.find_incumbents

    def stopped_by_the_clock(*args, **kwargs):
        return Incumbents(list(real(*args, **kwargs)), "time")

    monkeypatch.setattr(engine, "find_incumbents", stopped_by_the_clock)
    result = synthesize(ellipse, max_nodes=4, seed=3, incumbent_work=WORK, time_limit=60, class_boxes=0)
    assert "stopped the incumbent stage before its work budget was spent" in result.micp_skipped
    assert not result.rounds and "micp_build" not in result.stage_times
    assert _sources(result, "incumbent pass 2 #")
    given = synthesize(ellipse, max_nodes=4, seed=3, incumbent_work=WORK, time_limit=40, class_boxes=0,
                       incumbent_time=10.0)
    assert given.rounds, "an incumbent_time the caller chose leaves the MICP its time"


@pytest.mark.parametrize(("max_nodes", "degrees", "box"), [(6, 5.0, None), (7, 5.0, 10.0), (8, 5.0, 10.0),
                                                          (7, 20.0, 1000.0), (4, 20.0, 1000.0)])
def test_the_fits_box_widens_for_the_deep_search_and_under_an_angle(max_nodes, degrees, box):
    """Fits and refinement keep their default box of 5 up to K = 6; the deep search's longer
    chains get DEEP_BOX, and a minimum angle above the default ANGLE_BOX (far pivots)."""
    from types import SimpleNamespace

    from linkage_micp.incumbent.schedule import DEEP_BOX
    from linkage_micp.incumbent.fit import ANGLE_BOX
    from linkage_micp.synthesis.incumbents import _box

    run = SimpleNamespace(settings=SimpleNamespace(max_nodes=max_nodes, min_transmission_angle=math.radians(degrees)))
    assert _box(run) == ({} if box is None else {"box": {10.0: DEEP_BOX, 1000.0: ANGLE_BOX}[box]})
