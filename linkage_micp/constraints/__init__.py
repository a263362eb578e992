"""Design constraints a user imposes on the mechanism (beyond the paper): a pinned crank centre
or pivot, a region the pivots must stay in, regions no node may enter, rod-length and size limits.

Each constraint is one object, in user units, that knows how to

* state itself once on the mechanism's variables (``build(block)``, against
  ``block.model().mechanism``, the :class:`~linkage_micp.blocks.mechanism.Mechanism` that the
  MICP of :func:`linkage_micp.model.build_model` and the refinement of
  :func:`linkage_micp.refine.refine` both carry): the same rules serve both models, because the
  topology's indicators are binaries in the MICP and fixed Params in the refinement, and a
  choice the MICP makes by binaries (which edge of a forbidden region, which fixed node at a
  pivot) is a fixed variable in the refinement, whose rows for the choices not made are dropped.
  :func:`apply_to_micp` and :func:`refine_extra` make one
  :class:`~linkage_micp.constraints.base.DesignConstraintBlock` per constraint under
  ``model.design_constraints``;
* state itself on the incumbent engine's least-squares fits (``build_fit(fit)``, a
  :class:`linkage_micp.incumbent.FitSetup`): pinned points become fixed parameters of every
  start and fit, the others hinge penalties on the fitting grid (between the samples too), so
  that the fits already meet what refinement then imposes exactly;
* check a returned linkage over the dense cycle (``violations(simulation)``; :func:`check`);
* write its share of a MIP start (``assign(block, start)``, its own binaries).

Polygons are convex, counter-clockwise vertex lists ``[(x, y), ...]``
(:mod:`linkage_micp.constraints.regions`).

A user's own constraint is written the same way, once, and holds in both models; e.g. the crank
centre left of ``x = x0`` (user units)::

    import pyomo.environ as pyo
    from linkage_micp.constraints import DesignConstraint

    def _left_rule(b):
        mech = b.mechanism
        return mech.c[0] <= (b.constraint.x0 - mech.offset[0]) / mech.scale

    class CentreLeftOf(DesignConstraint):
        def __init__(self, x0):
            self.x0 = x0

        def build(self, block):
            block.left = pyo.Constraint(rule=_left_rule)

        def violations(self, simulation):
            x = simulation.linkage.motor.center[0]
            return [] if x <= self.x0 + 1e-7 else [f"crank centre at x = {x} > {self.x0}"]

Everything is stated on the nodes (and the crank centre) at the samples: the MICP and the
refinement see the ``T`` target samples, :func:`check` the dense cycle. Deliberately not added:
rods crossing a forbidden region between two nodes outside it, and samples between the ``T``
samples in the solvers (a node may cut a corner of a forbidden polygon between two samples;
:func:`check` reports it).
"""

from ..blocks.mechanism import CIRCLE_POINTS
from .base import (CHECK_TOLERANCE, DesignConstraint, DesignConstraintBlock, admits, apply_to_micp, check,
                   refine_extra, simulation_violations)
from .points import FixedCentre, FixedPivot
from .regions import BoundedRegion, ForbiddenRegion
from .sizes import RodLengthLimits, SizeLimits

__all__ = ["DesignConstraint", "FixedCentre", "FixedPivot", "BoundedRegion", "ForbiddenRegion", "RodLengthLimits",
           "SizeLimits", "apply_to_micp", "refine_extra", "check", "simulation_violations", "admits", "CHECK_TOLERANCE",
           "CIRCLE_POINTS", "DesignConstraintBlock"]
