"""A second simulator of the ``linkage-micp/1`` JSON format, written only from
``shared/linkage-format.md`` (it does not import linkage_micp).

For each movable node both intersections of its two circles are computed, and the one whose
``(P1 - N) x (P2 - N)`` has the sign of ``orientation`` is kept, which is the format's definition
word for word. The library's own simulator uses the closed form ``N = P1 + a u + o h perp(u)``;
the interchange tests check that the two agree.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np


def motor_positions(motor: dict[str, Any], t: np.ndarray) -> np.ndarray:
    """``center + radius * (cos(phase + direction*t), sin(phase + direction*t))``."""
    angle = motor.get("phase", 0.0) + motor.get("direction", 1) * t
    cx, cy = motor["center"]
    return np.stack([cx + motor["radius"] * np.cos(angle), cy + motor["radius"] * np.sin(angle)], axis=1)


def circle_intersections(p1: np.ndarray, p2: np.ndarray, r1: float, r2: float) -> tuple[np.ndarray, np.ndarray]:
    """Both intersection points of the circles ``|N - p1| = r1`` and ``|N - p2| = r2``, per row
    (NaN where the circles do not meet)."""
    dx, dy = p2[:, 0] - p1[:, 0], p2[:, 1] - p1[:, 1]
    dist = np.hypot(dx, dy)
    with np.errstate(invalid="ignore", divide="ignore"):
        along = (dist**2 + r1**2 - r2**2) / (2 * dist)          # from p1 towards p2
        half = np.sqrt(r1**2 - along**2)                          # NaN when they miss
        mx, my = p1[:, 0] + along * dx / dist, p1[:, 1] + along * dy / dist
        ox, oy = -dy / dist * half, dx / dist * half
    return np.stack([mx + ox, my + oy], axis=1), np.stack([mx - ox, my - oy], axis=1)


def cross_z(p1: np.ndarray, p2: np.ndarray, n: np.ndarray) -> np.ndarray:
    """z-component of ``(P1 - N) x (P2 - N)``."""
    a, b = p1 - n, p2 - n
    return a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]


def simulate_document(doc: dict[str, Any], steps: int) -> dict[str, np.ndarray]:
    """Positions ``(steps, 2)`` of every node id at crank angles ``2*pi*k/steps``."""
    assert doc["format"] == "linkage-micp/1"
    t = np.array([2 * math.pi * k / steps for k in range(steps)])
    paths: dict[str, np.ndarray] = {}
    for node in doc["nodes"]:
        if node["kind"] == "motor":
            paths[node["id"]] = motor_positions(doc["motor"], t)
        elif node["kind"] == "fixed":
            paths[node["id"]] = np.tile(np.asarray(node["position"], dtype=float), (steps, 1))
        else:
            p1, p2 = (paths[p] for p in node["parents"])
            first, second = circle_intersections(p1, p2, *node["lengths"])
            pick_first = np.sign(cross_z(p1, p2, first)) == node["orientation"]
            paths[node["id"]] = np.where(pick_first[:, None], first, second)
    return paths


def end_effector_path(doc: dict[str, Any], steps: int) -> np.ndarray:
    """The path of the document's ``end_effector``."""
    return simulate_document(doc, steps)[doc["end_effector"]]


def timed_rms_rel(doc: dict[str, Any], target: np.ndarray, per_sample: int = 720) -> float:
    """rms_rel of the linkage document ``doc`` against ``target`` at the crank angles
    ``2*pi*d/T`` (the shared format's timed error), simulated by the independent simulator on
    ``per_sample`` steps per sample; inf when the linkage does not assemble over that grid."""
    paths = simulate_document(doc, len(target) * per_sample)
    if not all(np.isfinite(p).all() for p in paths.values()):
        return math.inf
    path = paths[doc["end_effector"]][::per_sample]
    side = float(np.max(target.max(axis=0) - target.min(axis=0)))
    return math.sqrt(float(np.mean(np.sum((path - target) ** 2, axis=1)))) / side


def ordered_rms_rel(doc: dict[str, Any], target: np.ndarray, steps: int = 3600 * 64, starts: int = 8) -> float:
    """rms_rel of the linkage document ``doc`` against the ordered ``target`` at the best ordered
    angles found on a grid of ``steps`` crank steps (an upper bound of the exact ordered error), simulated by the
    independent simulator; inf when the linkage does not assemble over the whole cycle.

    Row 0 is tried at the ``starts`` best local minima of its distance to the path; from there
    the rows follow in order within one turn: ``F_0 = C_0`` at the start only,
    ``F_d(k) = C_d(k) + min_{j <= k} F_{d-1}(j)``."""
    paths = simulate_document(doc, steps)
    if not all(np.isfinite(p).all() for p in paths.values()):
        return math.inf
    path = paths[doc["end_effector"]]
    cost = ((target[:, None, :] - path[None, :, :]) ** 2).sum(axis=2)
    first = cost[0]
    minima = np.flatnonzero((first <= np.roll(first, 1)) & (first <= np.roll(first, -1)))
    best = math.inf
    for k0 in minima[np.argsort(first[minima])][:starts]:
        rolled = np.roll(cost, -k0, axis=1)
        front = np.full(steps, math.inf)
        front[0] = rolled[0, 0]
        for row in rolled[1:]:
            front = row + np.minimum.accumulate(front)
        best = min(best, float(front.min()))
    side = float(np.max(target.max(axis=0) - target.min(axis=0)))
    return math.sqrt(best / len(target)) / side
