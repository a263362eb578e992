"""A Griffe extension for the documentation site: Sphinx roles in docstrings become code spans.

The library's docstrings cross-reference with Sphinx roles (``:func:`synthesize```,
``:class:`~linkage_micp.model.MICPOptions```), which Markdown would print literally. This
extension rewrites each role to a code span before mkdocstrings renders the docstring: the role's
target as written, or its last component when it starts with ``~`` (Sphinx's own rule).
"""

from __future__ import annotations

import re
from typing import Any

from griffe import Extension, Module, Object

ROLE = re.compile(r":(?:py:)?(?:func|class|attr|mod|meth|data|obj|exc|const):`(~?)([^`]+)`")


def plain_roles(text: str) -> str:
    """``text`` with every Sphinx cross-reference role replaced by a Markdown code span."""
    return ROLE.sub(lambda m: f"`{m[2].rsplit('.', 1)[-1] if m[1] else m[2]}`", text)


def _rewrite(obj: Object) -> None:
    """Rewrite the docstrings of ``obj`` and of every member it defines (aliases are skipped)."""
    if obj.docstring is not None:
        obj.docstring.value = plain_roles(obj.docstring.value)
    for member in obj.members.values():
        if not member.is_alias:
            _rewrite(member)


class SphinxRolesToCode(Extension):
    """Run :func:`plain_roles` over every docstring of a package once it is loaded."""

    def on_package(self, *, pkg: Module, **kwargs: Any) -> None:
        """Rewrite the whole package's docstrings."""
        _rewrite(pkg)
