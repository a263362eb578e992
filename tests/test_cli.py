"""The linkage-micp command line: outputs, exit codes and one-line errors on bad input."""

from __future__ import annotations

import argparse
import copy
import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from linkage_micp.cli import SUBCOMMANDS, main, subcommand
from linkage_micp.kinematics import crank_angles, simulate, trajectory_error
from linkage_micp.linkage import Linkage
from linkage_micp.target import read_target, save_target

from format_example import FORMAT_EXAMPLE

FOUR_BAR = FORMAT_EXAMPLE

# n3's rods (2.0 + 1.5) are shorter than the crank-to-pivot distance near t = pi: it locks.
LOCKED = copy.deepcopy(FOUR_BAR)
LOCKED["nodes"][1]["position"] = [3.0, 0.0]
LOCKED["nodes"][2]["lengths"] = [2.0, 1.5]
LOCKED["nodes"][3]["lengths"] = [1.5, 1.2]


def _write(tmp_path: Path, name: str, doc: dict) -> Path:
    path = tmp_path / name
    path.write_text(json.dumps(doc))
    return path


@pytest.fixture
def four_bar(tmp_path: Path) -> Path:
    return _write(tmp_path, "four_bar.json", FOUR_BAR)


@pytest.fixture
def locked(tmp_path: Path) -> Path:
    return _write(tmp_path, "locked.json", LOCKED)


@pytest.fixture
def traced(tmp_path: Path) -> Path:
    """A 24-row target traced by the four-bar itself."""
    path = simulate(Linkage.from_dict(FOUR_BAR), 24).end_effector_path
    return save_target(tmp_path / "traced.csv", path)


# -- simulate ----------------------------------------------------------------------------------
def test_simulate_prints_end_effector_path_as_target_csv(four_bar, capsys):
    assert main(["simulate", str(four_bar), "--steps", "24"]) == 0
    printed = read_target(capsys.readouterr().out)
    expected = simulate(Linkage.from_dict(FOUR_BAR), 24).end_effector_path
    np.testing.assert_array_equal(printed, expected)


def test_simulate_out_writes_every_node(four_bar, tmp_path, capsys):
    out = tmp_path / "sim.csv"
    assert main(["simulate", str(four_bar), "--steps", "36", "--out", str(out)]) == 0
    lines = out.read_text().splitlines()
    assert lines[0] == "t,n1_x,n1_y,n2_x,n2_y,n3_x,n3_y,n4_x,n4_y"
    table = np.array([[float(v) for v in line.split(",")] for line in lines[1:]])
    assert table.shape == (36, 9)
    np.testing.assert_array_equal(table[:, 0], crank_angles(36))
    sim = simulate(Linkage.from_dict(FOUR_BAR), 36)
    np.testing.assert_array_equal(table[:, 1:].reshape(36, 4, 2), sim.positions)
    assert str(out) in capsys.readouterr().out


def test_simulate_reports_locking(locked, tmp_path, capsys):
    out = tmp_path / "sim.csv"
    assert main(["simulate", str(locked), "--steps", "4", "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert "locks at t = 3.14159" in err and "'n3'" in err
    rows = out.read_text().splitlines()[1:]
    assert rows[2].split(",")[5:] == ["nan"] * 4  # n3 and n4 are not placed at t = pi


# -- check -------------------------------------------------------------------------------------
def _check(capsys, *args: str, code: int = 0) -> dict:
    assert main(["check", *args]) == code
    return json.loads(capsys.readouterr().out)


def test_check_on_traced_target_is_exact(four_bar, traced, capsys):
    report = _check(capsys, str(four_bar), str(traced))
    assert {"assembles", "rms_rel", "sum_sq", "min_sin_angle", "rms", "T", "failure"} <= report.keys()
    assert report["assembles"] is True and report["failure"] is None and report["T"] == 24
    assert report["rms_rel"] < 1e-12 and report["sum_sq"] < 1e-20
    expected = trajectory_error(Linkage.from_dict(FOUR_BAR), read_target(traced.read_text()))
    assert report["min_sin_angle"] == pytest.approx(expected.min_sin_angle)
    assert 0.0 < report["min_sin_angle"] <= 1.0


def test_check_measures_a_shifted_target(four_bar, tmp_path, capsys):
    path = simulate(Linkage.from_dict(FOUR_BAR), 24).end_effector_path + [0.1, 0.0]
    report = _check(capsys, str(four_bar), str(save_target(tmp_path / "shifted.csv", path)))
    side = float(np.max(path.max(axis=0) - path.min(axis=0)))
    assert report["rms"] == pytest.approx(0.1)
    assert report["sum_sq"] == pytest.approx(24 * 0.01)
    assert report["rms_rel"] == pytest.approx(0.1 / side)


def test_check_locked_linkage_reports_failure(locked, traced, capsys):
    report = _check(capsys, str(locked), str(traced), code=3)
    assert report["assembles"] is False and report["rms_rel"] is None and report["min_sin_angle"] == 0.0
    assert report["failure"]["node"] == "n3"
    assert 0.0 < report["failure"]["angle"] < math.pi


# -- bad input ---------------------------------------------------------------------------------
def _broken(change) -> dict:
    doc = copy.deepcopy(FOUR_BAR)
    change(doc)
    return doc


BAD_LINKAGES = {
    "parent after child": (_broken(lambda d: d["nodes"].reverse()), "comes after it"),
    "negative length": (_broken(lambda d: d["nodes"][2].update(lengths=[-3.2, 2.1])), "positive"),
    "missing field": (_broken(lambda d: d["nodes"][3].pop("orientation")), "orientation"),
    "no motor": (_broken(lambda d: d["nodes"][0].update(kind="fixed", position=[0, 0])), "motor"),
}


def _assert_one_line_error(capsys, argv: list[str], *words: str) -> None:
    assert main(argv) == 1
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("linkage-micp: error: ")
    for word in words:
        assert word in lines[0]


@pytest.mark.parametrize("name", sorted(BAD_LINKAGES))
def test_malformed_linkage_is_a_one_line_error(name, tmp_path, traced, capsys):
    doc, word = BAD_LINKAGES[name]
    path = _write(tmp_path, "bad.json", doc)
    _assert_one_line_error(capsys, ["check", str(path), str(traced)], "bad.json", word)


def test_nan_length_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "nan.json"
    path.write_text(json.dumps(FOUR_BAR).replace("3.2", "NaN"))
    _assert_one_line_error(capsys, ["simulate", str(path)], "'n3'", "finite")


def test_invalid_json_is_a_one_line_error(tmp_path, capsys):
    path = tmp_path / "truncated.json"
    path.write_text(json.dumps(FOUR_BAR)[:50])
    _assert_one_line_error(capsys, ["plot", str(path), "--out", str(tmp_path / "x.png")], "not valid JSON")
    assert not (tmp_path / "x.png").exists()


def test_missing_files_are_one_line_errors(four_bar, tmp_path, capsys):
    _assert_one_line_error(capsys, ["simulate", str(tmp_path / "absent.json")], "absent.json")
    _assert_one_line_error(capsys, ["check", str(four_bar), str(tmp_path / "absent.csv")], "absent.csv")


@pytest.mark.parametrize(
    "text, word",
    [("a,b\n1,2\n", "header"), ("x,y\n0,0\n1,zero\n2,1\n0,1\n", "zero"), ("x,y\n0,0\n1,1\n", "at least")],
)
def test_bad_target_csv_is_a_one_line_error(four_bar, tmp_path, capsys, text, word):
    target = tmp_path / "bad.csv"
    target.write_text(text)
    _assert_one_line_error(capsys, ["check", str(four_bar), str(target)], "bad.csv", word)
    _assert_one_line_error(capsys, ["animate", str(four_bar), "--out", str(tmp_path / "a.gif"), "--target",
                                    str(target)], "bad.csv")


def test_unwritable_output_is_a_one_line_error(four_bar, tmp_path, capsys):
    out = tmp_path / "no" / "such" / "dir" / "fig.png"
    _assert_one_line_error(capsys, ["plot", str(four_bar), "--out", str(out)], "fig.png")


@pytest.mark.parametrize(
    "argv", [[], ["frobnicate"], ["simulate"], ["simulate", "x.json", "--steps", "0"], ["plot", "x.json"]]
)
def test_bad_command_line_exits_2(argv, capsys):
    assert main(argv) == 2
    assert "linkage-micp" in capsys.readouterr().err


# -- plot and animate --------------------------------------------------------------------------
def test_plot_writes_png_with_target(four_bar, traced, tmp_path, capsys):
    out = tmp_path / "fig.png"
    assert main(["plot", str(four_bar), str(traced), "--out", str(out)]) == 0
    with Image.open(out) as image:
        assert image.format == "PNG" and image.width > 600 and image.height > 600
    assert f"wrote {out}" in capsys.readouterr().out


def test_plot_locked_linkage(locked, tmp_path):
    out = tmp_path / "locked.png"
    assert main(["plot", str(locked), "--out", str(out), "--t", "3.14"]) == 0
    with Image.open(out) as image:
        assert image.format == "PNG" and image.width > 600


def test_animate_writes_gif(four_bar, traced, tmp_path):
    out = tmp_path / "anim.gif"
    assert main(["animate", str(four_bar), "--out", str(out), "--frames", "6", "--target", str(traced)]) == 0
    with Image.open(out) as image:
        assert image.format == "GIF" and image.n_frames == 6 and image.width > 300


# -- structure ---------------------------------------------------------------------------------
def test_registry_drives_the_parser(monkeypatch, capsys):
    assert {"simulate", "check", "plot", "animate"} <= SUBCOMMANDS.keys()
    monkeypatch.setitem(SUBCOMMANDS, "echo", SUBCOMMANDS["check"])  # keep the registry clean afterwards

    def arguments(parser: argparse.ArgumentParser) -> None:
        parser.add_argument("word")

    @subcommand("echo", "print a word", arguments)
    def echo(args: argparse.Namespace) -> int:
        print(args.word)
        return 7

    assert main(["echo", "hello"]) == 7
    assert capsys.readouterr().out == "hello\n"


def test_installed_entry_point(four_bar, traced, tmp_path):
    program = Path(sys.executable).parent / "linkage-micp"
    if not program.exists():
        pytest.skip(f"the linkage-micp entry point is not installed next to {sys.executable}")
    done = subprocess.run([str(program), "check", str(four_bar), str(traced)], capture_output=True, text=True,
                          timeout=120)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["assembles"] is True
    failed = subprocess.run([str(program), "simulate", str(tmp_path / "absent.json")], capture_output=True,
                            text=True, timeout=120)
    assert failed.returncode == 1
    assert failed.stderr.startswith("linkage-micp: error: ") and "absent.json" in failed.stderr


def test_demo_writes_jansen_files(tmp_path, capsys):
    from linkage_micp.demo import main as demo
    from linkage_micp.references import jansen

    assert demo(["--out", str(tmp_path / "demo"), "--skip-synthesis"]) == 0
    printed = capsys.readouterr().out
    folder = tmp_path / "demo"
    for name in ("jansen.json", "jansen.png", "jansen.gif"):
        assert f"wrote {folder / name}" in printed
    assert Linkage.load(folder / "jansen.json") == jansen()
    with Image.open(folder / "jansen.gif") as image:
        assert image.n_frames == 72
    with Image.open(folder / "jansen.png") as image:
        assert image.format == "PNG"


# -- check --timing free (docs/timing.md) --------------------------------------------------------
def test_check_with_free_timing_finds_the_angles_of_an_unevenly_sampled_target(four_bar, tmp_path, capsys):
    angles = 0.5 + np.sort(np.random.default_rng(3).uniform(0, 2 * math.pi, 30))
    path = simulate(Linkage.from_dict(FOUR_BAR), angles).end_effector_path
    target = str(save_target(tmp_path / "uneven.csv", path))
    assert _check(capsys, str(four_bar), target)["rms_rel"] > 1e-3      # timed: the default
    report = _check(capsys, str(four_bar), target, "--timing", "free")
    assert report["timing"] == "free" and report["closed"] is True and report["order_holds"] is True
    assert report["rms_rel"] < 1e-9 and len(report["angles"]) == 30
    assert report["chamfer"] < 0.01 and report["hausdorff"] < 0.05
    arc = str(save_target(tmp_path / "arc.csv", path[:12]))
    assert _check(capsys, str(four_bar), arc, "--timing", "free", "--open")["closed"] is False


def test_check_open_without_free_timing_and_too_few_points_are_one_line_errors(four_bar, traced, tmp_path, capsys):
    assert main(["check", str(four_bar), str(traced), "--open"]) == 1
    assert "--timing free" in capsys.readouterr().err
    few = save_target(tmp_path / "few.csv", [[0, 0], [1, 0], [1, 0], [0, 1], [0, 0]])
    assert main(["check", str(four_bar), str(few), "--timing", "free"]) == 1
    err = capsys.readouterr().err
    assert "3 distinct points" in err and len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("extra, expected", [
    ([], {"workers": 1, "scheduler": None, "dashboard": False}),
    (["--workers", "2", "--dashboard"], {"workers": 2, "scheduler": None, "dashboard": True}),
    (["--scheduler", "tcp://127.0.0.1:8786"], {"workers": None, "scheduler": "tcp://127.0.0.1:8786", "dashboard": False}),
])
def test_synth_hands_its_runner_options_to_synthesize(tmp_path, monkeypatch, extra, expected):
    """--workers, --scheduler and --dashboard reach synthesize as they reach a sweep's Runner."""
    import linkage_micp.synthesis as synthesis

    seen = {}

    class Stop(Exception):
        pass

    def record(target, **keywords):
        seen.update({key: keywords.get(key) for key in expected})
        raise Stop

    monkeypatch.setattr(synthesis, "synthesize", record)
    target = save_target(tmp_path / "t.csv", simulate(Linkage.from_dict(copy.deepcopy(FORMAT_EXAMPLE)), 8)
                         .end_effector_path)
    with pytest.raises(Stop):
        main(["synth", str(target), "--max-nodes", "4", "--no-micp", "--out", str(tmp_path / "out"), *extra])
    assert seen == expected


@pytest.mark.parametrize("limit", [20.0, 300.0])
def test_synth_time_limit_is_the_whole_commands(tmp_path, monkeypatch, limit):
    """--time-limit bounds the command: the synthesis gets what is left after reading the input,
    less the reserve for writing its files (5 % of the limit, at most 5 s)."""
    import time

    import linkage_micp.synthesis as synthesis
    from linkage_micp.cli.common import synthesis_time

    seen = {}

    class Stop(Exception):
        pass

    def record(target, **keywords):
        seen["time_limit"] = keywords["time_limit"]
        raise Stop

    monkeypatch.setattr(synthesis, "synthesize", record)
    target = save_target(tmp_path / "t.csv", simulate(Linkage.from_dict(copy.deepcopy(FORMAT_EXAMPLE)), 8)
                         .end_effector_path)
    with pytest.raises(Stop):
        main(["synth", str(target), "--max-nodes", "4", "--no-micp", "--out", str(tmp_path / "out"),
              "--time-limit", f"{limit:g}"])
    assert 0.1 * limit <= seen["time_limit"] <= limit - min(5.0, 0.05 * limit)
    assert synthesis_time(limit, time.perf_counter() - 2 * limit) == pytest.approx(0.1 * limit)   # late: a tenth
