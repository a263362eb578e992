"""The options of :func:`~linkage_micp.synthesis.synthesize`, declared and checked in one place.

Contract: every option is a field declared with :func:`knob` (its default, the check of its
value, what a good value is, whether the report records it). :class:`SynthesisOptions` holds the
tuning knobs, :class:`SynthesisSettings` the checked, resolved settings of one run (the common
keywords plus the options, defaults filled in); :func:`check_fields` is the only validation and
:meth:`SynthesisSettings.to_dict` the only writer of the report's ``settings``. Adding an option
is one ``knob`` field here: its check, its settings record, its report key (after the keys of
:data:`_REPORT_ORDER`) and, with ``micp=True``, its passing on to the MICP's options follow.
:func:`size_micp_options` sizes :class:`~linkage_micp.model.MICPOptions` for a start
(Eq. MICP's box, minimum rod length, sectors of Eq. sectorFinal); :func:`check_micp_overrides`
checks the ``micp_options`` mapping once.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from ..enumeration import MAX_ENUMERATED_NODES
from ..errors import OptionsError
from ..micp_base import DEFAULT_WEIGHT, SOLVERS
from ..kinematics import simulate
from ..target import Normalization, exact_tolerance, timed_samples
from ..timing import TIMINGS, untimed_samples
from ..verify import DEFAULT_MIN_TRANSMISSION_ANGLE

if TYPE_CHECKING:
    from ..constraints import DesignConstraint
    from ..linkage import Linkage
    from ..model import MICPOptions

__all__ = ["SynthesisOptions", "SynthesisSettings", "size_micp_options", "sized_micp_options", "micp_size", "MICPSize",
           "check_micp_overrides", "MAX_BOX",
           "check_fields", "target_samples", "MAX_SECTORS"]

MAX_SECTORS = 64
"""Most SO(2) sector pairs M the pipeline gives the MICP: its class then holds linkages with
transmission angles down to 2 pi / M = 5.6 deg, so that a start refined to the default 5 deg
minimum (plus :data:`~linkage_micp.synthesis.incumbents.REFINE_MARGIN`) maps. Against M = 32 it
costs one binary more per sector choice (log encoding) and about 1.8x the cone constraints
(K = 5, T = 10: 453 binaries and 35,617 constraints against 392 and 20,193), paid only by starts
whose angle needs it."""

MAX_BOX = 10.0
"""Largest box (normalized units: the target's larger side is 1) the pipeline sizes the MICP to
for a start's reach: twice the soft box of the incumbent engine's default fits, so every start
of a default run fits. A start beyond it (fits under a minimum angle may place pivots up to
:data:`~linkage_micp.incumbent.fit.ANGLE_BOX` away) leaves the MICP in this box without that
start: a box hundreds of target sizes wide took a minute to build and gave no usable bound."""

_REPORT_ORDER = ("max_nodes", "pieces", "solver", "time_limit", "min_transmission_angle",
                 "min_transmission_angle_deg", "seed", "weight", "mip_gap", "micp", "T", "target_rows",
                 "sample_stride", "exact_rms_rel", "constraints", "solutions", "incumbent_work")
"""The order of the report's ``settings`` keys as other tools read them; a reported option not
listed here follows them (an option reported ``"free"`` only under free timing, so that timed
reports keep exactly these keys)."""


def knob(default: Any, check: Callable[[Any], bool] | None, expect: str, *, report: bool | str = True,
         micp: bool = False) -> Any:
    """A checked option field: ``check(value)`` is True for a good value, ``expect`` says what a
    good value is (for the error), ``report`` puts it in the report's ``settings`` (``"free"``:
    only under free timing, so that timed reports keep their keys), ``micp``
    passes it on to :class:`~linkage_micp.model.MICPOptions` (a field of the same name, which
    ``micp_options`` may then not repeat)."""
    return field(default=default, metadata={"check": check, "expect": expect, "report": report, "micp": micp})


def _micp_fields(obj: Any) -> dict[str, Any]:
    """The :func:`knob` fields of dataclass ``obj`` that are passed on to MICPOptions, by name."""
    return {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.metadata.get("micp")}


def _integer(value: Any) -> bool:
    return isinstance(value, (int, np.integer)) and not isinstance(value, bool)


def _whole(value: Any) -> bool:
    """An integer, or a float with an integer value."""
    return _number(value) and int(value) == value


def _number(value: Any) -> bool:
    return isinstance(value, (int, float, np.floating)) and not isinstance(value, bool) and math.isfinite(value)


def _maybe(check: Callable[[Any], bool]) -> Callable[[Any], bool]:
    """``check``, with None also good (a default the run fills in)."""
    return lambda value: value is None or check(value)


def _solver(value: Any) -> bool:
    return value in SOLVERS


def _micp_overrides(value: Any) -> bool:
    if value is not None and not isinstance(value, Mapping):
        return False
    if value:
        check_micp_overrides(value)
    return True


def check_fields(obj: Any, prefix: str = "") -> None:
    """Raise OptionsError naming the first :func:`knob` field of dataclass ``obj`` whose value
    fails its check, with what a good value is."""
    for f in dataclasses.fields(obj):
        check = f.metadata.get("check")
        value = getattr(obj, f.name)
        if check is not None and not check(value):
            raise OptionsError(f"{prefix}{f.name} must be {f.metadata['expect']}, got {value!r}")


def check_micp_overrides(overrides: Mapping[str, Any], own: Sequence[str] | None = None) -> None:
    """Every key of ``overrides`` (``micp_options``) a field of
    :class:`~linkage_micp.model.MICPOptions` that the pipeline does not set itself (``own``,
    default :data:`SIZED`); else an OptionsError naming the key and where to set it."""
    from ..model import MICPOptions

    own = SIZED if own is None else own
    names = [f.name for f in dataclasses.fields(MICPOptions)]
    for key in overrides:
        if key in own:
            raise OptionsError(f"micp_options[{key!r}]: {key} is an option of synthesize itself; pass "
                               f"synthesize(..., {key}=...) or SynthesisOptions({key}=...), not micp_options")
        if key not in names:
            raise OptionsError(f"micp_options[{key!r}] is not an option of MICPOptions; use one of "
                               f"{', '.join(n for n in names if n not in own)}")


@dataclass(frozen=True)
class SynthesisOptions:
    """The tuning knobs of :func:`~linkage_micp.synthesis.synthesize` (each may also be given to
    it as a keyword of the same name, not both ways).

    ``pieces``: S, breakpoints of the MICP's square bounds (Eq. upper). ``solver``: "highs"
    (all-linear MICP), "scip" (native SOS) or "gurobi". ``weight``: w, the cost of a node in the
    MICP's objective (None: that of :class:`~linkage_micp.model.MICPOptions`). ``mip_gap``: the
    MICP's relative gap. ``incumbent_time``: seconds the incumbent engine may run (None: the
    whole time limit, with or without the MICP); it only stops work. ``incumbent_work``:
    the incumbent engine's budget, in starts fitted (None:
    :func:`~linkage_micp.incumbent.default_work` of ``max_nodes``), so that a seed gives the same answer on a fast
    and a loaded machine. ``cut_rounds``: extra MICP rounds of the verify-and-cut loop.
    ``incumbent_passes``: at most this many further passes of the incumbent engine over its
    best topologies when the MICP leaves time and no certificate
    (:func:`~linkage_micp.synthesis.incumbents.more_incumbents`): counted in passes, each of
    ``incumbent_work`` starts, so that the answer does not depend on how many fit in the time.
    ``tolerance``: the relative distance of the verified objective to the bound at which the
    loop stops, certified. ``micp_options``: overrides of
    :class:`~linkage_micp.model.MICPOptions` fields (not ``max_nodes``, ``pieces``, ``weight``:
    those are options here). ``samples``: how many of a timed target's rows the fits and the MICP
    use (:func:`~linkage_micp.target.timed_samples`), or under free timing how many samples the
    drawing is resampled to by arc length (:func:`~linkage_micp.timing.untimed_samples`).
    ``exact_rms_rel``: the error at which an answer is exact and the incumbent search stops
    (None: :func:`~linkage_micp.target.exact_tolerance` of the target). ``proof_time``: seconds
    the class bounds (:mod:`~linkage_micp.synthesis.class_stage`) may spend proving an exact
    answer optimal before the run ends (0: an exact answer ends it at once). ``class_boxes``: the
    class bounds' work budget, boxes of their branch-and-bound (0: no class bounds). ``timing``: ``"timed"``
    (row ``d`` at crank angle ``2 pi d / T``) or ``"free"`` (ordered rows at crank angles the
    synthesis chooses, ``docs/timing.md``; passed on to the MICP's options). ``closed``: under
    free timing, whether the curve closes (False: an open path covering part of a turn).
    ``workers``, ``scheduler``: where the incumbent engine's topology search runs
    (:class:`~linkage_micp.runner.Runner`: 1 serially, ``n`` on a local Dask cluster, or the
    workers of a running scheduler, ``workers=None`` then); the answer is the same.
    ``dashboard``: give that local cluster Dask's dashboard (its address is in the log).
    """

    pieces: int = knob(9, lambda v: _whole(v) and v >= 2, "an integer >= 2 (breakpoints of the square bounds)",
                       micp=True)
    solver: str = knob("highs", _solver, "one of ('highs', 'scip', 'gurobi')")
    weight: float | None = knob(None, _maybe(lambda v: _number(v) and v >= 0), "None or a finite number >= 0",
                                micp=True)
    mip_gap: float = knob(1e-4, lambda v: _number(v) and v >= 0, "a finite number >= 0")
    incumbent_time: float | None = knob(None, _maybe(lambda v: _number(v) and v >= 0),
                                        "None or a number of seconds >= 0", report=False)
    incumbent_work: int | None = knob(None, _maybe(lambda v: _integer(v) and v >= 1),
                                      "None or a positive integer (starts fitted)")
    cut_rounds: int = knob(2, lambda v: _integer(v) and v >= 0, "an integer >= 0 (extra MICP rounds)", report=False)
    incumbent_passes: int = knob(4, lambda v: _integer(v) and v >= 0,
                                 "an integer >= 0 (incumbent passes after the MICP)", report=False)
    tolerance: float = knob(1e-6, lambda v: _number(v) and v >= 0, "a finite number >= 0", report=False)
    micp_options: Mapping[str, Any] | None = knob(None, _micp_overrides, "None or a mapping of MICPOptions fields",
                                                  report=False)
    samples: int | None = knob(None, _maybe(lambda v: _integer(v) and v >= 1),
                               "None or a positive integer (timed: it divides the target's rows; free: the "
                               "arc-length resample count, >= 4)", report=False)
    exact_rms_rel: float | None = knob(None, _maybe(lambda v: _number(v) and 0 <= v < 1), "None or a number in [0, 1)")
    proof_time: float = knob(30.0, lambda v: _number(v) and v >= 0, "a finite number >= 0 (seconds)", report=False)
    class_boxes: int = knob(50_000, lambda v: _integer(v) and v >= 0, "an integer >= 0 (boxes; 0: none)",
                            report=False)
    timing: str = knob("timed", lambda v: v in TIMINGS, f"one of {TIMINGS} ('free': ordered rows, docs/timing.md)",
                       report="free", micp=True)
    closed: bool = knob(True, lambda v: isinstance(v, bool), "True or False (False: an open path)", report="free")
    workers: int | None = knob(1, _maybe(lambda v: _integer(v) and v >= 1),
                               "None (one per core) or a positive integer (1: serial, no Dask)", report=False)
    scheduler: str | None = knob(None, _maybe(lambda v: isinstance(v, str) and bool(v)),
                                 "None or a Dask scheduler's address tcp://HOST:PORT or scheduler file", report=False)
    dashboard: bool = knob(False, lambda v: isinstance(v, bool), "True or False", report=False)

    def __post_init__(self) -> None:
        check_fields(self)
        if not self.closed and self.timing == "timed":
            raise OptionsError("closed=False describes an open path without timing; pass timing='free' with it")
        object.__setattr__(self, "pieces", int(self.pieces))
        if self.micp_options is not None:   # a copy: the caller's dict may change later
            object.__setattr__(self, "micp_options", dict(self.micp_options))

    @classmethod
    def merged(cls, options: SynthesisOptions | None, keywords: Mapping[str, Any]) -> SynthesisOptions:
        """``options`` (default: all defaults) with ``keywords`` (fields of this class given to
        ``synthesize`` as keywords) set; a keyword that is no field, or one ``options`` already
        sets to another value than its default, is an OptionsError."""
        if options is not None and not isinstance(options, cls):
            raise OptionsError(f"options must be a SynthesisOptions (or None), got {options!r}; "
                               f"write options=SynthesisOptions(...)")
        names = {f.name: f.default for f in dataclasses.fields(cls)}
        for key, value in keywords.items():
            if key not in names:
                raise OptionsError(f"synthesize() has no option {key!r}; its options are the keywords max_nodes, "
                                   f"time_limit, min_transmission_angle, seed, micp, constraints, solutions, "
                                   f"progress, log and the fields of SynthesisOptions: {', '.join(names)}")
            if options is not None and getattr(options, key) != names[key]:
                raise OptionsError(f"{key} is given both as a keyword ({value!r}) and in options "
                                   f"({getattr(options, key)!r}); set it in one place")
        return dataclasses.replace(options or cls(), **keywords)


@dataclass(frozen=True)
class SynthesisSettings:
    """The checked settings of one :func:`~linkage_micp.synthesis.synthesize` call, defaults
    resolved (``options.weight``, ``options.incumbent_work``, ``options.exact_rms_rel`` are
    never None): what the run reads and the report's ``settings`` (:meth:`to_dict`)."""

    max_nodes: int = knob(5, lambda v: _whole(v) and 3 <= v <= MAX_ENUMERATED_NODES,
                          f"an integer from 3 (motor, fixed pivot, end effector) to {MAX_ENUMERATED_NODES} "
                          "(the incumbent engine enumerates topologies)", micp=True)
    time_limit: float = knob(120.0, lambda v: _number(v) and v > 0, "a positive number of seconds")
    min_transmission_angle: float = knob(DEFAULT_MIN_TRANSMISSION_ANGLE, lambda v: _number(v) and 0 <= v < math.pi / 2,
                                         "in [0, pi/2) radians")
    seed: int = knob(0, lambda v: _integer(v) and v >= 0, "an integer >= 0")
    micp: bool = knob(True, lambda v: isinstance(v, bool), "True or False")
    solutions: int = knob(1, lambda v: isinstance(v, int) and not isinstance(v, bool) and v >= 1,
                          "a positive integer (how many distinct topologies)")
    options: SynthesisOptions = field(default_factory=SynthesisOptions)
    T: int = 0
    target_rows: int = 0
    sample_stride: int = 1
    constraints: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        check_fields(self)
        object.__setattr__(self, "max_nodes", int(self.max_nodes))
        object.__setattr__(self, "time_limit", float(self.time_limit))
        if self.micp and self.options.micp_options:   # bad MICP options fail before any search
            # (without micp_options the MICP's options are valid by the checks above: no Pyomo import)
            size_micp_options(Normalization(1.0, (0.0, 0.0)), None, solver=self.options.solver,
                              **self.micp_overrides)

    @classmethod
    def resolve(cls, points: np.ndarray, samples: np.ndarray, stride: int, options: SynthesisOptions,
                constraints: Sequence[DesignConstraint], **keywords: Any) -> SynthesisSettings:
        """The settings of a run on the checked target ``points`` and the ``samples`` the fits and
        the MICP use (:func:`target_samples`, every ``stride``-th row when timed): ``keywords``
        (the common options of ``synthesize``), ``options`` with its defaults resolved
        (``weight``: that of :class:`~linkage_micp.model.MICPOptions`; ``incumbent_work``:
        :func:`~linkage_micp.incumbent.default_work` of ``max_nodes``; ``exact_rms_rel``:
        :func:`~linkage_micp.target.exact_tolerance` of the rows as written) and the constraints
        in words."""
        from ..incumbent import default_work

        resolved = dataclasses.replace(
            options, weight=DEFAULT_WEIGHT if options.weight is None else options.weight,
            incumbent_work=default_work(keywords["max_nodes"]) if options.incumbent_work is None
            else options.incumbent_work,
            exact_rms_rel=exact_tolerance(points) if options.exact_rms_rel is None else options.exact_rms_rel)
        return cls(**keywords, options=resolved, T=len(samples), target_rows=len(points),
                   sample_stride=stride, constraints=tuple(repr(c) for c in constraints))

    @property
    def min_transmission_angle_deg(self) -> float:
        return math.degrees(self.min_transmission_angle)

    @property
    def micp_overrides(self) -> Mapping[str, Any]:
        """The fields of :class:`~linkage_micp.model.MICPOptions` this run sets (K, S, w and
        ``micp_options``), for :func:`size_micp_options`."""
        return {**_micp_fields(self), **_micp_fields(self.options), **(self.options.micp_options or {})}

    def to_dict(self) -> dict[str, Any]:
        """The report's ``settings`` (keys and values as other tools read them)."""
        values = {f.name: getattr(self, f.name) for f in dataclasses.fields(self) if f.metadata.get("report", True)}
        values.pop("options")
        free = self.options.timing == "free"
        values.update({f.name: getattr(self.options, f.name) for f in dataclasses.fields(self.options)
                       if f.metadata["report"] is True or (f.metadata["report"] == "free" and free)})
        values["min_transmission_angle_deg"] = self.min_transmission_angle_deg
        values["constraints"] = list(self.constraints)
        ordered = {key: values.pop(key) for key in _REPORT_ORDER}
        return {**ordered, **values}


def target_samples(points: np.ndarray, options: SynthesisOptions) -> tuple[np.ndarray, int]:
    """The rows of the checked target ``points`` that the fits and the MICP use, and their
    stride: every ``k``-th row of a timed target (:func:`~linkage_micp.target.timed_samples`), or
    under free timing the drawing's ordered samples, resampled equally in arc length when
    ``options.samples`` asks for it or the drawing is long
    (:func:`~linkage_micp.timing.untimed_samples`; stride 1)."""
    if options.timing == "free":
        return untimed_samples(points, options.samples, closed=options.closed), 1
    return timed_samples(points, options.samples)


SIZED = tuple(f.name for cls in (SynthesisSettings, SynthesisOptions) for f in dataclasses.fields(cls)
              if f.metadata.get("micp"))
"""Fields of :class:`~linkage_micp.model.MICPOptions` that :func:`synthesize` sets from its own
options (``max_nodes``, ``pieces``, ``weight``); ``micp_options`` may not repeat them."""


@dataclass(frozen=True)
class MICPSize:
    """The numbers that size the MICP's class: the box's half-width and the minimum rod length
    (normalized units, Eq. MICP) and the sector pairs M (Eq. sectorFinal). Pyomo-free, so the
    class bounds (:mod:`.class_stage`) state the MICP's class without building its options."""

    box: float = 1.5
    min_length: float = 0.1
    sectors: int = 8

    def wider(self, other: MICPSize) -> MICPSize:
        """The larger box, the shorter minimum rod and the more sectors of the two: a class that
        contains both."""
        return MICPSize(max(self.box, other.box), min(self.min_length, other.min_length),
                        max(self.sectors, other.sectors))


def micp_size(normalization: Normalization, start: Linkage | None) -> MICPSize:
    """The size :func:`size_micp_options` gives the MICP: box, minimum rod length and sectors (at
    most :data:`MAX_SECTORS`, Eq. sectorFinal) such that ``start`` (user units, in the frame of
    ``normalization``) is a feasible point of the model when it reaches no farther than
    :data:`MAX_BOX`; the defaults without a start."""
    size = MICPSize()
    if start is None:
        return size
    unit = normalization.linkage_to_unit(start)
    sim = simulate(unit, 720)
    reach = float(np.nanmax(np.abs(np.concatenate([sim.positions.reshape(-1, 2), [unit.motor.center]]))))
    shortest = min([unit.motor.radius] + [length for n in unit.nodes if n.lengths for length in n.lengths])
    angle = math.asin(min(1.0, max(sim.min_sin_angle, 1e-9)))
    return MICPSize(box=min(MAX_BOX, max(size.box, math.ceil(reach * 1.05 * 4) / 4)),
                    min_length=min(size.min_length, 0.9 * shortest),
                    sectors=int(min(MAX_SECTORS, max(size.sectors, math.ceil(2 * math.pi / angle + 1e-9)))))


def size_micp_options(normalization: Normalization, start: Linkage | None, *, max_nodes: int, pieces: int = 9,
                      solver: str = "highs", weight: float | None = None, **overrides: Any) -> MICPOptions:
    """:class:`~linkage_micp.model.MICPOptions` sized as :func:`synthesize` sizes them
    (:func:`micp_size` of ``start``, :func:`sized_micp_options`)."""
    return sized_micp_options(micp_size(normalization, start), max_nodes=max_nodes, pieces=pieces, solver=solver,
                              weight=weight, **overrides)


def sized_micp_options(size: MICPSize, *, max_nodes: int, pieces: int = 9, solver: str = "highs",
                       weight: float | None = None, **overrides: Any) -> MICPOptions:
    """:class:`~linkage_micp.model.MICPOptions` of the class ``size``:
    log-encoded SOS for HiGHS, native for the other solvers, tangent-cut squares; ``overrides``
    replace any other field (:func:`check_micp_overrides`)."""
    from ..model import MICPOptions

    check_micp_overrides(overrides, own=())
    # "outer" for every solver: with the sector length relaxation SCIP proved (K, T) = (4, 8) in
    # 24 s with tangent cuts and not in 120 s with true quadratics (measured on these machines).
    values = dict(max_nodes=max_nodes, pieces=pieces, box=size.box, min_length=size.min_length, sectors=size.sectors,
                  weight=DEFAULT_WEIGHT if weight is None else weight,
                  sos="log" if solver == "highs" else "native", quadratic="outer")
    values.update(overrides)
    return MICPOptions(**values)
