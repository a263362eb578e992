"""The verified synthesis pipeline: target curve in, working linkage out.

:func:`synthesize` chains the three engines of the library, each checked by the next:

1. **Incumbents** (:mod:`linkage_micp.incumbent`): every canonical topology up to ``K`` nodes,
   multi-start least-squares fits, exact refinement (:mod:`linkage_micp.refine`, Eq. NLP).
2. **The MICP** (:mod:`linkage_micp.model`, Eq. MICP), started from the best verified incumbent,
   solved by branch-and-bound (:mod:`linkage_micp.solve`); its answer is extracted
   (:mod:`linkage_micp.extract`) and refined exactly. *Verify and cut* (beyond the paper): when a
   refined answer fails verification or its exact objective is far above the MICP's relaxed
   one, that topology is excluded with a no-good cut (:mod:`linkage_micp.cuts`) and the MICP is
   solved again, keeping the best verified linkage.
3. **Verification** (:mod:`linkage_micp.verify`): every candidate is re-simulated over the dense
   full cycle; only a linkage that assembles everywhere with transmission angles at least
   ``min_transmission_angle`` and a valid topology is ever returned.

Objectives are compared in the MICP's own terms: ``sum_sq`` in normalized units (the target's
bounding box centred, larger side 1) plus ``w`` times the number of nodes. The MICP's best bound
is a lower bound of that quantity over the class its relaxation contains (see
:attr:`SynthesisResult.certificate`).

The package's modules, each with its contract in its docstring: :mod:`.api` (the entry point),
:mod:`.options` (options, settings, MICP sizing), :mod:`.run` (a run's state),
:mod:`.incumbents` (stage 1 and refinement), :mod:`.class_stage` (class bounds of the small
linkages: certificate, objective bound, MICP cuts), :mod:`.micp_stage` (stage 2, the rounds),
:mod:`.conflicts` (the deletion filter), :mod:`.ranking` (best, distinct, bound),
:mod:`.results` (what is returned and saved).
"""

from .api import synthesize
from .conflicts import INFEASIBILITY_TEST  # noqa: F401 - the constants keep their old import path
from .incumbents import FIT_GRID, REFINE_MARGIN, REGION_MARGINS  # noqa: F401
from .micp_stage import MICP_LEAST, MICP_STALL, RESERVE  # noqa: F401
from .options import MAX_SECTORS, SynthesisOptions, SynthesisSettings, size_micp_options
from .results import CandidateReport, Certificate, MICPClass, MICPRound, SynthesisResult
from .run import Progress

__all__ = ["synthesize", "size_micp_options", "SynthesisResult", "CandidateReport", "MICPRound", "Progress",
           "SynthesisOptions", "SynthesisSettings", "MICPClass", "Certificate",
           "REFINE_MARGIN", "MAX_SECTORS"]
