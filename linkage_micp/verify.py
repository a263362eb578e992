"""Full-cycle verification: the last check every answer passes before it is returned.

The MICP and the refinement see the mechanism only at the ``T`` target samples; a linkage that
satisfies every sample can still lock, or pass near a dead-centre pose, between two of them. This
module re-simulates the whole cycle densely and applies the paper's symbolic rules (Sec. 4.1), so
an answer is *valid* only when

- its topology has no violation of :func:`linkage_micp.topology.validate_topology`,
- it assembles at every one of ``dense`` equal crank steps and at every target sample, and
- the transmission angle ``mu`` at every dyad stays in ``[mu_min, pi - mu_min]`` over the whole
  cycle, i.e. ``|sin mu| >= sin(mu_min)`` (the exact counterpart of the MICP's sector guarantee),
- and every design constraint the user gave (fixed centre, regions, rod lengths) holds over the
  whole cycle.

With ``timing="free"`` (``docs/timing.md``) the target's rows are ordered points: the error is
taken at the crank angles the library matches to them itself
(:func:`linkage_micp.timing.match_timing`: dense dynamic programme, order enforced, continuous
polish), the linkage must assemble there too, and the record adds the matched angles and the
Chamfer and Hausdorff distances between the dense path and the target polyline.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import ArrayLike

from .errors import OptionsError
from .kinematics import DENSE_STEPS, Simulation, TrajectoryError, crank_angles, simulate, trajectory_error
from .linkage import Linkage
from .target import check_target
from .timing import MatchedTiming, check_timing, match_timing, ordered_target
from .topology import Violation, validate_topology

if TYPE_CHECKING:
    from .constraints import DesignConstraint

__all__ = ["Verification", "verify", "DEFAULT_MIN_TRANSMISSION_ANGLE"]

DEFAULT_MIN_TRANSMISSION_ANGLE = math.radians(5.0)
"""Default smallest admissible transmission angle (radians): 5 degrees keeps every answer clear of
dead-centre poses while admitting the exact answer of most targets traced by real mechanisms
(random dyad-built linkages pass below 10 degrees often; Jansen's linkage reaches 8.8 degrees).
Designers who want stiffer transmission pass a larger value."""


@dataclass(frozen=True)
class Verification:
    """The verdict on one linkage against one target.

    ``error`` is the trajectory error of ``shared/linkage-format.md``: at the crank angles
    ``2*pi*d/T`` (timed), or at the matched angles (free timing; then ``matched`` is the
    :class:`~linkage_micp.timing.MatchedTiming` record it comes from, else None).
    """

    valid: bool
    error: TrajectoryError
    min_transmission_angle: float
    violations: tuple[Violation, ...] = ()
    reasons: tuple[str, ...] = field(default=())
    matched: MatchedTiming | None = None

    @property
    def timing(self) -> str:
        """``"timed"`` or ``"free"``: how the error was taken."""
        return "timed" if self.matched is None else "free"

    @property
    def transmission_angle(self) -> float:
        """Smallest transmission angle over the dense cycle, in radians (0 when it locks)."""
        return math.asin(min(1.0, self.error.min_sin_angle))

    @property
    def angles(self) -> np.ndarray:
        """The crank angle of each row ``(T,)``: ``2*pi*d/T`` (timed) or the matched angles (free)."""
        return crank_angles(len(self.error.errors)) if self.matched is None else self.matched.angles

    @property
    def chamfer(self) -> float | None:
        """Chamfer distance between the dense path and the target polyline over the larger side
        of the target's bounding box (free timing; None when timed)."""
        return None if self.matched is None else self.matched.chamfer

    @property
    def hausdorff(self) -> float | None:
        """Hausdorff distance, normalized like :attr:`chamfer` (free timing; None when timed)."""
        return None if self.matched is None else self.matched.hausdorff

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary; under free timing the error's keys come with those of
        :meth:`MatchedTiming.to_dict` (``timing``, ``closed``, ``angles``, ``order_holds``,
        ``proven``, ``nearest_rms_rel``, ``chamfer``, ``hausdorff``)."""
        return {
            "valid": self.valid,
            "reasons": list(self.reasons),
            "min_transmission_angle_deg": math.degrees(self.min_transmission_angle),
            "transmission_angle_deg": math.degrees(self.transmission_angle),
            "violations": [{"rule": v.rule, "nodes": list(v.nodes), "message": v.message} for v in self.violations],
            **(self.error if self.matched is None else self.matched).to_dict(),
        }


def _matched_error(linkage: Linkage, target: ArrayLike, closed: bool, full: Simulation
                   ) -> tuple[TrajectoryError, MatchedTiming]:
    """The free-timing error: :func:`match_timing` of the rows as given (after
    :func:`ordered_target` has checked them), as a :class:`TrajectoryError` at the matched angles."""
    ordered_target(target, closed)
    matched = match_timing(linkage, check_target(target), closed=closed, dense=len(full.angles), full=full)
    error = TrajectoryError(matched.sum_sq, matched.rms, matched.rms_rel, matched.assembles, matched.min_sin_angle,
                            matched.failure, matched.errors)
    return error, matched


def verify(
    linkage: Linkage,
    target: ArrayLike,
    *,
    min_transmission_angle: float = DEFAULT_MIN_TRANSMISSION_ANGLE,
    dense: int = DENSE_STEPS,
    constraints: Sequence[DesignConstraint] = (),
    timing: str = "timed",
    closed: bool = True,
) -> Verification:
    """Verify ``linkage`` against ``target`` ``(T, 2)``: topology, full-cycle assembly, transmission,
    and the user's design ``constraints`` (:mod:`linkage_micp.constraints`) over the dense cycle.

    ``timing="free"``: the rows are ordered points (``docs/timing.md``), scored at the angles
    :func:`~linkage_micp.timing.match_timing` finds over the ``dense`` cycle; ``closed`` says
    whether the curve closes (it chooses the path the shape distances compare). A target
    without 4 distinct points, of zero length or not finite is a TargetCurveError."""
    if not 0.0 <= min_transmission_angle < math.pi / 2:
        raise OptionsError(
            f"min_transmission_angle must be in [0, pi/2) radians, got {min_transmission_angle!r}"
        )
    check_timing(timing)
    violations = tuple(validate_topology(linkage))
    full = simulate(linkage, dense)
    matched = None
    if timing == "timed":
        error = trajectory_error(linkage, target, dense=dense, full=full)
    else:
        error, matched = _matched_error(linkage, target, closed, full)
    reasons = [f"topology: {v.rule}: {v.message}" for v in violations]
    if not error.assembles:
        f = error.failure
        reasons.append(f"locks at crank angle {math.degrees(f.angle):.2f} deg (node {f.node!r})")
    elif error.min_sin_angle < math.sin(min_transmission_angle):
        reasons.append(
            f"transmission angle drops to {math.degrees(math.asin(error.min_sin_angle)):.2f} deg, "
            f"below the minimum {math.degrees(min_transmission_angle):.2f} deg"
        )
    if constraints:
        from .constraints import simulation_violations

        reasons += [f"design constraint: {message}" for message in simulation_violations(full, constraints)]
    return Verification(not reasons, error, min_transmission_angle, violations, tuple(reasons), matched)
