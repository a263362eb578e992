"""The API reference (docs/api/*.md, mkdocstrings ``::: identifier`` directives) documents every
public name of ``linkage_micp.__all__``, and each directive names the object that name is."""

import importlib
import re
from pathlib import Path

import linkage_micp

PAGES = sorted((Path(__file__).resolve().parents[1] / "docs" / "api").glob("*.md"))
DIRECTIVE = re.compile(r"^::: (linkage_micp(?:\.\w+)+)\s*$", flags=re.M)


def _documented() -> dict[str, str]:
    """Last component -> full identifier of every ``:::`` directive of the reference pages."""
    found = [identifier for page in PAGES for identifier in DIRECTIVE.findall(page.read_text())]
    return {identifier.rsplit(".", 1)[1]: identifier for identifier in found}


def _resolve(identifier: str) -> object:
    """The object a dotted identifier names: the longest importable module, then attributes."""
    parts = identifier.split(".")
    for split in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:split]))
        except ImportError:
            continue
        for name in parts[split:]:
            obj = getattr(obj, name)
        return obj
    raise ImportError(identifier)


def test_every_public_name_is_in_the_reference():
    missing = sorted(set(linkage_micp.__all__) - set(_documented()))
    assert missing == [], f"add '::: linkage_micp.<module>.<name>' to a page of docs/api/ for {missing}"


def _public(name: str) -> object:
    """What ``linkage_micp.NAME`` gives: the lazy loader's object for an optimization name.

    (``getattr`` would not do: importing the submodule ``linkage_micp.solve`` rebinds the
    package's attribute ``solve`` to that module, and likewise ``refine``.)
    """
    return linkage_micp.__getattr__(name) if name in linkage_micp._LAZY else getattr(linkage_micp, name)


def test_each_directive_documents_the_public_object():
    documented = _documented()
    for name in linkage_micp.__all__:
        if name != "__version__":  # a string: equal values, not one object
            assert _resolve(documented[name]) is _public(name), name
    assert _resolve(documented["__version__"]) == linkage_micp.__version__
