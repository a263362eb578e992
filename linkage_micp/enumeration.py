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

The search (:func:`search_topologies`) takes seconds at ``K = 8`` (5 s on a quiet core), which
every synthesis at that size would pay before its first fit; so its result ships with the
package as a table (``data/topologies.json``, :data:`TABLE`), which :func:`enumerate_topologies`
reads. ``python -m linkage_micp.enumeration`` rewrites the table from the search, and the test
suite checks that the two agree, order included.
"""

from __future__ import annotations

import json
import sys
from functools import lru_cache
from importlib import resources
from itertools import combinations
from pathlib import Path

from .errors import OptionsError
from .linkage import FIXED, MOTOR, MOVABLE
from .topology import Topology, canonical_form, validate_topology

__all__ = ["MAX_ENUMERATED_NODES", "TABLE", "search_topologies", "encode", "decode", "write_table",
           "enumerate_topologies", "topologies_up_to", "rigid_extensions", "redundant",
           "irredundant_up_to"]

MAX_ENUMERATED_NODES = 8
"""Largest ``K`` enumerated (1845 topologies; ``K = 9`` would be tens of thousands)."""

TABLE = "topologies.json"
"""The shipped result of :func:`search_topologies` for every ``K`` from 3 to
:data:`MAX_ENUMERATED_NODES`, in the package's ``data`` folder: one :func:`encode` string per
topology, in the search's order."""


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


def search_topologies(n_nodes: int) -> tuple[Topology, ...]:
    """The enumeration itself: the canonical form of every numbering of :func:`_numberings` that
    :func:`~linkage_micp.topology.validate_topology` passes, first occurrence kept (the order of
    :func:`enumerate_topologies`)."""
    seen: dict[Topology, None] = {}
    for numbered in _numberings(_check_size(n_nodes, "search_topologies")):
        if not validate_topology(numbered):
            seen.setdefault(canonical_form(numbered), None)
    return tuple(seen)


def encode(topology: Topology) -> str:
    """A canonical topology as one line of :data:`TABLE`: a token per node, ``M`` the motor,
    ``F`` a fixed pivot, two digits the parents of a movable node (the end effector is the last
    node): ``"M F 01 02"`` is a four-bar's coupler point."""
    if topology.end_effector != topology.size - 1:
        raise OptionsError(f"encode: the end effector must be the last node (canonical form), got {topology!r}")
    return " ".join("M" if kind == MOTOR else "F" if kind == FIXED else "".join(map(str, parents))
                    for kind, parents in zip(topology.kinds, topology.parents))


def decode(line: str) -> Topology:
    """The :class:`~linkage_micp.topology.Topology` of one :func:`encode` line."""
    tokens = line.split()
    kinds = tuple(MOTOR if t == "M" else FIXED if t == "F" else MOVABLE for t in tokens)
    parents = tuple(None if t in ("M", "F") else tuple(int(c) for c in t) for t in tokens)
    return Topology(kinds, parents, len(tokens) - 1)


@lru_cache(maxsize=None)
def _table() -> dict[str, list[str]]:
    return json.loads(resources.files("linkage_micp").joinpath("data", TABLE).read_text())["topologies"]


@lru_cache(maxsize=None)
def _enumerate(n_nodes: int) -> tuple[Topology, ...]:
    """Cached body of :func:`enumerate_topologies`, as an immutable tuple: the shipped table."""
    return tuple(decode(line) for line in _table()[str(n_nodes)])


def write_table(path: str | Path) -> Path:
    """Write :data:`TABLE` to ``path`` from :func:`search_topologies` (every ``K`` from 3 to
    :data:`MAX_ENUMERATED_NODES`)."""
    sizes = range(3, MAX_ENUMERATED_NODES + 1)
    data = {"about": "linkage_micp.enumeration.search_topologies(K), one encode() line per topology, "
                     "rewritten by python -m linkage_micp.enumeration",
            "topologies": {str(k): [encode(t) for t in search_topologies(k)] for k in sizes}}
    path = Path(path)
    path.write_text(json.dumps(data, indent=0) + "\n")
    return path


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
    Read from the shipped :data:`TABLE` (:func:`search_topologies`' result, milliseconds where the
    search takes seconds at ``K = 8``) and cached per size. The order is deterministic.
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


if __name__ == "__main__":
    print(write_table(Path(__file__).parent / "data" / TABLE), file=sys.stderr)
