"""The import contract: layers a newcomer can see, kept by a test.

Bottom to top: ``spinsail.core`` (errors, atomic files, TOML, product schemas) ->
``spinsail.ingest`` -> ``spinsail.sim`` (may read and write canonical telemetry) ->
``spinsail.pipeline`` (the analysis stages, the campaign runner) -> ``spinsail.pipeline.cli``.
A module may import its own layer and the layers below it, never one above. Nothing
imports the bare folder names (``sim``, ``pipeline``, ``ingest``): installed, the
packages exist only under ``spinsail``.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# folder in the repository -> the installed package it is
PACKAGES = {"spinsail": "spinsail", "ingest": "spinsail.ingest", "sim": "spinsail.sim",
            "pipeline": "spinsail.pipeline"}
LAYERS = ["spinsail.core", "spinsail.ingest", "spinsail.sim", "spinsail.pipeline", "spinsail.pipeline.cli"]
BARE = {"ingest", "sim", "pipeline"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT)
    parts = list(rel.with_suffix("").parts)
    parts[0] = PACKAGES[parts[0]]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _layer(module: str) -> int | None:
    """Index of the layer a module belongs to (the longest matching prefix); None: the top-level API."""
    best = None
    for i, prefix in enumerate(LAYERS):
        if module == prefix or module.startswith(prefix + "."):
            best = i
    return best


def _imports(path: Path) -> list[tuple[int, str]]:
    """(line, absolute module name) of every import in a file, function-level ones included."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.lineno, node.module))
            found += [(node.lineno, f"{node.module}.{a.name}") for a in node.names]
    return found


def _sources(*folders: str) -> list[Path]:
    return sorted(p for f in folders for p in (ROOT / f).rglob("*.py") if "__pycache__" not in p.parts)


def _violations(path: Path, module: str) -> list[str]:
    own = _layer(module)
    out, lines = [], set()
    for line, name in _imports(path):
        if not name.startswith("spinsail.") or line in lines:
            continue
        target = _layer(name)
        if own is not None and target is not None and target > own:
            lines.add(line)
            out.append(f"{path.name}:{line}: {module} ({LAYERS[own]}) imports {name} "
                       f"({LAYERS[target]}), a layer above it")
    return out


def test_no_module_imports_a_layer_above_its_own():
    bad = []
    for path in _sources("spinsail", "ingest", "sim", "pipeline"):
        bad += _violations(path, _module_name(path))
    assert bad == [], "\n".join(bad)


def test_nothing_imports_the_bare_folder_names():
    bad = []
    for path in _sources("spinsail", "ingest", "sim", "pipeline", "tests", "benchmarks"):
        for line, name in _imports(path):
            if name.split(".")[0] in BARE:
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports {name}; use spinsail.{name}")
    assert bad == [], "\n".join(bad)


@pytest.mark.parametrize("code, module, expected", [
    ("from spinsail.pipeline.peaks import x\n", "spinsail.sim.mpm.analysis", 1),
    ("import spinsail.pipeline.cli\n", "spinsail.pipeline.stages", 1),
    ("def f():\n    from spinsail.sim import fmm\n", "spinsail.ingest.readers", 1),
    ("from spinsail.core.errors import InputError\n", "spinsail.ingest.readers", 0),
    ("from spinsail.sim.fmm import modes\n", "spinsail.pipeline.cli.fmm_cmd", 0),
])
def test_the_contract_catches_a_wrong_way_import(tmp_path, code, module, expected):
    path = tmp_path / "probe.py"
    path.write_text(code, encoding="utf-8")
    assert len(_violations(path, module)) == expected


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in _sources("spinsail", "ingest", "sim", "pipeline")}


def _edges(path: Path, modules: set[str]) -> set[str]:
    """The spinsail modules a file imports, functions and TYPE_CHECKING blocks included: ``from a.b import c``
    is an edge to module a.b.c if there is one, else to a.b (a package's ``__init__`` running first is
    Python's order of execution, not a dependency of the module on its siblings)."""
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    found = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names if a.name in modules}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            for a in node.names:
                name = f"{node.module}.{a.name}"
                found.add(name if name in modules else node.module)
    return found & modules


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components of more than one module (or a module importing itself)."""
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
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph.get(v, ()):
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_no_import_cycles_among_spinsail_modules():
    modules = _modules()
    graph = {name: _edges(path, set(modules)) - {name} for name, path in modules.items()}
    assert _cycles(graph) == [], "import cycles (each line a set of modules that import each other)"


def test_the_cycle_check_finds_a_cycle_through_a_function_level_import(tmp_path):
    a, b = tmp_path / "a.py", tmp_path / "b.py"
    a.write_text("from spinsail.pipeline import b\n", encoding="utf-8")
    b.write_text("def f():\n    from spinsail.pipeline.a import x\n", encoding="utf-8")
    names = {"spinsail.pipeline.a", "spinsail.pipeline.b"}
    graph = {"spinsail.pipeline.a": _edges(a, names), "spinsail.pipeline.b": _edges(b, names)}
    assert _cycles(graph) == [["spinsail.pipeline.a", "spinsail.pipeline.b"]]
