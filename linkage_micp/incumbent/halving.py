"""Successive halving, the incumbent engine's start schedule: every arm (topology) gets a fit
per round, the number of starts doubles each round, and each round keeps the better half.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

__all__ = ["starts_in_round", "successive_halving"]


def starts_in_round(n_starts: int, round_: int, max_starts: int) -> int:
    """Starts per crank direction of every fit in round ``round_``: ``n_starts`` doubled each
    round, at most ``max_starts``."""
    return min(n_starts * 2**round_, max_starts)


def successive_halving(count: int, fit: Callable[[int, int, int], bool], rank: Callable[[int], Any], *,
                       n_starts: int, max_starts: int, keep: int, rounds: int | None) -> None:
    """Rounds over the arms ``0 .. count - 1``: round 0 calls ``fit(arm, 0, n_starts)`` on every arm
    (in order), each later round on the better half (at least ``keep``) of the previous round's
    arms by ``rank(arm)`` (smaller first), with :func:`starts_in_round` starts; at most ``rounds``
    rounds (None: no limit). The search stops as soon as a ``fit`` returns False (a budget spent,
    or enough found)."""
    alive = list(range(count))
    round_ = 0
    while alive and (rounds is None or round_ < rounds):
        starts = starts_in_round(n_starts, round_, max_starts)
        for arm in alive:
            if not fit(arm, round_, starts):
                return
        ranked = sorted(alive, key=rank)
        alive = ranked[: max(min(keep, len(ranked)), math.ceil(len(ranked) / 2))]
        round_ += 1
