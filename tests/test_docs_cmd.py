"""`spinsail docs`: every page the code cites under docs/ is installed and prints."""

from __future__ import annotations

import re
from pathlib import Path

from click.testing import CliRunner

from spinsail.pipeline.cli import main
from spinsail.pipeline.cli.docs_cmd import pages

ROOT = Path(__file__).resolve().parents[1]
SOURCES = [p for folder in ("ingest", "sim", "pipeline", "src") for p in (ROOT / folder).rglob("*.py")]
CITED = re.compile(r"docs/([a-z0-9_-]+)\.md")


def test_every_page_the_code_cites_is_a_page_spinsail_docs_prints():
    cited = {m for path in SOURCES for m in CITED.findall(path.read_text(encoding="utf-8"))}
    assert "campaigns" in cited and "errors" in cited  # the search finds what --help cites
    missing = sorted(cited - set(pages()))
    assert not missing, f"cited but not installed as a page: {missing}"
    for name in sorted(cited):
        res = CliRunner().invoke(main, ["docs", f"docs/{name}.md"])
        assert res.exit_code == 0 and res.output == (ROOT / "docs" / f"{name}.md").read_text(encoding="utf-8")


def test_docs_lists_every_page_with_its_title():
    res = CliRunner().invoke(main, ["docs"])
    assert res.exit_code == 0
    listed = dict(line.split(None, 1) for line in res.output.splitlines())
    on_disk = {p.stem for p in (ROOT / "docs").glob("*.md")}
    assert set(listed) == on_disk
    first = next(line for line in (ROOT / "docs" / "errors.md").read_text().splitlines() if line.startswith("#"))
    assert listed["errors"] == first.lstrip("# ").strip()


def test_an_unknown_page_is_bad_input_naming_the_pages_there_are():
    res = CliRunner().invoke(main, ["docs", "nope"])
    assert res.exit_code == 2 and "nope" in res.output and "campaigns" in res.output


def test_the_group_help_says_where_the_cited_pages_are():
    res = CliRunner().invoke(main, ["--help"], terminal_width=200)
    assert "spinsail docs NAME" in " ".join(res.output.split())
