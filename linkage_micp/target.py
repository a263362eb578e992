"""Target curves: the CSV format, arc-length resampling and similarity normalization.

A target is an array ``(T, 2)``; row ``d`` is where the end effector should be at crank angle
``t_d = 2*pi*d/T`` and the curve is closed (``shared/linkage-format.md``, *Target curve: CSV*).
The MICP works in normalized units: the target's bounding box centred at the origin with its
larger side equal to 1 (docs/architecture.md), so an RMS error in normalized units is the format's
relative error ``rms_rel``. :class:`Normalization` records the similarity and maps points and
whole linkages both ways.
"""

from __future__ import annotations

import csv
import io
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from .errors import OptionsError, TargetCurveError
from .linkage import Linkage
from .outputs import atomic_path, read_input

__all__ = [
    "MIN_ROWS",
    "MAX_SAMPLES",
    "HEADER",
    "check_target",
    "read_target",
    "load_target",
    "save_target",
    "resample_arc_length",
    "timed_samples",
    "written_precision",
    "exact_tolerance",
    "Normalization",
    "normalize",
]

MIN_ROWS = 4
"""Fewest samples of a target curve (every engine: :func:`check_target` is the one check)."""

MAX_SAMPLES = 24
"""Most samples the fits and the MICP use by default: a timed target with more rows is reduced
to every k-th row (:func:`timed_samples`). The MICP grows with K * T (at (K, T) = (6, 20) it has
thousands of binaries) and the fits gain little from more samples than the curve has features."""

HEADER = ("x", "y")


def check_target(points: ArrayLike, min_rows: int = MIN_ROWS) -> np.ndarray:
    """``points`` as a float array ``(T, 2)``, or a TargetCurveError naming the bad row.

    The one target check of the library: the MICP (:func:`linkage_micp.model.build_model`), the
    incumbent engine, the anchor bounds, refinement, the baseline and synthesis all call it.
    Rejects the wrong shape, fewer than ``min_rows`` rows (:data:`MIN_ROWS`; a larger or smaller
    ``min_rows`` only for point lists that are no target, e.g. a region's polygon), non-finite
    values and a curve that does not move (zero bounding box: every point the same, up to
    rounding).
    """
    try:
        array = np.asarray(points, dtype=float)
    except (TypeError, ValueError):
        raise TargetCurveError(f"a target curve is an array of (x, y) numbers, got {points!r:.80}") from None
    if array.ndim != 2 or array.shape[1] != 2:
        raise TargetCurveError(f"a target curve has shape (T, 2), got {array.shape}; give one (x, y) row per sample")
    if len(array) < min_rows:
        raise TargetCurveError(
            f"a target curve needs at least {min_rows} rows (T >= {min_rows}), got {len(array)}; "
            "sample the curve more densely"
        )
    bad = np.argwhere(~np.isfinite(array))
    if len(bad):
        row, col = (int(v) for v in bad[0])
        raise TargetCurveError(
            f"target curve: row {row}, column {HEADER[col]!r} is {float(array[row, col])!r}; every coordinate "
            "must be a finite number"
        )
    extent = float(np.max(array.max(axis=0) - array.min(axis=0)))
    if extent == 0.0 or extent <= 1e-12 * float(np.max(np.abs(array))):
        raise TargetCurveError(
            f"all {len(array)} points are at ({float(array[0, 0])!r}, {float(array[0, 1])!r}): the curve has a zero bounding box; "
            "give a curve that moves"
        )
    return array


def _cell(text: str, line: int, column: str) -> float:
    """One CSV cell as a finite float."""
    try:
        value = float(text)
    except ValueError:
        raise TargetCurveError(
            f"line {line}, column {column!r}: {text!r} is not a number; write a decimal number such as 1.25"
        ) from None
    if not math.isfinite(value):
        raise TargetCurveError(f"line {line}, column {column!r}: {text!r} is not finite; write a finite number")
    return value


def read_target(text: str, min_rows: int = MIN_ROWS) -> np.ndarray:
    """Parse the target CSV (header ``x,y``, one ``x,y`` row per sample) into ``(T, 2)``.

    Blank lines are skipped; errors name the line (1-based, the header is line 1) and column.
    The same format holds other point lists (e.g. a region's polygon, ``min_rows=3``).
    """
    try:
        rows = [(n, row) for n, row in enumerate(csv.reader(io.StringIO(text.lstrip("\ufeff"))), start=1) if row]
    except csv.Error as exc:   # a field over the csv module's size limit (131072 characters)
        raise TargetCurveError(f"not a CSV text file ({exc}); give a text file with header 'x,y'") from None
    if not rows or tuple(cell.strip() for cell in rows[0][1]) != HEADER:
        got = ",".join(rows[0][1]) if rows else "an empty file"
        raise TargetCurveError(f"the first line must be the header 'x,y', got {got!r}; add the header line")
    points = []
    for line, row in rows[1:]:
        if len(row) != len(HEADER):
            raise TargetCurveError(
                f"line {line} has {len(row)} cells ({','.join(row)!r}); each row holds exactly two numbers 'x,y'"
            )
        points.append([_cell(cell.strip(), line, name) for cell, name in zip(row, HEADER)])
    return check_target(np.array(points, dtype=float).reshape(-1, 2), min_rows)


def load_target(path: str | Path, min_rows: int = MIN_ROWS) -> np.ndarray:
    """Read a target CSV file (see :func:`read_target`); errors start with the path."""
    return read_input(path, lambda text: read_target(text, min_rows), TargetCurveError, "target file",
                      "a CSV file with header 'x,y'")


def save_target(path: str | Path, points: ArrayLike) -> Path:
    """Write ``points`` as a target CSV; ``repr`` of each float, so loading gives the same array."""
    array = check_target(points)
    lines = [",".join(HEADER), *(f"{x!r},{y!r}" for x, y in array.tolist())]
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text("\n".join(lines) + "\n")
    return path


def resample_arc_length(points: ArrayLike, T: int, closed: bool = True) -> np.ndarray:
    """``T`` points equally spaced in arc length along the polyline ``points``, from its first point.

    ``points`` is any polyline of two or more points. ``closed=True`` includes the segment from the last point back to the first and returns the
    points at arc lengths ``k*L/T`` (``k = 0..T-1``), a target curve with the crank timing of a
    constant-speed trace; ``closed=False`` spans the open polyline, both ends included
    (``k*L/(T-1)``).
    """
    array = check_target(points, min_rows=2)
    if int(T) != T or T < 2:
        raise OptionsError(f"resample_arc_length: T must be an integer >= 2, got {T!r}")
    T = int(T)
    vertices = np.vstack([array, array[:1]]) if closed else array
    steps = np.diff(vertices, axis=0)
    cumulative = np.concatenate([[0.0], np.cumsum(np.hypot(steps[:, 0], steps[:, 1]))])
    total = cumulative[-1]
    s = total * np.arange(T) / (T if closed else T - 1)
    return np.stack([np.interp(s, cumulative, vertices[:, k]) for k in range(2)], axis=1)


def _divisors(n: int, low: int, high: int) -> list[int]:
    """The divisors of ``n`` in ``[low, high]``, ascending."""
    return [d for d in range(low, min(n, high) + 1) if n % d == 0]


def timed_samples(points: ArrayLike, samples: int | None = None, *, most: int = MAX_SAMPLES) -> tuple[np.ndarray, int]:
    """The rows of a timed target that the fits and the MICP use, and their stride ``k``.

    Row ``d`` of a timed target is reached at crank angle ``2*pi*d/N``; keeping every ``k``-th
    row keeps every kept row at its angle (row ``k*j`` of ``N`` is sample ``j`` of ``T = N/k``),
    so ``T`` must divide ``N``. ``samples``: the ``T`` to use (``None``: all ``N`` rows when
    ``N <= most``, else the largest divisor of ``N`` not above ``most``). Raises
    :class:`~linkage_micp.errors.OptionsError` naming the possible ``T`` when none fits.
    """
    array = check_target(points)
    n = len(array)
    if samples is None:
        if n <= most:
            return array, 1
        fitting = _divisors(n, MIN_ROWS, most)
        if not fitting:
            raise OptionsError(
                f"the target has {n} rows, more than the {most} samples used by default, and no T from "
                f"{MIN_ROWS} to {most} divides {n} (rows must stay at their crank angles 2*pi*d/{n}); pass "
                f"samples=T (--samples T) for a divisor T of {n} ({_divisors(n, MIN_ROWS, n)[:8]}), or "
                f"resample the curve to a multiple of a small T"
            )
        samples = fitting[-1]
    if isinstance(samples, bool) or not isinstance(samples, (int, np.integer)) or not MIN_ROWS <= samples <= n \
            or n % samples:
        possible = _divisors(n, MIN_ROWS, n)
        raise OptionsError(
            f"samples = {samples!r} does not divide the target's {n} rows into evenly timed samples; "
            f"possible values: {possible[:12]}{' ...' if len(possible) > 12 else ''}"
        )
    stride = n // int(samples)
    return array[::stride], stride


EXACT_FLOOR = 1e-10
"""Smallest ``rms_rel`` that counts as exact, whatever the data's precision (double rounding
in the kinematics of large mechanisms)."""

EXACT_FACTOR = 10.0
"""An exact fit is one within this many times the rounding noise of the written target."""


def _decimal_quantum(value: float) -> float | None:
    """The place value of the last digit of ``value``'s shortest decimal form (``repr``: what a
    CSV written from it holds): ``123.4567`` -> ``1e-4``, ``2.5e-07`` -> ``1e-8``; None for a
    whole number (``0``, ``1200``), which says nothing of how the curve was rounded."""
    mantissa, _, exponent = repr(abs(float(value))).partition("e")
    fraction = mantissa.partition(".")[2].rstrip("0")
    if not fraction and not exponent:
        return None
    return 10.0 ** (int(exponent or 0) - len(fraction))


def written_precision(points: ArrayLike) -> float:
    """The rounding quantum of the target's coordinates as written in decimal (user units): the
    upper quartile of the last-digit place values of its coordinates that are not whole numbers
    (:func:`_decimal_quantum`; a quartile, not the largest, since a value whose last written
    digit happened to be 0 looks ten times coarser than it is); 0 when every coordinate is
    whole. A CSV with 9 significant digits of values near 100 gives ``1e-6``; a curve computed
    in floating point about ``1e-16`` times its magnitude."""
    quanta = [q for q in map(_decimal_quantum, np.asarray(points, dtype=float).ravel()) if q is not None]
    return float(np.quantile(quanta, 0.75)) if quanta else 0.0


def exact_tolerance(points: ArrayLike) -> float:
    """The ``rms_rel`` below which a fit of ``points`` is exact: :data:`EXACT_FACTOR` times the
    rms_rel that rounding to :func:`written_precision` alone causes (a uniform error of
    ``q / sqrt(12)`` per coordinate, ``q / sqrt(6)`` per point, over the larger side of the
    bounding box), and at least :data:`EXACT_FLOOR`. A target traced by a linkage and written
    with 9 significant digits, 250 units wide at 1e4 from the origin, gives about 1e-6."""
    array = check_target(points)
    side = float(np.max(array.max(axis=0) - array.min(axis=0)))
    return max(EXACT_FLOOR, EXACT_FACTOR * written_precision(array) / math.sqrt(6.0) / side)


@dataclass(frozen=True)
class Normalization:
    """The similarity from user units to normalized units, ``p -> (p - offset) / scale``."""

    scale: float
    offset: tuple[float, float]

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise OptionsError(f"Normalization: scale must be finite and positive, got {self.scale!r}")
        offset = tuple(float(v) for v in self.offset)
        if len(offset) != 2 or not all(math.isfinite(v) for v in offset):
            raise OptionsError(f"Normalization: offset must be two finite numbers, got {self.offset!r}")
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "offset", offset)

    def to_unit(self, p: ArrayLike) -> np.ndarray:
        """Points ``(..., 2)`` from user to normalized units."""
        return (np.asarray(p, dtype=float) - np.asarray(self.offset)) / self.scale

    def to_user(self, p: ArrayLike) -> np.ndarray:
        """Points ``(..., 2)`` from normalized to user units (inverse of :meth:`to_unit`)."""
        return np.asarray(p, dtype=float) * self.scale + np.asarray(self.offset)

    def linkage_to_user(self, linkage: Linkage) -> Linkage:
        """A linkage designed in normalized units, moved to user units."""
        return linkage.transformed(self.scale, self.offset)

    def linkage_to_unit(self, linkage: Linkage) -> Linkage:
        """A linkage in user units, moved to normalized units."""
        return linkage.transformed(1.0 / self.scale, -np.asarray(self.offset) / self.scale)


def normalize(points: ArrayLike) -> tuple[np.ndarray, Normalization]:
    """The target in normalized units (bounding box centred at the origin, larger side 1) and
    the :class:`Normalization` that maps it back."""
    array = check_target(points)
    low, high = array.min(axis=0), array.max(axis=0)
    centre = (low + high) / 2.0
    norm = Normalization(scale=float(np.max(high - low)), offset=(float(centre[0]), float(centre[1])))
    return norm.to_unit(array), norm
