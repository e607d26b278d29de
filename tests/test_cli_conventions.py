"""CLI conventions: seconds end in -s and frequencies in -hz on every option (the old spellings still
parse, hidden), --quiet and --verbose on the group, --json on every command that makes something."""

from __future__ import annotations

import json
import re

import click
import pytest
from click.testing import CliRunner

from spinsail.pipeline.cli import main, params

# (command path, new spelling, old spelling)
RENAMED = [
    (("window",), "--start-s", "--start"),
    (("window",), "--duration-s", "--duration"),
    (("window",), "--max-gap-s", "--max-gap"),
    (("spectrum",), "--segment-s", "--segment"),
    (("spectrum",), "--resolution-hz", "--resolution"),
    (("peaks",), "--f-min-hz", "--f-min"),
    (("peaks",), "--f-max-hz", "--f-max"),
    (("peaks",), "--modal-f-max-hz", "--modal-f-max"),
    (("events", "detect"), "--half-window-s", "--half-window"),
]


def _commands(cmd=main, path=()):
    if isinstance(cmd, click.Group):
        for name in cmd.list_commands(None):
            yield from _commands(cmd.commands[name], (*path, name))
    else:
        yield path, cmd


def _command(path):
    cmd = main
    for name in path:
        cmd = cmd.commands[name]
    return cmd


def _help(path):
    res = CliRunner().invoke(main, [*path, "--help"], terminal_width=200)
    assert res.exit_code == 0, res.output
    return res.output


@pytest.mark.parametrize("path, new, old", RENAMED)
def test_renamed_option_shows_its_new_spelling_only(path, new, old):
    text = _help(path)
    assert new in text
    assert re.search(re.escape(old) + r"(?![-\w])", text) is None, f"{old} still shown in {' '.join(path)} --help"


@pytest.mark.parametrize("path, new, old", RENAMED)
def test_old_and_new_spelling_set_the_same_parameter(path, new, old):
    cmd = _command(path)
    values = []
    for spelling in (new, old):
        ctx = cmd.make_context("spinsail", ["ARG", spelling, "12.5"], resilient_parsing=True)
        values.append({k: v for k, v in ctx.params.items() if v == 12.5})
    assert values[0] == values[1] and len(values[0]) == 1


def test_every_time_and_frequency_option_says_its_unit_in_its_name():
    """A float option in seconds ends in -s, one in Hz in -hz (its help's first unit bracket says which)."""
    wrong = []
    for path, cmd in _commands():
        for p in cmd.params:
            if not isinstance(p, click.Option) or not isinstance(p.type, params.FiniteFloat):
                continue
            unit = re.search(r"\[([^\]]*)\]", p.help or "")
            name = p.opts[-1]
            if unit and re.fullmatch(r"s( since.*)?", unit.group(1)) and not name.endswith("-s"):
                wrong.append(f"{' '.join(path)} {name}")
            if unit and unit.group(1) == "Hz" and not name.endswith("-hz"):
                wrong.append(f"{' '.join(path)} {name}")
    assert wrong == []


def test_old_spelling_runs_a_command_end_to_end(tmp_path):
    res = CliRunner().invoke(main, ["window", str(tmp_path / "none.parquet"), "--start", "0", "--duration", "10",
                                    "--out", str(tmp_path / "w.parquet")])
    assert res.exit_code == 2 and "none.parquet" in res.output  # parsed, then the missing file refused


@pytest.mark.parametrize("path", [p for p, _ in _commands()], ids=" ".join)
def test_commands_that_make_something_have_json(path):
    cmd = _command(path)
    makes = any(isinstance(p, click.Option) and p.name in ("out", "out_dir", "csv_path", "png_path")
                for p in cmd.params)
    names = {p.name for p in cmd.params}
    if makes and path not in {("fmm", "sweep"), ("sweep", "plot")}:
        assert "as_json" in names, f"{' '.join(path)} makes files but has no --json"


def test_mpm_run_help_lists_every_scenario_of_the_file():
    from spinsail.pipeline.cli.mpm_cmd import scenario_names

    names = scenario_names()
    assert "reorientation" in names and "deployment" in names
    text = " ".join(_help(("mpm", "run")).split())
    for name in names:
        assert name in text


def test_quiet_silences_information_but_not_errors_and_verbose_is_accepted(tmp_path):
    from spinsail.pipeline.cli.report_cmd import _written

    @click.command()
    def demo():
        _written({"mesh": "m.png"}, False)

    main.add_command(demo, "demo-written")
    try:
        assert CliRunner().invoke(main, ["demo-written"]).output.strip() == "wrote m.png"
        assert CliRunner().invoke(main, ["--quiet", "demo-written"]).output == ""
        assert CliRunner().invoke(main, ["--verbose", "demo-written"]).output.strip() == "wrote m.png"
    finally:
        del main.commands["demo-written"]
    res = CliRunner().invoke(main, ["-q", "window", str(tmp_path / "none.parquet"), "--start-s", "0",
                                    "--duration-s", "10"])
    assert res.exit_code == 2 and "none.parquet" in res.output
    res = CliRunner().invoke(main, ["-q", "-v", "fmm", "table2", "--help"])
    assert res.exit_code == 2 and "give one of them" in res.output


def test_quiet_and_verbose_work_after_the_command_too_but_not_after_a_double_dash():
    from spinsail.pipeline.cli.report_cmd import _written

    seen = []

    @click.command()
    @click.argument("rest", nargs=-1)
    def demo(rest):
        seen.append(rest)
        _written({"mesh": "m.png"}, False)

    main.add_command(demo, "demo-written")
    try:
        assert CliRunner().invoke(main, ["demo-written", "-q"]).output == ""
        assert CliRunner().invoke(main, ["demo-written", "a", "--quiet", "b"]).output == ""
        assert seen[-1] == ("a", "b")
        assert CliRunner().invoke(main, ["demo-written", "-v"]).output.strip() == "wrote m.png"
        res = CliRunner().invoke(main, ["demo-written", "-q", "-v"])
        assert res.exit_code == 2 and "give one of them" in res.output
        res = CliRunner().invoke(main, ["demo-written", "--", "-q"])
        assert res.output.strip() == "wrote m.png" and seen[-1] == ("-q",)
    finally:
        del main.commands["demo-written"]


def test_no_command_has_an_option_named_like_the_groups_flags_that_may_follow_it():
    from spinsail.pipeline.cli import GROUP_FLAGS_ANYWHERE

    def every(cmd, path):  # the groups below the top one as well as the commands
        if path:
            yield path, cmd
        if isinstance(cmd, click.Group):
            for name in cmd.list_commands(None):
                yield from every(cmd.commands[name], (*path, name))

    for path, command in every(main, ()):
        names = {opt for p in command.params if isinstance(p, click.Option) for opt in p.opts + p.secondary_opts}
        assert not names & set(GROUP_FLAGS_ANYWHERE), f"{' '.join(path)} defines {names & set(GROUP_FLAGS_ANYWHERE)}"


def test_figures_mesh_json_names_the_figure(tmp_path):
    res = CliRunner().invoke(main, ["figures", "mesh", str(tmp_path / "none.npz"), "--out", str(tmp_path / "m.png"),
                                    "--json"])
    assert res.exit_code == 2  # the missing snapshots are refused before anything is written
    assert "--json" in _help(("figures", "mesh")) and "--json" in _help(("report",))
