"""Issue #11: the real ``linkage-micp`` command on awkward files, options and signals.

Every CLI case runs ``python -m linkage_micp.cli`` in a subprocess with the tested copy of the
package first on ``PYTHONPATH`` and ``TMPDIR`` pointing into the test's folder (so the solver's
``linkage_micp_*`` directories can be counted), and checks: the documented exit code, one
``linkage-micp: error:`` line on stderr as its last line, and no traceback. The readers are
fuzzed with Hypothesis: whatever the text, they return a valid object or raise a library error.
"""

from __future__ import annotations

import copy
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

import linkage_micp
from linkage_micp.errors import LinkageMicpError
from linkage_micp.kinematics import simulate
from linkage_micp.linkage import Linkage
from linkage_micp.references import compact_five_node, four_bar
from linkage_micp.target import read_target, save_target

from format_example import FORMAT_EXAMPLE

PACKAGE_PARENT = str(Path(linkage_micp.__file__).resolve().parents[1])
ENDED_WITHIN = 60.0
"""Seconds a refused run may take in all (start-up included) on a loaded machine."""
STOPPED_WITHIN = 20.0
"""Seconds from a signal to the exit on a loaded machine, writing the report and figure included
(an interrupted run skips the GIF); the issue's goal on a normal machine is about 2 s."""


# -- helpers -----------------------------------------------------------------------------------
def _env(tmp_path: Path) -> dict[str, str]:
    temp = tmp_path / "tmp"
    temp.mkdir(exist_ok=True)
    return dict(os.environ, PYTHONPATH=PACKAGE_PARENT, TMPDIR=str(temp))


def _cli(tmp_path: Path, *args: str, timeout: float = ENDED_WITHIN) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "linkage_micp.cli", *args], capture_output=True, text=True,
                          cwd=tmp_path, env=_env(tmp_path), timeout=timeout)


def _assert_refused(done: subprocess.CompletedProcess, code: int, *words: str) -> str:
    """Exit ``code``, no traceback, and the last stderr line the only ``linkage-micp[ COMMAND]: error:``
    line (argparse prints its usage above its error line)."""
    assert done.returncode == code, done.stderr
    assert "Traceback" not in done.stderr
    ours = [line for line in done.stderr.splitlines() if line.startswith("linkage-micp") and ": error: " in line]
    assert len(ours) == 1 and done.stderr.splitlines()[-1] == ours[0], done.stderr
    for word in words:
        assert word in ours[0], ours[0]
    return ours[0]


def _leftovers(tmp_path: Path) -> list[str]:
    """Temporary files and directories a run may have left: the solver's, the atomic writers'."""
    solver = [p.name for p in (tmp_path / "tmp").iterdir()]
    atomic = [p.name for p in tmp_path.iterdir() if ".tmp" in p.name or ".old-" in p.name]
    return solver + atomic


@pytest.fixture
def files(tmp_path: Path) -> dict[str, Path]:
    """A four-bar linkage and its 8-row target, a locked linkage, a five-node target."""
    linkage = tmp_path / "four_bar.json"
    linkage.write_text(json.dumps(FORMAT_EXAMPLE))
    locked = copy.deepcopy(FORMAT_EXAMPLE)
    locked["nodes"][1]["position"] = [3.0, 0.0]
    locked["nodes"][2]["lengths"] = [2.0, 1.5]
    locked["nodes"][3]["lengths"] = [1.5, 1.2]
    (tmp_path / "locked.json").write_text(json.dumps(locked))
    save_target(tmp_path / "target.csv", simulate(Linkage.from_dict(FORMAT_EXAMPLE), 8).end_effector_path)
    save_target(tmp_path / "five.csv", simulate(compact_five_node(), 10).end_effector_path)
    t = np.linspace(0.0, 2 * np.pi, 12, endpoint=False)
    save_target(tmp_path / "hard.csv", np.c_[np.cos(t) + 0.3 * np.cos(3 * t), 0.8 * np.sin(2 * t) + 0.2 * np.sin(5 * t)])
    return {"linkage": linkage, "locked": tmp_path / "locked.json", "target": tmp_path / "target.csv",
            "five": tmp_path / "five.csv", "hard": tmp_path / "hard.csv"}


# -- bad files ---------------------------------------------------------------------------------
BAD_CSV = {
    "binary": (bytes(range(256)) * 4, "UTF-8"),
    "empty": (b"", "header"),
    "wrong header": (b"a,b\n0,0\n1,0\n1,1\n0,1\n", "header"),
    "nan": (b"x,y\n0,0\n1,nan\n1,1\n0,1\n", "not finite"),
    "nul byte": (b"x,y\n0,0\n1,\x000\n1,1\n0,1\n", "not a number"),
    "huge field": (b"x,y\n" + b"1" * 200_000 + b",0\n", "not a CSV"),
}


@pytest.mark.parametrize("name", sorted(BAD_CSV))
def test_bad_target_csv(tmp_path, files, name):
    content, word = BAD_CSV[name]
    (tmp_path / "bad.csv").write_bytes(content)
    _assert_refused(_cli(tmp_path, "check", str(files["linkage"]), "bad.csv"), 1, "bad.csv", word)


BAD_JSON = {
    "binary": (bytes(range(256)) * 4, "UTF-8"),
    "nested": (b"[" * 100_000 + b"]" * 100_000, "nested too deeply"),
    "list end_effector": (json.dumps({**FORMAT_EXAMPLE, "end_effector": ["n4"]}).encode(), "end_effector"),
}


@pytest.mark.parametrize("name", sorted(BAD_JSON))
def test_bad_linkage_json(tmp_path, files, name):
    content, word = BAD_JSON[name]
    (tmp_path / "bad.json").write_bytes(content)
    _assert_refused(_cli(tmp_path, "simulate", "bad.json"), 1, "bad.json", word)


def test_check_exits_3_for_a_linkage_that_locks_and_still_prints_the_json(tmp_path, files):
    done = _cli(tmp_path, "check", str(files["locked"]), str(files["target"]))
    _assert_refused(done, 3, "does not assemble", "'n3'")
    assert json.loads(done.stdout)["assembles"] is False


# -- bad options, checked before any search ------------------------------------------------------
BAD_OPTIONS = {
    "max-nodes 9": (["--max-nodes", "9"], 2, "from 3 to 8"),
    "pieces 1": (["--max-nodes", "4", "--pieces", "1"], 2, ">= 2"),
    "min-angle 90": (["--max-nodes", "4", "--min-angle", "90"], 2, "< 90"),
    "time-limit inf": (["--max-nodes", "4", "--time-limit", "inf"], 2, "positive number"),
    "seed -1": (["--max-nodes", "4", "--seed", "-1"], 2, ">= 0"),
    "min-rod 0": (["--max-nodes", "4", "--min-rod", "0"], 2, "positive number"),
    "exact-rms-rel 1": (["--max-nodes", "4", "--exact-rms-rel", "1"], 2, "< 1"),
    "proof-time -1": (["--max-nodes", "4", "--proof-time", "-1"], 2, ">= 0"),
    "class-boxes 1.5": (["--max-nodes", "4", "--class-boxes", "1.5"], 2, "an integer >= 0"),
}


@pytest.mark.parametrize("name", sorted(BAD_OPTIONS))
def test_bad_synth_option(tmp_path, files, name):
    extra, code, word = BAD_OPTIONS[name]
    done = _cli(tmp_path, "synth", str(files["target"]), "--out", "out", *extra)
    _assert_refused(done, code, word)
    assert not (tmp_path / "out").exists()


def test_unavailable_solver_is_refused_in_cli_terms(tmp_path, files):
    import importlib.util

    if importlib.util.find_spec("gurobipy") is not None:
        pytest.skip("gurobipy is installed (and may have a licence)")
    done = _cli(tmp_path, "synth", str(files["target"]), "--max-nodes", "4", "--solver", "gurobi", "--out", "out")
    _assert_refused(done, 1, "--solver gurobi", "--solver highs", "--no-micp")


@pytest.mark.parametrize(("command", "out", "word"), [
    ("plot", "fig.xyz", ".xyz"), ("plot", "fig_noext", "no extension"), ("animate", "a.mp4", "GIF only"),
])
def test_figure_names_matplotlib_or_gif_cannot_write(tmp_path, files, command, out, word):
    _assert_refused(_cli(tmp_path, command, str(files["linkage"]), "--out", out), 2, word)
    assert list(tmp_path.glob(f"{Path(out).stem}*")) == []


@pytest.mark.parametrize(("out", "make", "word"), [
    ("out", lambda path: path.write_text("not a directory"), "is an existing file"),
    ("out", lambda path: (path.mkdir(), (path / "notes.txt").write_text("mine")), "notes.txt"),
    ("file/out", lambda path: path.parent.write_text("not a directory"), "is a file"),
    (".", lambda path: None, "the current directory"),
])
def test_synth_out_that_cannot_be_an_output_directory(tmp_path, files, out, make, word):
    make(tmp_path / out)
    done = _cli(tmp_path, "synth", str(files["target"]), "--max-nodes", "4", "--out", out)
    _assert_refused(done, 1, word)
    assert "incumbent" not in done.stderr   # refused before the search started


def test_no_admitted_topology_is_infeasible_at_once_and_replaces_stale_outputs(tmp_path, files):
    out = tmp_path / "out"
    (out / "1").mkdir(parents=True)
    for name in ("linkage.json", "figure.png", "animation.gif", "report.json", "1/linkage.json"):
        (out / name).write_text("a previous run's file")
    for sizes in (["--nodes", "5"], ["--nodes", "4", "--rods", "4"]):
        done = _cli(tmp_path, "synth", str(files["target"]), "--max-nodes", "4", *sizes, "--out", "out")
        _assert_refused(done, 4, "no topology of at most 4 nodes", "SizeLimits")
        assert sorted(p.name for p in out.iterdir()) == ["report.json"]
        report = json.loads((out / "report.json").read_text())
        assert report["ok"] is False and report["infeasible"] is True and report["micp_rounds"] == []
        assert report["conflict"] == [f"SizeLimits(nodes={sizes[1]}, rods={sizes[3] if len(sizes) > 2 else None})"]
    assert _leftovers(tmp_path) == []


# -- signals and concurrent runs -----------------------------------------------------------------
def _start_synth(tmp_path: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "linkage_micp.cli", "synth", *args, "--out", "out"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                            env=_env(tmp_path))


def _wait_for_line(run: subprocess.Popen, word: str) -> list[str]:
    """stderr lines up to the first progress line holding ``word`` (the stage has begun)."""
    lines = []
    for line in run.stderr:
        lines.append(line)
        if word in line:
            return lines
    pytest.fail(f"the run ended before {word!r}: {''.join(lines)}")


def _children(pid: int) -> list[int]:
    return [int(p) for p in Path(f"/proc/{pid}/task/{pid}/children").read_text().split()]


def _cmdline(pid: int) -> bytes:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes()
    except FileNotFoundError:
        return b""


def _alive(pid: int) -> bool:
    """The process exists and is not a zombie (an orphan's reaper may be slow)."""
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def _wait_for_child(run: subprocess.Popen) -> list[int]:
    """The solver process the run started (polled; the MICP stage has begun): a child running
    the solver worker (not the run's forked file writer, outputs.Preforked)."""
    while run.poll() is None:
        kids = [k for k in _children(run.pid) if b"solvers" in _cmdline(k)]
        if kids:
            return kids
        time.sleep(0.05)
    pytest.fail("the run ended before starting the solver")


def _stop(run: subprocess.Popen, number: int) -> tuple[str, str]:
    run.send_signal(number)
    out, err = run.communicate(timeout=STOPPED_WITHIN)
    assert run.returncode == 128 + number, err
    return out, err


def _assert_interrupted(tmp_path: Path, out: str, err: str, name: str, kids: list[int]) -> dict:
    assert "Traceback" not in err
    last = err.splitlines()[-1]
    assert last.startswith("linkage-micp: error: interrupted by " + name), err
    assert f"interrupted by {name}" in out.splitlines()[0]
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["interrupted"] == name
    time.sleep(2.0)
    assert [k for k in kids if _alive(k)] == []
    assert _leftovers(tmp_path) == []
    return report


@pytest.mark.parametrize("number", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_during_the_incumbent_stage_and_a_concurrent_run(tmp_path, files, number):
    run = _start_synth(tmp_path, str(files["hard"]), "--max-nodes", "5", "--no-micp", "--time-limit", "120")
    try:
        _wait_for_line(run, "incumbent")
        second = _cli(tmp_path, "synth", str(files["target"]), "--max-nodes", "4", "--out", "out")
        _assert_refused(second, 1, "another run is writing to")
        assert run.poll() is None   # the first is still searching
        out, err = _stop(run, number)
    finally:
        run.kill()
        run.wait()
    report = _assert_interrupted(tmp_path, out, err, signal.Signals(number).name, [])
    assert "incumbent" not in report["stage_times"] and report["ok"] is False   # stopped inside the search
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["report.json"]


@pytest.mark.parametrize("number", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_signal_during_the_micp_kills_the_solver_and_keeps_the_verified_linkage(tmp_path, files, number):
    run = _start_synth(tmp_path, str(files["five"]), "--max-nodes", "5", "--time-limit", "120",
                       "--exact-rms-rel", "0")   # the exact answer must not end the run before the MICP
    try:
        kids = _wait_for_child(run)
        out, err = _stop(run, number)
    finally:
        run.kill()
        run.wait()
    report = _assert_interrupted(tmp_path, out, err, signal.Signals(number).name, kids)
    assert report["ok"] is True and report["verification"]["valid"] is True   # the verified incumbent kept
    assert len(Linkage.load(tmp_path / "out" / "linkage.json").nodes) == 5
    # a stopped run writes what it found and skips the slow animation
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == ["figure.png", "linkage.json", "report.json"]


def test_the_solver_worker_exits_when_its_parent_goes(tmp_path):
    from linkage_micp.solve import _WORKER

    request = tmp_path / "request.pkl"
    os.mkfifo(request)   # nobody writes it: the worker waits on it, silent (no broken pipe to end it)
    worker = subprocess.Popen([sys.executable, "-P", str(_WORKER), str(request)], stdin=subprocess.PIPE,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    worker.stdin.close()   # what the parent's death does
    try:
        assert worker.wait(timeout=10) == 1
    finally:
        worker.kill()
        worker.wait()


# -- the readers on generated malformed input ------------------------------------------------------
JSON_VALUES = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=5),
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(st.text(max_size=5), inner, max_size=3),
    max_leaves=8,
)
FIELDS = [("format",), ("motor",), ("nodes",), ("end_effector",), ("motor", "center"), ("motor", "radius"),
          ("motor", "direction"), ("nodes", 0), ("nodes", 2, "parents"), ("nodes", 2, "lengths"),
          ("nodes", 3, "orientation"), ("nodes", 1, "position"), ("nodes", 1, "kind"), ("nodes", 0, "id")]


def _readable_or_library_error(read, text) -> None:
    try:
        read(text)
    except LinkageMicpError:
        pass


@settings(max_examples=300, deadline=None)
@given(st.text(alphabet=st.sampled_from("xy,.-+0123456789eEnaif \n\r\t\"\x00\ufeff")) | st.text())
def test_read_target_raises_only_library_errors(text):
    try:
        points = read_target(text)
    except LinkageMicpError:
        return
    assert points.ndim == 2 and points.shape[1] == 2 and np.all(np.isfinite(points))


@settings(max_examples=300, deadline=None)
@given(st.sampled_from(FIELDS), JSON_VALUES)
def test_linkage_from_json_raises_only_library_errors_for_any_field_value(path, value):
    doc = copy.deepcopy(FORMAT_EXAMPLE)
    parent = doc
    for key in path[:-1]:
        parent = parent[key]
    parent[path[-1]] = value
    _readable_or_library_error(Linkage.from_json, json.dumps(doc))


@settings(max_examples=200, deadline=None)
@given(st.text() | JSON_VALUES.map(json.dumps) | st.integers(0, 20_000).map(lambda n: "[" * n + "]" * n))
def test_linkage_from_json_raises_only_library_errors_for_any_text(text):
    _readable_or_library_error(Linkage.from_json, text)


def test_atomic_save_leaves_one_file_with_the_usual_permissions(tmp_path):
    path = four_bar().save(tmp_path / "fb.json")
    (tmp_path / "plain").write_text("")
    assert Linkage.load(path) == four_bar()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["fb.json", "plain"]
    assert path.stat().st_mode == (tmp_path / "plain").stat().st_mode


# -- in-process: the atomic directory and a notebook's Ctrl-C ------------------------------------
def test_a_failed_write_leaves_the_previous_directory_as_it_was(tmp_path):
    from linkage_micp.outputs import atomic_directory

    out = tmp_path / "out"
    with atomic_directory(out) as tmp:
        (tmp / "report.json").write_text("first")
    with pytest.raises(RuntimeError, match="disk full"), atomic_directory(out) as tmp:
        (tmp / "report.json").write_text("second")
        raise RuntimeError("disk full")
    assert [p.name for p in out.iterdir()] == ["report.json"] and (out / "report.json").read_text() == "first"
    assert sorted(p.name for p in tmp_path.iterdir()) == [".out.lock", "out"]


def test_keyboard_interrupt_in_synthesize_returns_the_verified_candidates_so_far():
    from linkage_micp.synthesis import synthesize

    def interrupt_after_the_first_verification(stage, info):
        if stage == "verify" and not seen:
            seen.append(info)
            raise KeyboardInterrupt

    seen: list = []
    target = simulate(four_bar(), 8).end_effector_path
    result = synthesize(target, max_nodes=4, time_limit=30, progress=interrupt_after_the_first_verification)
    assert result.interrupted == "SIGINT" and result.ok and len(result.candidates) == 1
    assert result.rounds == [] and result.to_dict()["interrupted"] == "SIGINT"
    assert result.summary().startswith("interrupted by SIGINT")


def test_an_interruption_inside_compiled_code_is_still_the_interruption():
    """A signal handler's Interrupted raised while numba's dispatcher calls back into Python
    reaches the caller as a SystemError chained to it: errors.interruption finds it; any other
    error is not one."""
    from linkage_micp.errors import Interrupted, interrupting_signal, interruption

    try:
        try:
            raise Interrupted("SIGTERM")
        except Interrupted as stop:
            raise SystemError("returned a result with an exception set") from stop
    except SystemError as wrapped:
        assert interruption(wrapped).signal == "SIGTERM" and interrupting_signal(wrapped) == "SIGTERM"
    assert interruption(SystemError("plain")) is None and interruption(ValueError()) is None
    assert interrupting_signal(KeyboardInterrupt()) == "SIGINT" and interrupting_signal(ValueError()) is None
