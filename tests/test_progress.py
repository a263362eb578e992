"""Progress adapters: one line per update off a terminal, nothing when quiet."""

from __future__ import annotations

import io

from linkage_micp.progress import StageProgress, TaskProgress


def test_stage_progress_writes_one_line_per_update():
    stream = io.StringIO()
    with StageProgress(10.0, stream=stream) as progress:
        progress("incumbent", {"elapsed": 0.5, "best_rms_rel": None, "bound": None, "gap": None})
        progress("micp", {"elapsed": 2.0, "best_rms_rel": 1.5e-3, "bound": 0.25, "gap": float("inf")})
    lines = stream.getvalue().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("[   0.5s] incumbent") and "rms_rel -" in lines[0]
    assert "rms_rel 1.500e-03" in lines[1] and "bound 0.25" in lines[1] and "gap -" in lines[1]


def test_task_progress_counts_and_keeps_the_best():
    stream = io.StringIO()
    progress = TaskProgress(4, done=1, label="runs", score=lambda r: r, score_name="err", stream=stream)
    for key, value in (("a", 0.5), ("b", None), ("c", 0.1)):
        progress(key, value)
    lines = stream.getvalue().splitlines()
    assert [line.split("]")[0] for line in lines] == ["[2/4 runs", "[3/4 runs", "[4/4 runs"]
    assert lines[1].endswith("best err 5.000e-01 (a)") and lines[2].endswith("best err 1.000e-01 (c)")


def test_quiet_writes_nothing():
    stream = io.StringIO()
    StageProgress(5.0, stream=stream, quiet=True)("micp", {"elapsed": 1.0})
    TaskProgress(1, stream=stream, quiet=True)("a", 1.0)
    assert stream.getvalue() == ""
