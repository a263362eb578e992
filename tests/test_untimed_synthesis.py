"""Synthesis of targets without timing (docs/timing.md): ``synthesize(..., timing="free")`` and
``linkage-micp synth --timing free``, checked by an independent simulator and ordered matching."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from independent_sim import ordered_rms_rel
from linkage_micp.cli import main
from linkage_micp.errors import OptionsError
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage
from linkage_micp.references import random_linkage
from linkage_micp.synthesis import Certificate, MICPClass, synthesize
from linkage_micp.target import save_target
from linkage_micp.timing import untimed_samples

SCALE, OFFSET = 37.0, np.array([420.0, -130.0])
"""User units, off the origin."""


def _uneven_angles(rng: np.random.Generator, count: int) -> np.ndarray:
    """``count`` increasing crank angles within one turn, unevenly spaced, from a random start."""
    gaps = rng.uniform(0.3, 1.7, count)
    return rng.uniform(0.0, 2 * math.pi) + 2 * math.pi * (np.cumsum(gaps) - gaps[0]) / gaps.sum()


@pytest.fixture(scope="module")
def hidden() -> Linkage:
    return random_linkage(4, np.random.default_rng(1))


@pytest.fixture(scope="module")
def target(hidden) -> np.ndarray:
    """12 samples of the hidden linkage's path at uneven angles it does not say."""
    return simulate(hidden, _uneven_angles(np.random.default_rng(11), 12)).end_effector_path * SCALE + OFFSET


def test_the_independent_check_scores_a_wrong_order_as_such(hidden, target):
    assert ordered_rms_rel(hidden.transformed(SCALE, tuple(OFFSET)).to_dict(), target) < 1e-5
    assert ordered_rms_rel(hidden.transformed(SCALE, tuple(OFFSET)).to_dict(), target[::-1]) > 1e-3


def test_free_timing_recovers_a_hidden_four_bar_at_uneven_angles(target):
    result = synthesize(target, timing="free", max_nodes=4, micp=False, time_limit=60)
    assert result.ok and result.verification.valid and result.verification.timing == "free"
    assert ordered_rms_rel(result.linkage.to_dict(), target) < 1e-4
    np.testing.assert_array_equal(result.samples, target)
    np.testing.assert_array_equal(result.target, target)
    angles = result.verification.angles
    assert len(angles) == 12 and np.all(np.diff(angles) >= 0) and angles[-1] - angles[0] < 2 * math.pi
    settings = result.to_dict()["settings"]
    assert list(settings)[-2:] == ["timing", "closed"] and settings["timing"] == "free" and settings["closed"]
    assert "without timing" in result.summary()


def test_free_timing_with_the_micp_runs_its_round_or_says_why_not(target):
    result = synthesize(target, timing="free", max_nodes=4, time_limit=45, incumbent_time=10)
    assert result.ok and ordered_rms_rel(result.linkage.to_dict(), target) < 1e-4
    if result.rounds:
        assert result.micp_class.timing == "free" and result.to_dict()["settings"]["sectors"] >= 8
        assert "untimed problem" in result.bound_statement or result.bound is None
    else:
        assert result.micp_skipped and result.to_dict()["settings"]["micp_skipped"] == result.micp_skipped


def test_the_cli_writes_the_free_timing_report(target, tmp_path, capsys):
    csv, out = save_target(tmp_path / "uneven.csv", target), tmp_path / "out"
    assert main(["synth", str(csv), "--timing", "free", "--max-nodes", "4", "--no-micp", "--time-limit", "30",
                 "--quiet", "--out", str(out)]) == 0
    report = json.loads((out / "report.json").read_text())
    verdict = report["verification"]
    assert verdict["timing"] == "free" and verdict["closed"] is True and len(verdict["angles"]) == 12
    assert verdict["chamfer"] is not None and verdict["hausdorff"] is not None and verdict["rms_rel"] < 1e-4
    assert report["settings"]["timing"] == "free" and report["target"]["sample_points"] == target.tolist()
    assert ordered_rms_rel(Linkage.load(out / "linkage.json").to_dict(), target) < 1e-4
    assert "without timing" in capsys.readouterr().out


def test_a_dense_drawing_is_resampled_and_the_report_keeps_every_row(hidden, tmp_path):
    rng = np.random.default_rng(5)
    drawing = simulate(hidden, np.sort(rng.uniform(0, 2 * math.pi, 300))).end_effector_path * SCALE + OFFSET
    result = synthesize(drawing, timing="free", samples=12, max_nodes=4, micp=False, time_limit=20)
    assert result.samples.shape == (12, 2) and len(result.target) == 300
    np.testing.assert_array_equal(result.samples, untimed_samples(drawing, 12))   # equal arc length
    report = json.loads(result.save(tmp_path / "out")["report"].read_text())
    assert report["target"]["rows"] == 300 and len(report["target"]["points"]) == 300
    assert report["target"]["samples"] == 12 and len(report["target"]["sample_points"]) == 12
    assert report["settings"]["T"] == 12 and report["settings"]["target_rows"] == 300
    assert result.ok and result.verification.error.rms_rel < 1e-3


@pytest.mark.parametrize("rows, words", [
    ([[0, 0], [1, 0], [1, 0], [0, 1], [0, 0]], "3 distinct points"),
    ([[2, 3]] * 5, "zero bounding box"),
])
def test_bad_drawings_are_one_line_errors(tmp_path, capsys, rows, words):
    csv = tmp_path / "bad.csv"
    csv.write_text("x,y\n" + "".join(f"{x},{y}\n" for x, y in rows))
    assert main(["synth", str(csv), "--timing", "free", "--max-nodes", "4", "--no-micp",
                 "--out", str(tmp_path / "out")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("linkage-micp: error: ") and words in err[0]
    assert not (tmp_path / "out").exists()


def test_a_nan_and_an_unknown_timing_are_one_line_errors(target, tmp_path, capsys):
    csv = tmp_path / "nan.csv"
    csv.write_text("x,y\n0,0\n1,0\nnan,1\n0,1\n0.5,0.5\n")
    assert main(["synth", str(csv), "--timing", "free", "--max-nodes", "4", "--out", str(tmp_path / "o")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "not finite" in err[0]
    good = save_target(tmp_path / "good.csv", target)
    assert main(["synth", str(good), "--timing", "sometimes", "--max-nodes", "4", "--out", str(tmp_path / "o")]) == 2
    assert "argument --timing: invalid choice: 'sometimes'" in capsys.readouterr().err.strip().splitlines()[-1]
    assert main(["synth", str(good), "--open", "--max-nodes", "4", "--out", str(tmp_path / "o")]) == 1
    assert capsys.readouterr().err.strip() == "linkage-micp: error: --open describes a path without timing; " \
                                             "add --timing free"


@pytest.mark.parametrize("kwargs, words", [
    (dict(timing="sometimes"), r"timing must be one of \('timed', 'free'\)"),
    (dict(closed=False), "closed=False describes an open path without timing"),
    (dict(timing="free", closed="yes"), "closed must be True or False"),
    (dict(timing="free", samples=3), "samples must be an integer >= 4"),
    (dict(timing="free", micp_options={"timing": "timed"}), r"micp_options\['timing'\]"),
])
def test_bad_timing_options_are_options_errors_before_any_search(target, kwargs, words):
    with pytest.raises(OptionsError, match=words):
        synthesize(target, max_nodes=4, **kwargs)


def test_the_bound_statement_names_the_untimed_problem():
    fields = dict(max_nodes=4, weight=1e-4, samples=8, box=1.5, min_length=0.1, sectors=8, sos="log",
                  quadratic="outer", length_relaxation="sector", relaxation="rods of constant length",
                  angle_range_deg=(45.0, 135.0), answer_angle_range_deg=(22.5, 157.5), anchor_bounds=None)
    timed = Certificate(MICPClass(**fields), 0.2, "optimal", 0.0).statement
    free = Certificate(MICPClass(**fields, timing="free"), 0.2, "optimal", 0.0).statement
    assert "untimed" not in timed and timed.endswith("so also of the exact problem over that class")
    assert "ordered crank sectors" in free and free.endswith("so also of the exact untimed problem over that class")
