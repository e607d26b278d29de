"""`spinsail ingest` (placeholder until the ingest stage lands in this session)."""

import click


@click.command()
def ingest() -> None:
    """Raw gyro telemetry to canonical Parquet."""
    raise click.ClickException("not implemented yet")
