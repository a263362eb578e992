"""Script the parent runs as ``python -P <this file> REQUEST`` (see :mod:`.worker`).

Run by path, this file imports its own package as ``linkage_micp.solvers`` straight from this
directory, without executing ``linkage_micp/__init__.py`` (which imports matplotlib and the rest
of the library), so the child loads only numpy and the solver. ``python -m linkage_micp.solvers
REQUEST`` works too (then through the installed package).
"""

from __future__ import annotations

import importlib
import importlib.util
import sys
from pathlib import Path

PACKAGE = "linkage_micp.solvers"


def load_package() -> None:
    """Import this directory as the package :data:`PACKAGE` without importing its parent."""
    here = Path(__file__).resolve().parent
    spec = importlib.util.spec_from_file_location(
        PACKAGE, here / "__init__.py", submodule_search_locations=[str(here)]
    )
    package = importlib.util.module_from_spec(spec)
    sys.modules[PACKAGE] = package
    spec.loader.exec_module(package)


if __name__ == "__main__":
    if not __package__:
        load_package()
    importlib.import_module(f"{PACKAGE}.worker").main()
