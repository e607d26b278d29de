"""The canonical telemetry Parquet: the contract every stage reads and writes.

This module is the only code that knows the schema; it lives in the bottom layer so that
every producer of telemetry (ingest, the MPM simulation, the surrogate) and every reader
takes it from this one place. A canonical file holds

- columns ``t`` (float64, seconds since the dataset's epoch, strictly
  increasing) and ``wx``, ``wy``, ``wz`` (float64, rad/s, body frame), plus any
  extra channels under their own names with their units recorded;
- where the epoch is known (``epoch_utc``), a column ``utc`` beside ``t``: the same instants
  as UTC timestamps (Arrow ``timestamp[ns, tz=UTC]``, POSIX nanoseconds, so a sample inside a
  leap second shows the second the clock repeats), for readers that want calendar time;
  spinsail itself computes with ``t``. The writer that knows the time scale makes it
  (ingest: :func:`spinsail.ingest.timescales.utc_stamps`) and :func:`write_telemetry` writes it;
- file metadata under the key ``spinsail``: a JSON object with the fields of
  :data:`METADATA_FIELDS` (``columns``: the unit of every column, also on each Arrow
  field as its ``unit``), built by :func:`spinsail.core.products.to_arrow`;
- the same units in the form astropy reads from Parquet (``astropy.table.QTable.read``), and
  ``utc`` as an astropy ``Time``: the file metadata key ``table_meta_yaml``
  (:mod:`spinsail.core.astropy_meta`), as on every Parquet product.

Writers build the metadata with :func:`make_metadata` and call
:func:`write_telemetry`; readers call :func:`read_telemetry`.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from spinsail.core import arguments
from spinsail.core import products
from spinsail.core.atomic import atomic_path
from spinsail.core.errors import InputError
from spinsail.core.schemas import TELEMETRY_UNITS

SCHEMA_VERSION = 2  # 2: column units under "columns" and on each field
# The UTC instants of the samples, written where the epoch is known; not a data channel.
UTC_COLUMN = "utc"
REQUIRED_COLUMNS = ("t", "wx", "wy", "wz")
REQUIRED_UNITS = TELEMETRY_UNITS
# Where telemetry comes from. "unknown" is what the defaults say where nobody declared it: a
# default never claims flight data.
SOURCES = ("flight", "surrogate", "mpm", "unknown")
DEFAULT_SOURCE = "unknown"
# How every table, caption, figure and report names telemetry of each source. The surrogate's
# label must never call it flight data, nor leave out that it is made up.
SOURCE_LABELS = {"flight": "flight telemetry", "surrogate": "SURROGATE telemetry (simulated, not measured)",
                 "mpm": "MPM simulation", "unknown": "telemetry of undeclared source (not declared flight data)"}


def source_label(source: str | None) -> str:
    """What telemetry of ``source`` (a canonical file's ``source``, e.g. a mapping's [dataset] source) is, in words."""
    return SOURCE_LABELS.get(source, f"{source} telemetry")


# A spacing larger than this multiple of the nominal sample period is a gap.
DEFAULT_GAP_FACTOR = 1.5

METADATA_FIELDS = (
    "schema_version",
    "source",
    "spacecraft",
    "epoch_utc",
    "columns",
    "sample_period_s",
    "gap_factor",
    "gaps",
    "raw_file",
    "raw_sha256",
    "rows_read",
    "rows_kept",
    "rows_quarantined",
    "duplicates_dropped",
    "notes",
)


def sampling(t: np.ndarray, gap_factor: float = DEFAULT_GAP_FACTOR) -> tuple[float, list[list[float]]]:
    """Nominal sample period (median spacing, s) and gaps ``[[start, end], ...]`` in t."""
    t = np.asarray(t, dtype=np.float64)
    if t.size < 2:
        return math.nan, []
    dt = np.diff(t)
    period = float(np.median(dt))
    idx = np.nonzero(dt > gap_factor * period)[0]
    return period, [[float(t[i]), float(t[i + 1])] for i in idx]


def make_metadata(
    frame: pd.DataFrame,
    *,
    source: str,
    spacecraft: str,
    epoch_utc: str | None,
    units: dict[str, str] | None = None,
    raw_file: str | None = None,
    raw_sha256: str | None = None,
    rows_read: int | None = None,
    rows_quarantined: int = 0,
    duplicates_dropped: int = 0,
    gap_factor: float = DEFAULT_GAP_FACTOR,
    notes: str | None = None,
) -> dict[str, Any]:
    """Metadata for ``frame``, with the sampling and gaps measured from its ``t``."""
    period, gaps = sampling(frame["t"].to_numpy(), gap_factor)
    all_units = dict(REQUIRED_UNITS)
    all_units.update(units or {})
    rows_kept = int(len(frame))
    return {
        "schema_version": SCHEMA_VERSION,
        "source": source,
        "spacecraft": spacecraft,
        "epoch_utc": epoch_utc,
        "columns": {c: all_units.get(c, "1") for c in frame.columns},
        "sample_period_s": period,
        "gap_factor": gap_factor,
        "gaps": gaps,
        "raw_file": raw_file,
        "raw_sha256": raw_sha256,
        "rows_read": rows_kept + rows_quarantined + duplicates_dropped if rows_read is None else int(rows_read),
        "rows_kept": rows_kept,
        "rows_quarantined": int(rows_quarantined),
        "duplicates_dropped": int(duplicates_dropped),
        "notes": notes,
    }


def _check(frame: pd.DataFrame, meta: dict[str, Any], where: str, *, whole: bool = True) -> None:
    """Refuse a frame or metadata that breaks the contract; ``whole=False``: the frame is one part of the file."""
    missing = [c for c in REQUIRED_COLUMNS if c not in frame.columns]
    if missing:
        raise InputError(f"{where}: missing column(s) {', '.join(missing)}; a canonical file needs t, wx, wy, wz")
    for c in frame.columns:
        if c == UTC_COLUMN:
            if str(frame[c].dtype) != "datetime64[ns, UTC]":
                raise InputError(f"{where}: column 'utc' is {frame[c].dtype}, expected datetime64[ns, UTC]")
            continue
        if frame[c].dtype != np.float64:
            raise InputError(f"{where}: column {c!r} is {frame[c].dtype}, expected float64")
    t = frame["t"].to_numpy()
    if t.size and not np.all(np.isfinite(t)):
        raise InputError(f"{where}: column 't' has non-finite values; re-run spinsail ingest on the raw file")
    if t.size > 1 and not np.all(np.diff(t) > 0):
        bad = int(np.argmin(np.diff(t) > 0)) + 1
        raise InputError(f"{where}: column 't' is not strictly increasing at row {bad}; re-run spinsail ingest")
    missing_meta = [k for k in METADATA_FIELDS if k not in meta]
    if missing_meta:
        raise InputError(f"{where}: metadata lacks field(s) {', '.join(missing_meta)}")
    if meta["schema_version"] != SCHEMA_VERSION:
        raise InputError(f"{where}: schema version {meta['schema_version']!r}, this spinsail reads {SCHEMA_VERSION}")
    if meta["source"] not in SOURCES:
        raise InputError(f"{where}: metadata source {meta['source']!r} is not one of {', '.join(SOURCES)}")
    for c, unit in REQUIRED_UNITS.items():
        if meta["columns"].get(c) != unit:
            raise InputError(f"{where}: column {c!r} must be in {unit}, metadata says {meta['columns'].get(c)!r}")
    if whole and meta["rows_kept"] != len(frame):
        raise InputError(f"{where}: metadata rows_kept={meta['rows_kept']} but the file has {len(frame)} rows")
    if meta["rows_kept"] + meta["rows_quarantined"] + meta["duplicates_dropped"] != meta["rows_read"]:
        raise InputError(f"{where}: row counts do not balance (kept + quarantined + duplicates != read)")


def write_telemetry(frame: pd.DataFrame, meta: dict[str, Any], path: str | os.PathLike) -> Path:
    """Validate and atomically write a canonical telemetry file; returns its path.

    A column ``utc`` of ``frame`` (UTC timestamps of the samples, datetime64[ns, UTC]) is
    written right after ``t``; it needs ``meta["epoch_utc"]``.
    """
    path = Path(path)
    frame = frame.reset_index(drop=True)
    _check(frame, meta, str(path))
    if UTC_COLUMN in frame.columns and not meta.get("epoch_utc"):
        raise InputError(f"{path}: a utc column needs the epoch (epoch_utc) in the metadata")
    columns = {c: (pa.float64(), meta["columns"].get(c, "1")) for c in frame.columns if c != UTC_COLUMN}
    if UTC_COLUMN in frame.columns:
        columns = {"t": columns.pop("t"), UTC_COLUMN: (pa.timestamp("ns", tz="UTC"), "UTC"), **columns}
    table = products.to_arrow(frame, {**meta, "columns": {c: u for c, (_t, u) in columns.items()}}, columns)
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return path


def write_telemetry_chunks(chunks: Iterable[pd.DataFrame], meta: dict[str, Any], path: str | os.PathLike) -> Path:
    """Atomically write a canonical telemetry file one row group per frame of ``chunks``; returns its path.

    For records too long to hold in memory. ``meta`` describes the whole file (``rows_kept``,
    ``gaps``, ``sample_period_s``): the writer checks each frame as :func:`write_telemetry`
    does (and ``t`` increasing across frames), and at the end the row count and the gaps
    against ``meta``; if any check fails nothing is written. No ``utc`` column.
    """
    path = Path(path)
    names = list(meta["columns"])
    columns = {c: (pa.float64(), meta["columns"][c]) for c in names}
    rows, last_t, gaps = 0, -math.inf, []
    period = float(meta["sample_period_s"])
    with atomic_path(path) as tmp:
        writer = None
        try:
            for k, frame in enumerate(chunks):
                frame = frame.reset_index(drop=True)
                _check(frame, meta, f"{path} (row group {k})", whole=False)
                if list(frame.columns) != names:
                    raise InputError(f"{path}: row group {k} has columns {list(frame.columns)}, "
                                     f"the metadata lists {names}")
                t = frame["t"].to_numpy()
                if t.size and t[0] <= last_t:
                    raise InputError(f"{path}: row group {k} starts at t = {t[0]!r} s, not after the last "
                                     f"row before it ({last_t!r} s)")
                if t.size:
                    joined = np.concatenate(([last_t], t)) if math.isfinite(last_t) else t
                    step = np.diff(joined)
                    gaps += [[float(joined[i]), float(joined[i + 1])]
                             for i in np.nonzero(step > float(meta["gap_factor"]) * period)[0]]
                    last_t = float(t[-1])
                table = products.to_arrow(frame, meta, columns)  # astropy's header too
                if writer is None:
                    writer = pq.ParquetWriter(tmp, table.schema, compression="zstd")
                writer.write_table(table)
                rows += len(frame)
        finally:
            if writer is not None:
                writer.close()
        if writer is None or rows != meta["rows_kept"]:
            raise InputError(f"{path}: metadata rows_kept={meta['rows_kept']} but {rows} rows were written")
        if gaps != meta["gaps"]:
            raise InputError(f"{path}: the rows' gaps {gaps} are not the metadata's gaps {meta['gaps']}")
    return path


def read_metadata(path: str | os.PathLike) -> dict[str, Any]:
    """The ``spinsail`` metadata of a canonical file, without reading its data."""
    return products.read_metadata(path, "telemetry", "give a file written by spinsail ingest")


def read_telemetry(path: str | os.PathLike, *, utc: bool = False) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a canonical telemetry file, rejecting one that breaks the contract.

    Parameters
    ----------
    path : str or os.PathLike
        A canonical telemetry Parquet file (written by ``spinsail ingest``, ``spinsail mpm run``
        or :func:`write_telemetry`).
    utc : bool
        Keep the column ``utc`` (UTC timestamps, epoch + t) where the file has one; by default
        the frame holds ``t`` and the data channels only.

    Returns
    -------
    frame : pandas.DataFrame
        ``t`` [s since ``epoch_utc``, strictly increasing], ``wx``, ``wy``, ``wz`` [rad/s, body
        frame] and any extra channels (float64; their units under ``meta["columns"]``).
    meta : dict
        The metadata of :data:`METADATA_FIELDS`: ``source``, ``sample_period_s`` [s], ``gaps``
        [s], the row counts, ``columns`` (column -> unit), ...

    Raises
    ------
    spinsail.InputError
        Not a canonical file, or one whose columns, units or counts break the contract.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> _ = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet")
    >>> frame, meta = spinsail.read_telemetry(tmp / "tel.parquet")
    >>> list(frame.columns), meta["columns"]["wx"], meta["sample_period_s"]
    (['t', 'wx', 'wy', 'wz', 'thruster_flag'], 'rad/s', 1.0)
    >>> meta["source"], len(frame)
    ('surrogate', 21769)
    >>> frame, meta = spinsail.read_telemetry(tmp / "tel.parquet", utc=True)
    >>> meta["epoch_utc"], str(frame["utc"].iloc[0]), meta["columns"]["utc"]
    ('2010-06-09T06:00:00Z', '2010-06-09 06:00:00+00:00', 'UTC')
    """
    arguments.path("path", path)
    arguments.instance("utc", utc, bool, "True or False")
    meta = read_metadata(path)
    frame = products.read_table(path, "telemetry", "re-run spinsail ingest")
    _check(frame, meta, str(path))
    if not utc:
        frame = frame.drop(columns=[UTC_COLUMN], errors="ignore")
    return frame, meta


def read_telemetry_span(path: str | os.PathLike, start_s: float, end_s: float, *,
                        meta: dict[str, Any] | None = None) -> pd.DataFrame:
    """The rows with ``start_s <= t < end_s`` [s] of a canonical file, without reading the rest.

    Only the row groups whose statistics of ``t`` meet the span are read (a pyarrow dataset
    filter), so the memory needed is the span's, not the file's. The rows are checked as
    :func:`read_telemetry` checks a whole file (columns, types, units, ``t`` increasing); no
    ``utc`` column. ``meta``: the file's metadata, when the caller has read it already.
    """
    import pyarrow.dataset as ds

    meta = read_metadata(path) if meta is None else meta
    names = [c for c in meta["columns"] if c != UTC_COLUMN]
    try:
        table = ds.dataset(str(path), format="parquet").to_table(
            columns=names, filter=(ds.field("t") >= float(start_s)) & (ds.field("t") < float(end_s)))
    except (pa.ArrowInvalid, KeyError) as exc:
        raise InputError(f"{path}: not a readable canonical telemetry file ({exc}); re-run spinsail ingest") from None
    frame = table.to_pandas()
    _check(frame, meta, f"{path} [{start_s:g}, {end_s:g}) s", whole=False)
    return frame


def telemetry_time_span(path: str | os.PathLike) -> tuple[float, float]:
    """(first, last) t [s] of a canonical file, from its row groups' statistics (no data read)."""
    try:
        info = pq.ParquetFile(str(path)).metadata
        column = info.schema.to_arrow_schema().get_field_index("t")
        stats = [info.row_group(k).column(column).statistics for k in range(info.num_row_groups)]
    except (OSError, pa.ArrowInvalid) as exc:
        raise InputError(f"{path}: not a readable Parquet file ({exc}); re-run spinsail ingest") from None
    stats = [s for s in stats if s is not None and s.has_min_max]
    if column < 0 or not stats:
        raise InputError(f"{path}: no statistics of column 't' to find the record's span; re-run spinsail ingest")
    return float(min(s.min for s in stats)), float(max(s.max for s in stats))
