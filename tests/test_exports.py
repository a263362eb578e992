"""``lm.NAME`` is the documented object whatever was imported before, the optimization names and
``lm.blocks`` load on first use, and ``import linkage_micp`` loads neither Pyomo nor the MICP."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

TESTS = Path(__file__).resolve().parent

EVERY_SUBMODULE_FIRST = f"""
import importlib, pkgutil, sys, types
sys.path.insert(0, {str(TESTS)!r})
import linkage_micp as lm
for info in pkgutil.walk_packages(lm.__path__, "linkage_micp."):
    if not info.name.endswith(".__main__"):          # entry points run their command when imported
        importlib.import_module(info.name)
from test_api_reference import _documented, _resolve
documented = _documented()
for name in lm.__all__:
    if name != "__version__":
        value = getattr(lm, name)
        assert not isinstance(value, types.ModuleType), (name, value)
        assert value is _resolve(documented[name]), (name, value, documented[name])
assert isinstance(lm.blocks, types.ModuleType) and lm.blocks.__name__ == "linkage_micp.blocks"
assert lm.solve is importlib.import_module("linkage_micp.solve").solve
print("ok", len(lm.__all__))
"""

LAZY = """
import sys, types
import linkage_micp as lm
loaded = sorted(m for m in sys.modules if m == "pyomo" or m.startswith(("linkage_micp.blocks", "linkage_micp.model",
                                                                            "linkage_micp.solve", "linkage_micp.synthesis")))
assert loaded == [], loaded
assert {"blocks", "solve", "synthesize"} <= set(dir(lm))
assert isinstance(lm.blocks, types.ModuleType) and "pyomo" in sys.modules
import linkage_micp.synthesis, linkage_micp.refine                 # import the submodules first ...
assert callable(lm.solve) and lm.solve.__module__ == "linkage_micp.solve"   # ... the names stay the functions
assert lm.refine.__module__ == "linkage_micp.refine"
print("ok")
"""


def _run(code: str) -> str:
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=TESTS.parent)
    assert done.returncode == 0, done.stderr[-3000:]
    return done.stdout


def test_every_public_name_is_the_documented_object_after_every_submodule_is_imported():
    assert _run(EVERY_SUBMODULE_FIRST).startswith("ok")


def test_optimization_names_and_blocks_load_on_first_use():
    assert _run(LAZY).startswith("ok")
