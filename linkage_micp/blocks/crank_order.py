"""Crank angles in order within one turn: the MICP of free timing (beyond the paper; ``docs/timing.md``).

With timed targets the crank turns by exactly ``2*pi/T`` per sample (Eq. rotation,
:class:`~linkage_micp.blocks.rotation.CrankRotation`). With free timing the samples are ordered
points reached at angles ``t_0 <= ... <= t_{T-1} < t_0 + 2*pi`` that the synthesis chooses. The
MICP then keeps the crank pin on its circle at every sample with the sector relaxation of
:class:`~linkage_micp.blocks.rod_length.RodLengthSectors` (one radius ``L``, and at every sample
``V^d = N_0^d - c`` in a chosen sector of ``2M`` with ``L cos(pi/(2M)) <= |V^d| <= L/cos(pi/P)``).
This block orders those sectors.

The crank pin's direction at sample ``d`` is ``alpha_d = phase + direction * t_d`` (mod
``2*pi``). Over the cycle of steps ``d -> d+1`` (the last step ``T-1 -> 0`` a turn later),
``direction * alpha`` increases by exactly ``2*pi`` in all, never decreasing. It therefore
crosses the direction 0 (the start of sector 0) in exactly one step. In every other step the
sector index ``s_d`` (``alpha_d`` in ``[s_d w, (s_d + 1) w]``, ``w = pi/M``) does not decrease
counter-clockwise (``g = 1``) and does not increase clockwise. With one weight ``lambda_d`` per step,
SOS1 and summing to 1 (``lambda_d = 1``: the step that wraps; :class:`~linkage_micp.blocks.sos.LogSOS1`,
``ceil(log2 T)`` binaries), the block adds::

    s_{d+1} - s_d >= -(2M - 1) (lambda_d + 1 - g)      (counter-clockwise)
    s_{d+1} - s_d <=  (2M - 1) (lambda_d + g)          (clockwise)

with ``s_d = sum_l 2^(B-1-l) z_l`` read from the sector choice's binaries (the binary code of
:class:`~linkage_micp.blocks.sos.LogChoice`). Every ordered assignment of crank angles within one
turn is feasible: give each sample the sector holding its pin and ``lambda = 1`` on the step
that crosses the direction 0. So a MICP built with it bounds the untimed problem. An assignment
that visits the samples in another order needs two wraps and is cut off, up to the
resolution of the sectors: samples inside one sector may be in any order there.

Binaries: ``ceil(log2 T)`` (``sos="log"``) or none (``"native"``), on top of the sector choices.
Deliberately not added: anything about the size of a step (the angles are free) or about an
open path's unused part of the turn.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from pyomo.common.config import ConfigDict, ConfigValue, In
from pyomo.core.base.block import BlockData, declare_custom_block
from pyomo.environ import Constraint, Expression, Var, value

from linkage_micp.blocks.base import LibraryBlockData, label, parse_options
from linkage_micp.blocks.sos import LogChoiceData, LogSOS1
from linkage_micp.errors import OptionsError

if TYPE_CHECKING:
    from linkage_micp.blocks.mechanism import Start

__all__ = ["CrankOrder", "CrankOrderData"]


def _index_rule(b: "CrankOrderData", d):
    """``s_d``: the sector index spelled by sample ``d``'s binaries (most significant first)."""
    bits = b.choices[d].binaries
    return sum(2 ** (len(bits) - 1 - l) * z for l, z in enumerate(bits))


def _advance(b: "CrankOrderData", k: int):
    """``s_{d+1} - s_d`` over step ``k`` (sample ``samples[k]`` to the next one, cyclically)."""
    here, after = b.samples[k], b.samples[(k + 1) % len(b.samples)]
    return b.sector[after] - b.sector[here]


def _ccw_rule(b: "CrankOrderData", k: int):
    return _advance(b, k) >= -b.big_m * (b.wrap[k] + 1 - b.turning)


def _cw_rule(b: "CrankOrderData", k: int):
    return _advance(b, k) <= b.big_m * (b.wrap[k] + b.turning)


_CONFIG = ConfigDict()
_CONFIG.declare("choices", ConfigValue(
    description="mapping sample -> LogChoice over the 2M sectors of the crank pin's direction "
                "(e.g. RodLengthSectors.choice), samples in their order",
))
_CONFIG.declare("turning", ConfigValue(
    default=1, description="binary g or 0/1: 1 counter-clockwise (direction +1), 0 clockwise",
))
_CONFIG.declare("sos", ConfigValue(
    default="log", domain=In(["log", "native"]), description="SOS1 encoding of the wrapping step",
))


def _choices(block: BlockData, given: Any) -> dict:
    """The sector choices, checked: two samples or more, LogChoice blocks over one even number
    of sectors."""
    choices = dict(given.items()) if hasattr(given, "items") else {}
    counts = {c.n if isinstance(c, LogChoiceData) else None for c in choices.values()}
    if len(choices) < 2 or len(counts) != 1 or None in counts or min(counts) % 2:
        raise OptionsError(f"{label(block)}: option 'choices' must map two samples or more to LogChoice blocks "
                           f"over the same even number of sectors, got {given!r}; pass "
                           "RodLengthSectors(...).choice")
    return choices


@declare_custom_block("CrankOrder", rule="build")
class CrankOrderData(LibraryBlockData):
    """The crank pin's sectors advance in the turning sense with one wrap (module docstring).

    Options: ``choices`` (sample -> LogChoice over 2M sectors), ``turning`` (the direction
    binary ``g``, or 1 / 0), ``sos`` ("log"). Usage::

        m.crank_length = RodLengthSectors(vectors={d: (V[d, 0], V[d, 1]) for d in samples}, ...)
        m.crank_order = CrankOrder(choices=m.crank_length.choice, turning=m.crank.g)

    Components: ``sector[d]`` (``s_d``), ``wrap[k]`` (weight of step ``k``: sample ``samples[k]``
    to the next), ``wraps`` (LogSOS1 on ``wrap``), constraints ``ccw[k]``, ``cw[k]``. Records:
    ``samples``, ``sectors`` (2M), ``big_m`` (2M - 1), ``n_binaries``.
    """

    CONFIG = _CONFIG

    def build(self, *index: Any, **options: Any) -> None:
        """Add the sector indices, the wrapping step and the order constraints."""
        cfg = parse_options(self, self.CONFIG, options)
        self.method = cfg.sos
        choices = _choices(self, cfg.choices)
        self.samples = sorted(choices)
        self.choices = choices
        self.sectors = next(iter(choices.values())).n
        self.big_m = self.sectors - 1
        self.turning = Expression(expr=cfg.turning)
        self.sector = Expression(self.samples, rule=_index_rule)
        steps = range(len(self.samples))
        self.wrap = Var(steps, bounds=(0, 1), initialize=0.0)
        self.wraps = LogSOS1(weights=self.wrap, method=cfg.sos)
        self.n_binaries = self.wraps.n_binaries
        self.ccw = Constraint(steps, rule=_ccw_rule)
        self.cw = Constraint(steps, rule=_cw_rule)

    def assign(self, start: Start | None = None) -> None:
        """Set the wrap weights (and their binaries) for a start from the current sector
        binaries and turning: ``wrap = 1`` on the first step whose sector index goes against
        the turning sense (on step ``T-1`` when none does)."""
        sense = 1 if value(self.turning) > 0.5 else -1
        against = [k for k in range(len(self.samples)) if sense * round(value(_advance(self, k))) < 0]
        chosen = against[0] if against else len(self.samples) - 1
        for k, weight in self.wrap.items():
            weight.set_value(1.0 if k == chosen else 0.0)
        for z, bit in zip(self.wraps.binaries, self.wraps.branching.codes[chosen]):
            z.set_value(float(bit))
