"""The import graph of the project's packages, built from the source with ``ast``, has no
cycle (a module that needs another's name imports it; nothing imports back up).

:func:`import_graph` counts every import statement, also those inside functions and under
``if TYPE_CHECKING:`` (an import inside a function is still a dependency, only a later
one), and resolves relative imports. Only edges between modules of the given packages are
kept. Importing ``pkg.mod`` is an edge to ``pkg.mod`` only, not to ``pkg`` (its
``__init__``), so a package whose ``__init__`` re-exports its modules is not a cycle by
itself.
"""

from __future__ import annotations

import ast
from collections.abc import Iterable
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _module_name(path: Path, package_dir: Path) -> str:
    parts = [package_dir.name, *path.relative_to(package_dir).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def import_graph(package_dirs: Iterable[str | Path]) -> dict[str, set[str]]:
    """Module -> the modules it imports, among the modules of ``package_dirs``.

    Parameters
    ----------
    package_dirs: directories of top-level packages (``ROOT / "ensembles"``, ...); every
        ``*.py`` below each is a module, named from its path (``ensembles/store.py`` ->
        ``ensembles.store``, ``ensembles/__init__.py`` -> ``ensembles``).

    Returns
    -------
    dict from every module name to the set of module names (of the same packages) it
    imports anywhere in its source (module level, functions, classes, conditionals).
    ``from pkg import name`` is an edge to ``pkg.name`` where that is a module, else to
    ``pkg``; relative imports are resolved against the importing module's package.
    """
    sources: dict[str, tuple[Path, bool]] = {}
    for d in map(Path, package_dirs):
        for path in sorted(d.rglob("*.py")):
            sources[_module_name(path, d)] = (path, path.name == "__init__.py")
    graph: dict[str, set[str]] = {name: set() for name in sources}
    for name, (path, is_package) in sources.items():
        package = name if is_package else name.rpartition(".")[0]
        tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
        for node in ast.walk(tree):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base_parts = package.split(".")
                    if node.level > 1:
                        base_parts = base_parts[:len(base_parts) - (node.level - 1)]
                    base = ".".join(base_parts + ([node.module] if node.module else []))
                else:
                    base = node.module or ""
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    targets.append(sub if sub in sources else base)
            for target in targets:
                # ``import a.b.c`` depends on the deepest of a.b.c, a.b, a that is ours
                while target and target not in sources:
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of ``graph`` with more than one module (Tarjan),
    each sorted: every import cycle lies inside one."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycle_among_the_ensembles_modules():
    graph = import_graph([ROOT / "ensembles"])
    assert "ensembles.runner" in graph and "ensembles.chunks" in graph
    assert not cycles(graph), cycles(graph)


def test_the_run_stages_import_downwards_only():
    """The orchestrator imports the cluster and the chunk module; they never import it."""
    g = import_graph([ROOT / "ensembles"])
    assert {"ensembles.cluster", "ensembles.chunks", "ensembles.case_stats",
            "ensembles.progress"} <= g["ensembles.runner"]
    assert "ensembles.chunks" in g["ensembles.cluster"]
    for low in ("ensembles.cluster", "ensembles.chunks", "ensembles.case_stats",
                "ensembles.progress", "ensembles.case_plan", "ensembles.store"):
        assert "ensembles.runner" not in g[low], low


def test_import_graph_sees_relative_and_function_level_imports(tmp_path):
    pkg = tmp_path / "pkg"
    (pkg / "sub").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text("from . import b\nfrom .sub.c import f\n")
    (pkg / "b.py").write_text("import os\n\ndef g():\n    from pkg import a\n    return a\n")
    (pkg / "sub" / "__init__.py").write_text("from .. import __name__ as top\n")
    (pkg / "sub" / "c.py").write_text("from ..b import g as f\nimport pkg.sub\n")
    g = import_graph([pkg])
    assert g == {"pkg": set(), "pkg.a": {"pkg.b", "pkg.sub.c"}, "pkg.b": {"pkg.a"},
                 "pkg.sub": {"pkg"}, "pkg.sub.c": {"pkg.b", "pkg.sub"}}
    assert cycles(g) == [["pkg.a", "pkg.b", "pkg.sub.c"]]  # a -> sub.c -> b -> a


MODEL = {"taichi_rail", "taichi_rail.errors", "taichi_rail.vehicles", "taichi_rail.contact",
         "taichi_rail.excitation", "taichi_rail.defects", "taichi_rail.supports",
         "taichi_rail.band_storage", "taichi_rail.system", "taichi_rail.support_field"}
"""The model descriptions (numpy only); every ``taichi_rail.tracks`` module is one too."""

LAYERS = ("model", "engine", "analysis", "ensembles", "benchmarks")
"""From the bottom up: a module imports only modules of its own layer or of those below."""


def layer(module: str) -> str:
    """The layer of a module of the project (see :data:`LAYERS`)."""
    top = module.split(".")[0]
    if top == "taichi_rail":
        return "model" if module in MODEL or module.startswith("taichi_rail.tracks") else "engine"
    return top


PACKAGES = [ROOT / "taichi_rail", ROOT / "analysis", ROOT / "ensembles", ROOT / "benchmarks"]


def test_no_import_cycle_anywhere():
    graph = import_graph(PACKAGES)
    assert {"taichi_rail.fixed_mesh_model", "taichi_rail.tracks.bridge", "analysis.frequency",
            "benchmarks.bench_mesh"} <= set(graph)
    assert not cycles(graph), cycles(graph)


def test_no_module_imports_from_a_layer_above():
    """Model descriptions never import the engine (the tracks describe a fixed mesh, the
    engine integrates it), the solver never imports the analysis or the campaigns, and the
    installed packages never import the benchmarks."""
    graph = import_graph(PACKAGES)
    upward = sorted((a, b) for a, targets in graph.items() for b in targets
                    if LAYERS.index(layer(b)) > LAYERS.index(layer(a)))
    assert upward == [], upward
    assert layer("taichi_rail.tracks.fixed_mesh_description") == "model"
    assert layer("taichi_rail.kernels") == "engine"
