"""Reusable Pyomo constraint blocks, one per idea of the paper.

Each block is a ``declare_custom_block(..., rule="build")`` component on
:class:`~linkage_micp.blocks.base.LibraryBlockData`: keyword options checked against its
``CONFIG`` (:class:`~pyomo.common.config.ConfigDict`, an
:class:`~linkage_micp.errors.OptionsError` naming the block and the valid options), Pyomo's
default ctype (so every solver interface sees it), a record of what it built (``record``: its
variables, constraints, binaries and ``method``), an ``assign(start)`` hook where it owns
variables (MIP starts, :func:`linkage_micp.extract.set_start`), and it clones and pickles with
its model::

    m.sq = SquareUpperPWL(x=m.x, lo=-2, hi=2, breakpoints=9)

One option name per kind of choice: ``method`` for a formulation block's single encoding
(``LogSOS2``, ``SquareUpperPWL``, ``SquareLowerBound``); in the blocks that assemble them,
``sos`` for the encoding of their SOS weights and ``lower`` for how squares are bounded below
("tangent" or "conic").

:class:`Mechanism` declares the mechanism's variables, shared by the MICP and the refinement
(:mod:`linkage_micp.blocks.mechanism`).

Generic formulations: :class:`LogSOS1`, :class:`LogSOS2`, :class:`LogChoice` (Vielma and
Nemhauser 2011), :class:`SquareUpperPWL` (Eq. upper), :class:`SquareLowerBound`,
:class:`SectorCone` (Eq. sectorFinal). The linkage blocks of Eq. MICP: :class:`NodeState`
(Eq. state), :class:`Connectivity` (Eq. connectivity), :class:`InfluenceFlow` (Eq. balance),
:class:`MotorFlow` (Eq. balance2), :class:`RodVectors` (Eq. distanceDef), :class:`Equidistance`
(Eq. equidistant), :class:`MinLength` (Eq. miniLength), :class:`CrankRotation` (Eq. rotation),
:class:`TrajectoryObjective` (Eq. MICP). Beyond the paper: :class:`RodLengthSectors`, a sector
relaxation of constant rod length (``L cos(w/2) <= |D| <= L / cos(pi/P)`` at every sample), the
default of :func:`linkage_micp.model.build_model`, and :class:`EndEffectorAnchorCuts`, the
proven error bounds of an end effector hung from a fixed node or the motor node, and
:class:`CrankOrder`, the crank pin's sectors in order with one wrap (free timing).
"""

from .anchor import EndEffectorAnchorCuts
from .base import BuildRecord, LibraryBlockData
from .class_cuts import ClassBoundCuts
from .connectivity import Connectivity
from .crank_order import CrankOrder
from .distance import RodVectors
from .equidistance import Equidistance
from .flow import InfluenceFlow, MotorFlow
from .mechanism import Mechanism, Start
from .min_length import MinLength
from .objective import TrajectoryObjective
from .rod_length import RodLengthSectors
from .rotation import CrankRotation
from .sectors import SectorCone, guaranteed_angle_range
from .sos import LogChoice, LogSOS1, LogSOS2
from .squares import DEFAULT_TANGENTS, SquareLowerBound, SquareUpperPWL
from .state import NodeState

__all__ = [
    "LogSOS1", "LogSOS2", "LogChoice",
    "SquareUpperPWL", "SquareLowerBound", "DEFAULT_TANGENTS",
    "SectorCone", "guaranteed_angle_range",
    "NodeState", "Connectivity", "InfluenceFlow", "MotorFlow", "RodVectors", "Equidistance",
    "MinLength", "CrankRotation", "TrajectoryObjective", "RodLengthSectors", "EndEffectorAnchorCuts",
    "ClassBoundCuts", "CrankOrder", "Mechanism", "Start", "LibraryBlockData", "BuildRecord",
]
