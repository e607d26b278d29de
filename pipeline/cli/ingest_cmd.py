"""`spinsail ingest`: raw gyro telemetry to canonical Parquet."""

from __future__ import annotations

from pathlib import Path

import click

from spinsail.pipeline.cli import params
from spinsail.core.errors import InputError
from spinsail.core.telemetry import SOURCES
from spinsail.ingest.mapping import (DELIMITERS, FORMATS, INDEX_PERIOD_MAX_S, INDEX_PERIOD_MIN_S, INDEX_START_MAX_S,
                                     RATE_COLUMNS, RATE_UNITS, TIME_FORMATS, Mapping, load_mapping,
                                     parse_delimiter)
from spinsail.ingest.raw_to_canonical import ingest_file


def _pairs(values: tuple[str, ...], option: str) -> dict[str, str]:
    out = {}
    for item in values:
        name, sep, value = item.partition("=")
        if not sep or not name or not value:
            raise InputError(f"{option} {item!r}: write NAME=VALUE, e.g. {option} wx=gyro_x")
        out[name.strip()] = value.strip()
    return out


@click.command()
@click.argument("raw", type=click.Path(path_type=Path))
@click.option("--mapping", "mapping_path", type=click.Path(path_type=Path),
              help="TOML mapping of the raw file onto t, wx, wy, wz (docs/ingest-mapping.md). Options below override it.")
@click.option("--out", type=click.Path(path_type=Path),
              help=f"Canonical Parquet to write [default: outputs/telemetry/<raw name>.parquet {params.CWD}]. "
                   "Rejected rows go beside it in <name>.quarantine.parquet.")
@click.option("--format", "fmt", type=click.Choice(FORMATS), help="Raw file format.")
@click.option("--delimiter", metavar="CHAR|NAME",
              help=f"Field separator of text files: one character (e.g. ';') or one of {', '.join(DELIMITERS)}.")
@click.option("--header/--no-header", default=None, help="Whether the first row names the columns.")
@click.option("--col", "cols", multiple=True, metavar="NAME=RAW",
              help="Map a canonical column (t, wx, wy, wz) to a raw column name, or a 0-based index with --no-header.")
@click.option("--time-format", type=click.Choice(TIME_FORMATS),
              help="Time column: ISO 8601 UTC strings, seconds (mission elapsed time) or spacecraft clock counts; "
                   "index: no time column, t = start + row x --sample-period-s.")
@click.option("--sample-period-s", type=params.FiniteFloat(INDEX_PERIOD_MIN_S, INDEX_PERIOD_MAX_S),
              help="Seconds between samples [s] (with --time-format index).")
@click.option("--start-s", type=params.FiniteFloat(-INDEX_START_MAX_S, INDEX_START_MAX_S),
              help="t of the first data row [s since the epoch] (with --time-format index) [default: 0].")
@click.option("--epoch-utc", help="ISO 8601 UTC instant of t = 0 s (for ISO time the default is the first sample).")
@click.option("--counts-scale-s", type=params.POSITIVE, help="Seconds per spacecraft clock count (with --time-format counts).")
@click.option("--rate-unit", type=click.Choice(list(RATE_UNITS)), help="Unit of all three raw rate columns.")
@click.option("--unit", "units", multiple=True, metavar="NAME=UNIT", help="Unit of one rate column, e.g. wz=rpm.")
@click.option("--source", type=click.Choice(list(SOURCES)),
              help="Where the data come from [default: the mapping's, else unknown: never flight unless said].")
@click.option("--spacecraft", help="Spacecraft name recorded in the metadata.")
@click.option("--max-rate-rad-s", type=params.POSITIVE, help="Rates beyond this magnitude [rad/s] are quarantined.")
@click.option("--json", "as_json", is_flag=True, help="Print the row counts and output paths as JSON.")
def ingest(raw, mapping_path, out, fmt, delimiter, header, cols, time_format, sample_period_s, start_s, epoch_utc,
           counts_scale_s, rate_unit, units, source, spacecraft, max_rate_rad_s, as_json) -> None:
    """Ingest RAW telemetry into the canonical Parquet (t [s], wx, wy, wz [rad/s]).

    Rows that cannot be used are not dropped silently: each goes to the
    quarantine file with its raw row number and the reason.
    """
    mapping = load_mapping(mapping_path) if mapping_path else Mapping(origin="command line")
    changes: dict = {}
    if fmt:
        changes["format"] = fmt
    if delimiter is not None:  # an empty --delimiter '' is refused as the mapping's would be, not ignored
        changes["delimiter"] = parse_delimiter(delimiter, "--delimiter")
    if header is not None:
        changes["header"] = header
    if cols:
        columns = dict(mapping.columns)
        for name, value in _pairs(cols, "--col").items():
            if name not in ("t", *RATE_COLUMNS):
                raise InputError(f"--col {name}={value}: {name!r} is not a canonical column; map t, wx, wy or wz "
                                 "(extra channels go in the mapping's [extra] tables)")
            columns[name] = int(value) if value.isdigit() else value
        changes["columns"] = columns
    if time_format:
        changes["time_format"] = time_format
    if sample_period_s is not None:
        changes["sample_period_s"] = sample_period_s
    if start_s is not None:
        changes["start_s"] = start_s
    if epoch_utc:
        changes["epoch_utc"] = epoch_utc
    if counts_scale_s is not None:
        changes["counts_scale_s"] = counts_scale_s
    if rate_unit or units:
        merged = dict(mapping.units)
        if rate_unit:
            merged.update({c: rate_unit for c in RATE_COLUMNS})
        merged.update(_pairs(units, "--unit"))
        changes["units"] = merged
    if source:
        changes["source"] = source
    if spacecraft:
        changes["spacecraft"] = spacecraft
    if max_rate_rad_s is not None:
        changes["max_rate_rad_s"] = max_rate_rad_s
    mapping = mapping.replace(**changes)  # validates, also a bare default mapping
    if out is None:
        out = Path("outputs/telemetry") / (raw.name.split(".")[0] + ".parquet")
    result = ingest_file(raw, mapping, out)
    summary = {
        "out": str(result.out),
        "quarantine": str(result.quarantine),
        "rows_read": result.rows_read,
        "rows_kept": result.rows_kept,
        "rows_quarantined": result.rows_quarantined,
        "duplicates_dropped": result.duplicates_dropped,
        "sample_period_s": result.metadata["sample_period_s"],
        "gaps": len(result.metadata["gaps"]),
        "gaps_detectable": result.metadata.get("time_source", {}).get("gaps_detectable", True),
    }
    if as_json:
        params.echo_json(summary, indent=2)
    else:
        gaps = (f"{summary['gaps']} gap(s)" if summary["gaps_detectable"]
                else "gaps not detectable (time from the row index)")
        click.echo(
            f"{raw}: {result.rows_read} rows read, {result.rows_kept} kept, "
            f"{result.rows_quarantined} quarantined, {result.duplicates_dropped} exact duplicates dropped; "
            f"period {summary['sample_period_s']:.6g} s, {gaps}\n"
            f"  -> {result.out}\n  -> {result.quarantine}"
        )
