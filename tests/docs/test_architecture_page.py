"""docs/architecture.md has a row for every module of the three packages, in its layer's
table, and no row for a module that does not exist (docs/architecture.md, "Three layers").

A row's first cell names a module by its path in its package, in backticks: ``kernels/builder``
is ``taichi_rail/kernels/builder.py``; a package's own name stands for its ``__init__.py``
(``taichi_rail``, ``kernels``, ``tracks``). Every table of a layer's section counts, down to
the next heading of that level or above; the second cell (the module's job) must not be
empty.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "architecture.md"

SECTIONS = {
    "taichi_rail": "### The solver: `taichi_rail`",
    "analysis": "### The scipy layer: `analysis`",
    "ensembles": "### The campaigns: `ensembles`",
}
"""Each package and the heading of its section on the page."""

_HEADING = re.compile(r"^(#{1,6}) ")


def section(text: str, heading: str) -> str:
    """The lines of ``text`` under ``heading`` up to the next heading of its level or above
    (``AssertionError`` if the heading is not on the page)."""
    lines = text.splitlines()
    assert heading in lines, f"no section {heading!r} on {PAGE.name}"
    start = lines.index(heading)
    level = len(_HEADING.match(heading).group(1))
    body = []
    for line in lines[start + 1:]:
        m = _HEADING.match(line)
        if m and len(m.group(1)) <= level:
            break
        body.append(line)
    return "\n".join(body)


def table_rows(text: str) -> list[tuple[str, str]]:
    """``(first cell, second cell)`` of every body row of the Markdown tables in ``text``
    (header rows, whose next line is the ``|---|`` separator, and separators left out)."""
    lines = [line.strip() for line in text.splitlines()]
    rows = []
    for i, line in enumerate(lines):
        if not line.startswith("|") or re.fullmatch(r"\|[-:| ]+\|", line):
            continue
        if i + 1 < len(lines) and re.fullmatch(r"\|[-:| ]+\|", lines[i + 1]):
            continue
        cells = [c.strip() for c in line.strip("|").split("|")]
        rows.append((cells[0], cells[1] if len(cells) > 1 else ""))
    return rows


def listed_modules(text: str, package: str) -> list[str]:
    """The dotted module names the rows of ``package``'s section name, in page order (a first
    cell that is not one backticked path is kept as it is, so it never matches a module)."""
    names = []
    for cell, _ in table_rows(section(text, SECTIONS[package])):
        m = re.fullmatch(r"`([A-Za-z_][\w/]*)`", cell)
        if not m:
            names.append(cell)
        elif m.group(1) == package:
            names.append(package)
        else:
            names.append(".".join([package, *m.group(1).split("/")]))
    return names


def package_modules(package: str) -> set[str]:
    """The dotted names of every module of ``package``'s source (``__init__.py`` as the
    package itself)."""
    names = set()
    for path in (ROOT / package).rglob("*.py"):
        parts = [package, *path.relative_to(ROOT / package).with_suffix("").parts]
        names.add(".".join(parts[:-1] if parts[-1] == "__init__" else parts))
    return names


def compare(text: str, package: str) -> tuple[list[str], list[str]]:
    """``(missing, stale)``: the modules of ``package`` without a row in ``text``, and the
    rows that name no module of it, each sorted."""
    listed = set(listed_modules(text, package))
    actual = package_modules(package)
    return sorted(actual - listed), sorted(listed - actual)


@pytest.mark.parametrize("package", sorted(SECTIONS))
def test_every_module_has_a_row_and_every_row_a_module(package):
    missing, stale = compare(PAGE.read_text(encoding="utf-8"), package)
    assert not missing, f"modules without a row in {PAGE.name}: {missing}"
    assert not stale, f"rows of {PAGE.name} naming no module: {stale}"


@pytest.mark.parametrize("package", sorted(SECTIONS))
def test_each_module_is_listed_once_with_its_job(package):
    text = PAGE.read_text(encoding="utf-8")
    names = listed_modules(text, package)
    assert len(names) == len(set(names)), sorted({n for n in names if names.count(n) > 1})
    empty = [cell for cell, job in table_rows(section(text, SECTIONS[package])) if not job]
    assert not empty, f"rows without a job: {empty}"


def test_a_removed_row_and_an_invented_row_are_found():
    """The comparison is not vacuous: the page without the row of ``kernels/builder``, and
    with a row for a module that does not exist, fails on both."""
    text = PAGE.read_text(encoding="utf-8")
    row = next(line for line in text.splitlines() if line.startswith("| `kernels/builder` |"))
    edited = text.replace(row, "| `kernels/no_such_module` | nothing |")
    assert compare(edited, "taichi_rail") == (["taichi_rail.kernels.builder"],
                                              ["taichi_rail.kernels.no_such_module"])
