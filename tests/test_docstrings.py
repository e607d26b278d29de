"""The public API's docstrings: numpydoc sections a user can learn from, and Examples that run.

Every name ``import spinsail`` exposes (``spinsail.__all__``) documents its Parameters and
Returns with their units and shows a short Examples section; the examples run here as
doctests, from the repository root (they read the bundled data in ``data/``) and with
:mod:`tempfile` pointed at a test folder, so that whatever they write goes there.
"""

from __future__ import annotations

import doctest
import inspect
import io
import tempfile
from pathlib import Path

import pytest

import spinsail

ROOT = Path(__file__).resolve().parents[1]
# Public names whose examples are still to come (none now): the tests of the others run theirs.
PENDING: set[str] = set()
DOCUMENTED = [name for name in spinsail.__all__ if name not in PENDING]
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


def _doctests(name: str) -> list[doctest.DocTest]:
    """The doctests of one public name's own docstring (not of its methods)."""
    return doctest.DocTestFinder(recurse=False).find(getattr(spinsail, name), name=f"spinsail.{name}", globs={})


@pytest.mark.parametrize("name", DOCUMENTED)
def test_public_definition_has_numpydoc_sections(name):
    obj = getattr(spinsail, name)
    doc = inspect.getdoc(obj) or ""
    assert "\nExamples\n--------\n" in doc, f"spinsail.{name}: no Examples section"
    if issubclass(obj, Exception) if inspect.isclass(obj) else False:
        return  # an exception is raised, never called: its examples show when
    assert "\nParameters\n----------\n" in doc, f"spinsail.{name}: no Parameters section"
    if not inspect.isclass(obj):
        assert "\nReturns\n-------\n" in doc, f"spinsail.{name}: no Returns section"


@pytest.mark.parametrize("name", DOCUMENTED)
def test_examples_run_and_show_real_output(name, tmp_path, monkeypatch):
    monkeypatch.chdir(ROOT)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    tests = [t for t in _doctests(name) if t.examples]
    assert tests, f"spinsail.{name}: no examples"
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report = io.StringIO()
    for test in tests:
        runner.run(test, out=report.write)
    assert runner.failures == 0, report.getvalue()


def test_pending_names_are_still_public():
    assert PENDING <= set(spinsail.__all__)
