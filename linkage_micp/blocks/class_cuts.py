"""Class-bound cuts: proven lower bounds of whole linkage classes as cuts on the MICP (issue #13).

:func:`linkage_micp.bounds.class_bound` proves, for a target, that every linkage with at most
``k`` nodes of the MICP's class (box, minimum rod length, angle range, both senses) has squared
error (normalized units, the objective's ``fit`` of Eq. MICP) at least ``bound_k``. With ``n =
sum_i U_i`` the number of used nodes (Eq. state) this block adds, for every proven ``k``::

    fit >= bound_k * (k + 1 - n)

``bound_k`` holds for every linkage of *at most* ``k`` nodes, so the cut must not ask more of a
linkage with ``n < k`` nodes, whose right-hand side is ``(k + 1 - n)`` times the coefficient:
the coefficient is the largest value that keeps every right-hand side at ``n <= k`` at most a
proven bound covering ``n`` (:func:`cut_coefficient`). At ``n > k`` it is at most 0, so no
linkage with more nodes is cut, and an exact linkage of the class is never cut off. These are
:mod:`.anchor`'s count cuts (``fit >= fixed_anchor * (4 - n)``) for any proven class.

Binaries: none.
"""

from __future__ import annotations

from pyomo.common.config import ConfigDict, ConfigValue
from pyomo.core.base.block import declare_custom_block
from pyomo.environ import Constraint, Expression, Reference

from linkage_micp.blocks.base import LibraryBlockData, parse_options
from linkage_micp.errors import OptionsError

__all__ = ["ClassBoundCuts", "ClassBoundCutsData", "cut_coefficient", "SMALLEST"]

SMALLEST = 3
"""The fewest nodes of a linkage (motor, fixed, end effector)."""


def _bounds(value) -> dict[int, float]:
    """``{k: bound_k}`` with ``k >= 3`` and finite ``bound_k >= 0``."""
    try:
        out = {int(k): float(v) for k, v in dict(value).items()}
    except (TypeError, ValueError):
        raise ValueError(f"bounds must map node counts to proven bounds, got {value!r}") from None
    if any(k < SMALLEST or not (0 <= v < float("inf")) for k, v in out.items()):
        raise ValueError(f"bounds need node counts >= {SMALLEST} and finite bounds >= 0, got {out!r}")
    return out


def cut_coefficient(bounds: dict[int, float], k: int) -> float:
    """The coefficient ``c_k`` of ``fit >= c_k (k + 1 - n)``: the largest value whose right-hand
    side at every used count ``n <= k`` stays at most a proven bound of that count (``bound_j``,
    proven for at most ``j`` nodes, holds for every ``n <= j``; the largest such one is kept):
    e.g. ``min(bound_4, bound_3 / 2)`` for ``k = 4``, as :mod:`.anchor`'s second count cut."""
    coefficient = bounds[k]
    for n in range(SMALLEST, k + 1):
        proven = max(b for j, b in bounds.items() if j >= n)
        coefficient = min(coefficient, proven / (k + 1 - n))
    return coefficient


def _count_rule(b, k):
    coefficient = cut_coefficient(b.config.bounds, k)
    if coefficient <= 0:
        return Constraint.Skip
    return b.fit >= coefficient * (k + 1 - sum(b.U[i] for i in b.U))


@declare_custom_block(name="ClassBoundCuts", rule="build")
class ClassBoundCutsData(LibraryBlockData):
    """The class-bound cuts of the module docstring.

    Usage: ``m.class_cuts = ClassBoundCuts(fit=m.objective.fit, used=m.state.U, bounds={4:
    0.03})`` (``bounds[k]``: a proven bound, normalized sum of squares, of every linkage of at
    most ``k`` nodes in the MICP's class; :attr:`~linkage_micp.bounds.ClassBound.lower_bound`).
    Components: ``fit`` (the error expression), ``U`` (reference), constraints ``count[k]``
    (absent for a coefficient of 0).
    """

    CONFIG = ConfigDict()
    CONFIG.declare("bounds", ConfigValue(default={}, domain=_bounds,
                                         description="{k: proven bound of every linkage of at most k nodes}"))

    def build(self, *args, fit, used, **options) -> None:
        self.config = cfg = parse_options(self, self.CONFIG, options)
        if not cfg.bounds:
            raise OptionsError(f"{self.name}: option 'bounds' is empty; give {{k: bound}} from "
                               "linkage_micp.bounds.class_bound(target, k).lower_bound")
        self.U = Reference(used)
        self.fit = Expression(expr=fit)
        self.count = Constraint(sorted(cfg.bounds), rule=_count_rule)
