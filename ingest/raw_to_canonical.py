"""The ingest stage: read, clean, write the canonical file and its quarantine."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path


from spinsail.core import arguments
from spinsail.core.atomic import atomic_paths, refuse_overwrite_of_inputs, sha256_of
from spinsail.core.telemetry import make_metadata, source_label, write_telemetry
from spinsail.ingest.clean import clean
from spinsail.ingest.timescales import utc_stamps
from spinsail.core.telemetry import UTC_COLUMN
from spinsail.core.errors import InputError
from spinsail.core.inputs import input_file
from spinsail.core.products import write_parquet
from spinsail.ingest.mapping import RATE_COLUMNS, Mapping
from spinsail.ingest.aem import read_aem
from spinsail.ingest.arrays import read_array_file
from spinsail.ingest.mapping import ARRAY_FORMATS
from spinsail.ingest.readers import RawTable, read_ccsds, read_columnar, read_delimited


@dataclass(frozen=True)
class IngestResult:
    out: Path
    quarantine: Path
    rows_read: int
    rows_kept: int
    rows_quarantined: int
    duplicates_dropped: int
    metadata: dict


def read_raw(path: Path, mapping: Mapping) -> RawTable:
    """Dispatch on the mapping's format (``path`` must be a regular file: a pipe would block the reader).

    It lives here, not in the readers module, because the AEM reader builds on the readers: the
    dispatch there made the two import each other.
    """
    input_file(path, "telemetry")
    if mapping.format == "delimited":
        return read_delimited(path, mapping)
    if mapping.format == "ccsds":
        return read_ccsds(path, mapping)
    if mapping.format == "ccsds-aem":
        return read_aem(path, mapping)
    if mapping.format in ARRAY_FORMATS:
        return read_array_file(path, mapping)
    return read_columnar(path, mapping)


def quarantine_path(out: Path) -> Path:
    """`deploy.parquet` -> `deploy.quarantine.parquet`, beside it."""
    out = Path(out)
    return out.with_name(out.name.removesuffix(".parquet") + ".quarantine.parquet")


def _write_quarantine(frame, meta: dict, path: Path, units: dict[str, str]) -> None:
    columns = {c: (None, units.get(c, "1")) for c in frame.columns}
    write_parquet(frame, meta, path, columns)


def _format_mapping(mapping: Mapping) -> Mapping:
    """The mapping a format with its own conventions implies (AEM: epochs in the message, rates in deg/s)."""
    if mapping.format == "ccsds-aem":
        default = Mapping()
        given = [name for name, value in (("[units]/--unit", mapping.units != default.units),
                                          ("[scale]", bool(mapping.scale)), ("[offset]", bool(mapping.offset)),
                                          ("[extra]", bool(mapping.extra)),
                                          ("[time] format", mapping.time_format != default.time_format),
                                          ("epoch_utc", mapping.epoch_utc is not None),
                                          ("[time] period_s", mapping.sample_period_s is not None)) if value]
        if given:
            raise InputError(f"{mapping.origin}: {', '.join(given)} do(es) not apply to format ccsds-aem: the "
                             "message gives its epochs, time system and deg/s rates; drop them")
        return mapping.replace(time_format="seconds", sample_period_s=None, start_s=0.0,
                               units={c: "deg/s" for c in RATE_COLUMNS}, scale={}, offset={}, extra={})
    return mapping


def ingest_file(raw_path: str | Path, mapping: Mapping, out: str | Path) -> IngestResult:
    """Ingest one raw telemetry file into canonical Parquet and its quarantine.

    The two files are one unit: both are written to temporaries and renamed only when both
    were written, so a failed ingest leaves no new file and any earlier pair as it was.
    An ``out`` (or its quarantine) that is the raw file or the mapping file, by path,
    symlink or hard link, is refused before anything is read.

    Parameters
    ----------
    raw_path : str or pathlib.Path
        The raw file, of the format the mapping names: delimited text, CCSDS (``ccsds``, ``ccsds-aem``),
        Parquet, Arrow, HDF5, NetCDF or CDF.
    mapping : spinsail.ingest.mapping.Mapping
        What the raw file is and how its columns, time and units become canonical ones
        (:func:`load_mapping`; docs/ingest-mapping.md).
    out : str or pathlib.Path
        The canonical file to write; the quarantine goes beside it (``NAME.quarantine.parquet``).

    Returns
    -------
    IngestResult
        ``out`` and ``quarantine`` (paths), the counts ``rows_read``, ``rows_kept``,
        ``rows_quarantined``, ``duplicates_dropped`` [rows; kept + quarantined + duplicates = read]
        and the canonical ``metadata`` (``sample_period_s`` [s], ``gaps`` [s], ...).

    Raises
    ------
    spinsail.InputError
        A raw file, mapping or output that breaks its contract, in one line naming it.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> result = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet")
    >>> result.rows_read, result.rows_kept, result.rows_quarantined, result.duplicates_dropped
    (21777, 21769, 2, 6)
    >>> result.quarantine.name, result.metadata["sample_period_s"]
    ('tel.quarantine.parquet', 1.0)
    """
    raw_path = arguments.path("raw_path", raw_path)
    arguments.instance("mapping", mapping, Mapping, "a spinsail.ingest.mapping.Mapping, e.g. spinsail.load_mapping(PATH)")
    out = arguments.path("out", out)
    input_file(raw_path, "telemetry")
    qpath = quarantine_path(out)
    mapping_file = Path(mapping.origin)
    refuse_overwrite_of_inputs([out, qpath], raw_path, *([mapping_file] if mapping_file.is_file() else []))
    for dest in (out, qpath):
        if dest.is_dir():
            raise InputError(f"--out {dest}: is a folder; give the path of a .parquet file to write")
    if raw_path.stat().st_size == 0:
        raise InputError(f"{raw_path}: the file is empty; give a file with telemetry rows")
    mapping = _format_mapping(mapping)
    try:
        raw = read_raw(raw_path, mapping)
    except OSError as exc:  # unreadable after the checks above: permissions, I/O error
        raise InputError(f"{raw_path}: cannot be read ({exc.strerror or exc}); check the file") from None
    if len(raw) == 0:
        raise InputError(f"{raw_path}: no data rows after the header; give a file with telemetry rows")
    if raw.time_format is not None:
        mapping = mapping.replace(time_format=raw.time_format)
    if raw.epoch_utc is not None:
        mapping = mapping.replace(epoch_utc=raw.epoch_utc)
    result = clean(raw, mapping, str(raw_path))
    if result.frame.empty:
        first = result.quarantine["reason"].iloc[0]
        raise InputError(
            f"{raw_path}: all {len(result.quarantine)} rows were rejected (first: row "
            f"{int(result.quarantine['raw_row'].iloc[0])}: {first}); nothing was written (no quarantine "
            "either): check the mapping"
        )
    units = {name: mapping.extra[name].unit for name in mapping.extra}
    qmeta = {
        "product": "quarantine",
        "schema_version": 2,
        "raw_file": raw_path.name,
        "descriptions": {"raw_row": "raw row number (1-based line for text and AEM KVN, 1-based attitude state "
                                    "for AEM XML, 0-based index for packets and Parquet/Arrow)",
                         "reason": "why the row was rejected",
                         "raw_text": "the row as it stood (text line; packet bytes in hex; Parquet row as JSON)"},
    }
    qunits = {"raw_row": "1", "reason": "text", "raw_text": "text", "t": "s", "wx": "rad/s", "wy": "rad/s",
              "wz": "rad/s", **units}
    notes = [source_label(mapping.source)] if mapping.source == "surrogate" else []
    if mapping.time_format == "index":
        notes.append(f"time from the sample index: t = {mapping.start_s:g} s + row x {mapping.sample_period_s:g} s "
                     "over data rows; gaps cannot be detected in such a file")
    meta = make_metadata(
        result.frame,
        source=mapping.source,
        spacecraft=mapping.spacecraft,
        epoch_utc=result.epoch_utc,
        units=units,
        raw_file=raw_path.name,
        raw_sha256=raw.sha256 or sha256_of(raw_path),
        rows_read=result.rows_read,
        rows_quarantined=len(result.quarantine),
        duplicates_dropped=result.duplicates_dropped,
        notes="; ".join(notes) or None,
    )
    if mapping.time_format == "index":
        meta["time_source"] = {"format": "index", "period_s": mapping.sample_period_s, "start_s": mapping.start_s,
                               "gaps_detectable": False}
    if raw.metadata:
        meta.update(raw.metadata)
    frame = result.frame
    if result.epoch_utc is not None:
        frame = frame.copy()
        frame.insert(1, UTC_COLUMN, utc_stamps(frame["t"].to_numpy(), result.epoch_utc).array)
    try:
        with atomic_paths(out, qpath) as (tmp_out, tmp_q):
            write_telemetry(frame, meta, tmp_out)
            _write_quarantine(result.quarantine, qmeta, tmp_q, qunits)
    except OSError as exc:
        raise InputError(f"--out {out}: cannot be written ({exc.strerror or exc}); nothing was written, "
                         "choose a writable folder with space") from None
    return IngestResult(
        out=out,
        quarantine=qpath,
        rows_read=result.rows_read,
        rows_kept=len(result.frame),
        rows_quarantined=len(result.quarantine),
        duplicates_dropped=result.duplicates_dropped,
        metadata=meta,
    )
