"""Reusable Pyomo constraint blocks, one per idea of the paper.

Each block is a ``declare_custom_block(..., rule="build")`` component with keyword options
checked against its ``CONFIG``; it keeps Pyomo's default ctype (so every solver interface sees
it), records what it built (``method``, ``n_binaries``), and clones and pickles with its model::

    m.sq = SquareUpperPWL(x=m.x, lo=-2, hi=2, breakpoints=9)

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
from .connectivity import Connectivity
from .crank_order import CrankOrder
from .distance import RodVectors
from .equidistance import Equidistance
from .flow import InfluenceFlow, MotorFlow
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
    "CrankOrder",
]
