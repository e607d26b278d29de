"""Products: the one writer and the one reader of each format of file a stage hands to the next.

One writer per format, each atomic (:mod:`spinsail.core.atomic`) and each writing what
the project's products of that format carry:

- Parquet: :func:`write_parquet` / :func:`read_product` (units on every column, below);
- JSON: :func:`write_json` / :func:`read_json` (peaks, sweep result rows, truth files);
- CSV: :func:`write_csv` / :func:`read_csv` (comparison, verdict, ensemble, FMM, tolerance and
  summary tables), ``#`` comment lines above the header where the product states its
  source or units, floats in the format the product is documented with, ``\\n`` line ends;
- Markdown: :func:`write_markdown` / :func:`read_markdown` (the tables for people);
- HTML: :func:`write_html` (the report; nothing reads it back);
- TOML: :func:`write_toml` (event catalogues, a sweep run's config), read back with
  :func:`spinsail.core.tomlfile.read_toml`.

Every Parquet file spinsail writes (canonical telemetry, windows, spectra, MPM
diagnostics, sweep partitions) goes through :func:`write_parquet`, which records
the unit of each column twice, so that any reader finds it:

- as Arrow field metadata ``unit`` on the column itself (DuckDB, polars and
  pyarrow show it with the schema);
- in the file metadata under the key ``spinsail``: a JSON object with
  ``product`` (what the file is), ``schema_version``, ``columns`` (column name
  -> unit) and the stage's own fields; where a stage's scalar fields carry
  units, they are listed under ``units`` (field name -> unit).

The column schemas themselves live in :mod:`spinsail.core.schemas` (canonical telemetry's in
:mod:`spinsail.core.telemetry`).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Callable, Collection, Mapping
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

from spinsail.core.atomic import atomic_path, write_text
from spinsail.core.errors import InputError
from spinsail.core.inputs import check_nesting, input_file, nesting_error, parse_json, read_input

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


# ---- JSON ---------------------------------------------------------------------------------------

def json_text(doc: Any, *, kind: str, indent: int | None = 2, sort_keys: bool = True, allow_nan: bool = False,
              final_newline: bool = True) -> str:
    """``doc`` as the text of a JSON product of ``kind`` (see :func:`write_json`)."""
    if isinstance(doc, Mapping) and "product" in doc and doc["product"] != kind:
        raise ValueError(f"a {kind} document says it is a {doc['product']!r} product")
    try:
        text = json.dumps(doc, indent=indent, sort_keys=sort_keys, allow_nan=allow_nan)
    except ValueError as exc:  # a nan or inf where the product's JSON must be standard JSON
        raise ValueError(f"the {kind} document cannot be written as JSON ({exc}); pass it through json_safe") \
            from None
    return text + "\n" if final_newline else text


def write_json(path: str | os.PathLike, doc: Any, *, kind: str, indent: int | None = 2, sort_keys: bool = True,
               allow_nan: bool = False, final_newline: bool = True) -> Path:
    """Atomically write ``doc`` as a JSON product of ``kind``; returns the path.

    A document that names its ``product`` must name ``kind``. Standard JSON unless ``allow_nan``
    (a sweep's result rows keep NaN for "no value", as Python's json reads it back); the
    defaults are the peaks' layout (two-space indent, sorted keys, a final newline).
    """
    path = Path(path)
    try:
        text = json_text(doc, kind=kind, indent=indent, sort_keys=sort_keys, allow_nan=allow_nan,
                         final_newline=final_newline)
    except ValueError as exc:
        raise ValueError(f"{path}: {exc}") from None
    write_text(path, text)
    return path


def read_json(path: str | os.PathLike, *, kind: str, hint: str, product: str | None = None) -> Any:
    """The JSON document of the product file ``path`` of ``kind``, strictly read.

    The file must be a regular file within the size limit of ``kind``
    (:data:`spinsail.core.inputs.INPUT_LIMITS_BYTES`), UTF-8, JSON, nested no deeper than
    :data:`spinsail.core.inputs.MAX_NESTING`; with ``product``, a JSON object whose ``product``
    is that name. ``hint`` says how to make a good one. Any failure is one InputError naming the file.
    """
    path = Path(path)
    try:
        text = read_input(path, kind).decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: not UTF-8 JSON ({exc}); {hint}") from None
    doc = parse_json(text, path, kind)
    if product is not None:
        found = doc.get("product", "no product name") if isinstance(doc, dict) else "not a JSON object"
        if found != product:
            raise InputError(f"{path}: this is not a {product} file ({found}); {hint}")
    return doc


# ---- CSV ----------------------------------------------------------------------------------------

# The comparison, verdict and ensemble tables: ten significant digits, more than any of their
# uncertainties resolves, few enough that a table reads in a diff.
TABLE_FLOAT_FORMAT = "%.10g"
FloatFormat = str | Callable[[float], str] | None


def exact_float(value: float) -> str:
    """The shortest text that reads back as exactly ``value`` (Python's repr of a float)."""
    return repr(float(value))


def csv_text(frame: pd.DataFrame, *, header_comment: str | None = None,
             float_format: FloatFormat = TABLE_FLOAT_FORMAT) -> str:
    """``frame`` as the text of a CSV product (see :func:`write_csv`)."""
    head = "".join(f"# {line}\n" for line in header_comment.splitlines()) if header_comment else ""
    return head + frame.to_csv(index=False, float_format=float_format, lineterminator="\n")


def write_csv(path: str | os.PathLike, frame: pd.DataFrame, *, header_comment: str | None = None,
              float_format: FloatFormat = TABLE_FLOAT_FORMAT) -> Path:
    """Atomically write ``frame`` (its columns in their order, no index) as a CSV product; returns the path.

    Parameters
    ----------
    header_comment : each of its lines becomes a ``# `` line above the header: what the table
        is, its source and its units, where the product states them (pandas skips them with
        ``comment="#"``, so does :func:`read_csv`).
    float_format : a printf format (``"%.10g"``, the tables' :data:`TABLE_FLOAT_FORMAT`), a
        function of a float (:func:`exact_float` for an exact round trip) or None (pandas' own).
        Missing values are empty cells; lines end with ``\\n`` on every system.
    """
    write_text(path, csv_text(frame, header_comment=header_comment, float_format=float_format))
    return Path(path)


# How a CSV product's cells become missing values: "default" (pandas' rules: an empty cell,
# "NA", "nan", ...), "empty" (only an empty cell: words such as "NA" stay words), "none"
# (every cell is text, an empty cell "").
MISSING = ("default", "empty", "none")


def read_csv(path: str | os.PathLike, *, kind: str, hint: str, columns: Collection[str] = (),
             missing: str = "default") -> pd.DataFrame:
    """A CSV product as :func:`write_csv` writes it, strictly read; InputError naming the file otherwise.

    ``#`` lines are skipped; ``columns`` must all be present; ``missing`` is one of :data:`MISSING`
    (``"none"`` also reads every cell as text). ``kind`` names the table in errors ("a comparison
    table"), ``hint`` says how to make a good one.
    """
    if missing not in MISSING:
        raise ValueError(f"missing={missing!r}: give one of {', '.join(MISSING)}")
    path = input_file(path, "product")
    options: dict[str, Any] = {"empty": {"keep_default_na": False, "na_values": [""]},
                               "none": {"keep_default_na": False, "dtype": str}}.get(missing, {})
    try:
        frame = pd.read_csv(path, comment="#", **options)
    except (OSError, UnicodeDecodeError, ValueError, pd.errors.ParserError, pd.errors.EmptyDataError) as exc:
        raise InputError(f"{path}: cannot be read as {kind} ({exc}); {hint}") from None
    absent = [c for c in columns if c not in frame.columns]
    if absent:
        raise InputError(f"{path}: not {kind} (no column {absent[0]!r}); {hint}")
    return frame


# ---- Markdown -----------------------------------------------------------------------------------

def write_markdown(path: str | os.PathLike, text: str) -> Path:
    """Atomically write ``text`` (one Markdown document, ending with a newline) as a product; returns the path."""
    if not text.endswith("\n"):
        raise ValueError(f"{path}: a Markdown product ends with a newline")
    write_text(path, text)
    return Path(path)


def read_markdown(path: str | os.PathLike, *, kind: str, hint: str) -> str:
    """The text of a Markdown product (regular file, UTF-8); InputError naming the file otherwise."""
    path = input_file(path, "product")
    try:
        return path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: cannot be read as {kind} ({exc}); {hint}") from None


# ---- HTML ---------------------------------------------------------------------------------------

def write_html(path: str | os.PathLike, page: str) -> Path:
    """Atomically write ``page`` (one self-contained HTML document, UTF-8) as a product; returns the path."""
    if not page.lstrip().lower().startswith("<!doctype html"):
        raise ValueError(f"{path}: an HTML product starts with <!DOCTYPE html>")
    write_text(path, page)
    return Path(path)


# ---- TOML ---------------------------------------------------------------------------------------

def toml_text(mapping: Mapping[str, Any], *, header_comment: str | None = None) -> str:
    """``mapping`` as TOML (tomli_w: floats exact, strings escaped) below ``#`` lines and a blank line."""
    import tomli_w  # only the TOML writers need it

    head = "".join(f"# {line}\n" for line in header_comment.splitlines()) if header_comment else ""
    body = tomli_w.dumps(mapping)
    return head + "\n" + body if head and body else head + body


def write_toml(path: str | os.PathLike, mapping: Mapping[str, Any], *, header_comment: str | None = None) -> Path:
    """Atomically write ``mapping`` as a TOML product (see :func:`toml_text`); returns the path.

    Read it back with :func:`spinsail.core.tomlfile.read_toml`, the one strict TOML reader.
    """
    write_text(path, toml_text(mapping, header_comment=header_comment))
    return Path(path)
