"""Node state of the MICP (paper Sec. 4, Eq. state): which nodes are used, which are fixed.

Nodes are ``0 .. K-1``: node ``0`` is the motor node and node ``K-1`` the end effector, both
always used and never fixed. The block also holds the node positions ``N[i, d, a]`` (sample ``d``,
axis ``a`` in ``{0, 1}``) in the box ``[-B, B]^2``, and the two linear consequences of the state:

* a fixed node does not move: ``F_i = 1  =>  N_i^d = N_i^0`` for every sample, an exact big-M
  constraint in the infinity norm (``|N_i^d - N_i^0| <= 2B (1 - F_i)``);
* an unused node sits at the origin (``|N_i^d| <= B U_i``), which removes its positions from the
  branch-and-bound search.

Symmetry breaking (optional, valid for every mechanism): fixed nodes have no parents, so they can
be listed right after the motor, and unused nodes can be listed last (before the end effector).
The block then asks for node ``1`` fixed (every mechanism needs a fixed pivot), fixed nodes before
movable ones (``F_{i+1} <= F_i``) and used nodes before unused ones (``U_{i+1} <= U_i``) among
nodes ``1 .. K-2``.

Binaries: ``2K`` declared, ``2K - 4`` free (``U_0, U_{K-1}, F_0, F_{K-1}`` are fixed), two fewer
with symmetry breaking (node ``1`` is fixed and used).
"""

from __future__ import annotations

from pyomo.common.config import Bool, ConfigDict, ConfigValue, PositiveInt
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, Reference

from linkage_micp.blocks.base import LibraryBlockData, box_option, parse_options
from linkage_micp.blocks.mechanism import Mechanism
from linkage_micp.errors import OptionsError

__all__ = ["NodeState", "NodeStateData"]

AXES = (0, 1)


def _fixed_used(b, i):
    return b.F[i] <= b.U[i]


def _still_upper(b, i, d, a):
    if d == 0:
        return Constraint.Skip
    return b.N[i, d, a] - b.N[i, 0, a] <= 2 * b.config.box * (1 - b.F[i])


def _still_lower(b, i, d, a):
    if d == 0:
        return Constraint.Skip
    return b.N[i, d, a] - b.N[i, 0, a] >= -2 * b.config.box * (1 - b.F[i])


def _unused_upper(b, i, d, a):
    return b.N[i, d, a] <= b.config.box * b.U[i]


def _unused_lower(b, i, d, a):
    return b.N[i, d, a] >= -b.config.box * b.U[i]


def _middle_pairs(b):
    return [i for i in range(1, b.config.nodes - 2)]


def _used_order(b, i):
    return b.U[i + 1] <= b.U[i]


def _fixed_order(b, i):
    return b.F[i + 1] <= b.F[i]


@declare_custom_block(name="NodeState", rule="build")
class NodeStateData(LibraryBlockData):
    """Eq. state: ``U_i`` (used) and ``F_i`` (fixed) binaries, ``F_i <= U_i``, positions ``N``.

    Usage: ``m.state = NodeState(mechanism=m.mechanism, symmetry_breaking=True)`` (or
    ``NodeState(nodes=K, samples=T, box=B)``, which declares a :class:`Mechanism` of its own as
    ``.mechanism``). Components: ``U``, ``F`` (binaries per node), ``N[i, d, a]`` (positions),
    References to the mechanism's variables, ``movable[i]``
    (expression ``U_i - F_i``), constraints ``fixed_used``, ``still_*``, ``unused_*`` and, with
    symmetry breaking, ``used_order``, ``fixed_order``.
    """

    CONFIG = ConfigDict()
    CONFIG.declare("mechanism", ConfigValue(default=None,
                                            description="the model's Mechanism block (default: one of its own)"))
    CONFIG.declare("nodes", ConfigValue(default=None, description="K, the number of nodes (without mechanism)"))
    CONFIG.declare("samples", ConfigValue(default=None, domain=PositiveInt,
                                          description="T, the number of samples (without mechanism)"))
    CONFIG.declare("box", box_option("B: positions live in [-B, B]^2 (without mechanism)"))
    CONFIG.declare("symmetry_breaking", ConfigValue(default=True, domain=Bool,
                                                    description="node 1 fixed, fixed nodes first, unused last"))

    def build(self, *args, **options) -> None:
        cfg = parse_options(self, self.CONFIG, options)
        mech = cfg.mechanism
        if mech is None:
            if cfg.nodes is None or cfg.samples is None:
                raise OptionsError(f"{self.name}: NodeState needs mechanism=m.mechanism, or nodes=K and samples=T")
            self.mechanism = mech = Mechanism(nodes=cfg.nodes, samples=cfg.samples, box=cfg.box)
        if mech.topology_fixed:
            raise OptionsError(f"{self.name}: NodeState states Eq. state on the binaries of an MICP; the "
                               "mechanism given has a fixed topology (kinds=...)")
        cfg.nodes, cfg.samples, cfg.box = mech.config.nodes, mech.config.samples, mech.config.box
        self.config = cfg
        self.nodes, self.samples = nodes, samples = range(cfg.nodes), range(cfg.samples)
        self.U = Reference(mech.U)
        self.F = Reference(mech.F)
        self.N = Reference(mech.N)
        self.movable = Reference(mech.movable)
        self.fixed_used = Constraint(nodes, rule=_fixed_used)
        self.still_upper = Constraint(nodes, samples, AXES, rule=_still_upper)
        self.still_lower = Constraint(nodes, samples, AXES, rule=_still_lower)
        self.unused_upper = Constraint(nodes, samples, AXES, rule=_unused_upper)
        self.unused_lower = Constraint(nodes, samples, AXES, rule=_unused_lower)
        if cfg.symmetry_breaking:
            self.U[1].fix(1)
            self.F[1].fix(1)
            self.used_order = Constraint(_middle_pairs(self), rule=_used_order)
            self.fixed_order = Constraint(_middle_pairs(self), rule=_fixed_order)

