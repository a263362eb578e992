"""Sweeps: every (target, settings) run recorded, failures kept apart, resumable, the same
linkages whether run serially or on a cluster."""

from __future__ import annotations

import csv
import io
import json
import logging
from pathlib import Path

import numpy as np
import pytest

from linkage_micp.cli import main
from linkage_micp.errors import OptionsError
from linkage_micp.kinematics import simulate
from linkage_micp.references import four_bar
from linkage_micp.sweep import FINISHED, expected_cost, load_grid, plan, settings_name, sweep
from linkage_micp.target import save_target

distributed = pytest.importorskip("distributed")

TINY = {"max_nodes": 4, "micp": False, "time_limit": 30.0}
"""A synthesis that ends on an exact fit in about a second, long before its time limit."""
BROKEN = {"max_nodes": 4, "micp": False, "solver": "cplex"}
"""Settings synthesize rejects: the run fails."""


@pytest.fixture(scope="module")
def cluster():
    with distributed.LocalCluster(processes=True, n_workers=2, threads_per_worker=1, dashboard_address=None,
                                  silence_logs=logging.ERROR) as local:
        yield local


@pytest.fixture(scope="module")
def targets(tmp_path_factory) -> Path:
    """Two tiny targets: coupler curves of two four-bars, T = 8."""
    folder = tmp_path_factory.mktemp("targets")
    base = four_bar()
    for name, linkage in (("plain", base), ("scaled", base.transformed(3.0, (10.0, -4.0)))):
        save_target(folder / f"{name}.csv", simulate(linkage, 8).end_effector_path)
    return folder


def _linkages(out: Path) -> dict[str, str]:
    return {str(p.relative_to(out)): p.read_text() for p in sorted(out.glob("*/*/linkage.json"))}


def test_parallel_sweep_records_every_run_resumes_and_matches_serial(targets, cluster, tmp_path):
    out = tmp_path / "parallel"
    stream = io.StringIO()
    result = sweep(targets, [TINY, BROKEN], out=out, scheduler=cluster.scheduler_address, stream=stream)
    status = {(r["target"], r["settings"]): r["status"] for r in result.rows}
    tiny, broken = settings_name(TINY), settings_name(BROKEN)
    assert status == {("plain", tiny): "ok", ("scaled", tiny): "ok",
                      ("plain", broken): "failed", ("scaled", broken): "failed"}
    assert all("cplex" in r["message"] for r in result.failed)
    assert all(r["rms_rel"] < 1e-8 and r["nodes"] == 4 for r in result.rows if r["status"] == "ok")
    assert all(0 < r["cpu_time"] and 0 < r["wall_time"] for r in result.rows)
    assert (out / "plain" / tiny / FINISHED).is_file() and not (out / "plain" / broken / FINISHED).exists()
    with open(out / "summary.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert [(r["target"], r["settings"], r["status"]) for r in rows] == [
        ("plain", tiny, "ok"), ("plain", broken, "failed"), ("scaled", tiny, "ok"), ("scaled", broken, "failed")]
    assert (out / "summary.md").read_text().count("| ok |") == 2 and (out / "grid.png").stat().st_size > 0
    assert "[4/4 runs]" in stream.getvalue()

    # Resumed: the complete runs are not run again, the failed ones are tried again.
    marker = (out / "plain" / tiny / FINISHED).stat().st_mtime_ns
    stream = io.StringIO()
    again = sweep(targets, [TINY, BROKEN], out=out, scheduler=cluster.scheduler_address, stream=stream)
    assert (out / "plain" / tiny / FINISHED).stat().st_mtime_ns == marker
    assert "2 already complete" in stream.getvalue() and len(again.failed) == 2
    assert [r["rms_rel"] for r in again.rows] == [r["rms_rel"] for r in result.rows]

    serial = sweep(targets, [TINY], out=tmp_path / "serial", workers=1, quiet=True)
    assert [r["rms_rel"] for r in serial.rows] == [r["rms_rel"] for r in result.rows if r["status"] == "ok"]
    assert _linkages(tmp_path / "serial") == _linkages(out)


def test_grid_files_and_bad_settings(tmp_path):
    toml = tmp_path / "grid.toml"
    toml.write_text('[[settings]]\nmax_nodes = 4\nmicp = false\n\n[[settings]]\nname = "wide"\nmin_angle = 10.0\n')
    assert load_grid(toml) == [{"max_nodes": 4, "micp": False}, {"name": "wide", "min_angle": 10.0}]
    (tmp_path / "grid.json").write_text(json.dumps({"settings": [{"seed": 3}]}))
    assert load_grid(tmp_path / "grid.json") == [{"seed": 3}]
    assert settings_name({"time_limit": 20.0, "max_nodes": 4, "micp": False}) == "max_nodes=4,micp=false,time_limit=20"
    assert settings_name({"name": "wide", "seed": 1}) == "wide"
    for bad, message in (({"max_node": 4}, "unknown"), ({"min_transmission_angle": 0.1}, "degrees"),
                         ({"micp": 1}, "expected bool"), ({"max_nodes": True}, "expected int")):
        with pytest.raises(OptionsError, match=message):
            sweep({"a": [[0, 0], [1, 0], [1, 1], [0, 1]]}, [bad], out=tmp_path / "x", workers=1)
    with pytest.raises(OptionsError, match="twice"):
        sweep({"a": [[0, 0], [1, 0], [1, 1], [0, 1]]}, [{"seed": 1}, {"seed": 1}], out=tmp_path / "x", workers=1)
    (tmp_path / "bad.json").write_text("{")
    with pytest.raises(OptionsError, match="not valid JSON"):
        load_grid(tmp_path / "bad.json")


def test_cli_sweep_quiet_serial(targets, tmp_path, capsys):
    (tmp_path / "one").mkdir()
    (tmp_path / "one" / "plain.csv").write_text((targets / "plain.csv").read_text())
    grid = tmp_path / "grid.json"
    grid.write_text(json.dumps([{"time_limit": 30}]))
    code = main(["sweep", str(tmp_path / "one"), "--grid", str(grid), "--max-nodes", "4", "--no-micp", "--workers", "1",
                 "--quiet", "--out", str(tmp_path / "out")])
    captured = capsys.readouterr()
    assert code == 0 and captured.err == ""
    assert "1 run(s), 1 with a verified linkage" in captured.out
    assert (tmp_path / "out" / "plain" / "max_nodes=4,micp=false,time_limit=30" / "linkage.json").is_file()
    assert main(["sweep", str(tmp_path / "nowhere"), "--out", str(tmp_path / "o"), "--workers", "1"]) == 1
    assert "is not a folder" in capsys.readouterr().err


def test_longer_runs_are_expected_to_cost_more(tmp_path):
    square = {"a": np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float), "b": np.zeros((8, 2)) + np.eye(8, 2)}
    runs = plan(square, [{"time_limit": 10.0}, {"time_limit": 60.0, "max_nodes": 6}, {}], tmp_path)
    costs = {(r.target, r.settings): expected_cost(r) for r in runs}
    for target in square:
        short, long, default = (costs[(target, name)] for name in
                                ("time_limit=10", "max_nodes=6,time_limit=60", "defaults"))
        assert short < long < default   # the default time limit is 120 s at 5 nodes
    assert costs[("a", "defaults")] < costs[("b", "defaults")]   # 4 samples against 8


def test_grid_is_made_of_the_runs_own_figures(tmp_path):
    from PIL import Image

    from linkage_micp.sweep import PANEL, draw_grid

    points = simulate(four_bar(), 8).end_effector_path
    runs = plan({"a": points, "b": points}, [{"name": "s1"}, {"name": "s2"}], tmp_path)
    Path(runs[0].folder).mkdir(parents=True)
    Image.new("RGB", (600, 300), (10, 200, 30)).save(Path(runs[0].folder) / "figure.png")
    rows = [{"status": "ok"}, {"status": "failed"}, {"status": "no_linkage"}, {"status": "ok"}]   # b/s2: no figure
    with Image.open(draw_grid(rows, runs, tmp_path / "grid.png")) as grid:
        assert grid.width == 2 * PANEL and grid.height > 2 * PANEL
        pixels = grid.convert("RGB")
        top_left = [pixels.getpixel((x, y)) for x in range(0, PANEL, 8) for y in range(0, grid.height // 2, 8)]
        elsewhere = [pixels.getpixel((x, y)) for x in range(PANEL, 2 * PANEL, 8) for y in range(0, grid.height, 8)]
    assert (10, 200, 30) in top_left   # a/s1's figure, scaled into its panel
    assert (10, 200, 30) not in elsewhere
