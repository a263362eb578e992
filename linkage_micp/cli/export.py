"""Subcommands that write a drawing or page of a linkage: ``export`` (DXF, SVG), ``view`` (HTML)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path

from ..errors import OptionsError
from ..linkage import Linkage
from ..target import load_target
from .common import add_linkage, subcommand

# -- export ------------------------------------------------------------------------------------
def _export_arguments(parser: argparse.ArgumentParser) -> None:
    """``export LINKAGE.json [--format dxf|svg] [--angle DEG] [--rod-width W] --out FILE``."""
    add_linkage(parser)
    parser.add_argument("--format", choices=("dxf", "svg"), help="drawing format (default: from the --out suffix)")
    parser.add_argument("--angle", type=float, default=0.0, metavar="DEG", help="crank angle of the pose, degrees (default 0)")
    parser.add_argument("--rod-width", type=float, metavar="W",
                        help="width of the slotted links, in the linkage's units (default a quarter of the shortest link)")
    parser.add_argument("--out", type=Path, required=True, metavar="FILE", help="drawing to write (.dxf or .svg)")


@subcommand("export", "CAD drawing (DXF or SVG) of a linkage at one crank angle", _export_arguments)
def _export(args: argparse.Namespace) -> int:
    """Write :func:`linkage_micp.cad.export_dxf` or :func:`~linkage_micp.cad.export_svg`'s drawing."""
    from ..cad import export_dxf, export_svg

    kind = args.format or args.out.suffix.lower().lstrip(".")
    if kind not in ("dxf", "svg"):
        raise OptionsError(f"cannot tell the drawing format from {str(args.out)!r}; "
                           "give --format dxf or --format svg")
    write = export_dxf if kind == "dxf" else export_svg
    write(Linkage.load(args.linkage), args.out, math.radians(args.angle), args.rod_width)
    print(f"wrote {args.out} ({kind}, crank angle {args.angle:g} deg)")
    return 0


# -- view --------------------------------------------------------------------------------------
def _view_arguments(parser: argparse.ArgumentParser) -> None:
    """``view LINKAGE.json [TARGET.csv] --out VIEW.html``."""
    add_linkage(parser)
    parser.add_argument("target", type=Path, nargs="?", metavar="TARGET.csv", help="optional target curve")
    parser.add_argument("--out", type=Path, required=True, metavar="VIEW.html", help="HTML page to write")


@subcommand("view", "self-contained HTML page: the linkage animated, a crank-angle slider, its rods", _view_arguments)
def _view(args: argparse.Namespace) -> int:
    """Write :func:`linkage_micp.viewer.write_viewer`'s page."""
    from ..viewer import write_viewer

    target = load_target(args.target) if args.target is not None else None
    write_viewer(Linkage.load(args.linkage), args.out, target=target, title=args.linkage.name)
    print(f"wrote {args.out}")
    return 0
