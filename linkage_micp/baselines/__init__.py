"""The simulated-annealing baseline of the paper's evaluation (after Zhu et al. 2012).

The paper compares its MICP against a re-implementation of the stochastic search of Zhu et al.,
*Motion-guided mechanical toy modeling* (SIGGRAPH Asia 2012): a random walk over linkages of up
to ``K`` nodes that changes either the geometry or the topology, keeps only *valid* mechanisms and
accepts a move by the Metropolis rule under a cooling temperature. This module is that baseline:

- **State.** A linkage in the MICP's node order (motor node 0, end effector last), in the
  normalized units of :func:`linkage_micp.target.normalize`: crank centre, radius, phase and
  direction; fixed-pivot positions; two rod lengths and an orientation per movable node.
- **Start.** ``initial``, or a random valid four-bar
  (:func:`linkage_micp.references.random_linkage`) whose end-effector path is scaled and moved
  onto the target's bounding box.
- **Moves.** With probabilities ``p_add`` and ``p_remove`` a topology move (when the node count
  stays in ``[4, K]``), otherwise a geometric move drawn uniformly from those that apply
  (Gaussian steps of standard deviation ``step`` in normalized units, ``step`` cooling from
  ``step_start`` to ``step_end``):

  ==================  ==========================================================================
  ``rod_length``      one rod length of one movable node ``+= N(0, step)``
  ``fixed_pivot``     one fixed pivot ``+= N(0, step)`` in x and y
  ``crank_centre``    the crank centre ``+= N(0, step)``
  ``crank_radius``    the crank radius ``+= N(0, step)``
  ``crank_phase``     the crank phase ``+= N(0, pi * step)`` radians (the timing of the curve)
  ``translate``       the whole mechanism (crank centre and every fixed pivot) ``+= N(0, step)``
  ``rotate``          the whole mechanism turned by ``N(0, pi * step)`` radians about the
                      target's centre (crank phase turned with it)
  ``scale``           the whole mechanism (positions, rods, crank radius) scaled by
                      ``exp(N(0, step))`` about the target's centre
  ``orientation``     one movable node switches to its other circle intersection
  ``direction``       the crank turns the other way
  ``add``             a new movable node, hung from two random distinct earlier nodes (with
                      probability ``p_new_pivot`` one of them a new random fixed pivot, two nodes
                      added), its rods the distances to a pose at crank angle 0 drawn around the
                      current end effector's (so it assembles there and starts on a nearby
                      path); the new node becomes the end effector
  ``remove``          the end effector is deleted, with any fixed pivot left without a child;
                      the last remaining movable node becomes the end effector
  ==================  ==========================================================================

- **Validity.** A candidate is valid when its topology passes
  :func:`linkage_micp.topology.validate_topology` and it assembles at ``check_steps`` equal crank
  angles and at the target's ``T`` angles with ``|sin mu| >= sin(min_transmission_angle)`` at
  every dyad (the distance from singularity of :mod:`linkage_micp.kinematics`). An inner loop
  draws candidates until one is valid; only then does the Metropolis rule decide. Every candidate
  drawn counts as one sample of the budget.
- **Objective.** The exact squared trajectory error at the target's samples, as a mean:
  ``E = sum_d |E(t_d) - target_d|^2 / T`` in normalized units, i.e. ``rms_rel^2``; the mechanism
  lives in the target's frame (no similarity is fitted). With ``timing="free"``
  (``docs/timing.md``) the rows are ordered points and ``t_d`` are the best ordered crank angles
  among the ``check_steps`` equal ones (the monotone dynamic programme of
  :func:`linkage_micp.timing.ordered_sum_sq`); validity is checked at those equal angles only. A worse candidate is accepted with
  probability ``exp(-(E' - E) / temperature)``; the temperature cools geometrically from
  ``t_start`` to ``t_end`` over the budget (or the time limit, whichever is further along).

The kinematics are the closed-form dyad of :func:`linkage_micp.kinematics.dyad`, vectorized over
all crank angles at once and stopped at the first node that fails
(:mod:`linkage_micp.baselines.mechanism`); the moves are in :mod:`linkage_micp.baselines.moves`,
the search in :mod:`linkage_micp.baselines.annealing`. The returned linkage is scored by
:func:`linkage_micp.verify.verify` under the run's timing.
"""

from .annealing import AnnealingResult, simulated_annealing
from .moves import GEOMETRIC_MOVES

__all__ = ["simulated_annealing", "AnnealingResult", "GEOMETRIC_MOVES"]
