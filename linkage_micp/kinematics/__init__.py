"""Kinematics of dyad-built linkages: the one core of mechanism formulas and the simulation.

:mod:`~linkage_micp.kinematics.core` holds the formulas (the dyad of Eq. dyad, its orientation
sign, the transmission sine, the crank pin, and their derivatives), vectorized over samples and
starts; :mod:`~linkage_micp.kinematics.simulation` simulates a :class:`~linkage_micp.linkage.Linkage`
with them and measures its trajectory error. Every name of both is importable from here.
"""

from __future__ import annotations

from . import core, simulation
from .core import (cross, crank_pin, dyad, dyad_derivative, orientation, rod, signed_area, transmission_sine,
                   transmission_sine_derivative)
from .simulation import (DENSE_STEPS, AssemblyFailure, Simulation, TrajectoryError, crank_angles, simulate,
                         trajectory_error)

__all__ = [*simulation.__all__, *core.__all__]
