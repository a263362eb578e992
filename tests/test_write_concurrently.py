"""linkage_micp.outputs.write_concurrently: several files written at once by forked children,
their paths (and failures) handed back to the parent."""

from __future__ import annotations

import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from linkage_micp.errors import LinkageMicpError
from linkage_micp.outputs import write_concurrently

FORKS = sys.platform.startswith("linux")
HERE = Path(__file__).resolve().parent


def _fresh(scenario: str, tmp_path: Path) -> None:
    """Run ``scenario(tmp_path)`` of this module in a fresh interpreter: it runs one thread, so
    the writers fork (a test process may still hold threads of earlier tests, e.g. Dask's, and
    then the writers run in turn)."""
    code = (f"import sys; sys.path.insert(0, {str(HERE)!r}); import threading; from pathlib import Path; "
            f"import test_write_concurrently as t; assert threading.active_count() == 1; "
            f"t.{scenario}(Path({str(tmp_path)!r}))")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr


def _writer(path: Path, text: str):
    def write() -> Path:
        path.write_text(f"{text} {os.getpid()}")
        return path
    return write


def _writers(tmp_path: Path) -> dict:
    return {name: _writer(tmp_path / f"{name}.txt", name) for name in ("figure", "animation", "third")}


def _every_file_is_written_and_its_path_returned_in_order(tmp_path):
    written = write_concurrently(_writers(tmp_path))
    assert list(written) == ["figure", "animation", "third"]
    pids = {name: int(path.read_text().split()[1]) for name, path in written.items()}
    assert pids["figure"] == os.getpid()   # the first writer runs here
    if FORKS:
        assert os.getpid() not in (pids["animation"], pids["third"])   # the others in children
        assert pids["animation"] != pids["third"]


def test_with_another_thread_running_the_writers_run_in_turn(tmp_path):
    stop = threading.Event()
    thread = threading.Thread(target=stop.wait)
    thread.start()
    try:
        written = write_concurrently(_writers(tmp_path))
    finally:
        stop.set()
        thread.join()
    assert {int(path.read_text().split()[1]) for path in written.values()} == {os.getpid()}


def _a_childs_exception_is_raised_in_the_parent_after_every_file_is_written(tmp_path):
    def broken() -> Path:
        raise FileNotFoundError(2, "No such file or directory", "missing/animation.gif")

    writers = {"figure": _writer(tmp_path / "figure.txt", "figure"), "animation": broken,
               "third": _writer(tmp_path / "third.txt", "third")}
    with pytest.raises(FileNotFoundError) as raised:
        write_concurrently(writers)
    assert raised.value.filename == "missing/animation.gif"
    assert (tmp_path / "figure.txt").exists() and (tmp_path / "third.txt").exists()


def _the_parents_own_failure_waits_for_the_children(tmp_path):
    def broken() -> Path:
        raise LinkageMicpError("figure: bad")

    writers = {"figure": broken, "animation": _writer(tmp_path / "animation.txt", "animation")}
    with pytest.raises(LinkageMicpError, match="figure: bad"):
        write_concurrently(writers)
    assert (tmp_path / "animation.txt").exists()


class _Unpicklable(Exception):
    def __reduce__(self):
        raise TypeError("cannot pickle")


def _an_exception_that_cannot_be_pickled_comes_back_as_its_text(tmp_path):
    def broken() -> Path:
        raise _Unpicklable("the palette broke")

    with pytest.raises(LinkageMicpError, match="_Unpicklable: the palette broke"):
        write_concurrently({"figure": _writer(tmp_path / "figure.txt", "figure"), "animation": broken})


def test_a_single_writer_runs_here(tmp_path):
    written = write_concurrently({"figure": _writer(tmp_path / "figure.txt", "figure")})
    assert int(written["figure"].read_text().split()[1]) == os.getpid()


def test_every_file_is_written_and_its_path_returned_in_order(tmp_path):
    _fresh("_every_file_is_written_and_its_path_returned_in_order", tmp_path)


def test_a_childs_exception_is_raised_in_the_parent_after_every_file_is_written(tmp_path):
    _fresh("_a_childs_exception_is_raised_in_the_parent_after_every_file_is_written", tmp_path)


def test_the_parents_own_failure_waits_for_the_children(tmp_path):
    _fresh("_the_parents_own_failure_waits_for_the_children", tmp_path)


@pytest.mark.skipif(not FORKS, reason='the writers fork on Linux only')
def test_an_exception_that_cannot_be_pickled_comes_back_as_its_text(tmp_path):
    _fresh("_an_exception_that_cannot_be_pickled_comes_back_as_its_text", tmp_path)


def _line(path: Path, text: str) -> Path:
    """A picklable writer: ``text`` and this process's id into ``path``."""
    path.write_text(f"{text} {os.getpid()}")
    return path


def _fails(path: Path) -> Path:
    raise LinkageMicpError(f"cannot write {path.name}")


def _preforked_writes_picklable_writers_in_its_process(tmp_path):
    import functools

    from linkage_micp.outputs import Preforked

    writers = {name: functools.partial(_line, tmp_path / f"{name}.txt", name) for name in ("figure", "animation")}
    with Preforked(lambda: None) as writer:
        child = writer._pid
        written = write_concurrently(writers)
        pids = {name: int(path.read_text().split()[1]) for name, path in written.items()}
        assert list(written) == ["figure", "animation"] and pids["figure"] == child
        assert pids["animation"] not in (child, os.getpid())   # the preforked process forks the second
        local = write_concurrently({"figure": _writer(tmp_path / "lambda.txt", "x")})   # does not pickle
        assert int(local["figure"].read_text().split()[1]) == os.getpid()
        with pytest.raises(LinkageMicpError, match="cannot write bad"):
            write_concurrently({"figure": functools.partial(_fails, tmp_path / "bad")})
        again = write_concurrently(writers)   # still serving after a failure
        assert int(again["figure"].read_text().split()[1]) == child
    with pytest.raises(ChildProcessError):   # reaped when the block ended
        os.waitpid(child, os.WNOHANG)


@pytest.mark.skipif(not FORKS, reason="forks on Linux only")
def test_a_preforked_process_writes_what_pickles_and_leaves_with_the_block(tmp_path):
    _fresh("_preforked_writes_picklable_writers_in_its_process", tmp_path)
