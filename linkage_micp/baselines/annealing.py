"""The annealing loop of the baseline (:mod:`linkage_micp.baselines`: moves, validity, objective).

The search runs in the normalized units of :func:`linkage_micp.target.normalize`: a Metropolis
walk over :class:`~linkage_micp.baselines.mechanism.Mechanism` states whose temperature and
geometric step cool geometrically over the budget, keeping the best mechanism that also passes
the dense :func:`~linkage_micp.verify.verify` under the run's timing.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from ..errors import OptionsError
from ..kinematics import TrajectoryError
from ..linkage import Linkage
from ..references import random_linkage
from ..target import Normalization, check_target, normalize
from ..timing import check_timing, ordered_target
from ..topology import validate_topology
from ..verify import DEFAULT_MIN_TRANSMISSION_ANGLE, Verification, verify
from .mechanism import CheckAngles, Mechanism, energy, trace
from .moves import pose_at_zero, propose

__all__ = ["simulated_annealing", "AnnealingResult"]

_START_TRIES = 100
"""Random four-bars drawn for a start before giving up."""


@dataclass(frozen=True)
class AnnealingResult:
    """What a simulated-annealing run found.

    ``linkage`` (user units) is the best valid mechanism seen and ``error`` its exact
    :func:`linkage_micp.kinematics.trajectory_error` against the target (dense full cycle).
    ``samples`` counts every candidate drawn (valid or not), ``proposals`` the valid candidates
    put to the Metropolis test, ``accepted`` those it accepted. ``history`` ``(n, 2)`` holds
    ``(samples, best rms_rel)`` at the start and at every improvement of the best, and a last row
    at the end: a convergence curve, non-increasing in its second column. Validity during the
    search is checked at ``check_steps`` crank angles; ``error`` re-checks the best on the dense
    cycle of :data:`linkage_micp.kinematics.DENSE_STEPS` angles. ``verification`` is the best's
    :func:`~linkage_micp.verify.verify` under ``timing``; with ``timing="free"`` ``error`` is its
    error at the matched angles and ``verification.matched`` has the angles and shape distances,
    while ``history`` (and ``on_accept``) give the search's energy, the ordered error over the
    ``check_steps`` (:func:`~linkage_micp.timing.ordered_sum_sq`).
    """

    linkage: Linkage
    error: TrajectoryError
    samples: int
    proposals: int
    accepted: int
    wall_time: float
    history: np.ndarray
    normalization: Normalization
    seed: int
    stopped_by: str  # "samples" or "time_limit"
    verification: Verification | None = None
    timing: str = "timed"

    @property
    def acceptance_rate(self) -> float:
        """Accepted moves over valid candidates put to the Metropolis test."""
        return self.accepted / self.proposals if self.proposals else 0.0

    @property
    def valid_rate(self) -> float:
        """Valid candidates over all candidates drawn."""
        return self.proposals / self.samples if self.samples else 0.0

    @property
    def samples_per_second(self) -> float:
        return self.samples / self.wall_time if self.wall_time > 0 else math.inf

    def to_dict(self) -> dict[str, object]:
        """JSON-ready summary (the linkage as a ``linkage-micp/1`` document); with free timing also
        ``timing`` and the ``verification`` record."""
        free = {} if self.timing == "timed" else {"timing": self.timing, "verification": self.verification.to_dict()}
        return {
            "linkage": self.linkage.to_dict(),
            "error": self.error.to_dict(),
            "samples": self.samples,
            "proposals": self.proposals,
            "accepted": self.accepted,
            "acceptance_rate": self.acceptance_rate,
            "valid_rate": self.valid_rate,
            "wall_time": self.wall_time,
            "samples_per_second": self.samples_per_second,
            "seed": self.seed,
            "stopped_by": self.stopped_by,
            "history": self.history.tolist(),
            **free,
        }


def _check_options(max_nodes: int, samples: int, time_limit: float | None, min_transmission_angle: float,
                   t_start: float, t_end: float, step_start: float, step_end: float, p_add: float,
                   p_remove: float, p_new_pivot: float, check_steps: int) -> None:
    """OptionsError naming the first impossible option."""
    def integer(name: str, value: object, low: int) -> None:
        if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < low:
            raise OptionsError(f"simulated_annealing: {name} must be an integer >= {low}, got {value!r}")

    integer("max_nodes", max_nodes, 4)
    integer("samples", samples, 1)
    integer("check_steps", check_steps, 3)
    if time_limit is not None and not (math.isfinite(time_limit) and time_limit > 0):
        raise OptionsError(
            f"simulated_annealing: time_limit must be None or a positive number of seconds, got {time_limit!r}"
        )
    if not 0.0 <= min_transmission_angle < math.pi / 2:
        raise OptionsError(
            f"simulated_annealing: min_transmission_angle must be in [0, pi/2) radians, got {min_transmission_angle!r}"
        )
    if not 0.0 < t_end <= t_start < math.inf:
        raise OptionsError(f"simulated_annealing: temperatures need 0 < t_end <= t_start, got t_start={t_start!r}, "
                           f"t_end={t_end!r}")
    if not 0.0 < step_end <= step_start < math.inf:
        raise OptionsError(f"simulated_annealing: step sizes need 0 < step_end <= step_start, got "
                           f"step_start={step_start!r}, step_end={step_end!r}")
    for name, p in (("p_add", p_add), ("p_remove", p_remove), ("p_new_pivot", p_new_pivot)):
        if not 0.0 <= p <= 1.0:
            raise OptionsError(f"simulated_annealing: {name} must be a probability in [0, 1], got {p!r}")
    if p_add + p_remove >= 1.0:
        raise OptionsError(f"simulated_annealing: p_add + p_remove = {p_add + p_remove!r} leaves no geometric moves; "
                           "keep their sum below 1")




def _start(initial: Linkage | None, norm: Normalization, target: np.ndarray, angles: CheckAngles, min_sin: float,
           max_nodes: int, rng: np.random.Generator) -> Mechanism:
    """The starting mechanism in normalized units: ``initial``, or a random valid four-bar whose
    end-effector path is scaled and moved onto the target's bounding box."""
    if initial is not None:
        violations = validate_topology(initial)
        if violations:
            raise OptionsError(f"simulated_annealing: initial linkage has an invalid topology: {violations[0].message}")
        if len(initial.nodes) > max_nodes:
            raise OptionsError(f"simulated_annealing: initial linkage has {len(initial.nodes)} nodes, more than "
                               f"max_nodes={max_nodes}; raise max_nodes")
        m = Mechanism.of(norm.linkage_to_unit(initial))
        if trace(m, angles, min_sin) is None:
            raise OptionsError("simulated_annealing: initial linkage locks or passes closer to a singular pose than "
                               "min_transmission_angle over the cycle; give a valid mechanism or lower the angle")
        return m
    for _ in range(_START_TRIES):
        m = Mechanism.of(random_linkage(4, rng, min_sin=min(0.99, min_sin + 0.01)))
        traced = trace(m, angles, min_sin)
        if traced is None:
            continue
        low, high = traced[-1].min(axis=0), traced[-1].max(axis=0)
        scale = 1.0 / float(np.max(high - low))
        offset = (target.min(axis=0) + target.max(axis=0)) / 2.0 - scale * (low + high) / 2.0
        return Mechanism.of(m.to_linkage().transformed(scale, offset))
    raise OptionsError(f"simulated_annealing: no random four-bar passed the transmission-angle check in {_START_TRIES} "
                       "draws; lower min_transmission_angle or give an initial linkage")


def _valid_topology(m: Mechanism, cache: dict[tuple, bool]) -> bool:
    """``validate_topology`` of ``m`` returns no violation (memoized per topology); a mechanism
    below four nodes is rejected too."""
    key = (m.kinds, m.parents)
    if key not in cache:
        cache[key] = m.size >= 4 and not validate_topology(m.topology())
    return cache[key]


@dataclass(frozen=True)
class _Run:
    """What every step of one search needs: the target (normalized units), the checked angles,
    the move probabilities and the dense check of a new best under the run's timing."""

    target: np.ndarray
    angles: CheckAngles
    min_sin: float
    min_transmission_angle: float
    timing: str
    closed: bool
    p_add: float
    p_remove: float
    p_new_pivot: float
    max_nodes: int

    def draw(self, current: Mechanism, pose: np.ndarray, rng: np.random.Generator, step: float,
             used: int, samples: int, topology_ok: dict[tuple, bool]) -> tuple[Mechanism | None, np.ndarray | None, int]:
        """Candidates drawn until one is valid (or the budget ends): it, its trace, the budget used."""
        while used < samples:
            used += 1
            candidate = propose(current, pose, rng, step, self.p_add, self.p_remove, self.p_new_pivot, self.max_nodes)
            if candidate is None or not _valid_topology(candidate, topology_ok):
                continue
            traced = trace(candidate, self.angles, self.min_sin)
            if traced is not None:
                return candidate, traced, used
        return None, None, used

    def valid_dense(self, m: Mechanism) -> bool:
        """The search checks only ``check_steps`` crank angles; a new best must also pass the dense
        full-cycle verification, so the returned linkage is always a valid one."""
        return verify(m.to_linkage(), self.target, min_transmission_angle=self.min_transmission_angle,
                      timing=self.timing, closed=self.closed).valid


def simulated_annealing(
    target: ArrayLike,
    *,
    max_nodes: int = 7,
    samples: int = 1_000_000,
    seed: int = 0,
    time_limit: float | None = None,
    min_transmission_angle: float = DEFAULT_MIN_TRANSMISSION_ANGLE,
    initial: Linkage | None = None,
    t_start: float = 1e-2,
    t_end: float = 1e-6,
    step_start: float = 0.1,
    step_end: float = 0.002,
    p_add: float = 0.05,
    p_remove: float = 0.05,
    p_new_pivot: float = 0.3,
    check_steps: int = 360,
    timing: str = "timed",
    closed: bool = True,
    on_accept: Callable[[int, Linkage, float], None] | None = None,
) -> AnnealingResult:
    """Simulated annealing over linkage topology and geometry (the paper's SA baseline, after
    Zhu et al. 2012; moves, validity and objective in :mod:`linkage_micp.baselines`).

    ``target`` ``(T, 2)`` is in any units; the search runs in normalized units and the result is
    returned in the target's units. ``max_nodes`` is ``K`` (node count stays in ``[4, K]``),
    ``samples`` the budget of candidates, ``seed`` makes a run deterministic (unless
    ``time_limit`` seconds stops it first). ``initial`` (user units, valid, at most ``K`` nodes)
    replaces the random starting four-bar. ``timing="free"`` (``docs/timing.md``) takes the rows
    as ordered points scored at their best ordered crank angles, ``closed`` saying whether the
    curve closes (for the verification's shape distances). ``on_accept(samples, linkage,
    rms_rel)`` is called after every accepted move with the new current mechanism in user units.
    """
    target = check_target(target)
    if check_timing(timing) == "free":
        ordered_target(target, closed)
    _check_options(max_nodes, samples, time_limit, min_transmission_angle, t_start, t_end, step_start, step_end,
                   p_add, p_remove, p_new_pivot, check_steps)
    unit, norm = normalize(target)
    run = _Run(unit, CheckAngles.make(check_steps, len(target), timing), math.sin(min_transmission_angle),
               min_transmission_angle, timing, closed, p_add, p_remove, p_new_pivot, max_nodes)
    rng = np.random.default_rng(seed)
    clock = time.perf_counter()

    current = _start(initial, norm, unit, run.angles, run.min_sin, max_nodes, rng)
    traced = trace(current, run.angles, run.min_sin)
    current_energy = energy(traced, run.angles, unit)
    best, best_energy = current, current_energy
    history = [(0, math.sqrt(current_energy))]
    topology_ok: dict[tuple, bool] = {}
    used = proposals = accepted = 0
    stopped_by = "samples"

    while used < samples:
        elapsed = time.perf_counter() - clock
        if time_limit is not None and elapsed >= time_limit:
            stopped_by = "time_limit"
            break
        progress = max(used / samples, elapsed / time_limit if time_limit else 0.0)
        temperature = t_start * (t_end / t_start) ** progress
        step = step_start * (step_end / step_start) ** progress
        candidate, candidate_trace, used = run.draw(current, pose_at_zero(traced), rng, step, used, samples,
                                                    topology_ok)
        if candidate is None:
            break
        proposals += 1
        new_energy = energy(candidate_trace, run.angles, unit)
        delta = new_energy - current_energy
        if delta <= 0.0 or rng.random() < math.exp(-delta / temperature):
            accepted += 1
            current, current_energy, traced = candidate, new_energy, candidate_trace
            if on_accept is not None:
                on_accept(used, norm.linkage_to_user(current.to_linkage()), math.sqrt(current_energy))
            if current_energy < best_energy and run.valid_dense(current):
                best, best_energy = current, current_energy
                history.append((used, math.sqrt(current_energy)))
    history.append((used, math.sqrt(best_energy)))
    wall = time.perf_counter() - clock
    linkage = norm.linkage_to_user(best.to_linkage())
    verdict = verify(linkage, target, min_transmission_angle=min_transmission_angle, timing=timing, closed=closed)
    return AnnealingResult(linkage, verdict.error, used, proposals, accepted, wall, np.array(history, dtype=float),
                           norm, seed, stopped_by, verdict, timing)
