"""Targets without timing (issue #14, ``docs/timing.md``): free timing against prescribed timing,
and digitized curves that no small linkage traces exactly.

Two parts, each at a wall-time budget per synthesis (``--time``):

- **gallery**: on every gallery target (``targets/gallery.json``), :func:`~linkage_micp.synthesis.synthesize`
  with ``timing="timed"`` and with ``timing="free"`` at equal wall time (``max_nodes=K``,
  ``pieces=S``). Free timing contains the timed problem (the equal crank steps are one ordered
  assignment), so its ``rms_rel`` at the matched angles must be at most the timed ``rms_rel``;
  rows where it is not are flagged. The timed answer scored at its own matched angles is shown
  too: how much of the gain comes from re-timing alone.
- **digitized**: the curves of ``targets/digitized/`` (written by ``--make-targets``,
  :func:`make_targets`: a figure-eight, a limaçon with an inner loop, a trefoil, a foot path with
  a flat stance and a hand-drawn blob, 60 to 450 unevenly spaced noisy points) with free timing
  by K. The synthesis resamples each drawing to its samples
  (:func:`~linkage_micp.timing.untimed_samples`); the table gives ``rms_rel`` at the matched
  angles over those samples, and the Chamfer and Hausdorff distances between the traced path and
  the whole drawing (:func:`~linkage_micp.timing.match_timing` of the drawing), with a picture
  grid drawn by :func:`~linkage_micp.plotting.draw_linkage` under free timing.

Usage::

    python benchmarks/untimed.py --make-targets   # (re)write targets/digitized/*.csv, deterministic
    python benchmarks/untimed.py --quick          # 4 gallery targets x 2 timings, 5 curves x K 4, 6; 15 s each
    python benchmarks/untimed.py                  # 15 gallery targets x 2, 5 curves x K 3..6; 60 s each
    python benchmarks/untimed.py --part digitized --workers 2

Writes ``benchmarks/results/untimed/<variant>.{md,json,png}`` (variants as in ``_common.variant``,
with ``_gallery`` or ``_digitized`` when one part runs alone, then ``--curves``, ``--ks`` and
``--seed`` when given) and the linkages to
``results/untimed/linkages/<variant>/``.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np

from _common import (QUICK_TARGETS, TARGETS, add_runner_arguments, command, figure_path, finish_machine, fmt,
                     gallery, linkage_dir, machine, machine_line, option_suffix, relative, run_tasks, table, variant,
                     write_results)
from linkage_micp.linkage import Linkage
from linkage_micp.synthesis import synthesize
from linkage_micp.target import load_target, save_target
from linkage_micp.timing import match_timing

STEM = "untimed"
DIGITIZED = TARGETS / "digitized"
TIE = 1e-3
"""Relative tolerance of the gallery comparison: free is flagged when its rms_rel exceeds the timed
one by more than this fraction (and both are above :data:`EXACT`)."""
EXACT = 1e-9
"""rms_rel below which two answers are both exact (a tie whatever their ratio)."""
QUICK_KS = (4, 6)
FULL_KS = (3, 4, 5, 6)


# -- the digitized curves -------------------------------------------------------------------------
def _figure_eight(u: np.ndarray) -> np.ndarray:
    """Lemniscate of Gerono: crosses itself once, at its centre."""
    return np.column_stack([np.sin(u), np.sin(u) * np.cos(u)])


def _limacon(u: np.ndarray) -> np.ndarray:
    """Limaçon ``r = 0.45 + cos(u)``: a large loop with a small loop inside it."""
    r = 0.45 + np.cos(u)
    return np.column_stack([r * np.cos(u), r * np.sin(u)])


def _trefoil(u: np.ndarray) -> np.ndarray:
    """The trefoil knot's plane projection: three lobes, three crossings."""
    return np.column_stack([np.sin(u) + 2 * np.sin(2 * u), np.cos(u) - 2 * np.cos(2 * u)])


def _foot_path(u: np.ndarray) -> np.ndarray:
    """A walking foot's path: a flat stance (the first 40 % of the cycle, straight) and a raised
    swing back (half an ellipse), joined with rounded corners."""
    stance = 0.4
    s = u / (2 * np.pi)
    x = np.where(s < stance, 1 - 2 * s / stance, -np.cos(np.pi * (s - stance) / (1 - stance)))
    swing = np.sin(np.pi * np.clip((s - stance) / (1 - stance), 0, 1))
    return np.column_stack([x, 0.45 * swing ** 1.3])


def _blob(u: np.ndarray) -> np.ndarray:
    """A hand-drawn blob: a circle whose radius wobbles with three low harmonics."""
    r = 1 + 0.18 * np.cos(2 * u + 0.4) + 0.12 * np.sin(3 * u + 1.1) + 0.07 * np.cos(5 * u + 2.0)
    return np.column_stack([r * np.cos(u), r * np.sin(u)])


CURVES = {
    # name: (shape, points, scale, centre, speed wobble, seed)
    "figure_eight": (_figure_eight, 180, 40.0, (120.0, 35.0), 0.6, 1),
    "limacon": (_limacon, 260, 25.0, (-60.0, 210.0), 0.5, 2),
    "trefoil": (_trefoil, 450, 12.0, (300.0, -80.0), 0.4, 3),
    "foot_path": (_foot_path, 120, 60.0, (15.0, -140.0), 0.7, 4),
    "blob": (_blob, 60, 30.0, (-250.0, -20.0), 0.5, 5),
}
"""The digitized curves: points (50 to 450), user units (scale, centre), how unevenly the pen moves
(the speed along the curve varies by up to this fraction) and the seed of the speed and the noise."""


def digitize(name: str) -> np.ndarray:
    """Curve ``name`` of :data:`CURVES` as a person digitizes it: ``points`` ordered points, the
    pen's speed varying along the curve (a seeded random warp of the parameter), small noise
    (0.4 % of the size), in user units. Deterministic."""
    shape, count, scale, centre, wobble, seed = CURVES[name]
    rng = np.random.default_rng(seed)
    s = np.arange(count) / count
    phases = rng.uniform(0, 2 * np.pi, 3)
    warp = sum(np.sin(2 * np.pi * k * s + p) / (2 * np.pi * k) for k, p in zip((1, 2, 3), phases))
    u = 2 * np.pi * (s + wobble * warp / 3)      # d/ds of the warp stays within (-1, 1): monotone
    points = shape(u)
    points = points / np.max(np.ptp(points, axis=0))
    points = points + rng.normal(0.0, 0.004, points.shape)
    return scale * points + np.asarray(centre)


def make_targets(folder: Path = DIGITIZED) -> list[Path]:
    """Write every curve of :data:`CURVES` as a target CSV (``shared/linkage-format.md``)."""
    folder.mkdir(parents=True, exist_ok=True)
    return [save_target(folder / f"{name}.csv", np.round(digitize(name), 4)) for name in CURVES]


# -- runs -----------------------------------------------------------------------------------------
def _solve(name: str, points: np.ndarray, K: int, budget: float, seed: int, timing: str, save: Path,
           S: int | None = None) -> dict[str, Any]:
    """One synthesis of ``points``; its answer saved to ``save`` and scored by the synthesis's own
    :func:`~linkage_micp.verify.verify` verdict (timed: every row; free: the samples it used, at
    their matched angles)."""
    extra = {} if S is None else {"pieces": S}
    row: dict[str, Any] = {"target": name, "K": K, "timing": timing, "rows": len(points), "linkage": None,
                           "rms_rel": None, "valid": False, "nodes": None, "error": None}
    started = time.perf_counter()
    try:
        result = synthesize(points, max_nodes=K, time_limit=budget, seed=seed, timing=timing, **extra)
    except Exception as error:  # a failed run is a row of the table (the error named), not the end of the batch
        row.update(wall=time.perf_counter() - started, samples=None, error=f"{type(error).__name__}: {error}")
        return row
    row.update(wall=time.perf_counter() - started, samples=len(result.samples))
    if result.linkage is None:
        return row
    v = result.verification
    row.update(linkage=relative(result.linkage.save(save)), rms_rel=_num(v.error.rms_rel), valid=bool(v.valid),
               nodes=len(result.linkage.nodes), reasons=list(v.reasons))
    return row


def _num(v: float) -> float | None:
    return float(v) if math.isfinite(v) else None


def gallery_pair(name: str, points: np.ndarray, K: int, S: int, budget: float, seed: int, folder: Path) -> dict:
    """Timed and free timing on one gallery target at equal wall time, and the timed answer
    re-scored at its matched angles."""
    runs = {t: _solve(name, points, K, budget, seed, t, folder / f"{name}_{t}.json", S) for t in ("timed", "free")}
    timed_run, free_run = runs["timed"], runs["free"]
    retimed = None
    if timed_run["linkage"] is not None:
        retimed = _num(match_timing(Linkage.load(folder / f"{name}_timed.json"), points).rms_rel)
    return {"target": name, "K": K, "S": S, "T": len(points), "timed": timed_run, "free": free_run,
            "timed_retimed": retimed, "free_worse": _worse(free_run["rms_rel"], timed_run["rms_rel"])}


def _worse(free: float | None, timed_rms: float | None) -> bool:
    """True when free timing did worse than timed (beyond :data:`TIE`), or found nothing when timed did."""
    if free is None:
        return timed_rms is not None
    if timed_rms is None or max(free, timed_rms) < EXACT:
        return False
    return free > timed_rms * (1 + TIE)


def digitized_run(name: str, points: np.ndarray, K: int, budget: float, seed: int, folder: Path) -> dict:
    """Free timing on one digitized curve with at most ``K`` nodes; the shape distances to the
    whole drawing."""
    row = _solve(name, points, K, budget, seed, "free", folder / f"{name}_K{K}.json")
    if row["linkage"] is not None:
        whole = match_timing(Linkage.load(folder / f"{name}_K{K}.json"), points)
        row.update(drawing_rms_rel=_num(whole.rms_rel), chamfer=whole.chamfer, hausdorff=whole.hausdorff,
                   order_holds=whole.order_holds)
    return row


def progress_line(row: dict) -> str:
    """One finished run on one line."""
    if "free_worse" in row:
        return (f"timed {fmt(row['timed']['rms_rel'])} free {fmt(row['free']['rms_rel'])}"
                + (" FREE WORSE" if row["free_worse"] else ""))
    return (f"K {row['K']} rms_rel {fmt(row['rms_rel'])} chamfer {fmt(row.get('chamfer'))} {row['wall']:.0f} s"
            + (f" ERROR {row['error']}" if row["error"] else ""))


# -- tables and pictures ----------------------------------------------------------------------------
def gallery_markdown(rows: list[dict], budget: float) -> list[str]:
    """The timed-against-free table."""
    lines = [f"## Free against prescribed timing on the gallery ({budget:g} s each)", "",
             "rms_rel of the verified answer: timed at the crank angles 2*pi*d/T, free at its matched "
             "angles (`verify(..., timing='free')`); 'timed, re-timed' is the timed answer scored at its "
             "own matched angles. Free contains the timed problem, so it should never be worse.", ""]
    body = [[r["target"], r["K"], r["T"], _cell(r["timed"]), r["timed_retimed"], _cell(r["free"]),
             r["timed"]["wall"], r["free"]["wall"], "**FREE WORSE**" if r["free_worse"] else "ok"] for r in rows]
    lines += table(["target", "K", "T", "timed", "timed, re-timed", "free", "timed (s)", "free (s)", "free <= timed"],
                   body)
    lines += _errors([run for r in rows for run in (r["timed"], r["free"])])
    worse = [r["target"] for r in rows if r["free_worse"]]
    lines += ["", f"Free timing at least as good (within a relative {TIE:g}, or both below {EXACT:g}): "
              f"{len(rows) - len(worse)} of {len(rows)} targets"
              + (f"; worse on {', '.join(worse)}." if worse else ".")]
    return lines


def _cell(run: dict) -> str:
    """rms_rel [nodes] of one run, INVALID or none when so."""
    if run["error"]:
        return "ERROR"
    if run["linkage"] is None:
        return "none"
    return f"{fmt(run['rms_rel'])} [{run['nodes']}]" + ("" if run["valid"] else " INVALID")


def digitized_markdown(rows: list[dict], budget: float, picture: Path | None) -> list[str]:
    """The by-K table of the digitized curves."""
    lines = [f"## Digitized curves by K, free timing ({budget:g} s each)", "",
             "rms_rel at the matched angles over the samples the synthesis used (the drawing resampled "
             "by arc length); on the whole drawing: rms_rel at its matched angles, and the Chamfer and "
             "Hausdorff distances between the traced path and the drawing's polygon, over the larger side "
             "of the drawing's box. 'order' says whether every point is matched as near as any point of "
             "the path (the curve traced in order).", ""]
    body = [[r["target"], r["rows"], r["samples"], r["K"], r["nodes"], r["rms_rel"], r.get("drawing_rms_rel"),
             r.get("chamfer"), r.get("hausdorff"), r.get("order_holds"), _verdict(r), r["wall"]] for r in rows]
    lines += table(["curve", "points", "samples", "K", "nodes", "rms_rel (samples)", "rms_rel (drawing)",
                    "chamfer", "hausdorff", "order", "valid", "time (s)"], body)
    lines += _errors(rows)
    if picture is not None:
        lines += ["", f"![digitized curves by K]({picture.name})"]
    return lines


def _verdict(run: dict) -> str | bool:
    """valid (yes / no), none (no linkage) or ERROR (the synthesis raised)."""
    return "ERROR" if run["error"] else run["valid"] if run["linkage"] else "none"


def _errors(runs: list[dict]) -> list[str]:
    """The runs whose synthesis raised, with the error (none: no lines)."""
    failed = [f"- {r['target']}, K = {r['K']}, {r['timing']}: `{r['error']}`" for r in runs if r["error"]]
    return ["", f"**{len(failed)} run(s) raised** (the synthesis, not this script):", "", *failed] if failed else []


def picture_grid(rows: list[dict], out: Path) -> Path:
    """One panel per curve (rows) and K (columns), each the answer under free timing: the drawing,
    the samples and the end effector where it meets each."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from _common import BENCH
    from linkage_micp.plotting import draw_linkage
    from linkage_micp.timing import untimed_samples

    curves = list(dict.fromkeys(r["target"] for r in rows))
    ks = sorted({r["K"] for r in rows})
    fig = Figure(figsize=(3.4 * len(ks), 3.6 * len(curves)), layout="constrained")
    FigureCanvasAgg(fig)
    axes = fig.subplots(len(curves), len(ks), squeeze=False)
    for r in rows:
        ax = axes[curves.index(r["target"]), ks.index(r["K"])]
        drawing = load_target(DIGITIZED / f"{r['target']}.csv")
        head = f"{r['target']}, K = {r['K']}"
        if r["linkage"] is None:
            ax.plot(*drawing.T, color="tab:red")
            ax.set_aspect("equal")
            ax.set_title(f"{head}: {'ERROR' if r['error'] else 'none'}", fontsize=8)
            continue
        draw_linkage(Linkage.load(BENCH / r["linkage"]), ax=ax, target=untimed_samples(drawing), drawing=drawing,
                     timing="free", labels=False,
                     title=f"{head}: {r['nodes']} nodes\nrms_rel {fmt(r['rms_rel'])}, chamfer {fmt(r.get('chamfer'))}")
        ax.title.set_fontsize(8)
        if ax.get_legend() is not None:
            ax.get_legend().remove()
    fig.savefig(out, dpi=80)
    return out


# -- the script -------------------------------------------------------------------------------------
def _arguments() -> argparse.Namespace:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--make-targets", action="store_true", help="write targets/digitized/*.csv and stop")
    ap.add_argument("--quick", action="store_true",
                    help=f"gallery {', '.join(QUICK_TARGETS)}; K {', '.join(map(str, QUICK_KS))}; 15 s each")
    ap.add_argument("--time", type=float, help="seconds per synthesis (default 15 quick, 60 full)")
    ap.add_argument("--targets", nargs="+", help="gallery names (default: quick set or all)")
    ap.add_argument("--curves", nargs="+", choices=sorted(CURVES), help="digitized curves (default all)")
    ap.add_argument("--ks", nargs="+", type=int, help="K of the digitized runs (default 4 6 quick, 3..6 full)")
    ap.add_argument("--part", choices=("both", "gallery", "digitized"), default="both")
    ap.add_argument("--seed", type=int, default=0)
    add_runner_arguments(ap, default=1)   # serial unless asked
    return ap.parse_args()


def main() -> None:
    args = _arguments()
    if args.make_targets:
        for path in make_targets():
            print(f"wrote {path.relative_to(TARGETS.parent.parent)} ({len(load_target(path))} points)")
        return
    default_time = 15.0 if args.quick else 60.0
    budget = args.time or default_time
    name = (variant(args.quick, budget, default_time, args.targets) + ("" if args.part == "both" else f"_{args.part}")
            + option_suffix(curves=(args.curves, None), ks=(args.ks, None), seed=(args.seed, 0)))
    folder = linkage_dir(STEM, name)
    info = machine()
    lines = [f"# Targets without timing ({'quick' if args.quick else 'full'}, seed {args.seed})", "",
             machine_line(info), "", f"Command: `{command('untimed.py', sys.argv[1:])}`", ""]
    data: dict[str, Any] = {"command": command("untimed.py", sys.argv[1:]), "variant": name, "time": budget,
                            "seed": args.seed}
    if args.part in ("both", "gallery"):
        tasks = {g.name: (g.name, g.points, g.K, g.S, budget, args.seed, folder)
                 for g in gallery(args.targets or (QUICK_TARGETS if args.quick else None))}
        data["gallery"] = run_tasks(args, gallery_pair, tasks, describe=progress_line)
        lines += gallery_markdown(data["gallery"], budget) + [""]
    if args.part in ("both", "digitized"):
        ks = args.ks or (QUICK_KS if args.quick else FULL_KS)
        tasks = {f"{c}_K{k}": (c, load_target(DIGITIZED / f"{c}.csv"), k, budget, args.seed, folder)
                 for c in args.curves or CURVES for k in ks}
        data["digitized"] = run_tasks(args, digitized_run, tasks, describe=progress_line)
        picture = picture_grid(data["digitized"], figure_path(STEM, name))
        lines += digitized_markdown(data["digitized"], budget, picture)
    data["machine"] = info = finish_machine(info)
    lines[2] = machine_line(info)
    write_results(STEM, name, lines, data)


if __name__ == "__main__":
    main()
