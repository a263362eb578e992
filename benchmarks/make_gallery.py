"""Generate the gallery of target curves of the evaluation (paper Fig. 4 style) into benchmarks/targets/.

Run ``python benchmarks/make_gallery.py`` from the repository root; it rewrites every CSV, the
generating linkages of the ``random*`` targets and the manifest ``gallery.json``. The files are
its output and are never edited by hand. Every CSV follows ``shared/linkage-format.md``: header
``x,y``, row ``d`` due at crank angle ``2*pi*d/T``.

Three kinds of target:

- **mechanism** curves, the end-effector path of a reference linkage sampled at the ``T`` crank
  angles (exactly traceable by that mechanism);
- **analytic** curves. A smooth closed curve is sampled at equal steps of its natural periodic
  parameter (``"parameterization": "natural"``); a curve with corners or straight pieces is
  sampled at equal arc length (``"arc_length"``, :func:`linkage_micp.target.resample_arc_length`
  of a dense polyline), the timing of a constant-speed trace;
- **random** linkages (:func:`linkage_micp.references.random_linkage`) moved to an arbitrary
  scale and placement; their generating linkage is saved beside the CSV (``random4_1.json``).

It takes ``--workers``/``--scheduler`` as every benchmark does, but only ``--workers 1``: the
whole gallery takes well under a second, less than a cluster takes to start.
"""

from __future__ import annotations

import argparse
import json
from collections.abc import Callable
from pathlib import Path

import numpy as np

from linkage_micp.cli import add_runner_arguments
from linkage_micp.kinematics import crank_angles, simulate
from linkage_micp.linkage import Linkage
from linkage_micp.references import four_bar, jansen, random_linkage, watt_six_bar
from linkage_micp.target import resample_arc_length, save_target

S = 9
"""Pieces of the piecewise-linear approximations (the paper's S) recorded for every target."""

DENSE = 4000
"""Vertices of the dense polyline that arc-length resampling walks along."""


def coupler_curve(linkage: Linkage, T: int) -> np.ndarray:
    """End-effector positions at the ``T`` crank angles ``2*pi*d/T``."""
    return simulate(linkage, T).end_effector_path


def ellipse(t: np.ndarray) -> np.ndarray:
    """Ellipse with semi-axes 2 and 1, tilted by 20 degrees."""
    c, s = np.cos(np.radians(20)), np.sin(np.radians(20))
    x, y = 2.0 * np.cos(t), np.sin(t)
    return np.stack([c * x - s * y, s * x + c * y], axis=1)


def teardrop(t: np.ndarray) -> np.ndarray:
    """Teardrop ``(cos t, sin t * sin(t/2)^2)``: round at the left, a point at ``t = 0``."""
    return np.stack([np.cos(t), np.sin(t) * np.sin(t / 2.0) ** 2], axis=1)


def kidney(t: np.ndarray) -> np.ndarray:
    """Kidney (bean): ``(cos t, 0.7 sin t + 0.45 cos 2t)``, its top side dented inwards."""
    return np.stack([np.cos(t), 0.7 * np.sin(t) + 0.45 * np.cos(2.0 * t)], axis=1)


def rounded_triangle(t: np.ndarray) -> np.ndarray:
    """Rounded triangle: the hypotrochoid ``(cos t + 0.18 cos 2t, sin t - 0.18 sin 2t)``."""
    return np.stack([np.cos(t) + 0.18 * np.cos(2.0 * t), np.sin(t) - 0.18 * np.sin(2.0 * t)], axis=1)


def figure_eight(t: np.ndarray) -> np.ndarray:
    """Figure-eight-like lemniscate of Gerono ``(sin t, sin t cos t)``, widened at one lobe."""
    return np.stack([np.sin(t) * (1.0 + 0.2 * np.sin(t)), 0.8 * np.sin(t) * np.cos(t)], axis=1)


def heart(t: np.ndarray) -> np.ndarray:
    """The classic heart ``(16 sin^3 t, 13 cos t - 5 cos 2t - 2 cos 3t - cos 4t)``."""
    return np.stack([16.0 * np.sin(t) ** 3,
                     13.0 * np.cos(t) - 5.0 * np.cos(2 * t) - 2.0 * np.cos(3 * t) - np.cos(4 * t)], axis=1)


def d_shape(t: np.ndarray) -> np.ndarray:
    """A "D": the right half of a unit circle closed by its vertical diameter (two corners)."""
    arc = t[: len(t) // 2] - np.pi / 2.0  # -pi/2 .. pi/2
    bow = np.stack([np.cos(arc), np.sin(arc)], axis=1)
    y = np.linspace(1.0, -1.0, len(t) - len(arc), endpoint=False)
    return np.vstack([bow, np.stack([np.zeros_like(y), y], axis=1)])


def rounded_square(t: np.ndarray) -> np.ndarray:
    """Rounded square: the superellipse ``|x|^4 + |y|^4 = 1``."""
    c, s = np.cos(t), np.sin(t)
    return np.stack([np.sign(c) * np.abs(c) ** 0.5, np.sign(s) * np.abs(s) ** 0.5], axis=1)


def natural(curve: Callable[[np.ndarray], np.ndarray], T: int) -> np.ndarray:
    """``curve`` at ``T`` equal steps of its parameter over ``[0, 2*pi)``."""
    return curve(crank_angles(T))


def arc_length(curve: Callable[[np.ndarray], np.ndarray], T: int) -> np.ndarray:
    """``curve`` at ``T`` points equally spaced in arc length (from its point at parameter 0)."""
    return resample_arc_length(curve(crank_angles(DENSE)), T)


# name: (points, K, source, parameterization)
CURVES: dict[str, tuple[Callable[[], np.ndarray], int, str, str]] = {
    "jansen": (lambda: coupler_curve(jansen(), 16), 7, "jansen coupler", "crank"),
    "four_bar": (lambda: coupler_curve(four_bar(), 12), 5, "four-bar coupler", "crank"),
    "watt_six_bar": (lambda: coupler_curve(watt_six_bar(), 14), 7, "watt six-bar coupler", "crank"),
    "ellipse": (lambda: natural(ellipse, 12), 5, "analytic", "natural"),
    "teardrop": (lambda: natural(teardrop, 14), 6, "analytic", "natural"),
    "kidney": (lambda: natural(kidney, 16), 6, "analytic", "natural"),
    "rounded_triangle": (lambda: natural(rounded_triangle, 15), 6, "analytic", "natural"),
    "figure_eight": (lambda: natural(figure_eight, 20), 7, "analytic", "natural"),
    "heart": (lambda: natural(heart, 20), 7, "analytic", "natural"),
    "d_shape": (lambda: arc_length(d_shape, 16), 6, "analytic", "arc_length"),
    "rounded_square": (lambda: arc_length(rounded_square, 16), 7, "analytic", "arc_length"),
}

# name: (nodes, seed, scale, offset, T)
RANDOM: dict[str, tuple[int, int, float, tuple[float, float], int]] = {
    "random4_1": (4, 41, 37.5, (120.0, -40.0), 12),
    "random4_2": (4, 42, 0.08, (-0.3, 1.7), 16),
    "random5_1": (5, 51, 12.0, (5.0, 60.0), 14),
    "random6_1": (6, 61, 250.0, (-900.0, 310.0), 18),
}


def write_gallery(out: Path) -> list[dict[str, object]]:
    """Write every target CSV (and random generating linkage) to ``out``; return the manifest."""
    out.mkdir(parents=True, exist_ok=True)
    manifest: list[dict[str, object]] = []
    for name, (make, K, source, parameterization) in CURVES.items():
        points = make()
        save_target(out / f"{name}.csv", points)
        manifest.append({"name": name, "file": f"{name}.csv", "K": K, "S": S, "T": len(points),
                         "source": source, "parameterization": parameterization})
    for name, (nodes, seed, scale, offset, T) in RANDOM.items():
        linkage = random_linkage(nodes, np.random.default_rng(seed), min_sin=0.2).transformed(scale, offset)
        linkage.save(out / f"{name}.json")
        save_target(out / f"{name}.csv", coupler_curve(linkage, T))
        manifest.append({"name": name, "file": f"{name}.csv", "K": max(5, nodes), "S": S, "T": T,
                         "source": f"random {nodes}-node linkage", "parameterization": "crank",
                         "linkage": f"{name}.json", "nodes": nodes})
    (out / "gallery.json").write_text(json.dumps(manifest, indent=2) + "\n")
    return manifest


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path(__file__).parent / "targets")
    add_runner_arguments(parser, default=1)
    args = parser.parse_args()
    from _common import serial_only  # here: the tests import this module without benchmarks/ on the path

    serial_only(parser, args, "the whole gallery takes well under a second, less than a cluster takes to start")
    for entry in write_gallery(args.out):
        print(f"{entry['name']:18s} K={entry['K']} T={entry['T']:2d}  {entry['source']}")


if __name__ == "__main__":
    main()
