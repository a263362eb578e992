"""Successive halving, the incumbent engine's start schedule: every arm (topology) gets a fit
per round, the number of starts doubles each round, and each round keeps the better half.

A round is handed whole to one callback (``fit_round``), so that its fits can run as a pool of
tasks on many workers (:mod:`~linkage_micp.incumbent.pool`): the halving is across the whole
pool, not per process.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

__all__ = ["starts_in_round", "survivors", "successive_halving", "halving_work"]


def starts_in_round(n_starts: int, round_: int, max_starts: int) -> int:
    """Starts per crank direction of every fit in round ``round_``: ``n_starts`` doubled each
    round, at most ``max_starts``."""
    return min(n_starts * 2**round_, max_starts)


def survivors(arms: Sequence[int], rank: Callable[[int], Any], keep: int) -> list[int]:
    """The better half (at least ``keep``, at most all) of ``arms`` by ``rank(arm)``, smaller
    first; ties keep the order of ``arms``."""
    ranked = sorted(arms, key=rank)
    return ranked[: max(min(keep, len(ranked)), math.ceil(len(ranked) / 2))]


def successive_halving(count: int, fit_round: Callable[[list[int], int, int], bool], rank: Callable[[int], Any], *,
                       n_starts: int, max_starts: int, keep: int, rounds: int | None) -> None:
    """Rounds over the arms ``0 .. count - 1``: round 0 calls ``fit_round(arms, 0, n_starts)``
    with every arm (in order), each later round with the :func:`survivors` of the previous
    round's arms, with :func:`starts_in_round` starts; at most ``rounds`` rounds (None: no
    limit). The search stops as soon as ``fit_round`` returns False (a budget spent, or enough
    found)."""
    alive = list(range(count))
    round_ = 0
    while alive and (rounds is None or round_ < rounds):
        if not fit_round(alive, round_, starts_in_round(n_starts, round_, max_starts)):
            return
        alive = survivors(alive, rank, keep)
        round_ += 1


def halving_work(count: int, n_starts: int, max_starts: int, keep: int) -> int:
    """Starts per crank direction, summed over the fits, of :func:`successive_halving` over
    ``count`` arms run until no more than ``keep`` are left: every round while more survive,
    then one round over the last ``keep`` (or fewer)."""
    alive, round_, total = count, 0, 0
    while alive > 0:
        total += alive * starts_in_round(n_starts, round_, max_starts)
        if alive <= keep:
            return total
        alive = max(min(keep, alive), math.ceil(alive / 2))
        round_ += 1
    return total
