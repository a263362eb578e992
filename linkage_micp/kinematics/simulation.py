"""Forward kinematics of a dyad-built linkage over crank angles: :func:`simulate` builds every
node with :func:`~linkage_micp.kinematics.core.dyad` (Eq. dyad), and :func:`trajectory_error`
measures a linkage against a target as ``shared/linkage-format.md`` defines it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
from numpy.typing import ArrayLike

from ..errors import OptionsError, TargetCurveError
from ..linkage import FIXED, MOTOR, Linkage
from .core import dyad

__all__ = [
    "crank_angles",
    "simulate",
    "Simulation",
    "AssemblyFailure",
    "trajectory_error",
    "TrajectoryError",
    "DENSE_STEPS",
]

DENSE_STEPS = 3600
"""Crank angles of the dense full-cycle check (0.1 degree)."""


def crank_angles(n: int) -> np.ndarray:
    """The ``n`` equal crank steps ``t_d = 2*pi*d/n`` of one cycle."""
    if int(n) != n or n < 1:
        raise OptionsError(f"crank_angles: the number of steps must be a positive integer, got {n!r}")
    return 2.0 * np.pi * np.arange(int(n)) / int(n)


@dataclass(frozen=True)
class AssemblyFailure:
    """Where a mechanism first fails to assemble: the crank angle and the node whose circles miss."""

    angle_index: int
    angle: float
    node: str


@dataclass(frozen=True)
class Simulation:
    """Node positions of a linkage over crank angles.

    ``positions`` is ``(n, K, 2)``, NaN where a node does not assemble; ``sin_angles`` ``(n, K)``
    holds the signed sine at each movable node (NaN for motor and fixed nodes and where the node
    does not assemble).
    """

    linkage: Linkage
    angles: np.ndarray
    positions: np.ndarray
    sin_angles: np.ndarray
    failure: AssemblyFailure | None

    @property
    def assembles(self) -> bool:
        """True when every node assembles at every simulated crank angle."""
        return self.failure is None

    @cached_property
    def min_sin_per_node(self) -> dict[str, float]:
        """Smallest ``|sin|`` at each movable node (0 where it fails to assemble)."""
        out = {}
        for i, node in enumerate(self.linkage.nodes):
            column = np.abs(self.sin_angles[:, i])
            if node.kind not in (MOTOR, FIXED):
                out[node.id] = 0.0 if np.isnan(column).any() else float(column.min())
        return out

    @property
    def min_sin_angle(self) -> float:
        """Smallest ``|sin|`` of the angle at any dyad over the simulated angles (1 with no dyad)."""
        return min(self.min_sin_per_node.values(), default=1.0)

    def path(self, node_id: str) -> np.ndarray:
        """Positions ``(n, 2)`` of one node."""
        return self.positions[:, self.linkage.index(node_id)]

    @property
    def end_effector_path(self) -> np.ndarray:
        return self.positions[:, self.linkage.end_effector_index]


def simulate(linkage: Linkage, angles: int | ArrayLike = 360) -> Simulation:
    """Positions of every node at crank angles ``angles`` (an array, or ``n`` equal steps)."""
    t = crank_angles(angles) if np.isscalar(angles) else np.atleast_1d(np.asarray(angles, dtype=float))
    n, count = len(t), len(linkage.nodes)
    positions = np.full((n, count, 2), np.nan)
    sin_angles = np.full((n, count), np.nan)
    for i, node in enumerate(linkage.nodes):
        if node.kind == MOTOR:
            positions[:, i] = linkage.motor.position(t)
        elif node.kind == FIXED:
            positions[:, i] = node.position
        else:
            j, k = linkage.parent_indices[i]
            pos, h2, sin = dyad(positions[:, j], positions[:, k], *node.lengths, node.orientation)
            positions[:, i] = pos
            sin_angles[:, i] = sin
    broken = np.isnan(positions[:, :, 0])
    failure = None
    if broken.any():
        first = int(np.argmax(broken.any(axis=1)))
        node = int(np.argmax(broken[first]))
        failure = AssemblyFailure(first, float(t[first]), linkage.nodes[node].id)
    return Simulation(linkage, t, positions, sin_angles, failure)


@dataclass(frozen=True)
class TrajectoryError:
    """A linkage's true error against a target (definitions of ``shared/linkage-format.md``).

    ``sum_sq``, ``rms`` and ``rms_rel`` are measured at the target's ``T`` crank angles (infinite
    if the mechanism does not assemble at one of them); ``assembles``, ``min_sin_angle`` and
    ``failure`` come from a dense simulation of the full cycle plus the samples.
    """

    sum_sq: float
    rms: float
    rms_rel: float
    assembles: bool
    min_sin_angle: float
    failure: AssemblyFailure | None
    errors: np.ndarray

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (infinite values become ``None``)."""

        def num(v: float) -> float | None:
            return float(v) if math.isfinite(v) else None

        return {
            "assembles": self.assembles,
            "rms_rel": num(self.rms_rel),
            "rms": num(self.rms),
            "sum_sq": num(self.sum_sq),
            "min_sin_angle": self.min_sin_angle,
            "T": int(len(self.errors)),
            "failure": None if self.failure is None else {
                "angle": self.failure.angle, "angle_index": self.failure.angle_index, "node": self.failure.node
            },
        }


def trajectory_error(linkage: Linkage, target: ArrayLike, dense: int = DENSE_STEPS, *,
                     full: Simulation | None = None) -> TrajectoryError:
    """Exact trajectory error of ``linkage`` against ``target`` ``(T, 2)``, sample ``d`` at ``2*pi*d/T``;
    ``full``, when given, is ``simulate(linkage, dense)`` already computed by the caller."""
    target = np.asarray(target, dtype=float)
    if target.ndim != 2 or target.shape[1] != 2 or len(target) < 1:
        raise TargetCurveError(f"target must be an array of shape (T, 2), got {target.shape}")
    samples = simulate(linkage, len(target))
    errors = np.linalg.norm(samples.end_effector_path - target, axis=1)
    side = float(np.max(target.max(axis=0) - target.min(axis=0)))
    if np.isnan(errors).any():
        sum_sq = rms = rms_rel = math.inf
    else:
        sum_sq = float(np.sum(errors**2))
        rms = math.sqrt(sum_sq / len(target))
        rms_rel = rms / side if side > 0 else math.inf
    full = simulate(linkage, dense) if full is None else full
    failure = full.failure or samples.failure
    min_sin = 0.0 if failure else min(full.min_sin_angle, samples.min_sin_angle)
    return TrajectoryError(sum_sq, rms, rms_rel, failure is None, min_sin, failure, errors)
