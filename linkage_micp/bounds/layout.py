"""The parameters of a topology's class (:class:`Layout`), one subtree of the search
(:class:`Task`, :class:`TaskResult`) and the exact error of parameters (:func:`evaluate`)."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..kinematics import crank_angles, dyad
from ..linkage import FIXED, MOTOR, MOVABLE, Linkage, Motor, Node
from ..topology import Topology

__all__ = ["Layout", "Task", "TaskResult", "evaluate"]

@dataclass(frozen=True)
class Layout:
    """The continuous parameters of ``topology``: ``start[i]`` is the first column of node
    ``i``'s parameters (fixed: ``x, y``; movable: ``l1, l2``; the motor node's are the crank's
    columns 0-3, ``cx, cy, r, phi``)."""

    topology: Topology

    @property
    def start(self) -> tuple[int, ...]:
        out, column = [], 4
        for kind in self.topology.kinds:
            out.append(0 if kind == MOTOR else column)
            column += 0 if kind == MOTOR else 2
        return tuple(out)

    @property
    def dims(self) -> int:
        return 4 + 2 * sum(kind != MOTOR for kind in self.topology.kinds)

    @property
    def movable(self) -> tuple[int, ...]:
        return tuple(i for i, kind in enumerate(self.topology.kinds) if kind == MOVABLE)

    def initial_box(self, box: float, min_length: float) -> tuple[np.ndarray, np.ndarray]:
        """The whole class: centre and fixed nodes in ``[-box, box]^2``, crank radius and rods in
        ``[min_length, 2 sqrt(2) box]`` (no two points of the box are farther apart), phase in
        ``[0, 2 pi]``."""
        longest = 2 * math.sqrt(2) * box
        lo, hi = [-box, -box, min_length, 0.0], [box, box, longest, 2 * math.pi]
        for kind in self.topology.kinds[1:]:
            lo += [-box, -box] if kind == FIXED else [min_length, min_length]
            hi += [box, box] if kind == FIXED else [longest, longest]
        return np.array(lo), np.array(hi)

    def split_weights(self, hi: np.ndarray) -> np.ndarray:
        """How far a unit of each parameter moves the nodes (the phase moves the pin by ``r``)."""
        weights = np.ones_like(hi)
        weights[:, 3] = hi[:, 2]
        return weights

    def linkage(self, x: np.ndarray, direction: int, orientations: tuple[int, ...]) -> Linkage:
        """The linkage of parameters ``x`` (normalized units)."""
        t, ids = self.topology, [f"n{i}" for i in range(self.topology.size)]
        nodes, sign = [], dict(zip(self.movable, orientations))
        for i, kind in enumerate(t.kinds):
            s = self.start[i]
            if kind == MOTOR:
                nodes.append(Node(ids[i], MOTOR))
            elif kind == FIXED:
                nodes.append(Node(ids[i], FIXED, position=(float(x[s]), float(x[s + 1]))))
            else:
                nodes.append(Node(ids[i], MOVABLE, parents=(ids[t.parents[i][0]], ids[t.parents[i][1]]),
                                  lengths=(float(x[s]), float(x[s + 1])), orientation=sign[i]))
        motor = Motor(center=(float(x[0]), float(x[1])), radius=float(x[2]), phase=float(x[3]), direction=direction)
        return Linkage(motor, tuple(nodes), ids[t.end_effector])


@dataclass(frozen=True)
class Task:
    """One subtree: a topology, crank direction, orientations and a box of its parameters,
    with the class's box, ``min_sin`` and the search's settings. Picklable (runs on dask)."""

    topology: Topology
    direction: int
    orientations: tuple[int, ...]
    lo: np.ndarray
    hi: np.ndarray
    target: np.ndarray
    box: float
    min_sin: float
    cutoff: float
    rel_tol: float
    abs_tol: float
    max_boxes: int
    deadline: float | None
    seed: int = 0
    centred: bool = True
    coupler: bool = False
    """Branch on the coupler's ``w`` (:mod:`.coupler`) instead of the end effector's and the tip's
    rods where the topology has one (the tasks of ``class_tasks``, whose orientations are
    :func:`orientation_choices`; the rods' ranges of ``lo``, ``hi`` then only limit ``w``);
    False: enclose the end effector as every other node."""
    polish: bool = True
    """Polish random linkages and promising box centres by local least squares for upper bounds
    (:func:`~.search.run_task`); False: only box centres are evaluated. Polishes only lower the
    pruning threshold below the cutoff when the class holds a linkage better than it, that is
    when the cutoff is not proven anyway: a proof that an answer is optimal does not need them."""


@dataclass(frozen=True)
class TaskResult:
    """``lower``: every linkage of the subtree has at least this error (normalized units);
    ``upper``, ``best``: the best attained error and its parameters (None: none met), with the
    movable nodes' ``orientations`` (a coupler task's tip takes either, :func:`tip_variants`);
    ``complete``: every box was pruned."""

    lower: float
    upper: float
    best: np.ndarray | None
    boxes: int
    complete: bool
    orientations: tuple[int, ...]


def evaluate(task: Task, x: np.ndarray) -> np.ndarray:
    """Exact ``sum_d |E(t_d) - q_d|^2`` of parameters ``x`` ``(n, p)``; inf where the linkage
    leaves the class at a sample (fails to assemble, ``|sin| < min_sin``, a node outside the box)."""
    positions, ok = _positions(task, x)
    err = ((positions[:, :, task.topology.end_effector] - task.target) ** 2).sum((-1, -2))
    return np.where(ok, err, np.inf)


def _positions(task: Task, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Node positions ``(n, T, K, 2)`` of parameters ``x`` and whether each is in the class."""
    layout, t = Layout(task.topology), task.topology
    angles = task.direction * crank_angles(len(task.target))
    sign = dict(zip(layout.movable, task.orientations))
    out = np.empty((len(x), len(angles), t.size, 2))
    ok = np.ones(len(x), dtype=bool)
    for i, kind in enumerate(t.kinds):
        s = layout.start[i]
        if kind == MOTOR:
            theta = x[:, 3, None] + angles
            out[:, :, i] = x[:, None, :2] + x[:, 2, None, None] * np.stack([np.cos(theta), np.sin(theta)], -1)
        elif kind == FIXED:
            out[:, :, i] = x[:, None, s:s + 2]
        else:
            j, k = t.parents[i]
            pos, h2, sin = dyad(out[:, :, j], out[:, :, k], x[:, s, None], x[:, s + 1, None], sign[i])
            ok &= ((h2 >= 0) & (np.abs(sin) >= task.min_sin)).all(-1)
            out[:, :, i] = pos
    ok &= (np.abs(np.nan_to_num(out, nan=np.inf)) <= task.box).all((1, 2, 3))
    return out, ok
