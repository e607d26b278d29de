"""`spinsail example`: write a bundled example campaign into a folder, ready to validate."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.pipeline.campaign import examples


@click.command()
@click.argument("name", type=click.Choice(sorted(examples.EXAMPLES)), metavar="NAME")
@click.argument("folder", type=click.Path(path_type=Path, file_okay=False))
@click.option("--force", is_flag=True, help="Overwrite the example's files where they exist already in FOLDER.")
@click.option("--no-mpm", is_flag=True,
              help="Leave out the MPM runs (the long part): a telemetry-only campaign of ingest, windows, spectra, "
                   "peaks, tables against the FMM, figures and the report.")
def example(name: str, folder: Path, force: bool, no_mpm: bool) -> None:
    """Write a bundled example campaign (its telemetry, configs and campaign file) into a folder.

    NAME is the example (ikaros: the IKAROS campaign with its SURROGATE telemetry); FOLDER
    is created if need be. The campaign names its files relative to itself, so that
    `spinsail validate FOLDER/campaign.toml --preset ci --out FOLDER/outputs` runs from anywhere.
    Files that exist already are refused (nothing is written) unless --force.
    """
    written = examples.write_example(name, folder, force=force, mpm=not no_mpm)
    click.echo(f"example {name}{' (no MPM)' if no_mpm else ''}: {len(written)} files -> {folder}")
    for path in written:
        click.echo(f"  {path.name}")
    click.echo(f"next: spinsail validate {folder / examples.CAMPAIGN} --preset ci --out {folder / 'outputs'}")
