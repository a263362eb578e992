"""linkage_micp: globally optimal joint search of topology and geometry for planar linkages.

The light, Pyomo-free parts (linkage model, kinematics, topology, targets, references, pictures)
are imported eagerly; the optimization parts (the MICP, solvers, refinement, synthesis) are
imported on first use, and so is the subpackage of MICP blocks (``lm.blocks``), so
``import linkage_micp`` stays fast::

    import linkage_micp as lm
    target = lm.load_target("target.csv")
    result = lm.synthesize(target, max_nodes=5, time_limit=120)
    result.save("out")

Every name of ``__all__`` is, as ``lm.NAME``, the function or class the API reference documents,
whatever was imported before: the submodules named after their main function (``solve``,
``refine``, ``sweep``, ``verify``) never replace it as an attribute of the package. Reach such a
module with ``from linkage_micp.solve import ...`` or ``importlib.import_module``, not with
``import linkage_micp.solve as module`` (that form reads the package's attribute: the function).
"""

import sys
from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from types import ModuleType
from typing import Any

_NAMED_LIKE_THEIR_MODULE = frozenset({"solve", "refine", "sweep", "verify"})
"""Public functions whose submodule has their name."""


class _Package(ModuleType):
    """The package's module type: when the import system binds a submodule of
    :data:`_NAMED_LIKE_THEIR_MODULE` as an attribute of the package (it does after every first
    import of it, e.g. ``import linkage_micp.solve`` inside another module), the attribute is
    the submodule's function instead, so ``lm.solve`` stays the function."""

    def __setattr__(self, name: str, value: Any) -> None:
        if name in _NAMED_LIKE_THEIR_MODULE and isinstance(value, ModuleType) \
                and value.__name__ == f"{__name__}.{name}":
            value = getattr(value, name)
        super().__setattr__(name, value)


sys.modules[__name__].__class__ = _Package

from .errors import (
    BudgetExceeded,
    DependencyError,
    Interrupted,
    LinkageFormatError,
    LinkageMicpError,
    OptionsError,
    OutputBusyError,
    SolverError,
    SolverUnavailableError,
    TargetCurveError,
)
from .kinematics import AssemblyFailure, Simulation, TrajectoryError, crank_angles, dyad, simulate, trajectory_error
from .linkage import Linkage, Motor, Node
from .plotting import animate, draw_linkage, save_figure
from .references import four_bar, jansen, random_linkage, watt_six_bar
from .target import (
    Normalization,
    exact_tolerance,
    load_target,
    normalize,
    read_target,
    resample_arc_length,
    save_target,
    timed_samples,
)
from .topology import Topology, Violation, are_isomorphic, canonical_form, validate_topology
from .verify import Verification, verify

try:
    __version__ = version("linkage_micp")
except PackageNotFoundError:  # pragma: no cover - running from a source tree without install
    __version__ = "0.0.0"

_LAZY = {
    "synthesize": "synthesis", "SynthesisResult": "synthesis", "SynthesisOptions": "synthesis",
    "MICPOptions": "model", "build_model": "model", "model_statistics": "model",
    "solve": "solve", "SolveResult": "solve",
    "extract_linkage": "extract", "set_start": "extract",
    "add_topology_cut": "cuts",
    "refine": "refine", "RefineResult": "refine",
    "match_timing": "timing", "MatchedTiming": "timing", "untimed_samples": "timing", "ordered_target": "timing",
    "ordered_sum_sq": "timing", "check_timing": "timing", "TIMINGS": "timing",
    "fixed_anchor_bound": "anchor_bounds",
    "solve_nlp": "nlp", "NLPResult": "nlp",
    "find_incumbents": "incumbent", "fit_topology": "incumbent",
    "enumerate_topologies": "enumeration", "topologies_up_to": "enumeration",
    "simulated_annealing": "baselines", "AnnealingResult": "baselines",
    "FixedCentre": "constraints", "FixedPivot": "constraints", "BoundedRegion": "constraints", "ForbiddenRegion": "constraints",
    "RodLengthLimits": "constraints", "SizeLimits": "constraints", "DesignConstraint": "constraints",
    "sweep": "sweep", "SweepResult": "sweep", "load_grid": "sweep", "Runner": "runner",
}


_SUBPACKAGES = ("blocks",)
"""Subpackages reached as ``lm.NAME``, imported on first use (not in ``__all__``: a star import
does not load Pyomo)."""


def __getattr__(name: str) -> Any:
    """Import the optimization parts of the public API, and the subpackages, on first use."""
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    if name in _SUBPACKAGES:
        return import_module(f".{name}", __name__)   # the import binds it as an attribute
    raise AttributeError(f"module 'linkage_micp' has no attribute {name!r}")


def __dir__() -> list[str]:
    """The public names, the lazy ones and the subpackages included (for completion)."""
    return sorted({*globals(), *_LAZY, *_SUBPACKAGES})


__all__ = [
    "__version__",
    # errors
    "LinkageMicpError", "LinkageFormatError", "TargetCurveError", "OptionsError",
    "SolverUnavailableError", "SolverError", "BudgetExceeded", "DependencyError", "OutputBusyError", "Interrupted",
    # model, kinematics, verification
    "Linkage", "Motor", "Node", "crank_angles", "dyad", "simulate", "Simulation", "AssemblyFailure",
    "trajectory_error", "TrajectoryError", "verify", "Verification",
    # topology, targets, references, pictures
    "Topology", "Violation", "validate_topology", "canonical_form", "are_isomorphic",
    "load_target", "read_target", "save_target", "resample_arc_length", "timed_samples", "exact_tolerance",
    "normalize", "Normalization",
    "four_bar", "jansen", "watt_six_bar", "random_linkage",
    "draw_linkage", "save_figure", "animate",
    # optimization (imported on first use)
    *_LAZY,
]
