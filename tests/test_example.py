"""`spinsail example ikaros DIR`: the bundled campaign, found as package data, written so that
it validates in DIR; refused over existing files unless --force."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner

from spinsail.pipeline.campaign import examples
from spinsail.pipeline.campaign.campaign import load_campaign
from spinsail.pipeline.cli import main

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "data" / "ikaros"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_bundled_files_are_the_repositorys():
    files = {f.name: f.data for f in examples.example_files("ikaros")}
    for name in ("events.toml", "surrogate_deployment.csv", "surrogate_reorientation.mapping.toml"):
        assert files[name] == (DATA / name).read_bytes()
    for name in ("ikaros.toml", "mpm_scenarios.toml"):
        assert files[name] == (ROOT / "sim" / "configs" / name).read_bytes()
    assert "__init__.py" not in files
    assert examples.ikaros_catalogue().read_bytes() == (DATA / "events.toml").read_bytes()


def test_written_campaign_names_its_files_beside_it(tmp_path):
    result = run("example", "ikaros", tmp_path / "ex")
    assert result.exit_code == 0, result.output
    campaign = tomllib.loads((tmp_path / "ex" / "campaign.toml").read_text(encoding="utf-8"))
    assert campaign["campaign"]["craft"] == "ikaros.toml"
    assert campaign["campaign"]["scenarios"] == "mpm_scenarios.toml"
    loaded = load_campaign(tmp_path / "ex" / "campaign.toml")  # checks every key and every file it names
    assert [e.name for e in loaded.events] == ["deployment", "reorientation"]
    original = tomllib.loads((DATA / "campaign.toml").read_text(encoding="utf-8"))
    assert campaign == examples.expected_campaign(original, {"craft": "ikaros.toml",
                                                             "scenarios": "mpm_scenarios.toml"}, mpm=True)


def test_no_mpm_leaves_out_every_mpm_table(tmp_path):
    assert run("example", "ikaros", tmp_path, "--no-mpm").exit_code == 0
    text = (tmp_path / "campaign.toml").read_text(encoding="utf-8")
    assert "[event.mpm]" not in text and "mpm]" not in text
    campaign = tomllib.loads(text)
    assert all("mpm" not in e for e in campaign["event"])
    assert "mpm" not in campaign["preset"]["ci"]
    assert "# The paper's Table 2" in text  # comments kept
    load_campaign(tmp_path / "campaign.toml", preset="ci")


def test_existing_files_are_refused_unless_force(tmp_path):
    (tmp_path / "events.toml").write_text("mine\n", encoding="utf-8")
    result = run("example", "ikaros", tmp_path)
    assert result.exit_code == 2
    lines = [ln for ln in result.output.splitlines() if ln.strip()]
    assert len(lines) == 1 and "--force" in lines[0] and "events.toml" in lines[0]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["events.toml"]  # nothing written
    assert (tmp_path / "events.toml").read_text(encoding="utf-8") == "mine\n"
    assert run("example", "ikaros", tmp_path, "--force").exit_code == 0
    assert (tmp_path / "events.toml").read_bytes() == (DATA / "events.toml").read_bytes()


def test_an_unknown_example_is_refused():
    with pytest.raises(examples.InputError, match="no such example"):
        examples.example_files("kestrel")
    assert run("example", "kestrel", "x").exit_code == 2


def test_rewrite_refuses_to_change_more_than_it_should():
    text = '[campaign]\nname = "X"\ncraft = "../c.toml"\n\n[event.mpm]\nscenario = "s"\n\n[other]\nmpm = 1\n'
    out = examples.rewrite_campaign(text, {"craft": "c.toml"}, mpm=True)
    assert tomllib.loads(out)["campaign"]["craft"] == "c.toml"
    # a key named mpm outside an [..mpm] table cannot be removed line by line: refused, not left in
    with pytest.raises(RuntimeError, match="changed more"):
        examples.rewrite_campaign(text, {"craft": "c.toml"}, mpm=False)
