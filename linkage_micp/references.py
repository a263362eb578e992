"""Reference mechanisms: a Grashof four-bar, Jansen's linkage, a Watt six-bar, random linkages.

Every mechanism here assembles over the whole crank cycle and passes
:func:`linkage_micp.topology.validate_topology`; they are the known answers of the tests, the
demos and the benchmarks (targets traced by known linkages).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import OptionsError
from .kinematics import crank_angles, dyad, orientation, rod, simulate
from .linkage import FIXED, MOTOR, MOVABLE, Linkage, Motor, Node
from .topology import Topology, random_topology

__all__ = ["four_bar", "compact_four_bar", "compact_five_node", "jansen", "watt_six_bar", "random_linkage", "random_paths",
           "RandomPaths", "JANSEN_HOLY_NUMBERS"]

JANSEN_HOLY_NUMBERS = {
    "a": 38.0, "b": 41.5, "c": 39.3, "d": 40.1, "e": 55.8, "f": 39.4, "g": 36.7,
    "h": 65.7, "i": 49.0, "j": 50.0, "k": 61.9, "l": 7.8, "m": 15.0,
}
"""Theo Jansen's link lengths (``a``, ``l``: pivot offset from the crank axle; ``m``: crank)."""


def _crank_rocker_nodes() -> tuple[Node, Node, Node]:
    """Motor node, ground pivot and rocker pin of a Grashof crank-rocker.

    Crank 1 about the origin, ground link 4 along the x axis, coupler 3.5, rocker 3: shortest +
    longest = 5 <= 6.5 = the other two, the shortest link is the crank, so it turns fully.
    The rocker pin is above the ground line (orientation +1 is the open configuration).
    """
    return (
        Node("crank", MOTOR),
        Node("ground", FIXED, position=(4.0, 0.0)),
        Node("rocker", MOVABLE, parents=("crank", "ground"), lengths=(3.5, 3.0), orientation=1),
    )


def four_bar() -> Linkage:
    """A Grashof crank-rocker with a coupler point (``K = 4``): crank 1, ground 4, coupler 3.5,
    rocker 3; the end effector sits 2.5 from the crank pin and 2 from the rocker pin."""
    coupler = Node("coupler", MOVABLE, parents=("crank", "rocker"), lengths=(2.5, 2.0), orientation=1)
    return Linkage(Motor(center=(0.0, 0.0), radius=1.0), (*_crank_rocker_nodes(), coupler), "coupler")


def watt_six_bar() -> Linkage:
    """A Watt II six-bar (``K = 7``): the crank-rocker of :func:`four_bar` whose ternary rocker
    (ground, rocker pin, ``arm``) drives a second four-bar about ``ground2``; the end effector is
    a point of the link ``arm``-``follower``. Six links, seven revolute joints, one DOF."""
    nodes = (
        *_crank_rocker_nodes(),
        Node("arm", MOVABLE, parents=("rocker", "ground"), lengths=(2.0, 2.5), orientation=-1),
        Node("ground2", FIXED, position=(7.0, -1.0)),
        Node("follower", MOVABLE, parents=("arm", "ground2"), lengths=(4.0, 4.0), orientation=-1),
        Node("point", MOVABLE, parents=("arm", "follower"), lengths=(3.5, 4.0), orientation=-1),
    )
    return Linkage(Motor(center=(0.0, 0.0), radius=1.0), nodes, "point")


def compact_four_bar() -> Linkage:
    """A crank-rocker with a coupler point whose poses fit the MICP's default box (B = 1.5) once
    its coupler curve is normalized, with every transmission angle in [51, 129] degrees."""
    return Linkage(
        Motor(center=(0.0, 0.0), radius=0.27, phase=2.0),
        (Node("m", MOTOR), Node("f", FIXED, position=(0.85, -0.18)),
         Node("c", MOVABLE, parents=("m", "f"), lengths=(0.72, 0.56), orientation=1),
         Node("e", MOVABLE, parents=("m", "c"), lengths=(0.62, 0.92), orientation=-1)),
        "e",
    )


def compact_five_node() -> Linkage:
    """A five-node linkage whose T = 10 sample curve no four-node linkage traces, with poses
    that fit the MICP's default box (B = 1.5) once its curve is normalized.

    A crank-rocker (``m``, ``f``, ``c``) whose rocker carries ``d``; the end effector ``e`` is
    a dyad from the crank pin ``m`` to ``d`` (a Watt-type six-bar's five joints), so its curve
    is not a four-bar coupler curve. Checked (``benchmarks/micp_scaling.py`` records how):
    transmission angle >= 28.9 degrees over the dense cycle, normalized poses within
    ``[-0.994, 0.994]^2``, its start feasible for the default MICP options at K >= 5; the
    incumbent engine's best 3- or 4-node fit of the T = 10 samples has ``rms_rel`` 0.058
    (three seeds, 30-60 s each), while at K = 5 it recovers this linkage exactly in 4 s.
    """
    return Linkage(
        Motor(center=(0.0, 0.0), radius=0.24, phase=0.8),
        (Node("m", MOTOR), Node("f", FIXED, position=(0.37, -0.36)),
         Node("c", MOVABLE, parents=("m", "f"), lengths=(0.435, 0.56), orientation=-1),
         Node("d", MOVABLE, parents=("c", "f"), lengths=(0.73, 0.70), orientation=1),
         Node("e", MOVABLE, parents=("m", "d"), lengths=(0.235, 0.455), orientation=-1)),
        "e",
    )


def jansen() -> Linkage:
    """Theo Jansen's leg with the holy numbers (``K = 7``), crank axle at the origin.

    Nodes: the crank pin (motor, radius ``m``), the frame pivot at ``(-a, -l)``, ``upper``
    (``j`` from the crank pin, ``b`` from the pivot), ``lower`` (``k``, ``c``), ``back`` (``e``
    from ``upper``, ``d`` from the pivot: the triangle b-d-e), ``knee`` (``f`` from ``back``,
    ``g`` from ``lower``) and the ``foot`` (``h`` from ``knee``, ``i`` from ``lower``: the
    triangle g-h-i). Orientations give the walking configuration: ``upper`` above the pivot,
    ``lower``, ``knee`` and ``foot`` below, ``back`` behind.
    """
    n = JANSEN_HOLY_NUMBERS
    nodes = (
        Node("crank", MOTOR),
        Node("pivot", FIXED, position=(-n["a"], -n["l"])),
        Node("upper", MOVABLE, parents=("crank", "pivot"), lengths=(n["j"], n["b"]), orientation=-1),
        Node("lower", MOVABLE, parents=("crank", "pivot"), lengths=(n["k"], n["c"]), orientation=1),
        Node("back", MOVABLE, parents=("upper", "pivot"), lengths=(n["e"], n["d"]), orientation=-1),
        Node("knee", MOVABLE, parents=("back", "lower"), lengths=(n["f"], n["g"]), orientation=-1),
        Node("foot", MOVABLE, parents=("knee", "lower"), lengths=(n["h"], n["i"]), orientation=-1),
    )
    return Linkage(Motor(center=(0.0, 0.0), radius=n["m"]), nodes, "foot")


@dataclass(frozen=True)
class RandomPaths:
    """``count`` random linkages of one topology: crank centres ``(count, 2)``, radii, phases and
    directions ``(count,)``, and every node's path ``(count, K, n, 2)`` at the ``n`` crank angles
    drawn for (NaN from the first node that could not be placed)."""

    centre: np.ndarray
    radius: np.ndarray
    phase: np.ndarray
    direction: np.ndarray
    paths: np.ndarray


def _place_dyads(p1: np.ndarray, p2: np.ndarray, rng: np.random.Generator, min_sin: float, tries: int,
                 batch: int, min_rod: float) -> np.ndarray:
    """Paths ``(count, n, 2)`` of a new dyad on the parent paths ``p1``, ``p2`` ``(count, n, 2)``:
    poses at the first angle drawn in the box ``[min - 1, max + 1]`` of the parents, ``batch`` per
    linkage at a time for those not yet placed, up to ``tries``, the first kept whose rods are at
    least ``min_rod`` long and whose dyad assembles with ``|sin| >= min_sin`` at every angle
    (NaN where none does, as where a parent is NaN)."""
    out = np.full(p1.shape, np.nan)
    todo = np.arange(len(p1))
    for _ in range(0, tries, batch):
        if todo.size == 0:
            break
        q1, q2 = p1[todo, None], p2[todo, None]                               # (m, 1, n, 2)
        low = np.minimum(q1[:, :, 0], q2[:, :, 0]) - 1.0
        pose = low + (np.maximum(q1[:, :, 0], q2[:, :, 0]) + 1.0 - low) * rng.random((len(todo), batch, 2))
        r1, r2 = rod(q1[:, :, 0], pose)[0], rod(q2[:, :, 0], pose)[0]
        with np.errstate(all="ignore"):
            sign = orientation(q1[:, :, 0], q2[:, :, 0], pose)
            path, h2, sin = dyad(q1, q2, r1[..., None], r2[..., None], sign[..., None])
        ok = np.all(h2 >= 0.0, axis=2) & np.all(np.abs(sin) >= min_sin, axis=2) & (np.minimum(r1, r2) >= min_rod)
        pick = np.argmax(ok, axis=1)
        placed = ok[np.arange(len(todo)), pick]
        out[todo[placed]] = path[np.flatnonzero(placed), pick[placed]]
        todo = todo[~placed]
    return out


def random_paths(
    topology: Topology, angles: np.ndarray, count: int, rng: np.random.Generator, *, min_sin: float,
    radius: tuple[float, float] = (0.15, 0.5), tries: int = 50, batch: int = 1, min_rod: float = 0.05,
    random_direction: bool = True,
) -> RandomPaths:
    """``count`` random linkages of ``topology`` in a box of half-side 1 and their paths at the
    crank ``angles``, built node by node so that each dyad assembles over ``angles``.

    Crank centre and fixed pivots uniform in ``[-1, 1]^2``, crank radius uniform in ``radius``,
    crank phase uniform, the direction +1 or -1 at random (+1 without ``random_direction``);
    each movable node, in order, from random poses near its parents (:func:`_place_dyads`:
    ``tries`` in batches of ``batch``, rods at least ``min_rod``, ``|sin| >= min_sin``). Drawing
    stops at the first node no linkage could place. :func:`random_linkage` draws one linkage at a
    time with the defaults; the incumbent engine draws its starts in bulk with its own radii and
    one batch of tries (:func:`linkage_micp.incumbent.starts.random_linkages`).
    """
    angles = np.asarray(angles, dtype=float)
    centre = rng.uniform(-1.0, 1.0, size=(count, 2))
    radii = rng.uniform(*radius, size=count)
    phase = rng.uniform(0.0, 2.0 * np.pi, size=count)
    direction = rng.choice((-1, 1), size=count) if random_direction else np.ones(count, dtype=int)
    theta = phase[:, None] + direction[:, None] * angles
    paths = np.full((count, topology.size, len(angles), 2), np.nan)
    for i, kind in enumerate(topology.kinds):
        if kind == MOTOR:
            paths[:, i] = centre[:, None] + radii[:, None, None] * np.stack([np.cos(theta), np.sin(theta)], axis=-1)
        elif kind == FIXED:
            paths[:, i] = rng.uniform(-1.0, 1.0, size=(count, 1, 2))
        else:
            p1, p2 = topology.parents[i]
            paths[:, i] = _place_dyads(paths[:, p1], paths[:, p2], rng, min_sin, tries, batch, min_rod)
            if np.isnan(paths[:, i, 0, 0]).all():
                break
    return RandomPaths(centre, radii, phase, direction, paths)


def random_linkage(
    n_nodes: int, rng: np.random.Generator, min_sin: float = 0.1, max_tries: int = 500, steps: int = 720
) -> Linkage:
    """A random valid linkage of exactly ``n_nodes`` nodes (4 to 8) that assembles over the
    whole cycle (``steps`` crank angles) with ``|sin| >= min_sin`` at every dyad.

    The topology is :func:`linkage_micp.topology.random_topology` (motor first, end effector
    last, no rule violated). The geometry is drawn in a box of side about 2: crank centre and
    fixed pivots uniform in ``[-1, 1]^2``, crank radius in ``[0.15, 0.5]``, each movable node's
    pose at crank angle 0 near its parents, redrawn (up to 50 times per node) until its dyad
    assembles with the wanted margin over the cycle; ``max_tries`` whole drawings are allowed.
    """
    if int(n_nodes) != n_nodes or not 4 <= n_nodes <= 8:
        raise OptionsError(f"random_linkage: n_nodes must be an integer from 4 to 8, got {n_nodes!r}")
    if not 0.0 <= min_sin < 1.0:
        raise OptionsError(f"random_linkage: min_sin must be in [0, 1), got {min_sin!r}")
    angles = crank_angles(steps)
    for _ in range(max_tries):
        topology = random_topology(int(n_nodes), rng)
        drawn = random_paths(topology, angles, 1, rng, min_sin=min_sin)
        if np.isnan(drawn.paths).any():
            continue
        linkage = Linkage.from_pose(drawn.centre[0], int(drawn.direction[0]), drawn.paths[0, :, 0], topology.kinds,
                                    topology.parents, end_effector=topology.end_effector)
        check = simulate(linkage, angles)
        if check.assembles and check.min_sin_angle >= min_sin:
            return linkage
    raise OptionsError(
        f"random_linkage: no {n_nodes}-node linkage with min |sin| >= {min_sin} in {max_tries} draws; "
        "lower min_sin or raise max_tries"
    )

