"""The ingest stage: read, clean, write the canonical file and its quarantine."""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from spinsail.core.atomic import atomic_path
from spinsail.ingest.canonical import make_metadata, write_telemetry
from spinsail.ingest.clean import clean
from spinsail.core.errors import InputError
from spinsail.ingest.mapping import Mapping
from spinsail.ingest.readers import read_raw


@dataclass(frozen=True)
class IngestResult:
    out: Path
    quarantine: Path
    rows_read: int
    rows_kept: int
    rows_quarantined: int
    duplicates_dropped: int
    metadata: dict


def quarantine_path(out: Path) -> Path:
    """`deploy.parquet` -> `deploy.quarantine.parquet`, beside it."""
    out = Path(out)
    return out.with_name(out.name.removesuffix(".parquet") + ".quarantine.parquet")


def sha256_of(path: Path) -> str:
    digest = hashlib.sha256()
    with path.open("rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


def _write_quarantine(frame, meta: dict, path: Path) -> None:
    table = pa.Table.from_pandas(frame, preserve_index=False)
    table = table.replace_schema_metadata({b"spinsail": json.dumps(meta, sort_keys=True).encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")


def ingest_file(raw_path: str | Path, mapping: Mapping, out: str | Path) -> IngestResult:
    """Ingest one raw file. Writes `out` and its quarantine file; raises InputError on bad input."""
    raw_path = Path(raw_path)
    out = Path(out)
    if not raw_path.is_file():
        raise InputError(f"{raw_path}: no such file; check the path to the raw telemetry")
    if raw_path.stat().st_size == 0:
        raise InputError(f"{raw_path}: the file is empty; give a file with telemetry rows")
    raw = read_raw(raw_path, mapping)
    if len(raw) == 0:
        raise InputError(f"{raw_path}: no data rows after the header; give a file with telemetry rows")
    result = clean(raw, mapping, str(raw_path))
    qpath = quarantine_path(out)
    units = {name: mapping.extra[name].unit for name in mapping.extra}
    qmeta = {
        "schema_version": 1,
        "raw_file": raw_path.name,
        "columns": {"raw_row": "raw row number (1-based line for text, 0-based index otherwise)",
                    "reason": "why the row was rejected", "raw_text": "the row as it stood, where known"},
        "units": {"t": "s", "wx": "rad/s", "wy": "rad/s", "wz": "rad/s", **units},
    }
    _write_quarantine(result.quarantine, qmeta, qpath)
    if result.frame.empty:
        first = result.quarantine["reason"].iloc[0]
        raise InputError(
            f"{raw_path}: all {len(result.quarantine)} rows were rejected (row "
            f"{int(result.quarantine['raw_row'].iloc[0])}: {first}); see {qpath} and check the mapping"
        )
    meta = make_metadata(
        result.frame,
        source=mapping.source,
        spacecraft=mapping.spacecraft,
        epoch_utc=result.epoch_utc,
        units=units,
        raw_file=raw_path.name,
        raw_sha256=sha256_of(raw_path),
        rows_read=result.rows_read,
        rows_quarantined=len(result.quarantine),
        duplicates_dropped=result.duplicates_dropped,
        notes="SURROGATE telemetry, not flight data" if mapping.source == "surrogate" else None,
    )
    write_telemetry(result.frame, meta, out)
    return IngestResult(
        out=out,
        quarantine=qpath,
        rows_read=result.rows_read,
        rows_kept=len(result.frame),
        rows_quarantined=len(result.quarantine),
        duplicates_dropped=result.duplicates_dropped,
        metadata=meta,
    )
