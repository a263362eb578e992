"""The annealing baseline's state and its trace over the checked crank angles.

A :class:`Mechanism` is a linkage in the MICP's node order (motor node 0, end effector last) as
plain arrays, cheap to copy and perturb; :func:`trace` simulates it with the closed-form dyad of
:func:`linkage_micp.kinematics.dyad` (the kinematics module's Eq. of the circle intersection and
its signed sine), vectorized over all checked crank angles and stopped at the first dyad that
does not assemble or comes closer to a singular pose than the minimum transmission angle.
:func:`energy` is the search's objective under either timing (``docs/timing.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..kinematics import crank_angles, dyad
from ..linkage import FIXED, MOTOR, MOVABLE, Linkage, Motor, Node
from ..timing import ordered_sum_sq
from ..topology import Topology

__all__ = ["Mechanism", "CheckAngles", "trace", "energy"]


@dataclass(frozen=True)
class Mechanism:
    """A linkage in the MICP's node order (motor 0, end effector last) as plain arrays."""

    kinds: tuple[str, ...]
    parents: tuple[tuple[int, int] | None, ...]
    center: np.ndarray
    radius: float
    phase: float
    direction: int
    fixed: np.ndarray  # (K, 2), NaN except at fixed nodes
    lengths: np.ndarray  # (K, 2), NaN except at movable nodes
    orientation: np.ndarray  # (K,), 0 except at movable nodes

    @property
    def size(self) -> int:
        return len(self.kinds)

    @property
    def motor(self) -> Motor:
        """The crank as the format's :class:`~linkage_micp.linkage.Motor`."""
        return Motor((float(self.center[0]), float(self.center[1])), float(self.radius), float(self.phase),
                     int(self.direction))

    @classmethod
    def of(cls, linkage: Linkage) -> Mechanism:
        """``linkage`` renumbered as :meth:`Topology.of` does (motor first, end effector last)."""
        topology = Topology.of(linkage)
        nodes = [linkage.node(i) for i in topology.ids]
        fixed = np.array([n.position if n.kind == FIXED else (np.nan, np.nan) for n in nodes], dtype=float)
        lengths = np.array([n.lengths if n.kind == MOVABLE else (np.nan, np.nan) for n in nodes], dtype=float)
        orientation = np.array([n.orientation if n.kind == MOVABLE else 0 for n in nodes], dtype=float)
        m = linkage.motor
        return cls(topology.kinds, topology.parents, np.array(m.center, dtype=float), m.radius, m.phase, m.direction,
                   fixed, lengths, orientation)

    def to_linkage(self) -> Linkage:
        """The :class:`Linkage` (ids ``n1..nK`` in node order, end effector the last node)."""
        ids = [f"n{i + 1}" for i in range(self.size)]
        nodes = []
        for i, kind in enumerate(self.kinds):
            if kind == MOTOR:
                nodes.append(Node(ids[i], MOTOR))
            elif kind == FIXED:
                nodes.append(Node(ids[i], FIXED, position=(float(self.fixed[i, 0]), float(self.fixed[i, 1]))))
            else:
                p1, p2 = self.parents[i]
                nodes.append(Node(ids[i], MOVABLE, parents=(ids[p1], ids[p2]),
                                  lengths=(float(self.lengths[i, 0]), float(self.lengths[i, 1])),
                                  orientation=int(self.orientation[i])))
        return Linkage(self.motor, tuple(nodes), ids[-1])

    def topology(self) -> Topology:
        return Topology(self.kinds, self.parents, self.size - 1)


@dataclass(frozen=True)
class CheckAngles:
    """The crank angles a candidate is traced at: ``check_steps`` equal steps, then (timed) the
    target's ``T`` angles ``2*pi*d/T``; ``samples`` is where the target's angles are, ``None``
    under free timing (the matched angles are chosen among the equal steps)."""

    angles: np.ndarray
    steps: int
    samples: slice | None

    @classmethod
    def make(cls, check_steps: int, T: int, timing: str = "timed") -> CheckAngles:
        if timing == "free":
            return cls(crank_angles(check_steps), check_steps, None)
        t = np.concatenate([crank_angles(check_steps), crank_angles(T)])
        return cls(t, check_steps, slice(check_steps, check_steps + T))


def trace(m: Mechanism, angles: CheckAngles, min_sin: float) -> np.ndarray | None:
    """Node positions ``(K, n, 2)`` over ``angles``, or None at the first dyad that does not
    assemble or comes closer to singularity than ``|sin mu| = min_sin`` (the signed sine of
    :func:`~linkage_micp.kinematics.dyad`)."""
    positions = np.empty((m.size, len(angles.angles), 2))
    for i, kind in enumerate(m.kinds):
        if kind == MOTOR:
            positions[i] = m.motor.position(angles.angles)
        elif kind == FIXED:
            positions[i] = m.fixed[i]
        else:
            j, k = m.parents[i]
            position, h2, sin = dyad(positions[j], positions[k], m.lengths[i, 0], m.lengths[i, 1], m.orientation[i])
            if h2.min() < 0.0 or np.abs(sin).min() < min_sin:
                return None
            positions[i] = position
    return positions


def energy(positions: np.ndarray, angles: CheckAngles, target: np.ndarray) -> float:
    """The search's objective in normalized units, ``rms_rel^2``: the mean squared end-effector
    error at the target's angles (timed), or at the best ordered check steps
    (:func:`~linkage_micp.timing.ordered_sum_sq`, free timing)."""
    path = positions[-1]
    if angles.samples is None:
        return ordered_sum_sq(path, target) / len(target)
    error = path[angles.samples] - target
    return float(np.mean(np.sum(error * error, axis=1)))
