"""Replace references to the former design documents by references to the project's docs.

Comments and docstrings used to cite three documents that are not in the repository
(``SPEC §5.4``, ``CONTRACT ``outputs````, ``ARCHITECTURE "The ensemble kernel"``). Their
content now lives in ``docs/model.md``, ``docs/campaign.md`` and ``docs/architecture.md``;
``docs/references.json`` maps every reference form to its replacement.

Usage (from the repository root)::

    python scripts/rewrite_references.py            # rewrite, print the count per file
    python scripts/rewrite_references.py --dry-run  # the same counts, nothing written
    python scripts/rewrite_references.py --check    # exit 1 if any reference remains

Rules:

* exact-string replacements, longest ``from`` first, in one pass over each file (a
  replacement is never rewritten again);
* only ``.py``, ``.md`` and ``.toml`` files under ``taichi_rail``, ``analysis``,
  ``ensembles``, ``benchmarks``, ``tests`` and ``scripts``, and ``README.md`` (this script
  itself excepted: it names the documents on purpose);
* nothing is written if a rewritten Python file would no longer parse or a changed line of
  a Python file would exceed the line length (100): the offending lines are printed and
  the exit code is 1, so a shorter form can be chosen in the mapping.
"""

from __future__ import annotations

import argparse
import ast
import json
import re
import sys
from collections.abc import Iterator, Sequence
from pathlib import Path

try:  # Python >= 3.11
    import tomllib
except ModuleNotFoundError:  # pragma: no cover - Python 3.10
    import tomli as tomllib

ROOT = Path(__file__).resolve().parents[1]
DIRECTORIES = ("taichi_rail", "analysis", "ensembles", "benchmarks", "tests", "scripts")
TOP_FILES = ("README.md",)
SUFFIXES = (".py", ".md", ".toml")
LINE_LENGTH = 100
DOCUMENTS = ("SPEC", "CONTRACT", "ARCHITECTURE")
REMAINING = re.compile(r"\b(?:" + "|".join(DOCUMENTS) + r")\b")
"""What ``--check`` counts as a remaining reference: one of the names as a whole word."""


def load_mapping(path: Path) -> list[tuple[str, str]]:
    """The ``(from, to)`` pairs of ``path`` (``{"replacements": [{"from", "to"}, ...]}``),
    longest ``from`` first."""
    data = json.loads(path.read_text(encoding="utf-8"))
    pairs = [(str(r["from"]), str(r["to"])) for r in data["replacements"]]
    froms = [a for a, _ in pairs]
    duplicates = sorted({a for a in froms if froms.count(a) > 1})
    if duplicates:
        raise ValueError(f"{path}: duplicate 'from' strings {duplicates}")
    if any(not a for a in froms):
        raise ValueError(f"{path}: an empty 'from' string")
    return sorted(pairs, key=lambda p: (-len(p[0]), p[0]))


def target_files(root: Path) -> Iterator[Path]:
    """The files the mapping applies to, in a stable order."""
    this = Path(__file__).resolve()
    for name in TOP_FILES:
        if (root / name).is_file():
            yield root / name
    for directory in DIRECTORIES:
        base = root / directory
        if not base.is_dir():
            continue
        for path in sorted(base.rglob("*")):
            parts = path.relative_to(root).parts
            if any(p.startswith(".") or p == "__pycache__" for p in parts):
                continue
            if path.suffix in SUFFIXES and path.is_file() and path.resolve() != this:
                yield path


def rewrite(text: str, pairs: Sequence[tuple[str, str]]) -> tuple[str, int]:
    """``text`` with every ``from`` replaced, longest first, in one pass; and the count."""
    table = dict(pairs)
    pattern = re.compile("|".join(re.escape(a) for a, _ in pairs))
    count = 0

    def replace(match: re.Match[str]) -> str:
        nonlocal count
        count += 1
        return table[match.group(0)]

    return pattern.sub(replace, text), count


def problems(path: Path, old: str, new: str) -> list[str]:
    """Why ``new`` may not replace ``old`` in ``path``: a Python file that does not parse,
    a changed Python line over :data:`LINE_LENGTH`, a TOML file that does not parse."""
    out = []
    if path.suffix == ".py":
        try:
            ast.parse(new)
        except SyntaxError as exc:
            out.append(f"{path}:{exc.lineno}: no longer parses ({exc.msg})")
        before = set(old.splitlines())
        for number, line in enumerate(new.splitlines(), start=1):
            if line not in before and len(line) > LINE_LENGTH:
                out.append(f"{path}:{number}: {len(line)} > {LINE_LENGTH} characters: {line}")
    elif path.suffix == ".toml":
        try:
            tomllib.loads(new)
        except tomllib.TOMLDecodeError as exc:
            out.append(f"{path}: no longer parses as TOML ({exc})")
    return out


def remaining(root: Path) -> list[str]:
    """``path:line: text`` of every remaining reference in the target files."""
    found = []
    for path in target_files(root):
        for number, line in enumerate(path.read_text(encoding="utf-8").splitlines(), 1):
            if REMAINING.search(line):
                found.append(f"{path.relative_to(root)}:{number}: {line.strip()}")
    return found


def main(argv: Sequence[str] | None = None) -> int:
    """Command line; returns the exit code (0 done / clean, 1 refused / references left)."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--root", type=Path, default=ROOT, help="repository root")
    parser.add_argument("--mapping", type=Path, help="default: ROOT/docs/references.json")
    parser.add_argument("--check", action="store_true",
                        help="change nothing; exit 1 if any reference remains")
    parser.add_argument("--dry-run", action="store_true", help="count, write nothing")
    args = parser.parse_args(argv)
    root = args.root.resolve()

    if args.check:
        found = remaining(root)
        for line in found:
            print(line)
        print(f"{len(found)} reference(s) left")
        return 1 if found else 0

    pairs = load_mapping(args.mapping or root / "docs" / "references.json")
    changes: list[tuple[Path, str, int]] = []
    refused: list[str] = []
    for path in target_files(root):
        old = path.read_bytes().decode("utf-8")  # byte-exact: no newline translation
        new, count = rewrite(old, pairs)
        if count:
            changes.append((path, new, count))
            refused += problems(path.relative_to(root), old, new)
    for path, _, count in changes:
        print(f"{count:4d}  {path.relative_to(root)}")
    print(f"{sum(c for _, _, c in changes)} replacement(s) in {len(changes)} file(s)")
    if refused:
        print("refused, nothing written:", file=sys.stderr)
        for line in refused:
            print(f"  {line}", file=sys.stderr)
        return 1
    if not args.dry_run:
        for path, new, _ in changes:
            path.write_bytes(new.encode("utf-8"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
