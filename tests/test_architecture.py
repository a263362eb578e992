"""docs/architecture.md names every module of the package; modules stay small; the mechanism's
formulas are written only in the kinematics core (issue #12)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "linkage_micp"
ARCHITECTURE = ROOT / "docs" / "architecture.md"
MAX_LINES = 500
LINE_EXEMPTIONS: dict[str, str] = {}
"""Modules allowed past MAX_LINES, each with its reason (none today)."""
CORE = "kinematics/core.py"


def modules() -> list[str]:
    """Every module of the package, relative to it (``kinematics/core.py``)."""
    return sorted(path.relative_to(PACKAGE).as_posix() for path in PACKAGE.rglob("*.py"))


def layout_block(text: str) -> str:
    """The first code block after the ``## Layout`` heading."""
    match = re.search(r"^## Layout\n.*?^```\n(.*?)^```", text, flags=re.S | re.M)
    assert match, "docs/architecture.md has no ## Layout section with a code block"
    return match.group(1)


def layout_modules(block: str) -> set[str]:
    """The module paths a layout tree names: a line's first word ending in ``/`` opens a package
    for the deeper-indented lines under it, one ending in ``.py`` is a module of the packages open."""
    named, open_packages = set(), []
    for line in block.splitlines():
        if not line.strip():
            continue
        indent, word = len(line) - len(line.lstrip()), line.split()[0]
        while open_packages and open_packages[-1][0] >= indent:
            open_packages.pop()
        if word.endswith("/"):
            open_packages.append((indent, word))
        elif word.endswith(".py"):
            named.add("".join(name for _, name in open_packages[1:]) + word)
    return named


def test_layout_reads_a_tree():
    block = "pkg/\n  a.py   text\n         more text\n  sub/   text\n    b.py\n  c.py\n"
    assert layout_modules(block) == {"a.py", "sub/b.py", "c.py"}


def test_every_module_is_in_the_layout():
    named = layout_modules(layout_block(ARCHITECTURE.read_text()))
    missing = [m for m in modules() if Path(m).name not in ("__init__.py", "__main__.py") and m not in named]
    assert not missing, f"add these modules to the layout of docs/architecture.md: {missing}"


def test_the_layout_names_no_module_that_is_gone():
    stale = sorted(layout_modules(layout_block(ARCHITECTURE.read_text())) - set(modules()))
    assert not stale, f"docs/architecture.md's layout names modules that do not exist: {stale}"


def test_modules_are_at_most_500_lines():
    long = {m: n for m in modules()
            if m not in LINE_EXEMPTIONS and (n := len((PACKAGE / m).read_text().splitlines())) > MAX_LINES}
    assert not long, f"split these modules (lines over {MAX_LINES}): {long}"


def test_exemptions_are_still_needed():
    for module, reason in LINE_EXEMPTIONS.items():
        assert reason and len((PACKAGE / module).read_text().splitlines()) > MAX_LINES, module


_INDEX = r"\[(?:[^\[\]]*,\s*)?{k}\s*\]"               # [0], [..., 0], [:, i, 0]
_OPERAND = r"(?:[A-Za-z_][\w.]*|\([^()]*\))"          # a, p.pos, (p1 - n)


def _product(first: int, second: int) -> str:
    return rf"{_OPERAND}{_INDEX.format(k=first)}\s*\*\s*{_OPERAND}{_INDEX.format(k=second)}"


CROSS_INDEXED = re.compile(rf"{_product(0, 1)}\s*-\s*{_product(1, 0)}|{_product(1, 0)}\s*-\s*{_product(0, 1)}")
"""``a[0] * b[1] - a[1] * b[0]`` in any indexing (``[..., 0]``) and either order."""
CROSS_NAMED = re.compile(r"\b(\w*)x(\w*)\s*\*\s*(\w*)y(\w*)\s*-\s*\1y\2\s*\*\s*\3x\4\b"
                         r"|\b(\w*)y(\w*)\s*\*\s*(\w*)x(\w*)\s*-\s*\5x\6\s*\*\s*\7y\8\b")
"""``ax * by - ay * bx`` on components named by their axis."""


def cross_products(text: str) -> list[int]:
    """The lines (1-based) of ``text`` that write a 2-D cross product out."""
    return [n for n, line in enumerate(text.splitlines(), 1) if CROSS_INDEXED.search(line) or CROSS_NAMED.search(line)]


@pytest.mark.parametrize("line", [
    "return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]",
    "s = u[0] * v[1] - u[1] * v[0]",
    "s = (p1 - n)[:, 1] * (p2 - n)[:, 0] - (p1 - n)[:, 0] * (p2 - n)[:, 1]",
    "return o * (ax * by - ay * bx) >= 0",
    "det = dx1 * dy2 - dy1 * dx2",
])
def test_the_patterns_find_cross_products(line):
    assert cross_products(line) == [1]


@pytest.mark.parametrize("line", [
    "out = cos * vx - sin * vy",
    "d = a[0] * b[0] - a[1] * b[1]",
    "n = x[0] * y[1] + x[1] * y[0]",
])
def test_the_patterns_leave_other_products(line):
    assert cross_products(line) == []


COMPILED_CORE = "incumbent/kernel.py"
"""The core's formulas compiled (numba) for the fits, the one place allowed to write them again:
``tests/test_kernel.py`` checks it against the core on random linkages of 3 to 8 nodes."""


def test_cross_products_only_in_the_kinematics_core():
    assert cross_products((PACKAGE / CORE).read_text()), "the core writes cross() itself"
    found = [f"linkage_micp/{m}:{n}" for m in modules() if m not in (CORE, COMPILED_CORE)
             for n in cross_products((PACKAGE / m).read_text())]
    assert not found, f"a mechanism formula outside {CORE} (call kinematics.core instead): {found}"
