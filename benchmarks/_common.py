"""Shared helpers of every benchmark script: the gallery, the machine, exact scoring, markdown
tables, result files, the ``--timing`` option, and the runner their independent runs go through
(``--workers N`` / ``--scheduler ADDR``, declared by :func:`linkage_micp.cli.add_runner_arguments`;
separately started workers need ``benchmarks/`` and the repository on their ``PYTHONPATH``).

Results go to ``benchmarks/results/<script>/<variant>.{md,json,png}`` (:func:`result_paths`,
:func:`figure_path`) and the linkages a script saves to
``benchmarks/results/<script>/linkages/<variant>/`` (:func:`linkage_dir`). A variant is named by
:func:`variant`: ``quick`` or ``full``, then the time limit and the targets when they differ from
the defaults, then the script's own options (``full_120s_teardrop-kidney_anchor_all``).

Every number these scripts report is measured by them; nothing here is edited by hand. Scores are
the exact ones of :func:`linkage_micp.verify.verify`: the linkage is re-simulated over the dense
full cycle in the target's own units, ``rms_rel`` is the RMS error at the ``T`` samples over the
larger side of the target's bounding box (``shared/linkage-format.md``).
"""

from __future__ import annotations

import argparse
import functools
import importlib.util
import json
import math
import os
import platform
import sys
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

from linkage_micp.linkage import Linkage
from linkage_micp.progress import TaskProgress
from linkage_micp.cli import add_runner_arguments, runner_of  # noqa: F401 (the scripts import it from here)
from linkage_micp.synthesis import SynthesisResult
from linkage_micp.target import load_target
from linkage_micp.verify import verify

BENCH = Path(__file__).resolve().parent
TARGETS = BENCH / "targets"
RESULTS = BENCH / "results"

QUICK_TARGETS = ("four_bar", "ellipse", "random5_1", "teardrop")
"""The gallery targets of the ``--quick`` variants: two K = 5 curves a four-bar traces, a K = 5
random mechanism's curve and an analytic K = 6 curve."""


@dataclass(frozen=True)
class GalleryTarget:
    """One row of ``benchmarks/targets/gallery.json`` with its points (user units)."""

    name: str
    K: int
    S: int
    T: int
    source: str
    points: np.ndarray


def gallery(names: Iterable[str] | None = None) -> list[GalleryTarget]:
    """The gallery targets, in ``gallery.json`` order, restricted to ``names`` when given."""
    rows = json.loads((TARGETS / "gallery.json").read_text())
    wanted = None if names is None else list(names)
    unknown = set(wanted or ()) - {r["name"] for r in rows}
    if unknown:
        raise SystemExit(f"unknown gallery target(s) {sorted(unknown)}; see {TARGETS / 'gallery.json'}")
    out = [GalleryTarget(r["name"], int(r["K"]), int(r["S"]), int(r["T"]), r.get("source", ""),
                         load_target(TARGETS / r["file"])) for r in rows]
    return out if wanted is None else [g for g in out if g.name in wanted]


def machine() -> dict[str, Any]:
    """The machine the numbers were measured on: cores, CPU model, RAM, load, versions."""
    cpu = "unknown"
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    ram = None
    meminfo = Path("/proc/meminfo")
    if meminfo.exists():
        for line in meminfo.read_text().splitlines():
            if line.startswith("MemTotal"):
                ram = round(int(line.split()[1]) / 2**20, 1)
    return {"nproc": os.cpu_count(), "cpu": cpu, "ram_gib": ram, "python": platform.python_version(),
            "load_at_start": [round(v, 2) for v in os.getloadavg()],
            "started_utc": datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")}


def finish_machine(info: dict[str, Any]) -> dict[str, Any]:
    """``info`` with the load average at the end of the run added."""
    return {**info, "load_at_end": [round(v, 2) for v in os.getloadavg()]}


def machine_line(info: Mapping[str, Any]) -> str:
    """One markdown line naming the machine and its load (the machine is shared)."""
    end = info.get("load_at_end")
    return (f"Machine: {info['nproc']} cores ({info['cpu']}), {info['ram_gib']} GiB RAM, Python {info['python']}; "
            f"load average (1/5/15 min) {info['load_at_start']} at start"
            + (f", {end} at end" if end else "") + f"; run {info['started_utc']}.")


def score(linkage: Linkage | None, target: np.ndarray) -> dict[str, Any]:
    """Exact verdict on ``linkage`` (user units) against ``target``: rms_rel, validity, nodes."""
    if linkage is None:
        return {"rms_rel": None, "valid": False, "nodes": None, "reasons": ["no linkage returned"]}
    v = verify(linkage, target)
    rms = v.error.rms_rel
    return {"rms_rel": float(rms) if math.isfinite(rms) else None, "valid": bool(v.valid),
            "nodes": len(linkage.nodes), "reasons": list(v.reasons),
            "transmission_angle_deg": math.degrees(v.transmission_angle)}


def micp_rounds(result: SynthesisResult) -> list[dict[str, Any]]:
    """The MICP rounds of a synthesis as JSON-ready dicts (history included)."""
    out = []
    for r in result.rounds:
        d = r.to_dict()
        d["history"] = [[_finite(v) for v in h] for h in d["history"]]
        out.append(d)
    return out


def _finite(v: Any) -> Any:
    return None if isinstance(v, float) and not math.isfinite(v) else v


def timed(fn, *args, **kwargs) -> tuple[Any, float]:
    """``fn(*args, **kwargs)`` and its wall time in seconds."""
    start = time.perf_counter()
    out = fn(*args, **kwargs)
    return out, time.perf_counter() - start


def fmt(v: Any) -> str:
    """A table cell: floats in 3 significant digits (scientific when small), None as a dash."""
    if v is None:
        return "-"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        if not math.isfinite(v):
            return "inf"
        return f"{v:.2e}" if v != 0 and (abs(v) < 1e-2 or abs(v) >= 1e4) else f"{v:.3g}"
    return str(v)


def table(head: Sequence[str], rows: Iterable[Sequence[Any]]) -> list[str]:
    """Markdown table lines."""
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    lines += ["| " + " | ".join(fmt(c) for c in row) + " |" for row in rows]
    return lines


def variant(quick: bool, time_limit: float, default_time: float, targets: Sequence[str] | None) -> str:
    """Name of a run's variant: ``quick`` or ``full``, suffixed by the time limit and the targets
    when they differ from the variant's defaults (so that no run overwrites another's results)."""
    name = "quick" if quick else "full"
    if time_limit != default_time:
        name += f"_{time_limit:g}s"
    if targets:
        name += "_" + ("-".join(targets) if len(targets) <= 3 else f"{len(targets)}targets")
    return name


def option_suffix(**options: tuple[Any, Any]) -> str:
    """``_<option><value>`` for each ``option=(value, default)`` whose value is not its default, to
    append to a variant name (``variant(...) + option_suffix(seeds=(args.seeds, 5))``): a true flag
    is its name alone, a list its items joined by ``-``."""
    return "".join(_option(key, value) for key, (value, default) in options.items() if value != default)


def _option(key: str, value: Any) -> str:
    """One part of :func:`option_suffix`."""
    if value is True:
        return f"_{key}"
    if isinstance(value, (list, tuple)):
        return f"_{key}" + "-".join(map(str, value))
    return f"_{key}{value:g}" if isinstance(value, float) else f"_{key}{value}"


def tests_module(name: str) -> Any:
    """The test-suite module ``tests/<name>.py`` (e.g. the independent simulator), imported by path
    so that ``tests/`` does not go onto ``sys.path``."""
    spec = importlib.util.spec_from_file_location(f"tests_{name}", BENCH.parent / "tests" / f"{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TIMINGS = ("timed", "free")
"""Values of :func:`add_timing_argument`'s ``--timing``."""


def add_timing_argument(parser: argparse.ArgumentParser) -> None:
    """``--timing {timed,free}`` (default ``timed``), shared by the scripts that synthesize:
    ``timed``, row ``d`` of a target is due at crank angle ``2*pi*d/T`` (``shared/linkage-format.md``);
    ``free``, the rows are an ordered path and the crank angles that fit best are searched too
    (``docs/timing.md``). Scripts hand ``args.timing`` to the synthesis and name the variant with a
    ``_free`` suffix when it is not the default."""
    parser.add_argument("--timing", choices=TIMINGS, default="timed",
                        help="timed (default): row d at crank angle 2*pi*d/T; free: ordered rows, at the "
                             "crank angles that fit best (docs/timing.md)")


def command(script: str, argv: Sequence[str]) -> str:
    """The command line that produced a result, for its table."""
    return " ".join(["python", f"benchmarks/{script}", *argv])


def result_dir(stem: str) -> Path:
    """``benchmarks/results/<stem>/``, the folder of script ``stem``'s results (created)."""
    folder = RESULTS / stem
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def result_paths(stem: str, name: str) -> tuple[Path, Path]:
    """``(markdown, json)``: ``benchmarks/results/<stem>/<name>.{md,json}`` for script ``stem``
    and variant ``name``."""
    folder = result_dir(stem)
    return folder / f"{name}.md", folder / f"{name}.json"


def figure_path(stem: str, name: str, suffix: str = "") -> Path:
    """``benchmarks/results/<stem>/<name><suffix>.png``, the figure of variant ``name`` (``suffix``
    tells several figures of one variant apart, e.g. ``_pipeline``)."""
    return result_dir(stem) / f"{name}{suffix}.png"


def linkage_dir(stem: str, name: str) -> Path:
    """``benchmarks/results/<stem>/linkages/<name>/``, where variant ``name`` saves its linkages
    (``linkage-micp/1`` JSON; created)."""
    folder = result_dir(stem) / "linkages" / name
    folder.mkdir(parents=True, exist_ok=True)
    return folder


def relative(path: Path) -> str:
    """``path`` relative to ``benchmarks/``, as result files store the paths of other results."""
    return path.resolve().relative_to(BENCH).as_posix()


def render_results(stem: str, name: str, args: Any, markdown: Callable[..., list[str]]) -> None:
    """``--render``: rewrite the markdown of the stored run ``stem``/``name`` from its JSON with
    ``markdown(rows, args, machine)`` (``args`` gets the run's command and seed); no runs."""
    data = json.loads(result_paths(stem, name)[1].read_text())
    args.command, args.seed = data["command"], data["seed"]
    write_results(stem, name, markdown(data["rows"], args, data["machine"]), data)


def write_results(stem: str, name: str, markdown: list[str], data: Mapping[str, Any]) -> None:
    """Write the markdown table and the raw JSON of one run; print the markdown."""
    md, raw = result_paths(stem, name)
    text = "\n".join(markdown) + "\n"
    md.write_text(text)
    raw.write_text(json.dumps(data, indent=1, default=_json_default) + "\n")
    print(text)
    print(f"wrote {md.relative_to(BENCH.parent)} and {raw.relative_to(BENCH.parent)}")


def _json_default(v: Any) -> Any:
    if isinstance(v, np.generic):
        return v.item()
    if isinstance(v, np.ndarray):
        return v.tolist()
    raise TypeError(f"cannot write {type(v).__name__} to JSON")


def run_tasks(args: argparse.Namespace, fn: Callable[..., Any], tasks: Mapping[Any, Sequence[Any]],
              describe: Callable[[Any], str] = str) -> list[Any]:
    """``fn(*task)`` for every task (independent runs, each seeded by its arguments) through the
    runner of ``--workers``/``--scheduler``; the results in the order of ``tasks``. One progress
    line per finished run on stdout: runs done, its key and ``describe(result)``."""
    return list(iter_tasks(args, fn, tasks, describe))


def iter_tasks(args: argparse.Namespace, fn: Callable[..., Any], tasks: Mapping[Any, Sequence[Any]],
               describe: Callable[[Any], str] = str) -> Iterator[Any]:
    """:func:`run_tasks` one result at a time, in the order of ``tasks``, each as soon as it and
    every earlier one are done (for scripts that save what they measured after every run)."""
    with runner_of(args) as runner:
        print(f"{len(tasks)} runs: {runner.describe()}", flush=True)
        with TaskProgress(len(tasks), label="runs", describe=describe, stream=sys.stdout) as progress:
            for _, result in runner.map_in_order(functools.partial(_apply, fn), tasks, progress):
                yield result


def serial_only(parser: argparse.ArgumentParser, args: argparse.Namespace, why: str) -> None:
    """Stop with a one-line usage error when ``--workers`` is not 1 or ``--scheduler`` is given,
    for a script that must run serially; ``why`` says why (e.g. it times its own measurements)."""
    if args.scheduler or args.workers != 1:
        parser.error(f"this script runs serially: {why}; run it without --workers/--scheduler")


def _apply(fn: Callable[..., Any], task: Sequence[Any]) -> Any:
    """``fn(*task)``: one run (module level, so that workers can unpickle it)."""
    return fn(*task)
