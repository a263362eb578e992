"""Subcommands on one linkage file and a target: ``simulate``, ``check``, ``plot``, ``animate``."""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import TextIO

import numpy as np

from ..kinematics import Simulation, simulate, trajectory_error
from ..linkage import Linkage
from ..outputs import atomic_path
from ..target import load_target
from .common import (PROG, add_linkage, add_timing, closed_path, figure_path, gif_path, integer, number, subcommand,
                     writable_file)

def _warn_if_locked(sim: Simulation) -> None:
    """Report on stderr where a simulated linkage fails to assemble."""
    if sim.failure is not None:
        f = sim.failure
        print(f"{PROG}: warning: the linkage locks at t = {f.angle:.6g} rad "
              f"({math.degrees(f.angle):.2f} deg, step {f.angle_index}): node {f.node!r} does not assemble; "
              "positions are nan where the linkage is not assembled", file=sys.stderr)


def _write_csv(out: TextIO, header: Sequence[str], rows: np.ndarray) -> None:
    """CSV with a header line; each float as its ``repr`` (exact round trip), ``nan`` where not assembled."""
    out.write(",".join(header) + "\n")
    out.writelines(",".join(map(repr, row)) + "\n" for row in rows.tolist())


# -- simulate ----------------------------------------------------------------------------------
def _simulate_arguments(parser: argparse.ArgumentParser) -> None:
    """``simulate LINKAGE.json [--steps N] [--out PATH.csv]``."""
    add_linkage(parser)
    parser.add_argument("--steps", type=integer(1), default=360, metavar="N",
                        help="crank angles t = 2*pi*k/N over one cycle (default 360)")
    parser.add_argument("--out", type=Path, metavar="PATH.csv",
                        help="write t and every node's x, y; without it the end-effector path is "
                             "printed as an x,y target CSV")


@subcommand("simulate", "positions over one crank cycle as CSV", _simulate_arguments)
def _simulate(args: argparse.Namespace) -> int:
    """Every node's CSV to ``--out``, or the end-effector path as a target CSV on stdout."""
    if args.out is not None:
        writable_file(args.out)
    linkage = Linkage.load(args.linkage)
    sim = simulate(linkage, args.steps)
    _warn_if_locked(sim)
    if args.out is None:
        _write_csv(sys.stdout, ("x", "y"), sim.end_effector_path)
        return 0
    header = ["t"] + [f"{node_id}_{axis}" for node_id in linkage.ids for axis in ("x", "y")]
    rows = np.column_stack([sim.angles, sim.positions.reshape(len(sim.angles), -1)])
    with atomic_path(args.out) as tmp, open(tmp, "w", newline="") as out:
        _write_csv(out, header, rows)
    print(f"wrote {args.out} ({len(rows)} crank angles x {len(linkage.ids)} nodes)")
    return 0


# -- check -------------------------------------------------------------------------------------
def _check_arguments(parser: argparse.ArgumentParser) -> None:
    """``check LINKAGE.json TARGET.csv [--timing timed|free] [--open]``."""
    add_linkage(parser)
    parser.add_argument("target", type=Path, metavar="TARGET.csv", help="target curve (header x,y)")
    add_timing(parser)


@subcommand("check", "trajectory error of a linkage against a target, as JSON (exit 3 if it locks)",
            _check_arguments)
def _check(args: argparse.Namespace) -> int:
    """Print :meth:`TrajectoryError.to_dict` (``assembles``, ``rms_rel``, ``sum_sq``, ...) as JSON;
    with ``--timing free``, :meth:`~linkage_micp.timing.MatchedTiming.to_dict` (matched angles,
    ``order_holds``, ``chamfer``, ``hausdorff`` besides). Exit 3 (with a line on stderr) when the
    linkage does not assemble over the whole cycle."""
    from ..timing import match_timing, ordered_target

    closed = closed_path(args)
    linkage, target = Linkage.load(args.linkage), load_target(args.target)
    if args.timing == "timed":
        report = trajectory_error(linkage, target).to_dict()
    else:
        ordered_target(target, closed=closed)
        report = match_timing(linkage, target, closed=closed).to_dict()
    print(json.dumps(report, indent=2))
    if not report["assembles"]:
        failure = report["failure"] or {}
        print(f"{PROG}: error: the linkage does not assemble: node {failure.get('node')!r} at "
              f"t = {failure.get('angle', math.nan):.6g} rad (exit 3)", file=sys.stderr)
        return 3
    return 0


# -- plot --------------------------------------------------------------------------------------
def _plot_arguments(parser: argparse.ArgumentParser) -> None:
    """``plot LINKAGE.json [TARGET.csv] --out FIG.png [--t ANGLE] [--title TEXT]``."""
    add_linkage(parser)
    parser.add_argument("target", type=Path, nargs="?", metavar="TARGET.csv", help="optional target curve")
    parser.add_argument("--out", type=figure_path, required=True, metavar="FIG.png",
                        help="figure file; its extension picks the format (png, svg, pdf, ...)")
    parser.add_argument("--t", type=number(), default=0.0, metavar="ANGLE", help="crank angle of the pose (radians)")
    parser.add_argument("--title", help="figure title (default: the linkage file name and rms_rel)")


@subcommand("plot", "draw a linkage, its path and an optional target", _plot_arguments)
def _plot(args: argparse.Namespace) -> int:
    """Save :func:`linkage_micp.plotting.save_figure`'s figure; with a target, its ``rms_rel`` is in the title."""
    from ..plotting import save_figure

    writable_file(args.out)
    linkage = Linkage.load(args.linkage)
    title = args.title or args.linkage.name
    target = None
    if args.target is not None:
        target = load_target(args.target)
        rms_rel = trajectory_error(linkage, target).rms_rel
        title += f"  (rms_rel = {rms_rel:.3g})" if math.isfinite(rms_rel) else ""
    with atomic_path(args.out) as tmp:
        save_figure(linkage, tmp, target=target, title=title, t=args.t)
    print(f"wrote {args.out}")
    return 0


# -- animate -----------------------------------------------------------------------------------
def _animate_arguments(parser: argparse.ArgumentParser) -> None:
    """``animate LINKAGE.json --out ANIM.gif [--frames N] [--fps N] [--target T.csv] [--title TEXT]``."""
    add_linkage(parser)
    parser.add_argument("--out", type=gif_path, required=True, metavar="ANIM.gif", help="animated GIF to write")
    parser.add_argument("--frames", type=integer(1), default=72, metavar="N", help="frames per cycle (default 72)")
    parser.add_argument("--fps", type=integer(1), default=24, metavar="N", help="frames per second (default 24)")
    parser.add_argument("--target", type=Path, metavar="T.csv", help="optional target curve")
    parser.add_argument("--title", help="title (default: the linkage file name)")


@subcommand("animate", "animated GIF of one crank cycle", _animate_arguments)
def _animate(args: argparse.Namespace) -> int:
    """Write :func:`linkage_micp.plotting.animate`'s GIF."""
    from ..plotting import animate

    writable_file(args.out)
    linkage = Linkage.load(args.linkage)
    target = load_target(args.target) if args.target is not None else None
    with atomic_path(args.out) as tmp:
        animate(linkage, tmp, frames=args.frames, fps=args.fps, target=target, title=args.title or args.linkage.name)
    print(f"wrote {args.out} ({args.frames} frames)")
    return 0
