"""Sweeps: one synthesis per (target, settings) pair, run in parallel, resumable.

:func:`sweep` runs :func:`linkage_micp.synthesis.synthesize` on every target with every settings
dict of a *grid*, as independent tasks of a :class:`linkage_micp.runner.Runner`, and writes::

    OUT/<target>/<settings>/      the run's files (SynthesisResult.save: report.json, linkage.json, ...)
    OUT/<target>/<settings>/finished.json   the run's summary row, written last and atomically
    OUT/summary.csv, OUT/summary.md         one row per run
    OUT/grid.png                            every answer, targets down, settings across

A run whose folder holds ``finished.json`` is complete: a second call with the same arguments
skips it, so a sweep stopped for any reason (a killed worker, a killed client) is resumed by
running it again. A run that raises is recorded with status ``failed`` and its message, does not
stop the others, and is tried again on the next call. The run's files are written by the worker
that ran it, so ``OUT`` must be on storage every worker shares (any local cluster does).

**Grid.** A list of settings dicts, in Python, or a file (see :func:`load_grid`). Keys are
:func:`~linkage_micp.synthesis.synthesize` keywords (:data:`SETTINGS`), with the transmission
angle given in degrees as ``min_angle`` (as the command line's ``--min-angle``); the optional key
``name`` names the settings' folder, which is otherwise derived from the settings
(:func:`settings_name`). Each run is seeded by its settings' ``seed`` (default 0), never by the
worker, so the linkages are the same whatever the number of workers, as long as the synthesis
ends before its ``time_limit`` (its stages' wall-clock limits only stop work).
"""

from __future__ import annotations

import csv
import hashlib
import json
import math
import re
import sys
import time
import tomllib
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TextIO

import numpy as np
from numpy.typing import ArrayLike

from .errors import OptionsError
from .outputs import atomic_path
from .target import check_target, load_target

try:
    import resource
except ImportError:   # Windows
    resource = None

__all__ = ["sweep", "SweepResult", "SweepRun", "load_grid", "settings_name", "run_one", "expected_cost", "SETTINGS",
           "COLUMNS", "FINISHED"]

SETTINGS: dict[str, tuple[type, ...]] = {
    "max_nodes": (int,), "pieces": (int,), "solver": (str,), "time_limit": (int, float),
    "min_angle": (int, float), "seed": (int,), "weight": (int, float), "mip_gap": (int, float),
    "micp": (bool,), "incumbent_time": (int, float), "cut_rounds": (int,), "tolerance": (int, float),
    "micp_options": (dict,), "solutions": (int,),
}
"""The keys a settings dict may hold and their types: ``synthesize``'s keywords, except
``min_angle`` (degrees) for ``min_transmission_angle`` (radians); plus ``name``."""

COLUMNS = ("target", "settings", "status", "nodes", "rms_rel", "min_transmission_angle_deg", "bound", "gap",
           "wall_time", "cpu_time", "message")
"""The columns of ``summary.csv``, one row per run. ``wall_time`` and ``cpu_time`` are the run's
seconds (synthesis and files); ``cpu_time`` counts the thread that ran it and its solver
processes, so on a loaded machine it stays near what the run costs while ``wall_time`` grows.
``status``: ``ok`` (a verified linkage),
``no_linkage`` (none verified within the time limit), ``infeasible`` (the design constraints
proven infeasible) or ``failed`` (the run raised; ``message`` says what)."""

FINISHED = "finished.json"
"""The marker file of a complete run: its summary row, written after every other file."""

_SAFE = re.compile(r"[^A-Za-z0-9._=,+-]")
_MAX_NAME = 100


@dataclass(frozen=True, eq=False)
class SweepRun:
    """One task of a sweep: a target, one settings dict and the folder its files go to."""

    target: str
    settings: str
    options: Mapping[str, Any]
    points: np.ndarray
    folder: str

    @property
    def key(self) -> str:
        """``target/settings``: the run's name in progress lines and its folder under the output."""
        return f"{self.target}/{self.settings}"


@dataclass(frozen=True)
class SweepResult:
    """The rows of a sweep (targets in order, settings in grid order) and the files written."""

    rows: list[dict[str, Any]]
    out: Path
    files: dict[str, Path]

    @property
    def failed(self) -> list[dict[str, Any]]:
        """The rows of runs that raised (tried again by the next call)."""
        return [r for r in self.rows if r["status"] == "failed"]


def load_grid(path: str | Path) -> list[dict[str, Any]]:
    """The settings dicts of a grid file: JSON (a list of objects, or ``{"settings": [...]}``)
    or TOML (``[[settings]]`` tables), chosen by the ``.toml`` suffix. Example (TOML)::

        [[settings]]
        max_nodes = 4
        micp = false
        time_limit = 20

        [[settings]]
        name = "k5-micp"
        max_nodes = 5
        min_angle = 10.0    # degrees
    """
    path = Path(path)
    text = path.read_text()
    try:
        data = tomllib.loads(text) if path.suffix == ".toml" else json.loads(text)
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise OptionsError(f"grid file {path}: not valid {'TOML' if path.suffix == '.toml' else 'JSON'} "
                           f"({exc}); see linkage_micp.sweep.load_grid for the format") from None
    entries = data.get("settings") if isinstance(data, dict) else data
    if not isinstance(entries, list) or not all(isinstance(e, dict) for e in entries) or not entries:
        raise OptionsError(f"grid file {path}: expected a non-empty list of settings tables "
                           "(JSON [{...}, ...] or {\"settings\": [...]}; TOML [[settings]])")
    return [check_settings(e) for e in entries]


def check_settings(settings: Mapping[str, Any]) -> dict[str, Any]:
    """``settings`` as a plain dict, after checking its keys and value types (:data:`SETTINGS`)."""
    for key, value in settings.items():
        if key == "min_transmission_angle":
            raise OptionsError("settings: give the minimum transmission angle in degrees as 'min_angle', "
                               f"not 'min_transmission_angle' = {value!r}")
        if key == "name":
            if not isinstance(value, str) or not value or _SAFE.search(value) or value.startswith("."):
                raise OptionsError(f"settings name {value!r}: use letters, digits and . _ = , + - only")
            continue
        if key not in SETTINGS:
            raise OptionsError(f"settings key {key!r} is unknown; use one of {', '.join(SETTINGS)} (or 'name')")
        kinds = SETTINGS[key]
        if not isinstance(value, kinds) or (isinstance(value, bool) and bool not in kinds):
            raise OptionsError(f"settings {key} = {value!r}: expected {' or '.join(k.__name__ for k in kinds)}")
    return dict(settings)


def settings_name(settings: Mapping[str, Any]) -> str:
    """The folder name of a settings dict: its ``name``, else its sorted ``key=value`` pairs
    joined by commas (``max_nodes=4,micp=false,time_limit=20``; ``defaults`` when empty),
    shortened with a hash of the settings past 100 characters."""
    if "name" in settings:
        return str(settings["name"])
    pairs = [f"{key}={_text(settings[key])}" for key in sorted(settings)]
    name = _SAFE.sub("_", ",".join(pairs)) or "defaults"
    if len(name) <= _MAX_NAME:
        return name
    digest = hashlib.sha1(json.dumps(settings, sort_keys=True).encode()).hexdigest()[:10]
    return name[: _MAX_NAME - 11] + "~" + digest


def _text(value: Any) -> str:
    """A settings value in a folder name: booleans in lower case, numbers in ``%g``."""
    if isinstance(value, bool):
        return str(value).lower()
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, dict):
        return json.dumps(value, sort_keys=True, separators=(",", ":"))
    return str(value)


def synthesize_keywords(settings: Mapping[str, Any]) -> dict[str, Any]:
    """The keywords of :func:`~linkage_micp.synthesis.synthesize` that ``settings`` stands for."""
    out = {k: v for k, v in settings.items() if k not in ("name", "min_angle")}
    if "min_angle" in settings:
        out["min_transmission_angle"] = math.radians(settings["min_angle"])
    return out


def run_one(run: SweepRun) -> dict[str, Any]:
    """Run one synthesis and write its files and marker; return its summary row (the task
    function of :func:`sweep`: it never raises, a failure is returned as a row)."""
    from .synthesis import synthesize

    started, cpu = time.perf_counter(), _cpu_seconds()
    try:
        result = synthesize(run.points, **synthesize_keywords(run.options))
        result.save(run.folder)
    except Exception as exc:  # noqa: BLE001 - a failed run is recorded, the sweep goes on
        outcome = {**_empty_row(), "status": "failed", "message": " ".join(f"{type(exc).__name__}: {exc}".split())}
    else:
        outcome = _result_row(result)
    row = {"target": run.target, "settings": run.settings, **outcome, "wall_time": time.perf_counter() - started,
           "cpu_time": _cpu_seconds() - cpu}
    row = {key: row[key] for key in COLUMNS}
    if row["status"] != "failed":
        with atomic_path(Path(run.folder) / FINISHED) as partial:   # readers see the whole marker or none
            partial.write_text(json.dumps({**row, "options": dict(run.options)}, indent=1) + "\n")
    return row


def _cpu_seconds() -> float:
    """CPU seconds of the calling thread plus those of this process's finished children (the
    MICP's solver processes): a run's own work, whatever else the process (a Dask worker's
    event loop) does meanwhile."""
    if resource is None:   # Windows: the thread's own seconds only
        return time.thread_time()
    children = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.thread_time() + children.ru_utime + children.ru_stime


def _empty_row() -> dict[str, Any]:
    return {"nodes": None, "rms_rel": None, "min_transmission_angle_deg": None, "bound": None, "gap": None,
            "message": ""}


def _finite(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else float(value)


def _result_row(result) -> dict[str, Any]:
    """The summary columns of a :class:`~linkage_micp.synthesis.SynthesisResult`."""
    row = _empty_row()
    row.update(bound=_finite(result.bound), gap=_finite(result.gap))
    if result.ok:
        v = result.verification
        row.update(status="ok", nodes=len(result.linkage.nodes), rms_rel=_finite(v.error.rms_rel),
                   min_transmission_angle_deg=math.degrees(v.transmission_angle))
    elif result.infeasible:
        row.update(status="infeasible", message="the design constraints are proven infeasible")
    else:
        row.update(status="no_linkage",
                   message=f"no verified linkage within time_limit = {result.settings.time_limit:g} s")
    return row


def _finished(folder: Path) -> dict[str, Any] | None:
    """The row of a complete run's folder, or None when the run has not finished."""
    marker = folder / FINISHED
    if not marker.is_file():
        return None
    row = json.loads(marker.read_text())
    row.pop("options", None)
    return row


def _targets(targets: str | Path | Mapping[str, ArrayLike] | Sequence[str | Path]) -> dict[str, np.ndarray]:
    """Named target curves: a folder of ``*.csv`` (names from the file stems, sorted), a list of
    CSV paths, or a mapping of names to ``(T, 2)`` arrays."""
    if isinstance(targets, (str, Path)):
        folder = Path(targets)
        if not folder.is_dir():
            raise OptionsError(f"targets {str(folder)!r} is not a folder; give a folder of x,y CSV files")
        paths = sorted(folder.glob("*.csv"))
        if not paths:
            raise OptionsError(f"targets folder {str(folder)!r} holds no *.csv file")
        targets = paths
    if isinstance(targets, Mapping):
        named = {str(name): check_target(points) for name, points in targets.items()}
    else:
        named = {}
        for path in map(Path, targets):
            if path.stem in named:
                raise OptionsError(f"two targets are named {path.stem!r}; give them distinct file names")
            named[path.stem] = load_target(path)
    for name in named:
        if not name or _SAFE.search(name) or name.startswith("."):
            raise OptionsError(f"target name {name!r}: use letters, digits and . _ = , + - only (it names a folder)")
    if not named:
        raise OptionsError("no targets given")
    return named


def plan(targets: Mapping[str, np.ndarray], grid: Sequence[Mapping[str, Any]], out: Path) -> list[SweepRun]:
    """Every run of a sweep, targets in order and settings in grid order."""
    grid = [check_settings(s) for s in grid]
    if not grid:
        raise OptionsError("the grid is empty; give at least one settings dict ({} for the defaults)")
    names = [settings_name(s) for s in grid]
    repeated = sorted({n for n in names if names.count(n) > 1})
    if repeated:
        raise OptionsError(f"settings {repeated} appear twice in the grid; remove the repeat or give each a 'name'")
    return [SweepRun(target, name, settings, points, str(out / target / name))
            for target, points in targets.items() for name, settings in zip(names, grid)]


def sweep(
    targets: str | Path | Mapping[str, ArrayLike] | Sequence[str | Path],
    grid: Sequence[Mapping[str, Any]] | str | Path,
    *,
    out: str | Path,
    workers: int | None = None,
    scheduler: str | Path | None = None,
    quiet: bool = False,
    stream: TextIO | None = None,
    dashboard: bool = False,
) -> SweepResult:
    """One synthesis per (target, settings) pair; files under ``out`` (see the module docstring).

    ``targets``: a folder of ``x,y`` CSV files, a list of them, or a mapping ``name -> (T, 2)``.
    ``grid``: settings dicts or a grid file (:func:`load_grid`). ``workers`` and ``scheduler``
    choose where the runs go (:class:`~linkage_micp.runner.Runner`: ``workers=1`` is a serial
    run in this process, the default one worker process per core; ``dashboard``: the local
    cluster's Dask dashboard, its address in the progress). Runs already complete in
    ``out`` are not run again. Progress (runs done, best ``rms_rel``) goes to ``stream``
    (default stderr) unless ``quiet``. Returns every run's row.
    """
    from .progress import TaskProgress
    from .runner import Runner

    out = Path(out)
    runs = plan(_targets(targets), load_grid(grid) if isinstance(grid, (str, Path)) else grid, out)
    rows = {run.key: _finished(Path(run.folder)) for run in runs}
    todo = {run.key: run for run in runs if rows[run.key] is None}
    stream = sys.stderr if stream is None else stream
    progress = TaskProgress(len(runs), done=len(runs) - len(todo), label="runs", describe=_describe,
                            score=lambda row: row["rms_rel"] if row["status"] == "ok" else None,
                            score_name="rms_rel", stream=stream, quiet=quiet)
    with Runner(workers=workers, scheduler=scheduler, dashboard=dashboard) as runner, progress:
        if not quiet:
            stream.write(f"sweep: {len(runs)} runs, {len(runs) - len(todo)} already complete in {out}; "
                         f"{runner.describe()}\n")
        for key, row in runner.map(run_one, todo, progress, cost=expected_cost):
            rows[key] = row
        runner.release()   # the workers stop while the summary is written
        ordered = [rows[run.key] for run in runs]
        files = write_summary(ordered, runs, out)
    return SweepResult(ordered, out, files)


def expected_cost(run: SweepRun) -> float:
    """A run's expected length, to start the longest first on a cluster
    (:meth:`~linkage_micp.runner.Runner.map`'s ``cost``): its time limit, times its node count
    and samples (what the incumbent engine's topologies and the MICP's size grow with)."""
    from .synthesis.options import SynthesisSettings

    limit = run.options.get("time_limit", SynthesisSettings.time_limit)
    return float(limit) * run.options.get("max_nodes", SynthesisSettings.max_nodes) * len(run.points)


def _describe(row: Mapping[str, Any]) -> str:
    """A run's row in a progress line."""
    if row["status"] == "ok":
        return f"ok, {row['nodes']} nodes, rms_rel {row['rms_rel']:.3e}, {row['wall_time']:.1f} s"
    return f"{row['status']} ({row['message']}), {row['wall_time']:.1f} s"


def write_summary(rows: Sequence[Mapping[str, Any]], runs: Sequence[SweepRun], out: Path) -> dict[str, Path]:
    """``summary.csv``, ``summary.md`` and ``grid.png`` of a sweep's rows; their paths."""
    out.mkdir(parents=True, exist_ok=True)
    files = {"csv": out / "summary.csv", "md": out / "summary.md", "grid": out / "grid.png"}
    with open(files["csv"], "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows({k: ("" if row.get(k) is None else row.get(k)) for k in COLUMNS} for row in rows)
    lines = ["| " + " | ".join(COLUMNS) + " |", "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(_cell(row.get(k)) for k in COLUMNS) + " |" for row in rows]
    done = sum(row["status"] == "ok" for row in rows)
    files["md"].write_text(f"# Sweep: {len(rows)} runs, {done} with a verified linkage\n\n" + "\n".join(lines) + "\n")
    draw_grid(rows, runs, files["grid"])
    return files


def _cell(value: Any) -> str:
    """A markdown cell: floats in 3 significant digits, None as a dash, ``|`` escaped."""
    if value is None or value == "":
        return "-"
    if isinstance(value, float):
        return f"{value:.3g}"
    return str(value).replace("|", "\\|")


PANEL = 320
"""Width and height in pixels of one panel of ``grid.png`` (a run's ``figure.png``, scaled to fit)."""
_CAPTION = 34
_FAILED_COLOUR = "#c0392b"


def draw_grid(rows: Sequence[Mapping[str, Any]], runs: Sequence[SweepRun], path: Path) -> Path:
    """Every answer of a sweep: one row of panels per target, one column per settings. A panel
    is the run's own ``figure.png`` (drawn by the worker that ran it, so the grid costs the
    client no drawing), scaled to :data:`PANEL` pixels under the target's and settings' names;
    a run without a figure shows its status."""
    from PIL import Image, ImageDraw, ImageFont

    targets = list(dict.fromkeys(run.target for run in runs))
    columns = list(dict.fromkeys(run.settings for run in runs))
    grid = Image.new("RGB", (PANEL * len(columns), (PANEL + _CAPTION) * len(targets)), "white")
    pen = ImageDraw.Draw(grid)
    font = ImageFont.load_default(size=12)
    for run, row in zip(runs, rows):
        left, top = PANEL * columns.index(run.settings), (PANEL + _CAPTION) * targets.index(run.target)
        pen.text((left + PANEL // 2, top + 2), f"{run.target}\n{_clip(run.settings, pen, font)}", fill="black",
                 font=font, anchor="ma", align="center")
        figure = Path(run.folder) / "figure.png"
        if row["status"] == "ok" and figure.is_file():
            with Image.open(figure) as image:
                image.thumbnail((PANEL, PANEL))
                grid.paste(image.convert("RGB"), (left + (PANEL - image.width) // 2, top + _CAPTION))
        else:
            pen.text((left + PANEL // 2, top + _CAPTION + PANEL // 2), row["status"], fill=_FAILED_COLOUR, font=font,
                     anchor="mm")
    grid.save(path)
    return path


def _clip(text: str, pen: Any, font: Any) -> str:
    """``text`` shortened with an ellipsis to fit in a panel's width."""
    if pen.textlength(text, font=font) <= PANEL - 8:
        return text
    while text and pen.textlength(text + "\N{HORIZONTAL ELLIPSIS}", font=font) > PANEL - 8:
        text = text[:-1]
    return text + "\N{HORIZONTAL ELLIPSIS}"
