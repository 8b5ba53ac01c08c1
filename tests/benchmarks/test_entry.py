"""The benchmarks run as their own module from a source checkout (``python -m benchmarks``),
``taichi-rail bench`` runs them there or refuses in one line, the installed packages never
import ``benchmarks``, and nothing edits ``sys.path``.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

from ensembles import bench

ROOT = Path(__file__).resolve().parents[2]


def _benchmarks(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "benchmarks", *args], cwd=ROOT,
                          capture_output=True, text=True, timeout=120)


def test_python_m_benchmarks_lists_the_benchmarks():
    out = _benchmarks("--help")
    assert out.returncode == 0, out.stderr
    for name in ("peers", "wagon", "mesh", "packs", "simd", "summarise", "costs", "all"):
        assert f"``{name}``" in out.stdout
    bad = _benchmarks("fortran")
    assert bad.returncode == 2 and "'fortran' is not one of" in bad.stderr
    mesh = _benchmarks("mesh", "--help")
    assert mesh.returncode == 0 and "python -m benchmarks mesh" in mesh.stdout


def test_bench_refuses_without_a_checkout(monkeypatch, capsys):
    monkeypatch.setattr(bench, "checkout_root", lambda: None)
    assert bench.run(["--json"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "source checkout" in err


def test_bench_runs_python_m_benchmarks_in_the_checkout():
    assert bench.checkout_root() == ROOT
    assert bench.bench_command(["--json"])[1:5] == ["-m", "benchmarks", "peers", "--json"]


def test_bench_errors_are_one_line_named_taichi_rail():
    proc = subprocess.run([sys.executable, "-m", "ensembles.cli", "bench", "--peers", "fortran"],
                          cwd=ROOT, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 2
    assert proc.stderr.strip().splitlines()[-1].startswith("taichi-rail: error: peers = ")


def _python_files():
    for path in sorted(ROOT.rglob("*.py")):
        rel = path.relative_to(ROOT)
        if rel.parts[0].startswith(".") or "site-packages" in rel.parts or \
                rel.parts[0].endswith(".egg-info"):
            continue
        yield rel, ast.parse(path.read_text(encoding="utf-8"))


def test_nothing_edits_sys_path():
    edits = []
    for rel, tree in _python_files():
        for node in ast.walk(tree):
            target = None
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute):
                target = node.func.value  # sys.path.insert(...), sys.path.append(...)
            elif isinstance(node, (ast.Assign, ast.AugAssign)):
                targets = node.targets if isinstance(node, ast.Assign) else [node.target]
                target = next((t for t in targets if isinstance(t, ast.Attribute)), None)
            if (isinstance(target, ast.Attribute) and target.attr == "path"
                    and isinstance(target.value, ast.Name) and target.value.id == "sys"):
                edits.append(f"{rel}:{node.lineno}")
    assert not edits, edits


def test_the_installed_packages_never_import_benchmarks():
    imports = []
    for rel, tree in _python_files():
        if rel.parts[0] not in ("ensembles", "taichi_rail", "analysis"):
            continue
        for node in ast.walk(tree):
            names = ([a.name for a in node.names] if isinstance(node, ast.Import) else
                     [node.module or ""] if isinstance(node, ast.ImportFrom) and not node.level
                     else [])
            imports += [f"{rel}:{node.lineno}" for n in names
                        if n.split(".")[0] == "benchmarks"]
    assert not imports, imports
