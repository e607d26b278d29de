"""Parquet products: the one writer and reader of every file a stage hands to the next.

Every Parquet file spinsail writes (canonical telemetry, windows, spectra, MPM
diagnostics, sweep partitions) goes through :func:`write_parquet`, which records
the unit of each column twice, so that any reader finds it:

- as Arrow field metadata ``unit`` on the column itself (DuckDB, polars and
  pyarrow show it with the schema);
- in the file metadata under the key ``spinsail``: a JSON object with
  ``product`` (what the file is), ``schema_version``, ``columns`` (column name
  -> unit) and the stage's own fields; where a stage's scalar fields carry
  units, they are listed under ``units`` (field name -> unit).

The column schemas themselves live in :mod:`spinsail.core.schemas`.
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
from spinsail.core.inputs import check_nesting, input_file, nesting_error

METADATA_KEY = b"spinsail"
UNIT_KEY = b"unit"
PRODUCT_SCHEMA_VERSION = 1

Columns = dict[str, tuple[pa.DataType | None, str]]  # column -> (arrow type or None: as inferred, unit)


def to_arrow(frame: pd.DataFrame, meta: dict[str, Any], columns: Columns, *, strict: bool = True) -> pa.Table:
    """``frame`` as an Arrow table with a unit on every column and ``meta`` (plus ``columns``) attached.

    Parameters
    ----------
    frame : the data; with ``strict`` its columns must be exactly ``columns``, in any order.
    meta : the product's metadata (JSON-serialisable).
    columns : column name -> (Arrow type, or None to keep the inferred type; unit string).
        Without ``strict``, columns of ``frame`` not listed get unit "1" and keep their order after
        the listed ones.
    """
    missing = [c for c in columns if c not in frame.columns]
    extra = [c for c in frame.columns if c not in columns]
    if missing or (strict and extra):
        raise ValueError(f"frame columns do not match the schema (missing {missing}, extra {extra})")
    spec = dict(columns)
    for c in extra:
        spec[c] = (None, "1")
    names = list(spec)
    table = pa.Table.from_pandas(frame[names], preserve_index=False)
    fields = []
    for name in names:
        typ, unit = spec[name]
        field = table.schema.field(name)
        fields.append(pa.field(name, typ or field.type, metadata={UNIT_KEY: unit.encode()}))
    table = table.cast(pa.schema(fields))
    full = {**meta, "columns": {name: spec[name][1] for name in names}}
    full.setdefault("schema_version", PRODUCT_SCHEMA_VERSION)
    return table.replace_schema_metadata({METADATA_KEY: json.dumps(full, sort_keys=True).encode()})


def write_parquet(frame: pd.DataFrame, meta: dict[str, Any], path: str | os.PathLike, columns: Columns,
                  *, strict: bool = True, compression: str = "zstd") -> Path:
    """Atomically write ``frame`` as a Parquet product at ``path`` (see :func:`to_arrow`); returns the path."""
    path = Path(path)
    try:
        table = to_arrow(frame, meta, columns, strict=strict)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    with atomic_path(path) as tmp:
        pq.write_table(table, tmp, compression=compression)
    return path


def read_metadata(path: str | os.PathLike, what: str, hint: str) -> dict[str, Any]:
    """The ``spinsail`` metadata of a Parquet file, without reading its data.

    ``what`` names the expected file in errors ("telemetry"); ``hint`` says how to make one.
    """
    path = Path(path)
    if not path.is_file():
        if path.exists():
            input_file(path, "product")  # says what it is instead (a folder, a pipe, a device)
        raise InputError(f"{path}: no such {what} file; {hint}")
    try:
        schema = pq.read_schema(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise InputError(f"{path}: not a Parquet file ({exc}); {hint}") from None
    raw = (schema.metadata or {}).get(METADATA_KEY)
    if raw is None:
        raise InputError(f"{path}: no 'spinsail' metadata, so not a {what} file; {hint}")
    try:
        meta = check_nesting(json.loads(raw), path, what)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: its 'spinsail' metadata is not JSON ({exc}); {hint}") from None
    except RecursionError:
        raise nesting_error(path, what) from None
    if not isinstance(meta, dict):
        raise InputError(f"{path}: its 'spinsail' metadata is not a JSON object; {hint}")
    return meta


def read_product(path: str | os.PathLike, product: str, hint: str) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Read a product file, checking that it is a ``product`` file of this schema version."""
    meta = read_metadata(path, product, hint)
    if meta.get("product") != product:
        found = meta.get("product", "no product name")
        raise InputError(f"{path}: this is not a {product} file ({found}); {hint}")
    if meta.get("schema_version") != PRODUCT_SCHEMA_VERSION:
        raise InputError(f"{path}: {product} schema version {meta.get('schema_version')!r}, "
                         f"this spinsail reads {PRODUCT_SCHEMA_VERSION}; {hint}")
    return read_table(path, product, hint), meta


def read_table(path: str | os.PathLike, what: str, hint: str) -> pd.DataFrame:
    """The data of a Parquet file as a DataFrame, with a one-line error if it cannot be read."""
    try:
        return pq.read_table(path).to_pandas()
    except (pa.ArrowInvalid, OSError) as exc:
        raise InputError(f"{path}: the {what} file cannot be read ({exc}); {hint}") from None


def column_units(path: str | os.PathLike) -> dict[str, str]:
    """Column name -> unit as recorded in the Arrow field metadata of a Parquet file."""
    schema = pq.read_schema(path)
    return {f.name: (f.metadata or {}).get(UNIT_KEY, b"").decode() for f in schema}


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
