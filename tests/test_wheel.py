"""The wheel works away from the checkout: built, installed into a new venv outside the
repository, it writes its bundled example and validates it (telemetry only, no MPM runs).

It needs the package index (the wheel's dependencies are installed from it) and a few
minutes, so `make test` skips it; `make wheel-test` runs it (SPINSAIL_WHEEL_TEST=1).
"""

from __future__ import annotations

import os
import subprocess
import sys
import zipfile
from email.parser import Parser
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
ENV_VAR = "SPINSAIL_WHEEL_TEST"

pytestmark = pytest.mark.skipif(
    os.environ.get(ENV_VAR) != "1",
    reason=f"builds and installs the wheel from the package index (minutes): run `make wheel-test` or set {ENV_VAR}=1")


def _run(args, cwd, timeout=600, env=None):
    done = subprocess.run([str(a) for a in args], cwd=cwd, capture_output=True, text=True, timeout=timeout,
                          env={**os.environ, **(env or {})})
    assert done.returncode == 0, f"{' '.join(map(str, args))}: exit {done.returncode}\n{done.stdout}\n{done.stderr}"
    return done


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """(wheel, venv's bin folder): the wheel built from the checkout and installed into a new venv."""
    tmp = tmp_path_factory.mktemp("wheel")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--quiet", "--wheel-dir", tmp / "dist", ROOT], cwd=tmp)
    wheel = next((tmp / "dist").glob("spinsail-*.whl"))
    _run([sys.executable, "-m", "venv", tmp / "venv"], cwd=tmp)
    bin_dir = tmp / "venv" / "bin"
    _run([bin_dir / "python", "-m", "pip", "install", "--quiet", wheel], cwd=tmp, timeout=900)
    return wheel, bin_dir


def test_wheel_holds_the_package_data_and_no_bare_folders(installed):
    wheel, _ = installed
    names = zipfile.ZipFile(wheel).namelist()
    for name in ("spinsail/__init__.py", "spinsail/__main__.py", "spinsail/data/ikaros/campaign.toml",
                 "spinsail/data/ikaros/surrogate_deployment.csv", "spinsail/data/ikaros/events.toml",
                 "spinsail/sim/configs/ikaros.toml", "spinsail/sim/configs/mpm_scenarios.toml",
                 "spinsail/docs/campaigns.md", "spinsail/docs/errors.md"):
        assert name in names, name
    assert not [n for n in names if n.split("/")[0] in {"ingest", "sim", "pipeline", "data", "src", "tests"}]
    meta = Parser().parsestr(zipfile.ZipFile(wheel).read(
        next(n for n in names if n.endswith(".dist-info/METADATA"))).decode("utf-8"))
    assert meta["License-Expression"] == "BSD-3-Clause"
    assert any(n.endswith(".dist-info/licenses/LICENSE") for n in names)
    # the core install carries no copyleft dependency: ccsds-ndm (GPL-3.0) only with the aem-xml extra
    requires = meta.get_all("Requires-Dist")
    assert 'ccsds-ndm>=3.1; extra == "aem-xml"' in requires, requires
    assert not [r for r in requires if r.startswith("ccsds-ndm") and "extra ==" not in r], requires


def test_installed_wheel_writes_and_validates_its_example(installed, tmp_path):
    _, bin_dir = installed
    spinsail = bin_dir / "spinsail"
    _run([spinsail, "--help"], cwd=tmp_path)
    # the pages --help cites, away from the checkout
    assert _run([spinsail, "docs", "campaigns"], cwd=tmp_path).stdout == (ROOT / "docs" / "campaigns.md").read_text()
    _run([spinsail, "example", "ikaros", "ex", "--no-mpm"], cwd=tmp_path)
    done = _run([spinsail, "validate", "ex/campaign.toml", "--preset", "ci", "--out", "ex/outputs", "--no-progress"],
                cwd=tmp_path, timeout=900)
    assert (tmp_path / "ex" / "outputs" / "report.html").is_file(), done.stdout
    assert (tmp_path / "ex" / "outputs" / "tables" / "table3_deployment.csv").is_file()
    assert not (tmp_path / "outputs").exists()  # nothing written beside the user but what was asked
    # the full example too (its MPM runs are not run here: minutes even at the CI preset)
    _run([spinsail, "example", "ikaros", "full"], cwd=tmp_path)
    _run([bin_dir / "python", "-c", "from spinsail.pipeline.campaign.campaign import load_campaign; "
          "load_campaign('full/campaign.toml', preset='ci')"], cwd=tmp_path)


def test_the_readmes_python_example_runs_from_the_installed_wheel(installed, tmp_path):
    import re

    _, bin_dir = installed
    block = re.search(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), re.S).group(1)
    _run([bin_dir / "spinsail", "example", "ikaros", "ex", "--no-mpm"], cwd=tmp_path)
    done = _run([bin_dir / "python", "-c", block], cwd=tmp_path)
    assert "B0" in done.stdout or "B1" in done.stdout or "B2" in done.stdout, done.stdout


def test_python_at_the_repository_root_imports_the_installed_package(installed):
    _, bin_dir = installed
    done = _run([bin_dir / "python", "-c", "import spinsail, spinsail.pipeline.cli; print(spinsail.__file__); "
                 "print(spinsail.__version__)"], cwd=ROOT)
    where = Path(done.stdout.splitlines()[0])
    assert where.is_relative_to(bin_dir.parent), f"imported {where}, not the installed package"
    assert done.stdout.splitlines()[1] != "0+unknown"
    _run([bin_dir / "python", "-m", "spinsail", "--help"], cwd=ROOT)


def test_aem_xml_without_the_extra_says_how_to_install_it(installed, tmp_path):
    _, bin_dir = installed
    (tmp_path / "a.xml").write_text("<ndm/>\n", encoding="utf-8")
    done = subprocess.run([bin_dir / "spinsail", "ingest", "a.xml", "--format", "ccsds-aem", "--out", "a.parquet"],
                          cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert done.returncode == 2, done.stderr
    assert "pip install 'spinsail[aem-xml]'" in done.stderr
