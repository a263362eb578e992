"""Per-run fixed costs (issue #13): a run whose answer is exact at once never imports Pyomo (nor,
for a three-node answer, the class bounds' SciPy optimizers).

Pyomo (with the part of SciPy it pulls in) costs about a second per process; nothing of an exact
answer's run needs it: not the solver check (:mod:`linkage_micp.micp_base`), not the settings,
not the class bounds (:func:`~linkage_micp.synthesis.micp_stage.sized_class`). Checked in a fresh
interpreter, since the test session imports Pyomo elsewhere.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]

SCRIPT = """
import json, sys
import numpy as np
from linkage_micp.kinematics import simulate
from linkage_micp.references import random_linkage
from linkage_micp.synthesis import synthesize
rng = np.random.default_rng([4, 2])   # case k4_s2 of benchmarks/synth_acceptance.py: a 9-digit CSV
scale, offset, samples = 10 ** rng.uniform(0, np.log10(300)), rng.uniform(-1e4, 1e4, size=2), int(rng.integers(10, 17))
linkage = random_linkage(4, rng).transformed(scale, offset)
target = np.array([[float(f"{v:.9g}") for v in row] for row in simulate(linkage, samples).end_effector_path])
result = synthesize(target, max_nodes=4, time_limit=60)
print(json.dumps({"pyomo": sorted(m for m in sys.modules if m.split('.')[0] == 'pyomo')[:3],
                  "optimize": "scipy.optimize" in sys.modules, "nodes": len(result.linkage.nodes),
                  "rms_rel": result.verification.error.rms_rel,
                  "exact": result.verification.error.rms_rel <= result.settings.options.exact_rms_rel,
                  "skipped": result.micp_skipped}))
"""


def _run(script: str) -> dict:
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    done = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True, env=env, cwd=ROOT,
                          timeout=300)
    assert done.returncode == 0, done.stderr[-2000:]
    return json.loads(done.stdout.strip().splitlines()[-1])


@pytest.mark.skipif(not __import__("importlib").util.find_spec("highspy"), reason="HiGHS not installed")
def test_an_exact_answer_never_imports_pyomo() -> None:
    out = _run(SCRIPT)
    assert out["exact"], out
    assert "exact" in (out["skipped"] or ""), out
    assert out["pyomo"] == [], out
    assert out["nodes"] == 3 and not out["optimize"], out   # no count below 3 to bound: no SciPy optimizers


def test_micp_base_is_what_solve_and_model_use() -> None:
    import importlib

    micp_base, model, solve = (importlib.import_module(f"linkage_micp.{name}") for name in ("micp_base", "model", "solve"))

    assert solve.check_available is micp_base.check_available
    assert solve.SOLVER_MODULES is micp_base.SOLVER_MODULES and solve.SOLVERS is micp_base.SOLVERS
    assert model.MICPOptions().weight == micp_base.DEFAULT_WEIGHT
