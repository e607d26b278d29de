"""The ``spinsail`` command: a click group with one subcommand per stage.

Each stage's commands live in their own module in this package and are
registered below. Exit codes: 0 success, 1 a failed check, 2 bad input or usage.
"""

from __future__ import annotations

import importlib
from importlib.metadata import PackageNotFoundError, version

import click

from spinsail.core.errors import InputError

try:
    __version__ = version("spinsail")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0+unknown"


class BadInput(click.ClickException):
    """Bad input: one line on stderr, exit code 2."""

    exit_code = 2

    def show(self, file=None) -> None:
        click.echo(f"spinsail: error: {self.format_message()}", err=True)


class CheckFailed(click.ClickException):
    """A check that ran and failed: exit code 1."""

    exit_code = 1

    def show(self, file=None) -> None:
        click.echo(f"spinsail: check failed: {self.format_message()}", err=True)


class _Group(click.Group):
    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except InputError as exc:
            raise BadInput(str(exc)) from None


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="spinsail")
def main() -> None:
    """spinsail: flight-data analysis and validation for spinning solar sails.

    Stages meet only through files: ingest raw telemetry to canonical Parquet,
    cut event windows, take spectra, pick peaks, match them to the First Mode
    Model (FMM) modes B0, B1, B2 and to Multi Particle Model (MPM) runs.
    """


# (module, command name) for each stage; a module defines a click command or group
# under that name. Listed here so that every stage shows in `spinsail --help`.
_STAGES = [
    ("spinsail.pipeline.cli.ingest_cmd", "ingest"),
    ("spinsail.pipeline.cli.fmm_cmd", "fmm"),
    ("spinsail.pipeline.cli.events_cmd", "events"),
    ("spinsail.pipeline.cli.window_cmd", "window"),
    ("spinsail.pipeline.cli.spectrum_cmd", "spectrum"),
    ("spinsail.pipeline.cli.peaks_cmd", "peaks"),
    ("spinsail.pipeline.cli.mpm_cmd", "mpm"),
    ("spinsail.pipeline.cli.match_cmd", "match"),
    ("spinsail.pipeline.cli.report_cmd", "figures"),
    ("spinsail.pipeline.cli.report_cmd", "report"),
    ("spinsail.pipeline.cli.check_cmd", "check"),
    ("spinsail.pipeline.cli.sweep_cmd", "sweep"),
    ("spinsail.pipeline.cli.validate_cmd", "validate"),
]
for _module, _name in _STAGES:
    main.add_command(getattr(importlib.import_module(_module), _name.replace("-", "_")))
