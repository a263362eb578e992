"""Fast incumbents: multi-start least-squares fits of the geometry of enumerated topologies.

The MICP (Eq. MICP) proves global optimality, but a branch-and-bound solver without a good
incumbent wastes most of its time; this module finds excellent incumbents in seconds, which the
pipeline hands to the solver as a MIP start. For a fixed topology the geometry is the continuous
part of the paper's exact problem (Eq. NLP); here it is fitted by least squares:

- parameters: the crank centre ``c`` and the positions at crank angle 0 of every node (the motor
  node's position fixes the crank radius and phase; the rod lengths follow from the pose, as in
  :meth:`Linkage.from_pose`); each movable node keeps the orientation of its starting pose;
  parameters a design constraint pins (a fixed crank centre or pivot, :class:`FitSetup`) are
  fixed: their Levenberg-Marquardt step is zero;
- residuals: the end-effector error ``E(t_d) - target_d`` at the ``T`` crank steps
  ``t_d = 2*pi*d/T`` (the objective of Eq. NLP); the design constraints' penalties on the
  fitting grid (:data:`Penalty`: regions, rod limits; from the start); a soft box
  ``max(0, |x_j| - box)`` on every coordinate (the bounds of Eq. NLP; wide,
  :data:`~linkage_micp.incumbent.fit.ANGLE_BOX`, under a minimum angle: far pivots keep the
  angle large); and, in a second phase,
  the soft singularity penalty ``weight * max(0, min_sin - |sin|)`` of every dyad at
  ``substeps * T`` equally spaced crank angles (the transmission-angle constraint of Eq. NLP,
  softened; ``min_sin`` is the user's minimum angle plus a margin in the pipeline). The penalty
  is added only once the fit has converged: the path to an exact fit often crosses near-singular
  poses, and penalizing them from the start stalls the fit far from it;
- assembly: a step after which some dyad's circles fail to meet (``h2 < 0`` in
  :func:`~linkage_micp.kinematics.dyad`) at one of those angles is rejected, so every iterate
  assembles on the fitting grid (an infinite barrier);
- solver: Levenberg-Marquardt with Marquardt's diagonal scaling, run on all starts of a topology
  at once (in chunks that bound the memory), with the exact Jacobian (forward-mode through the
  dyads: implicit differentiation of the circle equations).

Starts are random linkages of the topology, drawn as
:func:`~linkage_micp.references.random_paths` draws them for
:func:`~linkage_micp.references.random_linkage` (each dyad assembling over the cycle with at
least the wanted ``|sin|``), each moved onto the target by the similarity, crank
phase and direction that best map its end-effector curve onto the target (Procrustes, by FFT
over all ``2T`` restarts; about the pinned point when one is pinned): the fits then start from
the target's shape rather than from random placements, which raises the share of starts that
reach an exact fit tenfold on the hard 5- and 6-node targets of
``benchmarks/incumbent_recovery.py``. They are screened by their initial residual, raced for a
few iterations, and the best are fitted to convergence. :func:`find_incumbents` runs this over
:func:`~linkage_micp.enumeration.topologies_up_to` in rounds of successive halving under a work
budget (starts fitted; the wall-clock budget only stops work), re-simulates the best fits
exactly (:func:`~linkage_micp.kinematics.trajectory_error`, dense full cycle), hands a fit to the
optional exact refinement only when it beats every candidate so far, and ranks the topologies
by their best exact error.

Under free timing (``timing="free"``, ``docs/timing.md``) the rows are ordered points and the
``T`` sample angles are variables of the same Levenberg-Marquardt fit, monotone by construction:
``t_0 = 0`` and positive gaps ``2*pi*softmax(z)`` of ``T`` logits, one fixed
(:mod:`~linkage_micp.incumbent.angles`); their exact derivatives run through the crank pin and
the dyads like the geometry's. The starts are aligned onto the target resampled uniformly in
arc length, with angles uniform in arc length; the best fits are settled by alternation (angles
re-matched by :func:`~linkage_micp.timing.match_timing`, refitted from there, the better kept, a
bounded number of rounds), and every fit and candidate is scored by its ordered matched error,
the one verification reports, and carries its matched angles.

The package's modules: :mod:`~linkage_micp.incumbent.angles` (the free-timing angle
parametrization), :mod:`~linkage_micp.incumbent.problem` (parameters, forward kinematics
with derivatives, residuals), :mod:`~linkage_micp.incumbent.kernel` (that forward kinematics
compiled), :mod:`~linkage_micp.incumbent.starts` (random and aligned starts,
pinned nodes), :mod:`~linkage_micp.incumbent.least_squares` (Levenberg-Marquardt, :func:`hinge`),
:mod:`~linkage_micp.incumbent.fit` (:class:`FitSetup`, :func:`fit_topology`),
:mod:`~linkage_micp.incumbent.halving` (successive halving), :mod:`~linkage_micp.incumbent.schedule`
(the work, topologies and starts per K), :mod:`~linkage_micp.incumbent.pool`
(each round's fits as tasks on a :class:`~linkage_micp.runner.Runner`, taken in order) and
:mod:`~linkage_micp.incumbent.engine` (:func:`find_incumbents`); every formula of the mechanism
is :mod:`linkage_micp.kinematics.core`'s.
"""

from __future__ import annotations

from .engine import Candidate, Incumbents, default_refine_below, find_incumbents
from .fit import Fit, FitSetup, fit_topology
from .least_squares import hinge
from .problem import FitView, Penalty
from .schedule import DEFAULT_WORK, default_work

__all__ = ["Fit", "Candidate", "Incumbents", "FitSetup", "FitView", "Penalty", "hinge", "fit_topology", "find_incumbents",
           "DEFAULT_WORK", "default_refine_below", "default_work"]
