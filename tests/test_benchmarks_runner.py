"""Every benchmark script takes ``--workers``/``--scheduler`` (issue #15): its ``--help`` lists
both, the scripts that must run serially refuse ``--workers 2`` with a one-line reason, and
``benchmarks/_common.py``'s task helpers return the runs in task order. Cheap: ``--help`` runs
no solver."""

from __future__ import annotations

import argparse
import functools
import importlib.util
import subprocess
import sys
from pathlib import Path

import pytest

BENCH = Path(__file__).resolve().parent.parent / "benchmarks"

OWN_RUNNER = {"sweep_speedup"}
"""Scripts with a runner handling of their own (measuring the runner itself, or one Runner for
several phases), changed by their owners; not checked here."""

SERIAL = {"gallery_grid", "kinematics_speed", "make_gallery"}
"""Scripts that accept the runner's options but only ``--workers 1`` (their README rows say why)."""

SCRIPTS = sorted(p.stem for p in BENCH.glob("[a-z]*.py") if p.stem not in OWN_RUNNER)


def _script(name: str, *argv: str) -> subprocess.CompletedProcess:
    """``python benchmarks/<name>.py ARGV`` from the repository root."""
    return subprocess.run([sys.executable, str(BENCH / f"{name}.py"), *argv], capture_output=True, text=True,
                          cwd=BENCH.parent, timeout=300)


@pytest.mark.parametrize("name", SCRIPTS)
def test_every_script_takes_workers_and_scheduler(name):
    done = _script(name, "--help")
    assert done.returncode == 0, done.stderr
    assert "--workers N" in done.stdout and "--scheduler" in done.stdout


@pytest.mark.parametrize("name", sorted(SERIAL))
def test_serial_scripts_refuse_two_workers_saying_why(name):
    done = _script(name, "--workers", "2")
    assert done.returncode == 2
    assert "runs serially:" in done.stderr and len(done.stderr.strip().splitlines()[-1]) > 60


@functools.cache
def _common():
    """``benchmarks/_common.py``, imported by path (``benchmarks/`` does not go onto ``sys.path``;
    registered in ``sys.modules``, as its dataclass needs)."""
    spec = importlib.util.spec_from_file_location("bench_common", BENCH / "_common.py")
    module = sys.modules[spec.name] = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _square_plus(x: int, y: int) -> int:
    return x * x + y


def test_run_tasks_and_iter_tasks_keep_the_order_of_the_tasks(capsys):
    common = _common()
    args = argparse.Namespace(workers=1, scheduler=None, dashboard=False)
    tasks = {f"run{i}": (i, 10 * i) for i in (3, 1, 2)}
    assert common.run_tasks(args, _square_plus, tasks) == [39, 11, 24]
    seen = []
    for result in common.iter_tasks(args, _square_plus, tasks, describe=lambda r: f"got {r}"):
        seen.append(result)
        assert f"got {result}" in capsys.readouterr().out   # each run reported before the next starts
    assert seen == [39, 11, 24]


def test_serial_only_names_the_reason():
    common = _common()
    parser = argparse.ArgumentParser(prog="x")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--scheduler")
    common.serial_only(parser, parser.parse_args([]), "it times itself")      # serial: no error
    for argv in (["--workers", "2"], ["--scheduler", "tcp://127.0.0.1:8786"]):
        with pytest.raises(SystemExit):
            common.serial_only(parser, parser.parse_args(argv), "it times itself")
