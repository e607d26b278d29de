"""The docs hold together: links resolve, the README's commands exist, its example runs.

The README and docs/ are the user's way in; a link to a file that is not there, a command
that was renamed or an example that no longer runs is a bug like any other. The checks
also keep the rules of the code's comments: no references to notes outside the repository,
no tracker numbers, no per-machine timings.
"""

from __future__ import annotations

import datetime as dt
import importlib.util
import os
import re
from pathlib import Path

import click
import pytest
from click.testing import CliRunner

from spinsail.pipeline.cli import main

ROOT = Path(__file__).resolve().parent.parent
README = ROOT / "README.md"
DOCS = ROOT / "docs"

# Pages other branches bring, which the README already links; each entry goes when its branch is merged.
PENDING: set[str] = set()

SKIP_DIRS = {".git", ".venv", "outputs", "bench", "__pycache__", ".pytest_cache", ".hypothesis", "build"}
CODE_SUFFIXES = {".py", ".toml", ".cfg", ".sh"}
CODE_NAMES = {"Makefile", "run"}  # run: .ci/run

MD_LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")
DOCS_REF = re.compile(r"(?<![\w./-])docs/[\w./-]*\.[A-Za-z0-9]+\b")  # a file under docs/, with its suffix


def _walk(root: Path):
    for dirpath, dirnames, filenames in os.walk(root):
        dirnames[:] = [d for d in dirnames if d not in SKIP_DIRS and not d.endswith(".egg-info")]
        for name in filenames:
            yield Path(dirpath) / name


def code_files() -> list[Path]:
    """Source, config and build files of the repository (no data, outputs or the venv)."""
    return sorted(p for p in _walk(ROOT)
                  if p.relative_to(ROOT).parts[0] != "data" and (p.suffix in CODE_SUFFIXES or p.name in CODE_NAMES))


def doc_files() -> list[Path]:
    return [README, *sorted(DOCS.glob("*.md"))]


def _rel(path: Path) -> str:
    return path.resolve().relative_to(ROOT).as_posix()


def test_docs_folder_has_the_pages_the_readme_promises():
    for name in ("model.md", "data-products.md", "ingest-mapping.md", "validation.md", "decisions.md",
                 "performance.md"):
        assert (DOCS / name).is_file(), f"docs/{name} is missing"


def heading_anchors(markdown: str) -> set[str]:
    """The anchors GitHub gives a page's headings: lower case, punctuation dropped, spaces to hyphens."""
    anchors = set()
    for title in re.findall(r"^#{1,6} +(.+?) *#*$", re.sub(r"```.*?```", "", markdown, flags=re.S), re.M):
        anchors.add(re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-"))
    return anchors


def test_heading_anchors_follow_github():
    assert heading_anchors("# A title\n## 4. The paper's misprints\n### `make bench`, all\n") == {
        "a-title", "4-the-papers-misprints", "make-bench-all"}


@pytest.mark.parametrize("doc", doc_files(), ids=lambda p: _rel(p))
def test_every_relative_link_resolves(doc: Path):
    broken = []
    for target in MD_LINK.findall(doc.read_text(encoding="utf-8")):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):
            continue  # a URL
        file_part, _, anchor = target.partition("#")
        path = (doc.parent / file_part).resolve() if file_part else doc.resolve()
        try:
            rel = _rel(path)
        except ValueError:
            broken.append(f"{target} (outside the repository)")
            continue
        if rel in PENDING:
            continue
        if not path.exists():
            broken.append(target)
        elif anchor and path.suffix == ".md" and anchor not in heading_anchors(path.read_text(encoding="utf-8")):
            broken.append(f"{target} (no such heading)")
    assert not broken, f"{_rel(doc)}: links to files or headings that do not exist: {broken}"


@pytest.mark.parametrize("path", doc_files() + code_files(), ids=lambda p: _rel(p))
def test_every_docs_reference_resolves(path: Path):
    refs = set(DOCS_REF.findall(path.read_text(encoding="utf-8", errors="replace")))
    missing = sorted(r for r in refs if r not in PENDING and not (ROOT / r).exists())
    assert not missing, f"{_rel(path)} refers to {missing}, which do not exist"


@pytest.mark.parametrize("doc", doc_files(), ids=lambda p: _rel(p))
def test_source_paths_named_in_the_docs_exist(doc: Path):
    """A `sim/mpm/kernel.py` in the prose must still be there (outputs/ are made by a run, not checked)."""
    named = re.findall(r"`((?:ingest|sim|pipeline|spinsail|src|tests|benchmarks|data)/[^`\s]*)`",
                       doc.read_text(encoding="utf-8"))
    missing = sorted({n for n in named if not any(c in n for c in "*{}<>") and not (ROOT / n.split("::")[0]).exists()})
    assert not missing, f"{_rel(doc)} names files that do not exist: {missing}"


def test_model_section_references_name_existing_sections():
    """Code cites the model as "docs/model.md section N"; section N must be a heading there."""
    headings = set(re.findall(r"^## (\d+)\. ", (DOCS / "model.md").read_text(encoding="utf-8"), re.M))
    cited = {}
    for path in doc_files() + code_files():
        for n in re.findall(r"docs/model\.md,? section (\d+)", path.read_text(encoding="utf-8", errors="replace")):
            cited.setdefault(n, []).append(_rel(path))
    assert cited, "nothing cites docs/model.md by section"
    missing = {n: files for n, files in cited.items() if n not in headings}
    assert not missing, f"docs/model.md has no section(s) {sorted(missing)}, cited by {missing}"


def _stage_table_commands(text: str) -> list[str]:
    """The `spinsail ...` command of every row of the README's stage table."""
    lines = text.splitlines()
    start = next(i for i, line in enumerate(lines) if re.match(r"^\|\s*stage\s*\|\s*command\s*\|", line))
    rows = []
    for line in lines[start + 2:]:
        if not line.startswith("|"):
            break
        cell = line.split("|")[2]
        m = re.search(r"`(spinsail [^`]*)`", cell)
        assert m, f"stage table row without a spinsail command: {line}"
        rows.append(m.group(1))
    return rows


def _subcommand_path(command: str) -> list[str]:
    """The subcommand names at the start of a command line, checked against the click tree."""
    path, cmd = [], main
    for token in command.split()[1:]:
        if not isinstance(cmd, click.Group) or token.startswith("-") or not re.fullmatch(r"[a-z][a-z0-9-]*", token):
            break
        if token not in cmd.commands:
            if not path and token in PENDING:
                return [token]
            raise AssertionError(f"README stage table: `{command}`: spinsail {' '.join(path + [token])} does not exist")
        path.append(token)
        cmd = cmd.commands[token]
    return path


def test_readme_stage_table_lists_every_stage():
    commands = _stage_table_commands(README.read_text(encoding="utf-8"))
    firsts = {_subcommand_path(c)[0] for c in commands}
    for stage in ("ingest", "events", "window", "spectrum", "peaks", "fmm", "mpm", "match", "report", "validate"):
        assert stage in firsts, f"the README's stage table has no `spinsail {stage}` row"


@pytest.mark.parametrize("command", _stage_table_commands(README.read_text(encoding="utf-8")))
def test_readme_stage_table_command_exists(command: str):
    path = _subcommand_path(command)
    assert path, f"`{command}` names no spinsail command"
    if path[0] in PENDING and path[0] not in main.commands:
        pytest.skip(f"spinsail {path[0]} comes with another branch")
    result = CliRunner().invoke(main, [*path, "--help"])
    assert result.exit_code == 0, f"spinsail {' '.join(path)} --help: exit {result.exit_code}\n{result.output}"


def test_readme_stays_a_front_door():
    n = len(README.read_text(encoding="utf-8").splitlines())
    assert n <= 200, f"README.md has {n} lines; move detail into docs/ (at most about 200)"


def readme_python_block() -> str:
    """The README's Python example."""
    block = re.search(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert block, "the README has no ```python example"
    return block.group(1)


def test_readme_python_example_runs(tmp_path, monkeypatch, capsys):
    """The README's Python block runs as written, in a folder holding `spinsail example ikaros ex`
    and nothing of the checkout (tests/test_wheel.py runs it from the installed wheel too)."""
    from spinsail.pipeline.campaign.examples import write_example

    write_example("ikaros", tmp_path / "ex", mpm=False)
    monkeypatch.chdir(tmp_path)
    before = set(tmp_path.iterdir())
    exec(compile(readme_python_block(), "README.md", "exec"), {})
    assert capsys.readouterr().out.strip(), "the README example prints nothing"
    assert set(tmp_path.iterdir()) == before, "the README example writes beside the example's folder"


def test_no_reference_to_notes_outside_the_repository():
    outside = "shared" + "/notes"  # split so that this file does not match itself
    hits = [_rel(p) for p in doc_files() + code_files() if outside in p.read_text(encoding="utf-8", errors="replace")]
    assert not hits, f"files cite {outside}, which is not in the repository (point into docs/): {hits}"


def test_no_tracker_numbers_in_code_or_docs():
    pattern = re.compile(r"issue [0-9]")
    hits = [_rel(p) for p in doc_files() + code_files() if pattern.search(p.read_text(encoding="utf-8", errors="replace"))]
    assert not hits, f"issue numbers of a tracker that is not in the repository: {hits}"


def test_no_timings_in_code_comments():
    pattern = re.compile(r"[0-9] ?ns\b|% (slower|faster)")
    hits = [_rel(p) for p in code_files() if pattern.search(p.read_text(encoding="utf-8", errors="replace"))]
    assert not hits, f"per-machine timings belong in docs/performance.md, not in code: {hits}"


# ---- benchmarks/record.py: the benchmarks write docs/performance.md ------------------------------

def _record_module():
    spec = importlib.util.spec_from_file_location("bench_record", ROOT / "benchmarks" / "record.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_bench_record_keeps_only_bench_lines_with_their_units():
    rec = _record_module()
    rows = rec.parse_bench_lines(["generated x.csv in 2.0 s\n", "BENCH ingest_rows_per_s 123456 rows/s\n",
                                  "BENCH sweep_core_share_1_worker 0.83 1\n", "BENCH bare 3\n", "BENCH\n"])
    assert rows == [("ingest_rows_per_s", "123456", "rows/s"), ("sweep_core_share_1_worker", "0.83", "1"),
                    ("bare", "3", "")]


def test_bench_record_appends_a_dated_section_with_the_machine(tmp_path, monkeypatch, capsys):
    rec = _record_module()
    doc = tmp_path / "performance.md"
    doc.write_text("# Performance\n\nearlier text\n", encoding="utf-8")
    lines = ["warming up\n", "BENCH spectrum_peaks_over_rfft 2.050 ratio\n"]
    monkeypatch.setattr("sys.stdin", iter(lines))
    assert rec.main(["--bench", "bench-spectrum", "--doc", str(doc)]) == 0
    assert capsys.readouterr().out == "".join(lines)  # the bench's output passes through unchanged
    text = doc.read_text(encoding="utf-8")
    assert text.startswith("# Performance\n\nearlier text\n")
    section = text.split("earlier text\n", 1)[1]
    day = dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d")
    assert re.search(rf"### {day} \d\d:\d\d UTC, `make bench-spectrum`", section)
    for key in ("uname", "nproc", "cpu"):
        assert re.search(rf"^- {key}: \S", section, re.M), f"machine field {key} missing"
    assert "| `spectrum_peaks_over_rfft` | 2.050 | ratio |" in section
    # A second run appends below the first; nothing is rewritten.
    monkeypatch.setattr("sys.stdin", iter(["BENCH spectrum_peaks_over_rfft 1.990 ratio\n"]))
    assert rec.main(["--bench", "bench-spectrum", "--doc", str(doc)]) == 0
    again = doc.read_text(encoding="utf-8")
    assert again.startswith(text) and again.count("`make bench-spectrum`") == 2


def test_bench_record_leaves_the_file_alone_when_the_bench_printed_nothing(tmp_path, monkeypatch):
    rec = _record_module()
    doc = tmp_path / "performance.md"
    doc.write_text("# Performance\n", encoding="utf-8")
    monkeypatch.setattr("sys.stdin", iter(["Traceback (most recent call last):\n"]))
    assert rec.main(["--bench", "bench-mpm", "--doc", str(doc)]) == 1
    assert doc.read_text(encoding="utf-8") == "# Performance\n"
