"""Every canonical topology of a given size (paper Sec. 4.1), up to isomorphism.

The MICP searches topology and geometry jointly; the incumbent engine instead walks the (small)
set of topologies one by one and fits the geometry of each (:mod:`linkage_micp.incumbent`). This
module lists that set: every :class:`~linkage_micp.topology.Topology` with exactly ``K`` nodes in
the MICP's numbering (node 0 the motor, node ``K-1`` the movable end effector, each movable node
with two distinct parents of lower index) that breaks none of the rules of
:func:`~linkage_micp.topology.validate_topology`, one per isomorphism class.

Two numberings of the same mechanism are the same topology: duplicates are removed by
:func:`~linkage_micp.topology.canonical_form` (a relabelling-invariant representative; the motor
node, and through it the crank centre, is its own kind, so a fixed pivot is never exchanged with
the driving crank). Counts: 1, 2, 8, 39, 241, 1845 topologies for ``K = 3 ... 8``.

Some of them add nothing to the curves smaller ones trace (:func:`redundant`: a node that is a
rigid point of a link all of whose children are rigid points of the same link): 0, 4, 18, 120,
945 for ``K = 4 ... 8``. The incumbent engine's deep search (beyond ``K = 6``) skips them
(:func:`irredundant_up_to`).
"""

from __future__ import annotations

from functools import lru_cache
from itertools import combinations

from .errors import OptionsError
from .linkage import FIXED, MOTOR, MOVABLE
from .topology import Topology, canonical_form, validate_topology

__all__ = ["MAX_ENUMERATED_NODES", "enumerate_topologies", "topologies_up_to", "rigid_extensions", "redundant",
           "irredundant_up_to"]

MAX_ENUMERATED_NODES = 8
"""Largest ``K`` enumerated (1845 topologies; ``K = 9`` would be tens of thousands)."""


def _numberings(n_nodes: int) -> list[Topology]:
    """Every numbered topology of ``n_nodes`` nodes that can pass the rules: motor first,
    movable end effector last, each node in between fixed or movable on two earlier parents that
    are not both fixed (rule ``both_parents_fixed``), and every node but the end effector a parent
    of a later node (necessary for rule ``influences_end_effector``). Both are checked while
    numbering because they prune the search early; :func:`validate_topology` still judges all."""
    out: list[Topology] = []

    def extend(kinds: list[str], parents: list[tuple[int, int] | None], childless: frozenset[int]) -> None:
        i = len(kinds)
        if i == n_nodes:
            if childless == {n_nodes - 1}:
                out.append(Topology(tuple(kinds), tuple(parents), n_nodes - 1))
            return
        if len(childless) > 2 * (n_nodes - i):
            return
        if i < n_nodes - 1:
            extend([*kinds, FIXED], [*parents, None], childless | {i})
        for pair in combinations(range(i), 2):
            if kinds[pair[0]] != FIXED or kinds[pair[1]] != FIXED:
                extend([*kinds, MOVABLE], [*parents, pair], (childless - set(pair)) | {i})

    extend([MOTOR], [None], frozenset({0}))
    return out


@lru_cache(maxsize=None)
def _enumerate(n_nodes: int) -> tuple[Topology, ...]:
    """Cached body of :func:`enumerate_topologies`, as an immutable tuple."""
    seen: dict[Topology, None] = {}
    for numbered in _numberings(n_nodes):
        if not validate_topology(numbered):
            seen.setdefault(canonical_form(numbered), None)
    return tuple(seen)


def _check_size(n_nodes: int, name: str) -> int:
    if isinstance(n_nodes, bool) or int(n_nodes) != n_nodes or not 3 <= n_nodes <= MAX_ENUMERATED_NODES:
        raise OptionsError(
            f"{name}: n_nodes must be an integer from 3 to {MAX_ENUMERATED_NODES}, got {n_nodes!r}; "
            "larger mechanisms are the MICP's job (build_model with a larger K)"
        )
    return int(n_nodes)


def enumerate_topologies(n_nodes: int) -> list[Topology]:
    """Every valid topology with exactly ``n_nodes`` nodes, one per isomorphism class.

    Each is in canonical form (:func:`~linkage_micp.topology.canonical_form`): motor node 0, end
    effector ``n_nodes - 1``, and passes :func:`~linkage_micp.topology.validate_topology`.
    Results are cached per size (``K = 7`` and ``K = 8`` take a fraction of a second and a few
    seconds the first time). The order is deterministic.
    """
    return list(_enumerate(_check_size(n_nodes, "enumerate_topologies")))


def topologies_up_to(max_nodes: int) -> list[Topology]:
    """Every valid topology with 3 to ``max_nodes`` nodes, smallest first."""
    top = _check_size(max_nodes, "topologies_up_to")
    return [t for k in range(3, top + 1) for t in _enumerate(k)]


def rigid_extensions(topology: Topology) -> dict[int, int]:
    """The movable nodes whose two parents already lie on one rigid body (ground, crank, or a
    link grown from a dyad's rod), each mapped to the number of that body: such a node moves
    rigidly with the body, a point of a ternary (or larger) link. Bodies are numbered as found:
    0 the ground (fixed pivots), 1 the crank, then two per dyad (its rods to either parent)."""
    ground = {-1} | {i for i, k in enumerate(topology.kinds) if k == FIXED}
    bodies = [ground, {-1, 0}]
    extension: dict[int, int] = {}
    for n, parents in enumerate(topology.parents):
        if parents is None:
            continue
        common = [b for b, body in enumerate(bodies) if set(parents) <= body]
        if common:
            bodies[common[0]].add(n)
            extension[n] = common[0]
        else:
            bodies += [{n, parents[0]}, {n, parents[1]}]
    return extension


def redundant(topology: Topology) -> bool:
    """Whether a smaller topology traces every curve ``topology`` traces: some node other than
    the end effector is a rigid point of a body (:func:`rigid_extensions`) whose children all
    are rigid points of that same body; the node can be left out and its children hung on the
    body's own nodes, which moves none of them."""
    extension = rigid_extensions(topology)
    for n, body in extension.items():
        children = [c for c, pair in enumerate(topology.parents) if pair and n in pair]
        if n != topology.end_effector and all(extension.get(c) == body for c in children):
            return True
    return False


def irredundant_up_to(max_nodes: int) -> list[Topology]:
    """The topologies of :func:`topologies_up_to` that are not :func:`redundant`, smallest first
    (1 + 2 + 4 + 21 + 121 + 900 for ``K = 3 ... 8``)."""
    return [t for t in topologies_up_to(max_nodes) if not redundant(t)]
