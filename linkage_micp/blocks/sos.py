"""Special ordered sets and "choose one of n" with a logarithmic number of binaries.

The MICP of the paper needs SOS2 weights for its piecewise-linear squares (Eq. upper) and
"one of n" choices for its sectors (Eq. sectorFinal) and its connectivity. All three are encoded
with the logarithmic formulations of

    J. P. Vielma and G. L. Nemhauser, "Modeling disjunctive constraints with a logarithmic number
    of binary variables and constraints", Mathematical Programming 128 (2011) 49-72,

whose codes live in :mod:`linkage_micp.encodings`. The blocks are Pyomo custom blocks
(``declare_custom_block(name, rule="build")``, default ctype ``Block`` so every solver interface
sees them). Pyomo 6.11 passes a custom block's keyword arguments on to its ``build`` method (the
old ``Block(options={...})`` keyword is deprecated), so options are plain keywords, checked
against the block's ``CONFIG``; unknown or ill-typed options raise
:class:`~linkage_micp.errors.OptionsError`::

    m.lam = pyo.Var(range(9), bounds=(0, 1))
    m.sos = LogSOS2(weights=m.lam)                      # 3 binaries, m.sos.z
    m.sos1 = LogSOS1(weights=m.mu, binaries=shared_z)   # caller-made binaries, none created
    m.pick = LogChoice(n=5)                             # 3 binaries
    m.c = pyo.Constraint(expr=g <= big_m * m.pick.indicator_gap(2))

Each block records what it built: ``method`` ("log" or "native", never "auto"), ``n_binaries``
(binaries the block created itself) and ``binaries`` (the binaries it uses, created or given);
``switch`` is an Expression holding the ``active`` option (``.active`` is Pyomo's own block
flag).
Extend a block by subclassing its data class and calling ``super().build(*index, **options)``.
An indexed declaration (``LogSOS2(m.I, weights=...)``) gives every index the same options; for
one block per index, add them from a module-level ``Block(m.I, rule=...)`` rule instead.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pyomo.common.config import ConfigDict, ConfigValue, In, PositiveInt
from pyomo.core.base.block import BlockData, declare_custom_block
from pyomo.environ import Binary, Constraint, Expression, SOSConstraint, Var, value

from linkage_micp.blocks.base import LibraryBlockData, current, label, parse_options, set_value, var_list
from linkage_micp.encodings import (
    Code,
    LogBranching,
    binary_code,
    bits_needed,
    sos1_branching,
    sos2_branching,
)
from linkage_micp.errors import OptionsError

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = [
    "LogChoice",
    "LogChoiceData",
    "LogSOS1",
    "LogSOS1Data",
    "LogSOS2",
    "LogSOS2Data",
]


def _binaries(block: BlockData, given: Any, n_bits: int) -> tuple:
    """Caller-made binaries (checked), or ``n_bits`` new ones on ``block.z``."""
    if given is None:
        block.z = Var(range(n_bits), domain=Binary)
        block.n_binaries = n_bits
        return tuple(block.z[l] for l in range(n_bits))
    z = var_list(block, "binaries", given)
    if len(z) != n_bits:
        raise OptionsError(
            f"{label(block)}: option 'binaries' has {len(z)} variables, "
            f"the encoding needs exactly {n_bits}"
        )
    for v in z:
        if not v.is_binary():
            raise OptionsError(
                f"{label(block)}: binary {v.name} has domain {v.domain}; "
                "declare it with domain=Binary"
            )
    block.n_binaries = 0
    return z


def _left_rule(b: "_LogSOSData", l: int):
    members = b.branching.left[l]
    if not members:
        return Constraint.Skip
    return sum(b.weights[k] for k in members) <= b.binaries[l]


def _right_rule(b: "_LogSOSData", l: int):
    members = b.branching.right[l]
    if not members:
        return Constraint.Skip
    return sum(b.weights[k] for k in members) <= 1 - b.binaries[l]


def _total_rule(b: "_LogSOSData"):
    return sum(b.weights) == b.switch


def _native_rule(b: "_LogSOSData"):
    return (list(b.weights), list(range(1, len(b.weights) + 1)))


_SOS_CONFIG = ConfigDict()
_SOS_CONFIG.declare("weights", ConfigValue(
    description="nonnegative weights lambda: an indexed Var (index order) or a list of VarData",
))
_SOS_CONFIG.declare("method", ConfigValue(
    default="log", domain=In(["log", "native"]),
    description="'log': Vielma-Nemhauser binaries (any MILP solver); "
                "'native': a Pyomo SOSConstraint (SCIP, Gurobi; HiGHS cannot)",
))
_SOS_CONFIG.declare("binaries", ConfigValue(
    default=None,
    description="caller-made binaries for method 'log' (shared between blocks); default: new",
))
_SOS_CONFIG.declare("active", ConfigValue(
    default=1,
    description="sum of the weights: 1, or a binary / expression (all weights 0 when it is 0)",
))


class _LogSOSData(LibraryBlockData):
    """Shared construction of :class:`LogSOS1` and :class:`LogSOS2` (see their docstrings)."""

    CONFIG = _SOS_CONFIG
    level: int
    scheme: Any  # n_weights -> LogBranching, set by the subclass

    def build(self, *index: Any, **options: Any) -> None:
        """Add the SOS constraints on the given weights (keyword options: see ``CONFIG``)."""
        cfg = parse_options(self, self.CONFIG, options)
        if cfg.weights is None:
            raise OptionsError(f"{label(self)}: option 'weights' is required")
        self.weights = var_list(self, "weights", cfg.weights)
        for v in self.weights:
            if v.lb is None or v.lb < 0:
                raise OptionsError(
                    f"{label(self)}: weight {v.name} has lower bound "
                    f"{v.lb}; declare the weights with bounds=(0, 1) or domain=NonNegativeReals"
                )
        self.branching: LogBranching = self.scheme(len(self.weights))
        self.method = cfg.method
        self.switch = Expression(expr=cfg.active)
        self.total = Constraint(rule=_total_rule)
        if cfg.method == "native":
            if cfg.binaries is not None:
                raise OptionsError(
                    f"{label(self)}: method 'native' creates no binaries; "
                    "drop option 'binaries' or use method='log'"
                )
            self.binaries = ()
            self.n_binaries = 0
            self.sos = SOSConstraint(rule=_native_rule, sos=self.level)
            return
        self.binaries = _binaries(self, cfg.binaries, self.branching.n_bits)
        bits = range(self.branching.n_bits)
        self.left = Constraint(bits, rule=_left_rule)
        self.right = Constraint(bits, rule=_right_rule)

    def assign(self, start: Start | None = None) -> None:
        """Binaries consistent with the current weights ("log"): ``z_l = 1`` exactly when a
        nonzero weight lies in the branch ``L_l``."""
        if self.method != "log":
            return
        support = {k for k, w in enumerate(self.weights) if current(w) > 1e-12}
        for l, z in enumerate(self.binaries):
            set_value(z, 1.0 if support & set(self.branching.left[l]) else 0.0)


@declare_custom_block("LogSOS2", rule="build")
class LogSOS2Data(_LogSOSData):
    """SOS2 over ordered weights: at most two, adjacent, weights are nonzero.

    Options (keywords of ``LogSOS2(...)``): ``weights`` (n >= 2 nonnegative variables),
    ``method`` ("log" default, or "native"), ``binaries`` (caller-made, "log" only),
    ``active`` (1 default, or a binary / expression).

    Method "log" (Vielma & Nemhauser 2011): the ``n - 1`` segments ``{j, j+1}`` get reflected Gray
    codes and, with ``B = ceil(log2(n - 1))`` binaries ``z``, the block adds for every bit ``l``::

        sum(lambda[k] for k in L_l) <= z[l],    sum(lambda[k] for k in R_l) <= 1 - z[l]

    (``L_l``, ``R_l`` from :func:`linkage_micp.encodings.sos2_branching`) and
    ``sum(lambda) == active``. It creates ``B`` binaries on ``.z`` unless ``binaries`` is given.
    Method "native" adds a Pyomo ``SOSConstraint(sos=2)`` (weights 1..n) instead, no binaries.

    Deliberately not added: upper bounds on the weights (``sum == active`` implies them), and
    any constraint on ``z`` when ``active`` is 0 (then all weights vanish and shared binaries stay
    free for the other blocks that use them). With ``active == 1`` the codes that select no
    segment are infeasible, so no constraint excludes them explicitly.
    """

    level = 2
    scheme = staticmethod(sos2_branching)


@declare_custom_block("LogSOS1", rule="build")
class LogSOS1Data(_LogSOSData):
    """SOS1 over weights: at most one weight is nonzero.

    Options as :class:`LogSOS2` (``weights``: n >= 1 nonnegative variables).

    Method "log" (Vielma & Nemhauser 2011): weight ``k`` gets the binary code of ``k``; with
    ``B = ceil(log2(n))`` binaries the block adds the branching constraints of
    :func:`linkage_micp.encodings.sos1_branching` and ``sum(lambda) == active``; ``B`` new binaries
    on ``.z`` unless ``binaries`` is given. Method "native": ``SOSConstraint(sos=1)``.

    Deliberately not added: as for :class:`LogSOS2`.
    """

    level = 1
    scheme = staticmethod(sos1_branching)


def _cap_rule(b: "LogChoiceData"):
    n_bits = len(b.binaries)
    number = sum(2 ** (n_bits - 1 - l) * z for l, z in enumerate(b.binaries))
    return number <= b.n - 1


_CHOICE_CONFIG = ConfigDict()
_CHOICE_CONFIG.declare("n", ConfigValue(
    domain=PositiveInt, description="number of alternatives (>= 1)",
))
_CHOICE_CONFIG.declare("binaries", ConfigValue(
    default=None, description="caller-made binaries, ceil(log2(n)) of them; default: new",
))
_CHOICE_CONFIG.declare("active", ConfigValue(
    default=1,
    description="1, or a binary / expression; every gap is >= 1 when it is 0",
))


@declare_custom_block("LogChoice", rule="build")
class LogChoiceData(LibraryBlockData):
    """Choose one of ``n`` alternatives with ``B = ceil(log2(n))`` binaries (big-M disjunction).

    Options: ``n``, ``binaries`` (caller-made, ``B`` of them), ``active`` (1 default).

    Alternative ``k`` is selected when the binaries ``z`` spell the binary code ``c = code(k)``
    (most significant bit first). :meth:`indicator_gap` is the mismatch count::

        gap_k = sum(1 - z[l] for l with c[l] == 1) + sum(z[l] for l with c[l] == 0) + (1 - active)

    which is 0 exactly when the block is active and ``k`` is selected, and an integer >= 1
    otherwise. A constraint ``g(x) <= 0`` of alternative ``k`` becomes
    ``g(x) <= M * gap_k`` with ``M >= max g`` over the box of ``x``.

    The block creates ``B`` binaries on ``.z`` (none when ``binaries`` is given) and, when ``n``
    is not a power of two, the one constraint ``.cap``: ``sum(2**(B-1-l) z[l]) <= n - 1``, which
    excludes the codes of no alternative. Deliberately not added: anything tying ``z`` to
    ``active`` (an inactive choice leaves its binaries free).
    """

    CONFIG = _CHOICE_CONFIG

    def build(self, *index: Any, **options: Any) -> None:
        """Create (or adopt) the binaries (keyword options: see ``CONFIG``)."""
        cfg = parse_options(self, self.CONFIG, options)
        if cfg.n is None:
            raise OptionsError(f"{label(self)}: option 'n' is required")
        self.n = cfg.n
        self.method = "log"
        self.switch = Expression(expr=cfg.active)
        n_bits = bits_needed(cfg.n)
        self.codes: tuple[Code, ...] = binary_code(n_bits)[: cfg.n]
        self.binaries = _binaries(self, cfg.binaries, n_bits)
        if cfg.n < 2**n_bits:
            self.cap = Constraint(rule=_cap_rule)

    def indicator_gap(self, k: int):
        """Linear expression: 0 when alternative ``k`` is selected (and active), else >= 1."""
        if not 0 <= k < self.n:
            raise OptionsError(f"{label(self)}: alternative {k!r} is not in 0..{self.n - 1}")
        mismatch = sum(1 - z if bit else z for z, bit in zip(self.binaries, self.codes[k]))
        return mismatch + (1 - self.switch)

    def selected(self) -> int:
        """The alternative spelled by the current (rounded) values of the binaries."""
        bits = [round(value(z)) for z in self.binaries]
        return int("".join(map(str, bits)) or "0", 2)
