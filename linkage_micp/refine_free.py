"""The free-timing part of the refinement model (Eq. NLP with angle variables, ``docs/timing.md``).

Under free timing the rows are ordered points and the crank angles
``t_0 <= ... <= t_{T-1} <= t_0 + 2*pi`` are variables. The Ipopt bridge takes quadratic
expressions only, so the turn ``phi_d = t_d - t_0`` from sample 0 is written by its half angle, a
unit vector ``(a_d, b_d) = (cos(phi_d/2), sin(phi_d/2))`` with ``b_d >= 0`` (``phi_d`` in
``[0, 2*pi]``), the rotation by its double-angle formulas, and the order as ``a_d <= a_{d-1}``
(``cos`` decreases on ``[0, pi]``), all exact:

- ``a_d^2 + b_d^2 = 1``, ``C_d = a_d^2 - b_d^2``, ``S_d = 2 a_d b_d`` (``cos phi_d``, ``sin phi_d``);
- ``N_m^d - c = R(direction * phi_d) (N_m^0 - c)``, bilinear in ``(C_d, S_d)`` and ``N_m^0 - c``;
- ``a_d <= a_{d-1}`` for ``d >= 2``.

**Check poses.** The matched angles of a drawn curve cluster where the end effector moves
slowly, leaving long stretches of the turn between two samples where nothing is stated: a
refinement that holds the rods and the transmission angle at the samples alone locks or passes
a singular pose there. So the model can carry check poses at fixed turns ``psi_j`` from sample
0, with the crank pin there ``N_m^j - c = R(direction * psi_j) (N_m^0 - c)`` (linear) and the
rods, fixed pivots and the non-singularity constraint at every pose, but no error term: the
mechanism is held assembled and non-singular over the whole turn, not only where it meets the
target. The turns are chosen by exchange, as for a semi-infinite constraint: :data:`~linkage_micp.timing.CHECKS`
uniform ones (:func:`~linkage_micp.timing.check_turns`, whatever the sample angles) and then, for up to
:data:`CHECK_ROUNDS` solves, the worst pose of every stretch of the dense cycle where the last
answer still locks or drops below the minimum angle (:func:`violated_turns`): a transmission
angle near a toggle dips sharply, and a fit pushes such a dip between two fixed checks.

Names: ``m.LATER`` samples ``1..T-1``; ``m.CHECK`` the check poses ``T..T+J-1`` (of ``m.POSE``,
every pose); ``m.half[d, k]`` (``a_d``, ``b_d``), ``m.turn[d, k]`` (``C_d``, ``S_d``); parameters
``m.direction``, ``m.check_turn[j]`` (``psi_j``); constraints ``m.half_unit``, ``m.turn_angle``,
``m.crank_pin``, ``m.crank_order``, ``m.check_pin``.
"""

from __future__ import annotations

import math

import numpy as np
import pyomo.environ as pe

from .kinematics import DENSE_STEPS, simulate
from .linkage import FIXED, MOTOR, Linkage

__all__ = ["CHECK_ROUNDS", "violated_turns", "add_free_crank", "initialize_angles", "pose_angles"]

CHECK_ROUNDS = 2
"""Solves with check poses after the one without: the uniform ones, then the violated turns
added (:func:`violated_turns`)."""


def _half_unit_rule(m, d):
    """``a_d^2 + b_d^2 = 1``: the half turn from sample 0 is a unit vector."""
    return m.half[d, 0] ** 2 + m.half[d, 1] ** 2 == 1.0


def _turn_angle_rule(m, d, k):
    """``C_d = a_d^2 - b_d^2``, ``S_d = 2 a_d b_d``: the turn ``phi_d`` from its half angle."""
    a, b = m.half[d, 0], m.half[d, 1]
    return m.turn[d, k] == (a * a - b * b if k == 0 else 2.0 * a * b)


def _half_bounds(m, d, k):
    """``a_d`` in ``[-1, 1]``, ``b_d`` in ``[0, 1]`` (half angles in ``[0, pi]``)."""
    return (-1.0, 1.0) if k == 0 else (0.0, 1.0)


def _rotated(m, k, cos, sin):
    """Axis ``k`` of ``R (N_m^0 - c)`` for the rotation ``(cos, sin)``."""
    mo = pe.value(m.motor_node)
    u, v = m.N[mo, 0, 0] - m.c[0], m.N[mo, 0, 1] - m.c[1]
    return cos * u - sin * v if k == 0 else sin * u + cos * v


def _crank_pin_rule(m, d, k):
    """``N_m^d - c = R(direction * phi_d) (N_m^0 - c)``."""
    return m.N[pe.value(m.motor_node), d, k] - m.c[k] == _rotated(m, k, m.turn[d, 0], m.direction * m.turn[d, 1])


def _check_pin_rule(m, j, k):
    """``N_m^j - c = R(direction * psi_j) (N_m^0 - c)`` at check pose ``j`` (fixed turn, linear)."""
    psi = pe.value(m.direction) * pe.value(m.check_turn[j])
    return m.N[pe.value(m.motor_node), j, k] - m.c[k] == _rotated(m, k, math.cos(psi), math.sin(psi))


def _crank_order_rule(m, d):
    """``a_d <= a_{d-1}``: the half angles, so the crank angles, do not decrease."""
    if d == m.LATER.first():
        return pe.Constraint.Skip
    return m.half[d, 0] <= m.half[d - 1, 0]


def violated_turns(linkage: Linkage, min_sin: float, dense: int = DENSE_STEPS) -> np.ndarray:
    """The crank angles of ``linkage`` (a refined answer: crank angle 0 is sample 0, so these
    are turns from it) at the worst pose of every stretch of the dense cycle where it does not
    assemble or some dyad's ``|sin|`` is below ``min_sin``: the middle of a stretch that does not
    assemble, else the smallest ``|sin|``. Empty when it holds over the whole cycle."""
    sim = simulate(linkage, dense)
    movable = [i for i, n in enumerate(linkage.nodes) if n.kind not in (MOTOR, FIXED)]
    sines = np.abs(sim.sin_angles[:, movable])
    worst = np.where(np.isnan(sines).any(axis=1), -1.0, sines.min(axis=1, initial=1.0))
    bad = worst < min_sin
    if not bad.any():
        return np.empty(0)
    shift = int(np.argmin(bad)) if not bad.all() else 0          # start the cycle at a good step
    steps = np.roll(np.arange(dense), -shift)
    bad, worst = bad[steps], worst[steps]
    edges = np.flatnonzero(np.diff(np.concatenate([[0], bad.astype(int), [0]])))
    picks = []
    for first, end in zip(edges[::2], edges[1::2]):
        run = worst[first:end]
        picks.append(first + ((end - first) // 2 if run.min() < 0 else int(np.argmin(run))))
    return sim.angles[steps[picks]]


def add_free_crank(m: pe.ConcreteModel, direction: int, checks: np.ndarray) -> None:
    """The ordered crank angles of free timing and the crank pin at check poses at the turns
    ``checks`` from sample 0 (module docstring) on model ``m``, whose poses ``m.POSE`` are the
    samples ``m.D`` then the check poses."""
    samples = len(m.D)
    m.LATER = pe.RangeSet(1, m.D.last())
    m.CHECK = pe.Set(initialize=range(samples, samples + len(checks)), ordered=True)
    m.direction = pe.Param(initialize=direction)
    m.check_turn = pe.Param(m.CHECK, initialize=dict(zip(m.CHECK, map(float, checks))))
    m.half = pe.Var(m.LATER, m.XY, bounds=_half_bounds)
    m.turn = pe.Var(m.LATER, m.XY, bounds=(-1.0, 1.0))
    m.half_unit = pe.Constraint(m.LATER, rule=_half_unit_rule)
    m.turn_angle = pe.Constraint(m.LATER, m.XY, rule=_turn_angle_rule)
    m.crank_pin = pe.Constraint(m.LATER, m.XY, rule=_crank_pin_rule)
    m.crank_order = pe.Constraint(m.LATER, rule=_crank_order_rule)
    m.check_pin = pe.Constraint(m.CHECK, m.XY, rule=_check_pin_rule)


def initialize_angles(m: pe.ConcreteModel, angles: np.ndarray) -> None:
    """Start values of the half angles and turns from crank angles ``(T,)``."""
    for d in m.LATER:
        phi = float(angles[d] - angles[0])
        for k, value in enumerate((math.cos(phi / 2), math.sin(phi / 2))):
            m.half[d, k].set_value(value, skip_validation=True)
        for k, value in enumerate((math.cos(phi), math.sin(phi))):
            m.turn[d, k].set_value(value, skip_validation=True)


def pose_angles(angles: np.ndarray, checks: np.ndarray) -> np.ndarray:
    """The crank angles of every pose of the model: the samples' ``angles`` ``(T,)``, then the
    check poses' ``angles[0] + psi_j`` for the turns ``checks``."""
    return np.concatenate([angles, angles[0] + np.asarray(checks, dtype=float)])
