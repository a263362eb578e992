"""linkage_micp: globally optimal joint search of topology and geometry for planar linkages.

The light, Pyomo-free parts (linkage model, kinematics, topology, targets, references, pictures)
are imported eagerly; the optimization parts (the MICP, solvers, refinement, synthesis) are
imported on first use, so ``import linkage_micp`` stays fast::

    import linkage_micp as lm
    target = lm.load_target("target.csv")
    result = lm.synthesize(target, max_nodes=5, time_limit=120)
    result.save("out")
"""

from importlib import import_module
from importlib.metadata import PackageNotFoundError, version
from typing import Any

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
    "match_timing": "timing", "MatchedTiming": "timing", "untimed_samples": "timing",
    "solve_nlp": "nlp", "NLPResult": "nlp",
    "find_incumbents": "incumbent", "fit_topology": "incumbent",
    "enumerate_topologies": "enumeration", "topologies_up_to": "enumeration",
    "simulated_annealing": "baselines", "AnnealingResult": "baselines",
    "FixedCentre": "constraints", "FixedPivot": "constraints", "BoundedRegion": "constraints", "ForbiddenRegion": "constraints",
    "RodLengthLimits": "constraints", "SizeLimits": "constraints", "DesignConstraint": "constraints",
    "sweep": "sweep", "SweepResult": "sweep", "load_grid": "sweep", "Runner": "runner",
}


def __getattr__(name: str) -> Any:
    """Import the optimization parts of the public API on first use."""
    if name in _LAZY:
        value = getattr(import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'linkage_micp' has no attribute {name!r}")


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
