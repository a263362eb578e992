"""The assembled MICP of the paper (Sec. 4, Eq. MICP), built from the blocks of
:mod:`linkage_micp.blocks`.

``build_model(target, options)`` normalizes the target (:func:`linkage_micp.target.normalize`:
bounding box centred at the origin, larger side 1), builds a Pyomo ``ConcreteModel`` and returns
it unsolved. The model carries:

* ``model.normalization`` (user units -> normalized units), ``model.micp_options`` (the
  :class:`MICPOptions`), ``model.target_unit`` (the normalized target, ``(T, 2)``);
* ``mechanism`` (:class:`~linkage_micp.blocks.mechanism.Mechanism`): the mechanism's variables
  shared with the refinement model (poses ``N``, crank centre ``c``, node binaries ``U``, ``F``,
  with the "sector" relaxation the crank radius ``r`` and rod lengths ``L[i, s]``, and the
  normalization ``scale``, ``offset``); design constraints and users' blocks are written
  against it;
* one named block per idea of the paper, also listed in ``model.handles``:
  ``state`` (Eq. state, on the mechanism's ``U``, ``F``, ``N``), ``connectivity`` (Eq. connectivity), ``influence``
  (Eq. balance), ``drive`` (Eq. balance2), ``rods`` (Eq. distanceDef), ``lengths``
  (constant rod lengths, see below), ``crank`` (Eq. rotation, Eq. distanceDefMotor),
  ``sectors`` (Eq. sectorFinal, indexed by ``(node, sample)``, each holding ``.cone``),
  ``orientation`` (one binary per node) and ``objective`` (Eq. MICP);
* for the constant rod lengths, by ``length_relaxation``:

  - ``"sector"`` (default, beyond the paper): ``lengths[i, s].rod``, one
    :class:`~linkage_micp.blocks.rod_length.RodLengthSectors` per rod (length ``L``, Eq.
    miniLength on ``L``; the first rod of a node reuses the sector choice of ``sectors[i, d]``)
    and ``crank_length`` (the same block on the crank rod at sample 0; the crank's PWL squares
    ``crank.squares`` are deactivated). Lengths are constant to a relative ``1 - cos(pi/(2M_L))``
    below and ``1/cos(pi/P) - 1`` above (M_L = 16, P = 32: 0.48 % each way);
  - ``"pwl"`` (the paper): ``lengths`` (:class:`~linkage_micp.blocks.equidistance.Equidistance`,
    Eq. equidistant and Eq. upper), ``min_length`` (Eq. miniLength) and ``crank_min_length``.

The rod vectors, lengths and PWL weights of a node that is not movable are pinned to 0
by the blocks themselves. Its sector and orientation binaries are deliberately left free:
pinning them to 0 was measured to slow SCIP from 4 s to 211 s on (K, T, S) = (4, 6, 9) (HiGHS:
7.0 s to 8.7 s on (4, 8, 9)).

Users extend the model before solving like any Pyomo model; e.g. keep the crank centre on the
left half of the box and solve::

    import pyomo.environ as pyo
    from linkage_micp.model import MICPOptions, build_model
    m = build_model(target, MICPOptions(max_nodes=4))
    m.centre_left = pyo.Constraint(expr=m.mechanism.c[0] <= 0.0)   # normalized units
    result = solve(m, solver="highs", time_limit=60)             # linkage_micp.solve

Every option of :class:`MICPOptions` is a switch for ablation studies.
"""

from __future__ import annotations

import logging
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, fields

import numpy as np
import pyomo.environ as pyo
from numpy.typing import ArrayLike

from linkage_micp.anchor_bounds import anchor_bounds
from linkage_micp.blocks.anchor import EndEffectorAnchorCuts
from linkage_micp.blocks.connectivity import Connectivity
from linkage_micp.blocks.crank_order import CrankOrder
from linkage_micp.blocks.distance import RodVectors
from linkage_micp.blocks.equidistance import Equidistance
from linkage_micp.blocks.flow import InfluenceFlow, MotorFlow
from linkage_micp.blocks.mechanism import Mechanism
from linkage_micp.blocks.min_length import MinLength
from linkage_micp.blocks.rod_length import RodLengthSectors
from linkage_micp.blocks.objective import TrajectoryObjective
from linkage_micp.blocks.rotation import CrankRotation
from linkage_micp.blocks.sectors import SectorCone, guaranteed_angle_range
from linkage_micp.blocks.state import NodeState
from linkage_micp.errors import BudgetExceeded, OptionsError
from linkage_micp.micp_base import DEFAULT_WEIGHT
from linkage_micp.target import check_target, normalize
from linkage_micp.timing import check_timing
from linkage_micp.topology import Topology

__all__ = ["MICPOptions", "build_model", "model_statistics", "MIN_SAMPLES"]

DEFAULT_LENGTH_SECTORS = 16
"""Fewest sector pairs M_L of the default "sector" length relaxation (tolerance 0.48 %). Measured,
HiGHS, four-bar target from the true start: (K, T) = (4, 6) proven in 7.7 s with 16, 31.4 s with 8."""

MIN_SAMPLES = 4
"""Fewest target rows the MICP accepts (below that, the crank motion is not pinned down)."""

ANCHOR_CUTS = ("fixed", "all", "none")
"""Values of :attr:`MICPOptions.anchor_cuts`."""
ANCHOR_PRECISION = 0.01
"""The anchor bounds are computed to ``ANCHOR_PRECISION * weight`` (finer cannot change a proof)."""

HANDLES = ("mechanism", "state", "connectivity", "influence", "drive", "rods", "lengths", "min_length",
           "crank", "crank_min_length", "crank_length", "crank_order", "orientation", "sectors", "objective",
           "anchor")
"""Names of the model's blocks; ``model.handles`` holds those the chosen options build."""


@dataclass(frozen=True)
class _Domain:
    """What an option of :class:`MICPOptions` admits: ``admits(value)`` and its ``text``."""

    admits: Callable[[object], bool]
    text: str


def _is_integer(value: object) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, np.integer))


def _integer(low: int, optional: bool = False) -> dict[str, _Domain]:
    """Field metadata: an integer ``>= low`` (or None when ``optional``)."""
    text = f"an integer >= {low}" + (" or None" if optional else "")
    return {"domain": _Domain(lambda v: (optional and v is None) or (_is_integer(v) and v >= low), text)}


def _number(positive: bool = False) -> dict[str, _Domain]:
    """Field metadata: a finite number ``> 0`` (``positive``) or ``>= 0``."""
    def admits(v: object) -> bool:
        return (isinstance(v, (int, float, np.integer, np.floating)) and not isinstance(v, bool)
                and math.isfinite(v) and (v > 0 if positive else v >= 0))
    return {"domain": _Domain(admits, f"a finite number {'> 0' if positive else '>= 0'}")}


def _one_of(values: tuple[str, ...]) -> dict[str, _Domain]:
    """Field metadata: one of ``values``."""
    return {"domain": _Domain(lambda v: v in values, f"one of {values}")}


@dataclass(frozen=True)
class MICPOptions:
    """Options of :func:`build_model`; each one is a switch for ablation.

    Each option's domain is declared on its field (``metadata["domain"]``) and checked on
    construction: a value outside it raises :class:`~linkage_micp.errors.OptionsError` naming the
    option, what it admits and the value given; options that constrain one another (the angle
    margin and the sectors, the shortest rod and the box, free timing) are checked after.

    Attributes:
        max_nodes: K, the most nodes (motor + fixed + movable, end effector included), >= 3.
        length_relaxation: how rods keep their length over the cycle. "sector" (default, beyond
            the paper): one length L per rod, and at every sample the rod vector in a chosen
            sector of 2 M_L with ``L cos(pi/(2 M_L)) <= |D| <= L / cos(pi/P)``
            (:mod:`linkage_micp.blocks.rod_length`). "pwl" (the paper): squared lengths between
            ``|D|^2`` and piecewise-linear upper bounds of the squares (Eq. upper, ``pieces``).
        length_sectors: M_L, sector pairs of the "sector" relaxation, >= 2, or None (default):
            the smallest multiple of ``sectors`` that is >= 16 (:attr:`length_sector_pairs`;
            ``sectors = 8``: 16, lengths constant to 0.48 %). A multiple of ``sectors`` lets the
            first rod of every node reuse the sector binaries of Eq. sectorFinal.
        length_facets: P, facets of the polygon bounding ``|D| <= L`` ("sector"), >= 4.
        pieces: S, breakpoints of the piecewise-linear upper bounds of squares (Eq. upper), >= 2;
            used by ``length_relaxation="pwl"`` only. With "pwl", S = 5 gave a wrong "proven
            optimum" on a four-bar target (a 3-node mechanism that locks under exact kinematics);
            9 and 17 found the four-bar.
        box: B, positions live in ``[-B, B]^2`` (normalized units; the target fits in the unit box).
        min_length: Lmin, the shortest rod and crank radius (Eq. miniLength), normalized units.
        sectors: M, sector pairs of the SO(2) double cover (Eq. sectorFinal), >= 3; the angle at
            every movable node stays in ``[pi/M + eps, pi - pi/M]``, and every angle in
            ``[2 pi/M + eps, pi - 2 pi/M]`` is admitted whatever the rods' directions (M = 8:
            45 to 135 degrees always admitted, 22.5 to 157.5 degrees guaranteed).
        sector_epsilon: eps, the margin (radians) added to the smallest guaranteed angle.
        weight: w, the cost of each used node in the objective (> 0 prunes big mechanisms early:
            an incumbent with n nodes prunes every branch with more). 1e-4: with w = 1e-3 a
            3-node mechanism whose MICP poses fit to 9e-4 (but that locks exactly) beat the
            exact four-bar at (K, T, S) = (4, 6, 9).
        sos: "log" (Vielma-Nemhauser binaries, any MILP solver) or "native" (SOS constraints;
            SCIP and Gurobi, not HiGHS).
        quadratic: "conic" (true quadratic objective, and ``|D|^2 <= l`` with "pwl"; SCIP,
            Gurobi) or "outer" (tangent cuts, a valid lower bound; any MILP solver, HiGHS
            included). The "sector" length relaxation is linear either way.
        tangent_cuts: tangent cuts per square for ``quadratic="outer"``.
        symmetry_breaking: node 1 fixed, fixed nodes first, used nodes before unused ones, slot 0
            the lower-numbered parent (measured about 4x faster).
        per_sample_lengths: ("pwl") one squared length per rod bounded at every sample (tighter,
            stops lengths drifting around the cycle); False: per-sample lengths coupled only
            between consecutive samples (the paper's form).
        motor_square_sample0: ("pwl") bound the crank radius square at sample 0 only (the
            rotation is exact, so other samples add nothing); False: at every sample.
        anchor_cuts: end-effector anchor cuts (:mod:`linkage_micp.blocks.anchor`, beyond the
            paper): "fixed" (default) proves the target's best circle fit (well under a second)
            and asks that error of every end effector hung from a fixed node, which removes the
            relaxation's 3-node "mechanisms" that fit any curve; "all" also bounds an end
            effector hung from the motor node (a 4-D search: instant when the target admits one,
            6-40 s on the gallery's free-form curves in the default box at load 2 on 2 cores,
            capped at ``anchor_bounds.CRANK_PIN_SECONDS``, keeping the weaker valid bound reached
            at the cap); "none".
        topology: a :class:`linkage_micp.topology.Topology` to impose (motor first, end effector
            last, at most K nodes; nodes beyond it are unused), or None.
        kinds: partial topology, MICP node index -> "motor" | "fixed" | "movable" | "unused";
            pins ``U`` and ``F`` of those nodes.
        parents: partial topology, MICP node index -> its two parents (lower first); pins the
            parent binaries of those nodes.
        timing: "timed" (default): row d at crank angle 2 pi d/T, the exact crank rotation (Eq.
            rotation). "free" (``docs/timing.md``): ordered rows at angles the MICP chooses; the
            crank pin on its circle by sectors at every sample (``crank_length`` over all
            samples) and the sectors in order with one wrap (``crank_order``,
            :mod:`linkage_micp.blocks.crank_order`); needs ``length_relaxation="sector"`` and
            ``anchor_cuts`` "fixed" or "none" (the crank-pin bound assumes timed angles).
    """

    max_nodes: int = field(default=4, metadata=_integer(3))
    length_relaxation: str = field(default="sector", metadata=_one_of(("sector", "pwl")))
    length_sectors: int | None = field(default=None, metadata=_integer(2, optional=True))
    length_facets: int = field(default=32, metadata=_integer(4))
    pieces: int = field(default=9, metadata=_integer(2))
    box: float = field(default=1.5, metadata=_number(positive=True))
    min_length: float = field(default=0.1, metadata=_number())
    sectors: int = field(default=8, metadata=_integer(3))
    sector_epsilon: float = 0.0
    weight: float = field(default=DEFAULT_WEIGHT, metadata=_number())
    sos: str = field(default="log", metadata=_one_of(("log", "native")))
    quadratic: str = field(default="outer", metadata=_one_of(("conic", "outer")))
    tangent_cuts: int = field(default=65, metadata=_integer(2))
    symmetry_breaking: bool = True
    per_sample_lengths: bool = True
    motor_square_sample0: bool = True
    anchor_cuts: str = field(default="fixed", metadata=_one_of(ANCHOR_CUTS))
    topology: Topology | None = None
    kinds: Mapping[int, str] = field(default_factory=dict)
    parents: Mapping[int, tuple[int, int]] = field(default_factory=dict)
    timing: str = "timed"

    def __post_init__(self) -> None:
        for option in fields(self):
            domain = option.metadata.get("domain")
            value = getattr(self, option.name)
            if domain is not None and not domain.admits(value):
                raise OptionsError(f"MICPOptions: option {option.name!r} must be {domain.text}, got {value!r}")
        try:
            guaranteed_angle_range(self.sectors, float(self.sector_epsilon))
        except (OptionsError, TypeError, ValueError) as err:
            raise OptionsError(f"MICPOptions: option 'sector_epsilon' = {self.sector_epsilon!r} "
                               f"does not fit sectors={self.sectors}: {err}") from err
        if self.min_length > 2 * self.box:
            raise OptionsError(f"MICPOptions: option 'min_length' = {self.min_length} is longer than any "
                               f"rod in the box of half-width {self.box}; lower min_length or raise box")
        try:
            check_timing(self.timing)
        except OptionsError as err:
            raise OptionsError(f"MICPOptions: option 'timing': {err}") from None
        if self.timing == "free" and self.length_relaxation != "sector":
            raise OptionsError("MICPOptions: option 'timing' = 'free' keeps the crank pin on its circle with the "
                               "sector relaxation; use length_relaxation='sector'")
        if self.timing == "free" and self.anchor_cuts == "all":
            raise OptionsError("MICPOptions: option 'anchor_cuts' = 'all' bounds an end effector on the crank pin "
                               "at the timed crank angles, not a bound with timing='free'; use anchor_cuts='fixed' "
                               "(the circle fit holds whatever the timing)")
        kinds, parents = _pinned(self)
        object.__setattr__(self, "kinds", kinds)
        object.__setattr__(self, "parents", parents)

    @property
    def length_sector_pairs(self) -> int:
        """M_L: ``length_sectors``, or the smallest multiple of ``sectors`` that is >= 16."""
        if self.length_sectors is not None:
            return int(self.length_sectors)
        return self.sectors * math.ceil(DEFAULT_LENGTH_SECTORS / self.sectors)

    def replace(self, **changes) -> MICPOptions:
        """A copy with some options changed (validated again)."""
        values = {f.name: getattr(self, f.name) for f in fields(self)}
        if "topology" in changes:
            values["kinds"], values["parents"] = {}, {}
        values.update(changes)
        return MICPOptions(**values)


def _topology_pins(options: MICPOptions) -> tuple[dict[int, str], dict[int, tuple[int, int]]]:
    """The node kinds and parents that a full ``topology`` imposes, in MICP numbering."""
    topo, K = options.topology, options.max_nodes
    n = topo.size
    if n > K or topo.kinds[0] != "motor" or topo.end_effector != n - 1:
        raise OptionsError(
            f"MICPOptions: option 'topology' must have at most max_nodes={K} nodes, the motor first "
            f"and the end effector last (Topology.of orders it so), got {n} nodes, kinds "
            f"{topo.kinds}, end effector {topo.end_effector}")
    place = {i: (i if i < n - 1 else K - 1) for i in range(n)}
    kinds = {place[i]: kind for i, kind in enumerate(topo.kinds)}
    kinds.update({i: "unused" for i in range(n - 1, K - 1)})
    parents = {place[i]: tuple(sorted(place[p] for p in pair))
               for i, pair in enumerate(topo.parents) if pair is not None}
    return kinds, parents


def _pinned(options: MICPOptions) -> tuple[dict[int, str], dict[int, tuple[int, int]]]:
    """Validated partial topology (from ``topology`` and/or ``kinds`` / ``parents``)."""
    kinds, parents = ({}, {}) if options.topology is None else _topology_pins(options)
    kinds.update({int(i): k for i, k in dict(options.kinds).items()})
    parents.update({int(i): tuple(sorted(int(p) for p in pair)) for i, pair in dict(options.parents).items()})
    K = options.max_nodes
    allowed = {0: ("motor",), K - 1: ("movable",)}
    for i, kind in kinds.items():
        if not 0 <= i < K or kind not in allowed.get(i, ("fixed", "movable", "unused")):
            raise OptionsError(f"MICPOptions: option 'kinds' gives node {i} kind {kind!r}; node 0 is the "
                               f"motor, node {K - 1} the movable end effector, nodes 1..{K - 2} are "
                               "'fixed', 'movable' or 'unused'")
    for i, pair in parents.items():
        if not 2 <= i < K or len(pair) != 2 or pair[0] == pair[1] or not 0 <= pair[0] < pair[1] < i:
            raise OptionsError(f"MICPOptions: option 'parents' gives node {i} parents {pair}; a node "
                               "i >= 2 needs two distinct earlier parents")
        if kinds.get(i, "movable") != "movable":
            raise OptionsError(f"MICPOptions: option 'parents' gives parents to node {i} of kind "
                               f"{kinds[i]!r}; only movable nodes have parents")
    return kinds, parents


def _check_target(target: ArrayLike, options: MICPOptions) -> np.ndarray:
    """``target`` checked by :func:`linkage_micp.target.check_target`, and the box checked to hold it."""
    array = check_target(target)
    if options.box < 0.5:
        raise OptionsError(f"MICPOptions: option 'box' = {options.box} cannot hold the normalized target "
                           "(it spans [-0.5, 0.5]); use box >= 0.5 (1.5 to 2 leaves room for pivots)")
    return array


def _on_time(m: pyo.ConcreteModel, stage: str) -> None:
    """Raise BudgetExceeded when the build's deadline (``m.build_deadline``) has passed."""
    if m.build_deadline is not None and time.perf_counter() > m.build_deadline:
        K, T = m.micp_options.max_nodes, len(m.target_unit)
        raise BudgetExceeded(f"build_model: the MICP at (K, T) = ({K}, {T}) was not built in the time given "
                             f"(stopped at {stage}); give more time, or fewer nodes or samples")


_LOWER = {"outer": "tangent", "conic": "conic"}
"""The blocks' ``lower`` option of each :attr:`MICPOptions.quadratic`."""


def _sector_rule(b, i, d):
    """Eq. sectorFinal for node ``i`` at sample ``d``: cones on ``u = -D[i,0]``, ``v = -D[i,1]``
    (the rods ``P1 - N``, ``P2 - N``), orientation binary shared across samples."""
    m = b.model()
    _on_time(m, f"sectors of node {i}, sample {d}")
    D, options = m.rods.D, m.micp_options
    b.cone = SectorCone(u=(-D[i, 0, d, 0], -D[i, 0, d, 1]), v=(-D[i, 1, d, 0], -D[i, 1, d, 1]),
                        orientation=m.orientation[i], sectors=options.sectors,
                        eps=options.sector_epsilon, bound=2 * options.box, active=m.state.movable[i])


def _rod_length_rule(b, i, s):
    """Constant length of rod ``(i, s)`` by sectors; the first rod (``u = -D[i, 0]`` of
    Eq. sectorFinal) refines the sector choice of ``sectors[i, d]`` when ``M_L`` is a multiple
    of ``M``."""
    m = b.model()
    _on_time(m, f"length of rod ({i}, {s})")
    D, options = m.rods.D, m.micp_options
    samples = m.rods.samples
    shared = None
    if s == 0 and options.length_sector_pairs % options.sectors == 0:
        shared = {d: m.sectors[i, d].cone.choice for d in samples}
    b.rod = RodLengthSectors(vectors={d: (D[i, s, d, 0], D[i, s, d, 1]) for d in samples},
                             sign=-1 if shared else 1, sectors=options.length_sector_pairs,
                             facets=options.length_facets, bound=2 * options.box,
                             min_length=options.min_length, active=m.state.movable[i], shared=shared)


def _add_pwl_lengths(m: pyo.ConcreteModel, options: MICPOptions) -> None:
    """Eq. equidistant, Eq. upper and Eq. miniLength on squared lengths (the paper's form)."""
    m.lengths = Equidistance(vectors=m.rods.D, active=m.state.movable, box=options.box,
                             breakpoints=options.pieces, sos=options.sos,
                             lower=_LOWER[options.quadratic],
                             tangents=options.tangent_cuts, per_sample=options.per_sample_lengths)
    m.min_length = MinLength(lengths=m.lengths.l, active=m.state.movable, min_length=options.min_length)
    m.crank_min_length = MinLength(lengths=m.crank.radius_upper, min_length=options.min_length)


def _add_sector_lengths(m: pyo.ConcreteModel, options: MICPOptions) -> None:
    """One length per rod by sectors (:mod:`linkage_micp.blocks.rod_length`), and the crank
    radius at sample 0 likewise (the rotation is exact, so sample 0 bounds every sample); with
    free timing at every sample, and the crank's sectors in order (``crank_order``)."""
    m.lengths = pyo.Block(m.rods.rods, rule=_rod_length_rule)
    V = m.crank.V
    bounded = m.crank.samples if options.timing == "free" else m.crank.samples[:1]
    m.crank_length = RodLengthSectors(vectors={d: (V[d, 0], V[d, 1]) for d in bounded},
                                      sectors=options.length_sector_pairs, facets=options.length_facets,
                                      bound=2 * options.box, min_length=options.min_length)
    m.crank.squares.deactivate()
    m.mechanism.bind_lengths(m.crank_length.L, {key: m.lengths[key].rod.L for key in m.rods.rods})
    if options.timing == "free":
        m.crank_order = CrankOrder(choices=m.crank_length.choice, turning=m.crank.g, sos=options.sos)


def _add_anchor_cuts(m: pyo.ConcreteModel, options: MICPOptions) -> None:
    """The anchor bounds of the target (:mod:`linkage_micp.anchor_bounds`, in
    ``m.anchor_bounds``) as cuts on the objective's fit; nothing for ``anchor_cuts="none"``.
    Their searches stop at the build's deadline (a weaker, still valid bound; the build then
    raises BudgetExceeded after the block)."""
    if options.anchor_cuts == "none":
        m.anchor_bounds = None
        return
    left = None if m.build_deadline is None else max(m.build_deadline - time.perf_counter(), 0.0)
    bounds = anchor_bounds(m.target_unit, box=options.box, min_length=options.min_length,
                           abs_tol=ANCHOR_PRECISION * options.weight, crank_pin=options.anchor_cuts == "all",
                           time_limit=left)
    m.anchor_bounds = bounds
    m.anchor = EndEffectorAnchorCuts(fit=m.objective.fit, connection=m.connectivity.C, fixed=m.state.F,
                                     used=m.state.U, node=options.max_nodes - 1, fixed_anchor=bounds.fixed.lower,
                                     crank_pin=0.0 if bounds.crank_pin is None else bounds.crank_pin.lower)


def _pin_topology(m: pyo.ConcreteModel, options: MICPOptions) -> None:
    """Fix ``U``, ``F`` and the parent binaries that a (partial) topology imposes."""
    state, conn = m.state, m.connectivity
    for i, kind in options.kinds.items():
        if kind == "motor":
            continue
        state.U[i].fix(0 if kind == "unused" else 1)
        state.F[i].fix(1 if kind == "fixed" else 0)
    for i, pair in options.parents.items():
        for s in (0, 1):
            for j in range(i):
                conn.P[i, s, j].fix(1 if j == pair[s] else 0)


class _BudgetLogFilter(logging.Filter):
    """Drops Pyomo's "Constructing component ... failed" log line when the failure is the build's
    own :class:`~linkage_micp.errors.BudgetExceeded`: the caller gets the exception, and the
    pipeline reports the skipped MICP in one line of its own."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not any(isinstance(arg, BudgetExceeded) for arg in (record.args or ()))


_PYOMO_LOG = logging.getLogger("pyomo.core")


def build_model(target: ArrayLike, options: MICPOptions | None = None, *,
                deadline: float | None = None) -> pyo.ConcreteModel:
    """The MICP of Eq. MICP for a target curve ``(T, 2)`` in user units (see the module docstring).

    ``deadline``: a ``time.perf_counter()`` instant; the build checks it after every block and
    inside the per-sample blocks, and raises :class:`~linkage_micp.errors.BudgetExceeded` once
    it has passed (a large K and T can take minutes to build). Raises
    :class:`~linkage_micp.errors.OptionsError` for impossible options or targets.
    """
    quiet = _BudgetLogFilter()
    _PYOMO_LOG.addFilter(quiet)
    try:
        return _build(target, MICPOptions() if options is None else options, deadline)
    finally:
        _PYOMO_LOG.removeFilter(quiet)


def _build(target: ArrayLike, options: MICPOptions, deadline: float | None) -> pyo.ConcreteModel:
    """:func:`build_model`'s blocks, in order, checking ``deadline`` between them."""
    unit, norm = normalize(_check_target(target, options))
    K, T, B, S = options.max_nodes, len(unit), float(options.box), options.pieces
    m = pyo.ConcreteModel(name="linkage_micp")
    m.build_deadline = deadline
    m.normalization = norm
    m.micp_options = options
    m.target_unit = unit
    m.mechanism = Mechanism(nodes=K, samples=T, box=B, scale=norm.scale, offset=norm.offset)
    m.state = NodeState(mechanism=m.mechanism, symmetry_breaking=options.symmetry_breaking and not options.kinds)
    m.connectivity = Connectivity(used=m.state.U, fixed=m.state.F)
    flow_args = dict(used=m.state.U, fixed=m.state.F, connection=m.connectivity.C)
    m.influence = InfluenceFlow(**flow_args)
    m.drive = MotorFlow(**flow_args)
    m.rods = RodVectors(positions=m.state.N, parents=m.connectivity.P, used=m.state.U,
                        fixed=m.state.F, box=B)
    m.crank = CrankRotation(positions=m.mechanism.N, centre=m.mechanism.c, node=0, box=B, breakpoints=S, sos=options.sos,
                            all_samples=not options.motor_square_sample0, rotation=options.timing == "timed")
    _on_time(m, "rod vectors and crank")
    m.orientation = pyo.Var(range(2, K), within=pyo.Binary, initialize=1)
    m.sectors = pyo.Block(range(2, K), range(T), rule=_sector_rule)
    if options.length_relaxation == "pwl":
        _add_pwl_lengths(m, options)
    else:
        _add_sector_lengths(m, options)
    _on_time(m, "sectors and rod lengths")
    m.objective = TrajectoryObjective(positions=m.state.N, used=m.state.U, target=unit, node=K - 1,
                                      weight=options.weight, lower=_LOWER[options.quadratic],
                                      tangents=options.tangent_cuts, box=B)
    _on_time(m, "objective")
    _add_anchor_cuts(m, options)
    _on_time(m, "anchor cuts")
    _pin_topology(m, options)
    m.handles = {name: m.component(name) for name in HANDLES if m.component(name) is not None}
    return m


def model_statistics(model: pyo.ConcreteModel) -> dict[str, int]:
    """Sizes of a model: free binaries, free integers, free continuous variables, fixed
    variables, active constraints and SOS constraints (each variable counted once, whatever
    the number of References to it; variables of deactivated blocks are not counted)."""
    seen: dict[int, pyo.Var] = {}
    for v in model.component_data_objects(pyo.Var, active=True, descend_into=True):
        seen.setdefault(id(v), v)
    free = [v for v in seen.values() if not v.fixed]
    binaries = sum(1 for v in free if v.is_binary())
    integers = sum(1 for v in free if v.is_integer() and not v.is_binary())
    return {
        "binaries": binaries,
        "integers": integers,
        "continuous": len(free) - binaries - integers,
        "fixed": len(seen) - len(free),
        "constraints": sum(1 for _ in model.component_data_objects(pyo.Constraint, active=True)),
        "sos": sum(1 for _ in model.component_data_objects(pyo.SOSConstraint, active=True)),
    }
