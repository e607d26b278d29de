"""Readers: raw files (delimited text, CCSDS packets, Parquet/Arrow) to a RawTable.

A reader does not judge values: it returns every data record of the file with
its raw row number, the mapped fields as numbers (NaN where a field did not
parse) or, for ISO time tags, as strings, and for each record the reason it
could not be parsed (None when it could). Cleaning happens in `ingest.clean`.

Raw row numbers: 1-based physical line numbers for delimited text, 0-based
packet indices for CCSDS, 0-based row indices for Parquet/Arrow.
"""

from __future__ import annotations

import csv
import io
import logging
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.feather as feather
import pyarrow.parquet as pq

from spinsail.core.errors import InputError
from spinsail.ingest.mapping import Mapping


@dataclass
class RawTable:
    """Every data record of a raw file, before cleaning."""

    raw_row: np.ndarray  # int64, one per record
    fields: dict[str, np.ndarray]  # canonical name -> float64 (NaN if unparsed) or object (ISO strings)
    reason: np.ndarray  # object: None, or why the record did not parse
    raw_text: np.ndarray | None = None  # object: the record as it stood in the file, where known

    def __len__(self) -> int:
        return int(self.raw_row.size)


def read_raw(path: Path, mapping: Mapping) -> RawTable:
    """Dispatch on the mapping's format."""
    if mapping.format == "delimited":
        return read_delimited(path, mapping)
    if mapping.format == "ccsds":
        return read_ccsds(path, mapping)
    return read_columnar(path, mapping)


# ---- delimited text ---------------------------------------------------------------


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return next(csv.reader([line], delimiter=delimiter))


def _leading_lines(path: Path, comment: str | None) -> tuple[int, str | None, int]:
    """(comment lines before the first record or header, that first line, its 1-based line number)."""
    skipped = 0
    with path.open("r", encoding="utf-8", errors="replace", newline="") as fh:
        for number, line in enumerate(fh, start=1):
            stripped = line.strip()
            if not stripped or (comment and stripped.startswith(comment)):
                skipped += 1
                continue
            return skipped, line.rstrip("\r\n"), number
    return skipped, None, 0


def _resolve_columns(path: Path, mapping: Mapping, first_line: str) -> tuple[list[str], dict[str, int]]:
    """Header names (or generated ones) and canonical name -> field index."""
    cells = _split(first_line, mapping.delimiter)
    wanted = mapping.all_columns()
    if mapping.header:
        names = [c.strip() for c in cells]
        if wanted["t"] not in names:
            raise InputError(
                f"{path}: no time column {wanted['t']!r} in the header ({', '.join(names)}); "
                "name it with --col t=NAME or [columns] t in the mapping"
            )
        absent = [f"{canon}->{raw!r}" for canon, raw in wanted.items() if raw not in names]
        if absent:
            raise InputError(
                f"{path}: mapping names column(s) absent from the header: {', '.join(absent)}; "
                f"the header has {', '.join(names)}"
            )
        return names, {canon: names.index(raw) for canon, raw in wanted.items()}
    names = [f"f{i}" for i in range(len(cells))]
    absent = [f"{canon}->{raw}" for canon, raw in wanted.items() if not 0 <= raw < len(cells)]
    if absent:
        raise InputError(
            f"{path}: mapping names field index(es) {', '.join(absent)} but line 1 has {len(cells)} fields"
        )
    return names, {canon: raw for canon, raw in wanted.items()}


def read_delimited(path: Path, mapping: Mapping) -> RawTable:
    skipped, first_line, first_number = _leading_lines(path, mapping.comment)
    if first_line is None:
        raise InputError(f"{path}: the file is empty (no header, no data rows); give a file with telemetry rows")
    names, index = _resolve_columns(path, mapping, first_line)
    if mapping.delimiter is not None:
        fast = _read_delimited_arrow(path, mapping, names, index, skipped)
        if fast is not None:
            return fast
    return _read_delimited_lines(path, mapping, index, len(names))


def _numeric_names(mapping: Mapping) -> list[str]:
    names = list(mapping.all_columns())
    if mapping.time_format == "iso8601":
        names.remove("t")
    return names


def _read_delimited_arrow(
    path: Path, mapping: Mapping, names: list[str], index: dict[str, int], skipped: int
) -> RawTable | None:
    """pyarrow's multithreaded parser for a clean file; None when anything needs row-level care."""
    invalid: list[object] = []

    def on_invalid(row: object) -> str:
        invalid.append(row)
        return "skip"

    raw_names = {canon: names[i] for canon, i in index.items()}
    types = {raw_names[c]: pa.float64() for c in _numeric_names(mapping)}
    if mapping.time_format == "iso8601":
        types[raw_names["t"]] = pa.timestamp("ns", tz="UTC")
    try:
        table = pacsv.read_csv(
            path,
            read_options=pacsv.ReadOptions(
                skip_rows=skipped + (1 if mapping.header else 0),
                column_names=names,
                block_size=1 << 24,
            ),
            parse_options=pacsv.ParseOptions(delimiter=mapping.delimiter, invalid_row_handler=on_invalid),
            convert_options=pacsv.ConvertOptions(
                include_columns=sorted(set(raw_names.values()), key=names.index),
                column_types=types,
                null_values=[""],
                strings_can_be_null=True,
            ),
        )
    except (pa.ArrowInvalid, pa.ArrowNotImplementedError):
        return None
    if invalid or any(table.column(n).null_count for n in table.column_names):
        return None
    # Every physical line after the header is a record: numbering is direct.
    first = skipped + (2 if mapping.header else 1)
    n = table.num_rows
    fields: dict[str, np.ndarray] = {}
    for canon, raw in raw_names.items():
        col = table.column(raw)
        if canon == "t" and mapping.time_format == "iso8601":
            ns = pc.cast(col, pa.int64()).to_numpy()
            fields[canon] = ns.astype("datetime64[ns]")
        else:
            fields[canon] = col.to_numpy()
    return RawTable(
        raw_row=np.arange(first, first + n, dtype=np.int64),
        fields=fields,
        reason=np.full(n, None, dtype=object),
    )


def _read_delimited_lines(path: Path, mapping: Mapping, index: dict[str, int], n_fields: int) -> RawTable:
    """Line by line: exact line numbers, raw text and a reason for every record that fails."""
    iso = mapping.time_format == "iso8601"
    numeric = _numeric_names(mapping)
    rows: list[int] = []
    texts: list[str] = []
    reasons: list[str | None] = []
    values: dict[str, list[float]] = {c: [] for c in numeric}
    times: list[str | None] = []
    header_pending = mapping.header
    with path.open("r", encoding="utf-8", errors="replace", newline="") as fh:
        for number, line in enumerate(fh, start=1):
            text = line.rstrip("\r\n")
            stripped = text.strip()
            if not stripped or (mapping.comment and stripped.startswith(mapping.comment)):
                continue
            if header_pending:
                header_pending = False
                continue
            rows.append(number)
            texts.append(text)
            try:
                cells = _split(text, mapping.delimiter)
            except csv.Error as exc:
                cells = []
                why = f"does not parse ({exc})"
            else:
                why = None
            if why is None and len(cells) != n_fields:
                why = f"has {len(cells)} fields, expected {n_fields}"
            parsed: dict[str, float] = {}
            time_text: str | None = None
            if why is None:
                for canon in numeric:
                    cell = cells[index[canon]].strip()
                    try:
                        parsed[canon] = float(cell)
                    except ValueError:
                        why = f"field {canon} {cell!r} is not a number" if cell else f"field {canon} is empty"
                        break
                if iso:
                    time_text = cells[index["t"]].strip() or None
                    if time_text is None and why is None:
                        why = "field t is empty"
            reasons.append(why)
            times.append(time_text if why is None else None)
            for canon in numeric:
                values[canon].append(parsed.get(canon, np.nan) if why is None else np.nan)
    fields = {c: np.asarray(v, dtype=np.float64) for c, v in values.items()}
    if iso:
        fields["t"] = np.asarray(times, dtype=object)
    return RawTable(
        raw_row=np.asarray(rows, dtype=np.int64),
        fields=fields,
        reason=np.asarray(reasons, dtype=object),
        raw_text=np.asarray(texts, dtype=object),
    )


# ---- CCSDS space packets -------------------------------------------------------------


def read_ccsds(path: Path, mapping: Mapping) -> RawTable:
    """Fixed-length CCSDS packets, decoded by ccsdspy from the mapping's packet definition."""
    logging.getLogger("ccsdspy").setLevel(logging.WARNING)
    import ccsdspy  # imported here: it logs on import and only this reader needs it

    data = path.read_bytes()
    if not data:
        raise InputError(f"{path}: the file is empty; give a file of CCSDS packets")
    user_bits = sum(f.bit_length for f in mapping.ccsds_fields)
    if user_bits % 8:
        raise InputError(f"{path}: the packet definition has {user_bits} bits, not whole bytes; fix [[ccsds.fields]]")
    packet_bytes = 6 + user_bits // 8
    if len(data) % packet_bytes:
        raise InputError(
            f"{path}: {len(data)} bytes is not a whole number of {packet_bytes}-byte packets "
            f"({len(data) // packet_bytes} whole, {len(data) % packet_bytes} bytes left over); "
            "the file is truncated or the packet definition is wrong"
        )
    # Every packet's own length field must agree with the definition.
    raw = np.frombuffer(data, dtype=np.uint8).reshape(-1, packet_bytes)
    declared = (raw[:, 4].astype(np.int64) << 8 | raw[:, 5]) + 7
    wrong = np.nonzero(declared != packet_bytes)[0]
    if wrong.size:
        raise InputError(
            f"{path}: packet {int(wrong[0])} declares {int(declared[wrong[0]])} bytes but the definition gives "
            f"{packet_bytes}; the file holds variable-length packets or the definition is wrong"
        )
    definition = ccsdspy.FixedLength(
        [ccsdspy.PacketField(name=f.name, data_type=f.data_type, bit_length=f.bit_length, byte_order=f.byte_order)
         for f in mapping.ccsds_fields]
    )
    decoded = definition.load(io.BytesIO(data))
    n = raw.shape[0]
    fields = {canon: np.asarray(decoded[name], dtype=np.float64) for canon, name in mapping.all_columns().items()}
    return RawTable(
        raw_row=np.arange(n, dtype=np.int64),
        fields=fields,
        reason=np.full(n, None, dtype=object),
    )


# ---- Parquet / Arrow --------------------------------------------------------------------


def read_columnar(path: Path, mapping: Mapping) -> RawTable:
    """Parquet or Arrow IPC (Feather v2) with columns named by the mapping."""
    try:
        table = pq.read_table(path) if mapping.format == "parquet" else feather.read_table(path)
    except (pa.ArrowInvalid, OSError) as exc:
        raise InputError(f"{path}: cannot be read as {mapping.format} ({exc}); check [file] format") from None
    if table.num_rows == 0:
        raise InputError(f"{path}: the file has no rows; give a file with telemetry rows")
    wanted = mapping.all_columns()
    absent = [f"{canon}->{raw!r}" for canon, raw in wanted.items() if raw not in table.column_names]
    if absent:
        raise InputError(
            f"{path}: mapping names column(s) absent from the file: {', '.join(absent)}; "
            f"it has {', '.join(table.column_names)}"
        )
    n = table.num_rows
    fields: dict[str, np.ndarray] = {}
    reason = np.full(n, None, dtype=object)
    for canon, raw in wanted.items():
        col = table.column(raw)
        if canon == "t" and mapping.time_format == "iso8601":
            if pa.types.is_timestamp(col.type):
                col = pc.cast(col, pa.timestamp("ns", tz="UTC"))
                fields[canon] = pc.cast(col, pa.int64()).to_numpy(zero_copy_only=False).astype("datetime64[ns]")
                # to_numpy turns nulls into arbitrary ints: mark them
                nulls = col.is_null().to_numpy(zero_copy_only=False)
                reason[nulls & (reason == None)] = "field t is null"  # noqa: E711
            else:
                fields[canon] = np.asarray(col.to_pylist(), dtype=object)
            continue
        if not (pa.types.is_integer(col.type) or pa.types.is_floating(col.type)):
            raise InputError(f"{path}: column {raw!r} ({canon}) is {col.type}, not numeric; map a numeric column")
        nulls = col.is_null().to_numpy(zero_copy_only=False)
        values = pc.cast(col, pa.float64()).to_numpy(zero_copy_only=False)
        values = np.where(nulls, np.nan, values)
        reason[nulls & (reason == None)] = f"field {canon} is null"  # noqa: E711
        fields[canon] = values
    return RawTable(raw_row=np.arange(n, dtype=np.int64), fields=fields, reason=reason)
