"""The incumbent engine's schedule: how much it fits (its default work), which topologies, with
how many starts in round 0, how many survive each round of successive halving
(:mod:`~linkage_micp.incumbent.halving`), and, from K = 7, the deep search's box and refinement
share. :func:`~linkage_micp.incumbent.engine.find_incumbents` runs it.
"""

from __future__ import annotations

from ..enumeration import irredundant_up_to, topologies_up_to
from ..topology import Topology
from .halving import halving_work

__all__ = ["DEFAULT_WORK", "DEEP_FROM", "DEEP_STARTS", "SCREEN_FROM", "DEEP_REFINED", "DEEP_BOX", "DEEP_FINISH_SHARE",
           "KEEP", "MAX_STARTS", "deep_search", "default_starts", "searched_topologies", "default_work"]

DEFAULT_WORK = 1200
"""Default work budget of :func:`~linkage_micp.incumbent.engine.find_incumbents`: starts fitted to convergence, summed over its
fits (a fit of ``n`` starts per crank direction costs ``2 n``): for K = 6 one full round over
its 65 topologies and a little of the next. On the 2 cores of the development machine, shared
(load average 4-5.5), the 20-sample heart curve spends it in 17 s at K = 4, 31 s at K = 5 and
43 s at K = 6 (a minimum angle of 20 degrees, which doubles the fitting grid, cost 1.5-2.3x as
much at the same work); an exact fit stops the search far sooner."""

DEEP_FROM = 7
"""Smallest ``max_nodes`` of the deep search (:func:`deep_search`): from K = 7 the engine skips
the :func:`~linkage_micp.enumeration.redundant` topologies, screens every other one with
:func:`default_starts` starts and runs the successive halving to its end (:func:`default_work`)."""

DEEP_STARTS = 2
"""Starts per crank direction of round 0 from :data:`SCREEN_FROM` nodes (:func:`default_starts`):
2 starts cost about half as much as 8 (a fit's cost is mostly its Levenberg-Marquardt iterations
over all its starts at once) and reach every topology twice as soon."""

SCREEN_FROM = 8
"""Smallest ``max_nodes`` whose round 0 screens with :data:`DEEP_STARTS` starts instead of 8: the
1,049 topologies of up to 8 nodes, whose 2-start halving the clock already cuts. At K = 7 (149)
8 starts fit in the time and rank the hidden topology of ``benchmarks/deep_recovery.py``'s cases
1-4 26th, 1st, 19th and 46th, where 2 starts ranked it 92nd, 10th, 17th and 77th and lost case 1
(``docs/scaling.md``)."""

DEEP_REFINED = 8
"""Topologies whose best candidates the deep search refines at its end (the final leader alone
up to K = 6). The least squares often stalls near an exact fit that the exact refinement then
reaches: on hidden 8-node targets, 64-start fits of the hidden topology at rms_rel 6.2e-4,
1.0e-4 and 5.7e-3 refined to 1.3e-5, 6.2e-6 and 2.1e-4 (0.3-1 s of Ipopt each), so the leader
alone is too narrow a net."""

DEEP_FINISH_SHARE = 0.1
"""Share of the deep search's time budget kept for refining its :data:`DEEP_REFINED` leaders at
its end: the fitting rounds stop at the rest, so that a search the clock stops still refines."""

DEEP_BOX = 10.0
"""The soft ``box`` (normalized units: target sizes) of the deep search's fits, and the hard one
of their refinement (``synthesis.incumbents``; 5 up to K = 6). Longer chains reach further: of
150 random non-degenerate 7-node linkages 6.7 % have a node more than 5 target sizes from the
path's centre (8-node: 8 %); on such a case (``benchmarks/deep_recovery.py`` K = 7 case 1) 512
to 4,096 starts of its own topology ended at rms_rel 3.0e-4 or more in the box of 5."""

KEEP = 4
"""The fewest topologies a round of :func:`~linkage_micp.incumbent.engine.find_incumbents` keeps (its ``keep``)."""

MAX_STARTS = 256
"""The most starts per crank direction of a fit of :func:`~linkage_micp.incumbent.engine.find_incumbents` (its ``max_starts``)."""


def deep_search(max_nodes: int) -> bool:
    """Whether :func:`~linkage_micp.incumbent.engine.find_incumbents` over topologies of up to ``max_nodes`` nodes is the deep
    search (from :data:`DEEP_FROM` nodes): irredundant topologies only, the successive halving
    to its end, leaders refined only near the target (:func:`~linkage_micp.incumbent.engine.default_refine_below`)."""
    return max_nodes >= DEEP_FROM


def default_starts(max_nodes: int) -> int:
    """The default ``n_starts`` of :func:`~linkage_micp.incumbent.engine.find_incumbents`: 8, :data:`DEEP_STARTS` from
    :data:`SCREEN_FROM` nodes."""
    return DEEP_STARTS if max_nodes >= SCREEN_FROM else 8


def searched_topologies(max_nodes: int) -> list[Topology]:
    """The topologies :func:`~linkage_micp.incumbent.engine.find_incumbents` fits (before its ``admit``), smallest first: every
    one of :func:`~linkage_micp.enumeration.topologies_up_to` up to K = 6; in the deep search
    only the irredundant ones (:func:`~linkage_micp.enumeration.irredundant_up_to`: 149 of 291
    at K = 7, 1,049 of 2,136 at K = 8), whose curves include every curve the others trace (a
    rehung node's transmission angle differs, and ``admit`` may refuse the smaller topology)."""
    return irredundant_up_to(max_nodes) if deep_search(max_nodes) else topologies_up_to(max_nodes)


def default_work(max_nodes: int, n_starts: int | None = None, directions: int = 2) -> int:
    """The default work budget of :func:`~linkage_micp.incumbent.engine.find_incumbents` for topologies of up to ``max_nodes``
    nodes: :data:`DEFAULT_WORK` up to K = 6; in the deep search the whole successive halving
    (:func:`~linkage_micp.incumbent.halving.halving_work`) over :func:`searched_topologies` from
    ``n_starts`` (None: :func:`default_starts`) starts per direction down to :data:`KEEP`
    topologies (K = 7: 16,816 starts; K = 8: 38,844); the wall-clock budget usually stops a
    K = 8 search first."""
    if not deep_search(max_nodes):
        return DEFAULT_WORK
    n_starts = default_starts(max_nodes) if n_starts is None else n_starts
    return halving_work(len(searched_topologies(max_nodes)), n_starts, MAX_STARTS, KEEP) * directions
