"""The CLI answers at once: `spinsail --help`, TAB completion and `import spinsail.pipeline.cli`
import no heavy library; a command's module is imported only when that command runs.

These are tests of imports (sys.modules in a new process), not of wall time: the time is a
benchmark's (benchmarks/bench_cli.py, `make bench-cli`).
"""

from __future__ import annotations

import importlib
import json
import os
import subprocess
import sys
from importlib.metadata import version

import click
import pytest
from click.testing import CliRunner

import spinsail
from spinsail.pipeline import cli

HEAVY = ("numpy", "pandas", "scipy", "matplotlib", "numba", "pyarrow", "dask", "astropy", "tqdm")


def _heavy_imported(code: str, env: dict[str, str] | None = None) -> tuple[list[str], subprocess.CompletedProcess]:
    """Run ``code`` in a new python; the heavy modules it left in sys.modules (printed at exit)."""
    probe = ("import atexit, json, sys\n"
             f"atexit.register(lambda: print('HEAVY=' + json.dumps(sorted(m for m in {HEAVY!r} if m in sys.modules)), "
             "file=sys.stderr))\n" + code)
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120,
                          env={**os.environ, **(env or {})})
    line = next(ln for ln in done.stderr.splitlines() if ln.startswith("HEAVY="))
    return json.loads(line[len("HEAVY="):]), done


def test_importing_the_cli_imports_no_heavy_library():
    heavy, done = _heavy_imported("import spinsail.pipeline.cli")
    assert done.returncode == 0, done.stderr
    assert heavy == []


def test_help_imports_no_command_module_nor_heavy_library():
    heavy, done = _heavy_imported(
        "from spinsail.pipeline.cli import main\n"
        "try:\n    main.main(['--help'], prog_name='spinsail')\nexcept SystemExit:\n    pass\n"
        "print('CMD=' + json.dumps(sorted(m for m in sys.modules if m.endswith('_cmd'))), file=sys.stderr)\n")
    assert done.returncode == 0, done.stderr
    assert heavy == []
    assert "CMD=[]" in done.stderr
    for name, _, _ in cli._STAGES:
        assert name in done.stdout


def test_tab_completion_of_command_names_imports_no_heavy_library():
    env = {"_SPINSAIL_COMPLETE": "bash_complete", "COMP_WORDS": "spinsail va", "COMP_CWORD": "1"}
    heavy, done = _heavy_imported("from spinsail.pipeline.cli import main\nmain.main(prog_name='spinsail')\n", env)
    assert heavy == []
    assert "plain,validate" in done.stdout.split(), done.stdout + done.stderr


def test_version_is_the_installed_distributions():
    assert spinsail.__version__ == version("spinsail")
    result = CliRunner().invoke(cli.main, ["--version"])
    assert result.exit_code == 0 and spinsail.__version__ in result.output


def test_python_dash_m_spinsail_is_the_command():
    done = subprocess.run([sys.executable, "-m", "spinsail", "--help"], capture_output=True, text=True, timeout=120)
    assert done.returncode == 0, done.stderr
    assert "Usage: spinsail" in done.stdout or "Usage: python -m spinsail" in done.stdout


@pytest.mark.parametrize("name, module, short_help", cli._STAGES, ids=[s[0] for s in cli._STAGES])
def test_registered_short_help_is_the_commands_own(name, module, short_help):
    command = getattr(importlib.import_module(module), name.replace("-", "_"))
    assert isinstance(command, click.Command)
    for limit in (45, 1000):  # as `spinsail --help` cuts it, and whole
        assert click.Command(name, help=short_help).get_short_help_str(limit) == command.get_short_help_str(limit), (
            f"_STAGES' short help of {name} differs from the command's docstring: update _STAGES")


def test_every_registered_command_runs_its_help():
    for name, _, _ in cli._STAGES:
        result = CliRunner().invoke(cli.main, [name, "--help"])
        assert result.exit_code == 0, f"spinsail {name} --help: {result.output}"
    assert list(cli.main.commands) == [name for name, _, _ in cli._STAGES]


def test_an_unknown_command_is_one_line_exit_2():
    result = CliRunner().invoke(cli.main, ["valdate"])
    assert result.exit_code == 2


def test_validate_refuses_a_missing_campaign_file_before_importing_a_heavy_library(tmp_path):
    missing = tmp_path / "no_campaign.toml"
    heavy, done = _heavy_imported(
        "from spinsail.pipeline.cli import main\n"
        f"try:\n    main.main(['validate', {str(missing)!r}, '--out', {str(tmp_path / 'out')!r}], prog_name='spinsail')\n"
        "except SystemExit as exc:\n    print('EXIT=' + str(exc.code), file=sys.stderr)\n")
    assert "EXIT=2" in done.stderr, done.stderr
    assert f"{missing}: no such campaign file" in done.stderr
    assert heavy == [], heavy
