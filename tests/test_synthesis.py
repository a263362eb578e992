"""The verified pipeline: target in, verified linkage out, with its certificate and files."""

import json
import math

import numpy as np
import pytest
from PIL import Image

from linkage_micp.cli import main
from linkage_micp.errors import OptionsError, SolverUnavailableError, TargetCurveError
from linkage_micp.kinematics import simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.references import four_bar
from linkage_micp.synthesis import synthesize
from linkage_micp.target import normalize, save_target


@pytest.fixture(scope="module")
def target():
    return simulate(four_bar(), 10).end_effector_path


def test_incumbent_engine_alone_recovers_a_four_bar(target):
    result = synthesize(target, max_nodes=4, micp=False, time_limit=30)
    assert result.ok and result.verification.valid
    exact = trajectory_error(result.linkage, target)
    assert exact.assembles and exact.rms_rel < 1e-6
    assert result.rounds == [] and result.bound is None and math.isinf(result.gap)
    assert all(c.verification.error.rms_rel >= exact.rms_rel - 1e-15 for c in result.candidates if c.verification.valid)


def test_user_units_far_from_the_origin_give_the_scaled_answer(target):
    unit, frame = normalize(target)
    millimetres = unit * 250.0 + np.array([1e4, -3e3])
    a = synthesize(unit, max_nodes=4, micp=False, time_limit=30, seed=3)
    b = synthesize(millimetres, max_nodes=4, micp=False, time_limit=30, seed=3)
    assert a.ok and b.ok
    assert b.verification.error.rms_rel == pytest.approx(a.verification.error.rms_rel, abs=1e-8)
    np.testing.assert_allclose(simulate(b.linkage, 64).end_effector_path,
                               simulate(a.linkage.transformed(250.0, (1e4, -3e3)), 64).end_effector_path,
                               rtol=1e-6, atol=1e-6 * 250)


@pytest.mark.parametrize("kwargs, error, words", [
    (dict(max_nodes=2), OptionsError, "max_nodes"),
    (dict(max_nodes=4, solver="cplex"), OptionsError, "solver"),
    (dict(max_nodes=4, time_limit=0), OptionsError, "time_limit"),
    (dict(max_nodes=4, min_transmission_angle=2.0), OptionsError, "min_transmission_angle"),
])
def test_impossible_options_are_clear_errors(target, kwargs, error, words):
    with pytest.raises(error, match=words):
        synthesize(target, **kwargs)


def test_bad_targets_are_clear_errors(target):
    bad = target.copy()
    bad[3, 0] = np.nan
    with pytest.raises(TargetCurveError):
        synthesize(bad, max_nodes=4)
    with pytest.raises(TargetCurveError):
        synthesize(target[:3], max_nodes=4)


def test_a_missing_solver_is_reported_before_any_work(target, monkeypatch):
    import importlib.util

    real = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pyscipopt" else real(name, *a))
    with pytest.raises(SolverUnavailableError, match="pyscipopt.*micp=False"):
        synthesize(target, max_nodes=4, solver="scip")


@pytest.mark.slow
def test_full_pipeline_with_the_micp_certifies_or_reports_its_gap(target, tmp_path):
    # exact_rms_rel=0: the exact answer does not end the run, the MICP is asked to prove it
    result = synthesize(target[::2].copy(), max_nodes=4, time_limit=60, exact_rms_rel=0.0, incumbent_work=200,
                        class_boxes=0)
    assert result.ok and result.verification.valid
    assert result.rounds, "the MICP ran"
    first = result.rounds[0]
    assert first.start_accepted is True
    assert result.bound is not None and result.bound <= result.best.objective + 1e-9
    assert "lower bound" in result.bound_statement
    written = result.save(tmp_path / "out")
    report = json.loads(written["report"].read_text())
    assert report["ok"] and report["micp_rounds"][0]["status"] in ("optimal", "time_limit", "stalled")
    assert Image.open(written["figure"]).format == "PNG"
    assert Image.open(written["animation"]).n_frames > 1


def test_cli_synth_writes_its_files_and_exit_codes(target, tmp_path, capsys):
    csv = save_target(tmp_path / "t.csv", target)
    out = tmp_path / "run"
    assert main(["synth", str(csv), "--max-nodes", "4", "--no-micp", "--time-limit", "20", "--out", str(out)]) == 0
    for name in ("linkage.json", "report.json", "figure.png", "animation.gif"):
        assert (out / name).exists()
    assert "verified linkage" in capsys.readouterr().out
    assert main(["synth", str(csv), "--max-nodes", "2", "--out", str(out)]) == 2
    assert "--max-nodes" in capsys.readouterr().err
    broken = tmp_path / "bad.csv"
    broken.write_text("x,y\n1,2\n3,nan\n")
    assert main(["synth", str(broken), "--max-nodes", "4", "--out", str(out)]) == 1


def test_design_constraints_reach_refinement_and_verification(target, tmp_path):
    from linkage_micp.constraints import FixedCentre

    centre = (0.3, -0.2)
    result = synthesize(target, max_nodes=4, micp=False, time_limit=30, constraints=[FixedCentre(*centre)])
    assert result.ok and result.verification.valid
    np.testing.assert_allclose(result.linkage.motor.center, centre, atol=1e-7)
    assert result.verification.error.rms_rel < 0.02   # the true centre is elsewhere: a close fit, not exact
    # an answer that breaks a constraint is not valid: the same linkage against a far centre
    from linkage_micp.verify import verify
    report = verify(result.linkage, target, constraints=[FixedCentre(5.0, 5.0)])
    assert not report.valid and any("FixedCentre" in r for r in report.reasons)


def test_cli_synth_takes_design_constraints(target, tmp_path):
    csv = save_target(tmp_path / "t.csv", target)
    square = save_target(tmp_path / "region.csv", np.array([[-20.0, -20.0], [20.0, -20.0], [20.0, 20.0], [-20.0, 20.0]]))
    out = tmp_path / "run"
    code = main(["synth", str(csv), "--max-nodes", "4", "--no-micp", "--time-limit", "20", "--fix-center", "0.3,-0.2",
                 "--fix-pivot", "4,0.1", "--region", str(square), "--max-rod", "30", "--out", str(out)])
    assert code == 0
    written = json.loads((out / "linkage.json").read_text())
    np.testing.assert_allclose(written["motor"]["center"], [0.3, -0.2], atol=1e-7)
    pivots = [n["position"] for n in written["nodes"] if n["kind"] == "fixed"]
    assert any(np.allclose(p, [4.0, 0.1], atol=1e-7) for p in pivots)
    assert main(["synth", str(csv), "--max-nodes", "4", "--fix-center", "nope", "--out", str(out)]) == 2


@pytest.fixture(scope="module")
def three_solutions():
    return synthesize(simulate(four_bar(), 8).end_effector_path, max_nodes=5, micp=False, time_limit=30,
                      solutions=3)


def test_several_solutions_are_distinct_verified_topologies_in_ranked_order(three_solutions, tmp_path):
    from linkage_micp.topology import Topology, are_isomorphic

    result = three_solutions
    found = result.solutions
    assert len(found) == 3 and all(c.verification.valid for c in found)
    topologies = [Topology.of(c.linkage) for c in found]
    assert not any(are_isomorphic(a, b) for i, a in enumerate(topologies) for b in topologies[i + 1:])
    assert [c.objective for c in found] == sorted(c.objective for c in found)
    assert found[0].linkage is result.linkage
    written = result.save(tmp_path)
    for rank in (1, 2, 3):
        assert (tmp_path / str(rank) / "linkage.json").exists() and (tmp_path / str(rank) / "figure.png").exists()
        assert json.loads((tmp_path / str(rank) / "verification.json").read_text())["rank"] == rank
    assert written["3/linkage"] == tmp_path / "3" / "linkage.json"
    report = json.loads((tmp_path / "report.json").read_text())
    assert [s["rank"] for s in report["solutions"]] == [1, 2, 3]


def test_cli_synth_writes_each_solution(target, tmp_path):
    csv = save_target(tmp_path / "t.csv", target)
    out = tmp_path / "run"
    assert main(["synth", str(csv), "--max-nodes", "4", "--no-micp", "--time-limit", "20", "--solutions", "2",
                 "--nodes", "3:4", "--out", str(out)]) == 0
    for rank in (1, 2):
        assert Linkage.load(out / str(rank) / "linkage.json").nodes
    assert not (out / "3").exists()
    assert main(["synth", str(csv), "--max-nodes", "4", "--nodes", "3:x", "--out", str(out)]) == 2


@pytest.mark.slow
def test_micp_rounds_return_distinct_topologies(target):
    """solutions=2 at K=4 (about 70 s): the second MICP round runs with the first's topology cut,
    from the best other verified topology, and answers with a topology the first did not."""
    from linkage_micp.topology import Topology, are_isomorphic

    result = synthesize(target[::2].copy(), max_nodes=4, time_limit=70, incumbent_time=10, solutions=2,
                        exact_rms_rel=0.0)
    assert len(result.solutions) == 2
    assert len(result.rounds) >= 2 and result.rounds[1].excluded_topologies == 1
    answers = {c.source: Topology.of(c.linkage) for c in result.candidates if c.source.startswith("micp")}
    assert result.rounds[1].start_accepted and "micp round 2" in answers
    assert not are_isomorphic(answers["micp round 1"], answers["micp round 2"])


@pytest.mark.slow
def test_impossible_constraints_are_reported_infeasible_with_the_conflict(target):
    """A centre pinned inside a forbidden square: the MICP proves it infeasible and the deletion
    filter drops the irrelevant rod limit from the conflict. About 40 s alone on 2 cores; the
    time limit only stops work, so it is set far above that (at 45 s a loaded machine ran out)."""
    from linkage_micp.constraints import FixedCentre, ForbiddenRegion, RodLengthLimits

    square = [(-0.5, -0.5), (0.5, -0.5), (0.5, 0.5), (-0.5, 0.5)]
    constraints = [FixedCentre(0.0, 0.0), RodLengthLimits(max_length=50.0), ForbiddenRegion(square)]
    result = synthesize(target[::2].copy(), max_nodes=4, time_limit=300, constraints=constraints)
    assert not result.ok and result.infeasible
    assert [type(c).__name__ for c in result.conflict] == ["FixedCentre", "ForbiddenRegion"]
    assert "infeasible" in result.summary() and "ForbiddenRegion" in result.summary()
    assert result.to_dict()["conflict"] == [repr(constraints[0]), repr(constraints[2])]


def test_sized_micp_options_make_the_start_a_feasible_point(target):
    from linkage_micp.extract import set_start
    from linkage_micp.model import build_model
    from linkage_micp.synthesis import size_micp_options

    _, norm = normalize(target)
    options = size_micp_options(norm, four_bar(), max_nodes=4, pieces=5, solver="scip")
    assert options.sos == "native" and options.pieces == 5 and options.sectors >= 8
    assert set_start(build_model(target, options), four_bar())
    assert size_micp_options(norm, None, max_nodes=4, box=9.0).box == 9.0


def test_a_start_reaching_far_away_does_not_widen_the_micp_past_max_box(target):
    """Fits under a minimum angle may put a pivot hundreds of target sizes away; the MICP keeps
    its box at MAX_BOX (that start then is no feasible point of it)."""
    import dataclasses

    from linkage_micp.synthesis import size_micp_options
    from linkage_micp.synthesis.options import MAX_BOX

    _, norm = normalize(target)
    near = four_bar()
    pivot = next(i for i, n in enumerate(near.nodes) if n.kind == "fixed")
    far_point = np.asarray(near.nodes[pivot].position) + 1000.0 * norm.scale
    far = dataclasses.replace(near, nodes=[dataclasses.replace(n, position=tuple(far_point)) if i == pivot else n
                                           for i, n in enumerate(near.nodes)])
    assert size_micp_options(norm, near, max_nodes=4).box < MAX_BOX
    assert size_micp_options(norm, far, max_nodes=4).box == MAX_BOX


def test_a_long_timed_target_is_fitted_on_every_kth_row_and_verified_on_all(tmp_path):
    long = simulate(four_bar(), 240).end_effector_path * 40.0 + np.array([500.0, -200.0])
    result = synthesize(long, max_nodes=4, micp=False, time_limit=60)
    assert result.sample_stride == 10 and len(result.samples) == 24 and len(result.target) == 240
    assert result.ok and len(result.verification.error.errors) == 240          # scored on every row
    assert result.verification.error.rms_rel < 1e-6
    report = json.loads((result.save(tmp_path)["report"]).read_text())
    assert report["target"]["rows"] == 240 and report["target"]["samples"] == 24
    assert len(report["target"]["points"]) == 240 and report["settings"]["T"] == 24


def test_a_micp_without_time_left_is_skipped_and_says_so(target):
    result = synthesize(target, max_nodes=4, time_limit=2.0, incumbent_time=1.5, exact_rms_rel=0.0)
    assert result.rounds == [] and "left after the incumbent stage" in result.micp_skipped
    assert "MICP skipped" in result.summary() and result.to_dict()["settings"]["micp_skipped"]


@pytest.mark.parametrize("which", ["centre", "pivot"])
def test_a_pin_where_the_hidden_four_bar_has_it_gives_it_back_exactly(target, which):
    from linkage_micp.constraints import FixedCentre, FixedPivot

    pin = FixedCentre(*four_bar().motor.center) if which == "centre" else FixedPivot(*four_bar().node("ground").position)
    result = synthesize(target, max_nodes=4, micp=False, time_limit=60, constraints=[pin])
    assert result.ok and result.verification.error.rms_rel < 1e-9


def test_incumbent_work_is_checked_and_recorded(target):
    with pytest.raises(OptionsError, match="incumbent_work"):
        synthesize(target, max_nodes=4, micp=False, incumbent_work=0)
    result = synthesize(target, max_nodes=4, micp=False, incumbent_work=64)
    assert result.settings.options.incumbent_work == 64


def test_no_admitted_topology_ends_without_a_linkage(target):
    from linkage_micp.constraints import SizeLimits

    result = synthesize(target, max_nodes=4, micp=False, time_limit=600, constraints=[SizeLimits(nodes=5)])
    assert not result.ok and not result.candidates


@pytest.mark.parametrize("micp_options, words", [
    ({"pieces": 5}, r"micp_options\['pieces'\].*synthesize\(\.\.\., pieces=\.\.\.\)"),
    ({"weight": 1e-3}, r"micp_options\['weight'\].*SynthesisOptions\(weight=\.\.\.\)"),
    ({"max_nodes": 5}, r"micp_options\['max_nodes'\]"),
    ({"no_such_option": 1}, r"micp_options\['no_such_option'\] is not an option of MICPOptions.*anchor_cuts"),
])
def test_micp_options_that_belong_elsewhere_or_nowhere_are_options_errors(target, micp_options, words):
    with pytest.raises(OptionsError, match=words):
        synthesize(target, max_nodes=4, micp_options=micp_options)


def test_tuning_knobs_come_as_keywords_or_as_options_but_not_both(target):
    from linkage_micp.synthesis import SynthesisOptions

    with pytest.raises(OptionsError, match=r"pieces is given both as a keyword \(5\) and in options \(7\)"):
        synthesize(target, max_nodes=4, options=SynthesisOptions(pieces=7), pieces=5)
    with pytest.raises(OptionsError, match="no option 'piece'.*SynthesisOptions: pieces"):
        synthesize(target, max_nodes=4, piece=5)
    with pytest.raises(OptionsError, match="cut_rounds must be an integer >= 0"):
        SynthesisOptions(cut_rounds=-1)
    with pytest.raises(OptionsError, match="options must be a SynthesisOptions"):
        synthesize(target, max_nodes=4, options={"pieces": 5})
    by_options = synthesize(target, max_nodes=4, micp=False, options=SynthesisOptions(incumbent_work=64, mip_gap=0.01))
    by_keywords = synthesize(target, max_nodes=4, micp=False, incumbent_work=64, mip_gap=0.01)
    assert by_options.settings == by_keywords.settings
    assert by_options.settings.options.incumbent_work == 64 and by_options.settings.options.mip_gap == 0.01


def test_the_report_settings_keep_their_keys_and_values(target):
    from linkage_micp.target import exact_tolerance

    result = synthesize(target, max_nodes=4, micp=False, time_limit=30, incumbent_work=64)
    settings = result.to_dict()["settings"]
    assert list(settings) == ["max_nodes", "pieces", "solver", "time_limit", "min_transmission_angle",
                              "min_transmission_angle_deg", "seed", "weight", "mip_gap", "micp", "T", "target_rows",
                              "sample_stride", "exact_rms_rel", "constraints", "solutions", "incumbent_work"]
    assert settings["time_limit"] == 30.0 and isinstance(settings["time_limit"], float)
    assert settings["min_transmission_angle_deg"] == pytest.approx(5.0) and settings["weight"] == 1e-4
    assert settings["T"] == settings["target_rows"] == len(target) and settings["constraints"] == []
    assert settings["exact_rms_rel"] == exact_tolerance(target) and settings["incumbent_work"] == 64
    assert json.loads(json.dumps(result.to_dict()))["settings"] == settings


def test_the_bound_statement_is_rendered_from_the_certificate_record():
    from linkage_micp.synthesis import Certificate, MICPClass

    micp_class = MICPClass(max_nodes=4, weight=1e-4, samples=8, box=1.5, min_length=0.1, sectors=8, sos="log",
                           quadratic="outer", length_relaxation="sector", relaxation="rods of constant length",
                           angle_range_deg=(45.0, 135.0), answer_angle_range_deg=(22.5, 157.5),
                           anchor_bounds={"fixed": {"lower": 0.0123}, "crank_pin": None})
    assert Certificate(micp_class, 0.2, "optimal", 0.0).statement == (
        "lower bound on sum_sq (normalized units: target box centred, larger side 1) + 0.0001 * nodes over every "
        "linkage of at most 4 nodes whose nodes stay in the box |x|, |y| <= 1.5 (normalized), rods >= 0.1, angles "
        "between 45.0 and 135.0 deg at every movable node at all 8 samples (for rods in any direction), with rods "
        "of constant length, and sum_sq >= 0.0123 (the target's proven best circle fit) when the end effector "
        "hangs from a fixed node; a bound of the relaxation, so also of the exact problem over that class")
    assert Certificate(micp_class, None, "no_incumbent", math.inf).statement.startswith("no MICP bound")
    assert micp_class.to_dict()["sector_guarantee_deg"] == (45.0, 135.0)


def test_the_deletion_filter_keeps_an_irreducible_conflict():
    from linkage_micp.synthesis.conflicts import deletion_filter

    def conflict(_, __, trial):   # a set is infeasible exactly when it holds both 1 and 3
        return 1 in trial and 3 in trial, True

    assert deletion_filter([1, 2, 3, 4], conflict) == ((1, 3), True)
    assert deletion_filter([1, 3], lambda *_: (False, False)) == ((1, 3), False)
