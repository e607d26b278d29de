"""The import contract: layers a newcomer can see, kept by a test.

Bottom to top: ``spinsail.core`` (errors, atomic files, TOML, product writers and readers, the
schemas, canonical telemetry included) -> ``spinsail.ingest`` and ``spinsail.sim`` side by side
(each writes canonical telemetry through core; neither imports the other) -> the rooms of
``spinsail.pipeline``: ``orchestration`` (the generic stage runner, the dask cluster, progress;
it knows nothing of campaigns) -> ``analysis`` (events, windows, spectra, peaks) -> ``compare``
(matching, tables, verdicts, the golden check) -> ``campaign`` (the domain: the campaign file,
the catalogue of its products, MPM ensembles and sweeps) and ``checks`` (the MPM's physical
checks) side by side -> ``report``
(figures, the HTML report) -> ``validation`` (a campaign's stages wired into the runner) ->
``cli``. A module may import its own package and the layers below it, never one above nor a
package beside it on its own layer. Every module of ``spinsail.pipeline`` lives in one of its
rooms. Nothing imports the bare folder names (``sim``, ``pipeline``, ``ingest``): installed, the
packages exist only under ``spinsail``.
"""

from __future__ import annotations

import ast
from importlib.machinery import PathFinder
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
# folder in the repository -> the installed package it is
PACKAGES = {"src/spinsail": "spinsail", "ingest": "spinsail.ingest", "sim": "spinsail.sim",
            "pipeline": "spinsail.pipeline"}
# package -> its layer, bottom (0) to top; packages of one layer may not import each other
LAYERS = {"spinsail.core": 0, "spinsail.ingest": 1, "spinsail.sim": 1,
          "spinsail.pipeline.orchestration": 2, "spinsail.pipeline.analysis": 3, "spinsail.pipeline.compare": 4,
          "spinsail.pipeline.campaign": 5, "spinsail.pipeline.checks": 5,
          "spinsail.pipeline.report": 6, "spinsail.pipeline.validation": 7, "spinsail.pipeline.cli": 8}
BARE = {"ingest", "sim", "pipeline"}


def _module_name(path: Path) -> str:
    rel = path.relative_to(ROOT)
    folder = next(f for f in PACKAGES if rel.is_relative_to(f))
    parts = [PACKAGES[folder], *rel.relative_to(folder).with_suffix("").parts]
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def _package(module: str) -> str | None:
    """The package of :data:`LAYERS` a module belongs to (the longest matching prefix); None: the top-level API."""
    best = None
    for prefix in LAYERS:
        if (module == prefix or module.startswith(prefix + ".")) and (best is None or len(prefix) > len(best)):
            best = prefix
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
    own = _package(module)
    out, lines = [], set()
    for line, name in _imports(path):
        if not name.startswith("spinsail.") or line in lines:
            continue
        target = _package(name)
        if own is None or target is None or target == own:
            continue
        if LAYERS[target] > LAYERS[own]:
            where = "a layer above it"
        elif LAYERS[target] == LAYERS[own]:
            where = "beside it on its layer"
        else:
            continue
        lines.add(line)
        out.append(f"{path.name}:{line}: {module} ({own}) imports {name} ({target}), {where}")
    return out


def test_no_module_imports_a_layer_above_its_own():
    bad = []
    for path in _sources(*PACKAGES):
        bad += _violations(path, _module_name(path))
    assert bad == [], "\n".join(bad)


def test_every_pipeline_module_lives_in_a_room_of_its_layers():
    loose = [name for name in _modules() if name.startswith("spinsail.pipeline.") and _package(name) is None]
    assert loose == [], "modules of spinsail.pipeline outside its subpackages: " + ", ".join(loose)


def test_nothing_imports_the_bare_folder_names():
    bad = []
    for path in _sources(*PACKAGES, "tests", "benchmarks"):
        for line, name in _imports(path):
            if name.split(".")[0] in BARE:
                bad.append(f"{path.relative_to(ROOT)}:{line}: imports {name}; use spinsail.{name}")
    assert bad == [], "\n".join(bad)


def test_spinsail_modules_are_imported_under_their_own_names():
    """``from spinsail.pipeline.compare import verdict as vd`` costs every reader a lookup: an alias of
    a spinsail module must keep the module's name in it (``detect as detect_step``)."""
    modules = set(_modules())
    bad = []
    for path in _sources(*PACKAGES, "tests", "benchmarks"):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), filename=str(path))):
            if isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
                named = [(f"{node.module}.{a.name}", a.name, a.asname) for a in node.names]
            elif isinstance(node, ast.Import):
                named = [(a.name, a.name.rsplit(".", 1)[-1], a.asname) for a in node.names]
            else:
                continue
            bad += [f"{path.relative_to(ROOT)}:{node.lineno}: {module} as {alias}" for module, name, alias in named
                    if alias and module in modules and name not in alias]
    assert bad == [], "\n".join(bad)


def test_sim_imports_nothing_of_ingest():
    """The MPM and the surrogate write canonical telemetry through spinsail.core.telemetry alone."""
    bad = [f"{p.relative_to(ROOT)}:{line}: {name}" for p in _sources("sim") for line, name in _imports(p)
           if name == "spinsail.ingest" or name.startswith("spinsail.ingest.")]
    assert bad == [], "\n".join(bad)


@pytest.mark.parametrize("code, module, expected", [
    ("from spinsail.pipeline.analysis.peaks import x\n", "spinsail.sim.mpm.analysis", 1),
    ("import spinsail.pipeline.cli\n", "spinsail.pipeline.analysis.chain", 1),
    ("def f():\n    from spinsail.sim import fmm\n", "spinsail.ingest.readers", 1),
    ("from spinsail.core.errors import InputError\n", "spinsail.ingest.readers", 0),
    ("from spinsail.sim.fmm import modes\n", "spinsail.pipeline.cli.fmm_cmd", 0),
    ("from spinsail.ingest.raw_to_canonical import ingest_file\n", "spinsail.sim.mpm.stage", 1),
    ("import spinsail.sim.surrogate\n", "spinsail.ingest.raw_to_canonical", 1),
    ("from spinsail.core.telemetry import write_telemetry\n", "spinsail.sim.mpm.stage", 0),
    ("from spinsail.sim.mpm import stage\n", "spinsail.sim.surrogate", 0),
    ("from spinsail.pipeline.compare.match import assign_modes\n", "spinsail.pipeline.analysis.peaks", 1),
    ("from spinsail.pipeline.analysis.peaks import find_spectral_peaks\n", "spinsail.pipeline.compare.match", 0),
    ("from spinsail.pipeline.report.report import campaign_report\n", "spinsail.pipeline.orchestration.runner", 1),
    ("from spinsail.pipeline.orchestration.runner import code_hash\n", "spinsail.pipeline.report.report", 0),
    ("from spinsail.pipeline.checks.mpm_analysis import band_peak\n", "spinsail.pipeline.campaign.sweep", 1),
    ("from spinsail.pipeline.report.report import campaign_report\n", "spinsail.pipeline.validation.validate", 0),
    ("from spinsail.pipeline.validation.validate import run_campaign\n", "spinsail.pipeline.report.report", 1),
    ("import spinsail.pipeline.cli\n", "spinsail.pipeline.validation.validate", 1),
])
def test_the_contract_catches_a_wrong_way_import(tmp_path, code, module, expected):
    path = tmp_path / "probe.py"
    path.write_text(code, encoding="utf-8")
    assert len(_violations(path, module)) == expected


def test_the_repository_root_holds_no_spinsail_to_import():
    # python puts the current folder first on sys.path: a spinsail there, complete or not, would
    # be imported instead of the installed package (docs/decisions.md, the package's layout).
    assert PathFinder.find_spec("spinsail", [str(ROOT)]) is None, (
        "a spinsail folder at the repository's root shadows the installed package; "
        "if it holds only __pycache__, remove it (make venv does)")


def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in _sources("src/spinsail", "ingest", "sim", "pipeline")}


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
