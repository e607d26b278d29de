"""Parquet files written by the analysis stages (window, spectrum): declared schemas, metadata, I/O.

Every product is a Parquet file whose columns match a declared schema (name, type,
unit) and whose file metadata under the key ``spinsail`` is a JSON object with at
least ``product`` (what the file is), ``schema_version``, ``source`` (flight,
surrogate or mpm, carried from the telemetry), ``columns`` (name -> unit) and the
stage's own fields. This module is the only code that reads or writes them.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from spinsail.core.atomic import atomic_path
from spinsail.core.errors import InputError

PRODUCT_SCHEMA_VERSION = 1
METADATA_KEY = b"spinsail"

# product -> ordered {column: (arrow type, unit)}; "{axis}" columns are repeated per axis.
WINDOW_COLUMNS = {
    "t": (pa.float64(), "s"),  # seconds since the telemetry epoch, uniform grid
    "wx": (pa.float64(), "rad/s"),  # trend removed
    "wy": (pa.float64(), "rad/s"),
    "wz": (pa.float64(), "rad/s"),  # spin fit (mean and drift) removed
    "interpolated": (pa.bool_(), "1"),  # True where the sample was filled across a gap
}
SPECTRUM_COLUMNS = {
    "f_hz": (pa.float64(), "Hz"),
    "f_norm": (pa.float64(), "1"),  # f / spin rate of the window
}


def write_product(frame: pd.DataFrame, meta: dict[str, Any], path: str | os.PathLike,
                  columns: dict[str, tuple[pa.DataType, str]]) -> Path:
    """Atomically write ``frame`` with exactly ``columns`` (in order) and ``meta``; returns the path."""
    path = Path(path)
    missing = [c for c in columns if c not in frame.columns]
    extra = [c for c in frame.columns if c not in columns]
    if missing or extra:
        raise ValueError(f"{path}: frame columns do not match the schema (missing {missing}, extra {extra})")
    schema = pa.schema([pa.field(name, typ) for name, (typ, _unit) in columns.items()])
    table = pa.Table.from_pandas(frame[list(columns)], schema=schema, preserve_index=False)
    meta = {**meta, "schema_version": PRODUCT_SCHEMA_VERSION,
            "columns": {name: unit for name, (_typ, unit) in columns.items()}}
    table = table.replace_schema_metadata({METADATA_KEY: json.dumps(meta, sort_keys=True).encode()})
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression="zstd")
    return path


def read_product(path: str | os.PathLike, product: str, hint: str) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a product file, checking that it is a ``product`` file; ``hint`` says how to make one."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such {product} file; {hint}")
    try:
        table = pq.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise InputError(f"{path}: not a Parquet file ({exc}); {hint}") from None
    raw = (table.schema.metadata or {}).get(METADATA_KEY)
    meta = json.loads(raw) if raw else {}
    if meta.get("product") != product:
        found = meta.get("product", "no spinsail product metadata")
        raise InputError(f"{path}: this is not a {product} file ({found}); {hint}")
    if meta.get("schema_version") != PRODUCT_SCHEMA_VERSION:
        raise InputError(f"{path}: {product} schema version {meta.get('schema_version')!r}, "
                         f"this spinsail reads {PRODUCT_SCHEMA_VERSION}; {hint}")
    return table.to_pandas(), meta


def read_window(path: str | os.PathLike) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A window file written by ``spinsail window``: (frame, metadata)."""
    return read_product(path, "window", "make one with spinsail window")


def read_spectrum(path: str | os.PathLike) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A spectrum file written by ``spinsail spectrum``: (frame, metadata)."""
    return read_product(path, "spectrum", "make one with spinsail spectrum")


def json_safe(value: Any) -> Any:
    """``value`` with non-finite floats replaced by None (JSON has no nan), recursively."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if hasattr(value, "item") and not isinstance(value, (str, bytes)):  # numpy scalars
        return json_safe(value.item())
    return value
