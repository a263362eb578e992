"""A picture grid of the gallery results (the paper's Fig. 4): target points against the traced path.

Reads ``benchmarks/results/compare_methods/<variant>.json`` (run ``compare_methods.py`` first)
and the linkages it saved under ``benchmarks/results/compare_methods/linkages/<variant>/``; draws two panels per
target with :func:`linkage_micp.plotting.draw_linkage`: the whole mechanism at crank angle 0 with
its end-effector path, and below it the same drawing zoomed on the target (target samples joined to
where the end effector is at each sample's time), titled with the exact rms_rel of the comparison.
No solver is run.

Usage::

    python benchmarks/gallery_grid.py --quick             # from compare_methods/quick.json
    python benchmarks/gallery_grid.py                     # from compare_methods/full.json
    python benchmarks/gallery_grid.py --variant full_20s  # from compare_methods/full_20s.json
    python benchmarks/gallery_grid.py --method SA         # another method's answers

Writes ``benchmarks/results/gallery_grid/<variant>[_<method>].png``. ``--workers``/``--scheduler``
are accepted as by every benchmark, but only ``--workers 1``: the script runs nothing, it draws
one figure in this process.
"""

from __future__ import annotations

import argparse
import json
import math

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from _common import BENCH, add_runner_arguments, figure_path, fmt, gallery, result_paths, serial_only  # noqa: E402
from linkage_micp.linkage import Linkage  # noqa: E402
from linkage_micp.plotting import draw_linkage  # noqa: E402

COLUMNS = 5
ZOOM_MARGIN = 0.15
"""Margin of the zoomed panel around the target's bounding box, as a fraction of its larger side."""


def zoom(ax, points) -> None:
    """Limit ``ax`` to the bounding box of ``points`` plus a margin, keeping equal aspect."""
    low, high = points.min(axis=0), points.max(axis=0)
    centre, half = (low + high) / 2, (1 + 2 * ZOOM_MARGIN) * max(high - low) / 2
    ax.set_xlim(centre[0] - half, centre[0] + half)
    ax.set_ylim(centre[1] - half, centre[1] + half)


def panel_pair(top, bottom, row: dict, res: dict, points) -> None:
    """The mechanism (top) and the zoom on the target (bottom) of one gallery answer."""
    head = f"{row['target']} (K={row['K']}, T={row['T']})"
    if res["linkage"] is None:
        for ax in (top, bottom):
            ax.scatter(*points.T, s=12, color="tab:red")
            ax.set_aspect("equal")
        top.set_title(f"{head}\nno answer", fontsize=9)
        return
    linkage = Linkage.load(BENCH / res["linkage"])
    verdict = "" if res["valid"] else " INVALID"
    draw_linkage(linkage, ax=top, target=points, labels=False,
                 title=f"{head}\n{res['nodes']} nodes, rms_rel {fmt(res['rms_rel'])}{verdict}")
    draw_linkage(linkage, ax=bottom, target=points, labels=False, title="zoom on the target")
    zoom(bottom, points)
    for ax in (top, bottom):
        if ax.get_legend() is not None:
            ax.get_legend().remove()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="read the quick comparison")
    ap.add_argument("--variant", help="the compare_methods variant to read (default quick or full)")
    ap.add_argument("--method", default="pipeline", help="pipeline, incumbent, SA or DE")
    add_runner_arguments(ap, default=1)
    args = ap.parse_args()
    serial_only(ap, args, "it runs no solver, it draws one figure from compare_methods' results")
    name = args.variant or ("quick" if args.quick else "full")
    _, raw = result_paths("compare_methods", name)
    if not raw.exists():
        raise SystemExit(f"{raw} not found: run `python benchmarks/compare_methods.py"
                         f"{' --quick' if args.quick else ''}` first")
    data = json.loads(raw.read_text())
    rows = data["rows"]
    points = {g.name: g.points for g in gallery([r["target"] for r in rows])}
    cols = min(COLUMNS, len(rows))
    bands = math.ceil(len(rows) / cols)
    fig, axes = plt.subplots(2 * bands, cols, figsize=(3.6 * cols, 7.0 * bands), squeeze=False)
    for i, row in enumerate(rows):
        band, col = divmod(i, cols)
        panel_pair(axes[2 * band, col], axes[2 * band + 1, col], row, row[args.method], points[row["target"]])
    for i in range(len(rows), bands * cols):
        band, col = divmod(i, cols)
        axes[2 * band, col].axis("off")
        axes[2 * band + 1, col].axis("off")
    machine = data["machine"]
    fig.suptitle(f"{args.method} answers at {data['time_per_method']:g} s per target "
                 f"({machine['nproc']} cores, load {machine['load_at_start']}): target samples vs traced path",
                 fontsize=11)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.3 / fig.get_figheight()))  # room for the suptitle
    out = figure_path("gallery_grid", name, "" if args.method == "pipeline" else f"_{args.method}")
    fig.savefig(out, dpi=100)
    plt.close(fig)
    print(f"wrote {out.relative_to(BENCH.parent)}")


if __name__ == "__main__":
    main()
