"""Readers: raw files (delimited text, CCSDS packets, CCSDS AEM, Parquet/Arrow) to a RawTable.

A reader does not judge values: it returns every data record of the file with
its raw row number, the mapped fields as numbers (NaN where a field did not
parse) or, for ISO time tags, as strings, and for each record the reason it
could not be parsed (None when it could). Cleaning happens in `ingest.clean`.

Raw row numbers: 1-based physical line numbers for delimited text and AEM KVN
(whatever blank, comment or header lines come before), 1-based attitude-state
numbers for AEM XML, 0-based packet indices for CCSDS, 0-based row indices for
Parquet/Arrow. Every record's raw text can be had (`RawTable.texts`): the line
as it stands in a text file, an AEM XML state's element, the packet's bytes in
hex, a Parquet row as JSON.

Text files are checked before they are parsed (`scan_text`): UTF-8 with or
without a byte-order mark, no NUL bytes, no line longer than MAX_LINE_BYTES.
Lines end in LF, CR LF or (old Mac files) a lone CR, as Python's universal newlines
read them; a file whose first block has CRs and no LF is taken to end its lines in CR.
"""

from __future__ import annotations

import codecs
import csv
import hashlib
import io
import json
import logging
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.csv as pacsv
import pyarrow.feather as feather
import pyarrow.parquet as pq

from spinsail.core.errors import InputError
from spinsail.ingest import timescales
from spinsail.ingest.mapping import Mapping

# The longest line a text reader accepts [bytes]: a gyro record is some tens of bytes, so a
# longer line is not telemetry (a binary file, a file with no line breaks) and is refused
# before it is held in memory.
MAX_LINE_BYTES = 1 << 16
_SCAN_BLOCK = 1 << 20
_BOMS = (
    (codecs.BOM_UTF32_LE, "UTF-32 (little-endian)"),
    (codecs.BOM_UTF32_BE, "UTF-32 (big-endian)"),
    (codecs.BOM_UTF16_LE, "UTF-16 (little-endian)"),
    (codecs.BOM_UTF16_BE, "UTF-16 (big-endian)"),
)
TEXT_ENCODING = "utf-8-sig"  # UTF-8; a leading byte-order mark is dropped


@dataclass
class RawTable:
    """Every data record of a raw file, before cleaning."""

    raw_row: np.ndarray  # int64, one per record
    fields: dict[str, np.ndarray]  # canonical name -> float64 (NaN if unparsed) or object (ISO strings)
    reason: np.ndarray  # object: None, or why the record did not parse
    raw_text: np.ndarray | None = None  # object: the record as it stood in the file, when held
    text_of: Callable[[np.ndarray], list[str]] | None = None  # raw text of records by index, when not held
    sha256: str | None = None  # of the whole file, when the reader read it all
    epoch_utc: str | None = None  # set by readers whose format carries its own time scale (AEM)
    metadata: dict | None = None  # format metadata for the canonical file (AEM segments)
    time_format: str | None = None  # set by readers whose file fixes how t is written (CDF epochs, CF units)

    def __len__(self) -> int:
        return int(self.raw_row.size)

    def texts(self, idx: np.ndarray) -> list[str | None]:
        """The raw text of the records at positions ``idx``."""
        idx = np.asarray(idx, dtype=np.int64)
        if self.raw_text is not None:
            return self.raw_text[idx].tolist()
        if self.text_of is not None and idx.size:
            return self.text_of(idx)
        return [None] * idx.size


# ---- text files: encoding, NUL bytes, line length ------------------------------------


LF, CR = 10, 13


def _line_of(newlines_before: int, block: bytes, at: int, line_break: int = LF) -> int:
    return newlines_before + block.count(bytes([line_break]), 0, at) + 1


def line_break_of(first_block: bytes) -> int:
    """The byte that ends a text file's lines: LF (also for CR LF), or CR in a CR-only (old Mac) file."""
    return CR if b"\r" in first_block and b"\n" not in first_block else LF


@dataclass(frozen=True)
class TextScan:
    sha256: str
    blank_lines: int  # lines that are empty (or a lone carriage return)


def scan_text(path: Path, what: str = "text") -> TextScan:
    """Check that ``path`` is UTF-8 text a reader can take, streaming; return its SHA-256 and blank lines.

    Refused, naming the encoding, line or offset: a UTF-16 or UTF-32 byte-order mark,
    NUL bytes (UTF-16 without a mark, binary data, a sparse file: found in the first
    block, without reading on), bytes that are not UTF-8, and a line longer than
    MAX_LINE_BYTES. Memory stays at one block whatever the file's size. Lines end as
    :func:`line_break_of` the first block says.
    """
    digest = hashlib.sha256()
    decoder = codecs.getincrementaldecoder("utf-8")("strict")
    newlines = 0  # line breaks before the current block
    blank = 0
    line_start = 0  # file offset of the current line's first byte
    offset = 0  # file offset of the current block
    line_break = LF
    with path.open("rb") as fh:
        while True:
            block = fh.read(_SCAN_BLOCK)
            if not block:
                break
            if offset == 0:
                line_break = line_break_of(block)
                for bom, name in _BOMS:
                    if block.startswith(bom):
                        raise InputError(f"{path}: the file is {name} text; spinsail reads UTF-8 "
                                         f"(with or without a byte-order mark): convert it, e.g. iconv -f {name.split()[0]} -t UTF-8")
            nul = block.find(b"\0")
            if nul >= 0:
                if offset == 0 and nul < 2 and block[:64].count(b"\0") >= 16:
                    odd = block[1:64:2].count(b"\0") > block[0:64:2].count(b"\0")
                    kind = "UTF-16 (little-endian)" if odd else "UTF-16 (big-endian)"
                    raise InputError(f"{path}: looks like {kind} text without a byte-order mark (NUL bytes); "
                                     "spinsail reads UTF-8: convert the file")
                raise InputError(f"{path}: NUL byte at offset {offset + nul} (line "
                                 f"{_line_of(newlines, block, nul, line_break)}): binary data, not {what}; "
                                 "check the file and its [file] format")
            try:
                decoder.decode(block, final=False)
            except UnicodeDecodeError as exc:
                line = _line_of(newlines, block, exc.start, line_break)
                raise InputError(f"{path}: byte 0x{block[exc.start]:02x} on line {line} is not UTF-8 (the file may be "
                                 "Latin-1 or Windows-1252); save it as UTF-8") from None
            breaks = np.flatnonzero(np.frombuffer(block, dtype=np.uint8) == line_break)
            if breaks.size:
                starts = np.r_[line_start, offset + breaks[:-1] + 1]
                lengths = offset + breaks - starts
                longest = int(np.argmax(lengths))
                if lengths[longest] > MAX_LINE_BYTES:
                    raise InputError(f"{path}: line {newlines + longest + 1} is {int(lengths[longest])} bytes long, "
                                     f"more than the {MAX_LINE_BYTES} a {what} record may have; is it the right file?")
                crlf = (np.frombuffer(block, dtype=np.uint8)[np.maximum(breaks - 1, 0)] == CR) & (line_break == LF)
                blank += int(np.count_nonzero((lengths == 0) | ((lengths == 1) & crlf & (breaks > 0))))
                line_start = offset + int(breaks[-1]) + 1
            newlines += int(breaks.size)
            offset += len(block)
            if offset - line_start > MAX_LINE_BYTES:
                raise InputError(f"{path}: line {newlines + 1} is more than {MAX_LINE_BYTES} bytes long "
                                 f"(no line break); is it the right file?")
            digest.update(block)
    try:
        decoder.decode(b"", final=True)
    except UnicodeDecodeError:
        raise InputError(f"{path}: the file ends inside a UTF-8 character (truncated?); save it as UTF-8") from None
    return TextScan(digest.hexdigest(), blank)


def lines_at(path: Path, numbers: np.ndarray) -> list[str]:
    """The text of the 1-based lines ``numbers`` (any order), reading the file once."""
    wanted = {int(n) for n in numbers}
    found: dict[int, str] = {}
    with path.open("r", encoding=TEXT_ENCODING, newline="") as fh:
        for number, line in enumerate(fh, start=1):
            if number in wanted:
                found[number] = line.rstrip("\r\n")
                if len(found) == len(wanted):
                    break
    return [found.get(int(n)) for n in numbers]


# ---- delimited text ---------------------------------------------------------------


def _split(line: str, delimiter: str | None) -> list[str]:
    if delimiter is None:
        return line.split()
    return next(csv.reader([line], delimiter=delimiter))


def _leading_lines(path: Path, comment: str | None) -> tuple[int, str | None, int]:
    """(comment lines before the first record or header, that first line, its 1-based line number)."""
    skipped = 0
    with path.open("r", encoding=TEXT_ENCODING, newline="") as fh:
        for number, line in enumerate(fh, start=1):
            stripped = line.strip()
            if not stripped or (comment and stripped.startswith(comment)):
                skipped += 1
                continue
            return skipped, line.rstrip("\r\n"), number
    return skipped, None, 0


def _shown(names: list[str]) -> str:
    """Header names for a one-line message: any name with control or separator characters escaped."""
    return ", ".join(n if n.isprintable() else repr(n)[1:-1] for n in names)


def _resolve_columns(path: Path, mapping: Mapping, first_line: str) -> tuple[list[str], dict[str, int]]:
    """Header names (or generated ones) and canonical name -> field index."""
    cells = _split(first_line, mapping.delimiter)
    wanted = mapping.all_columns()
    if mapping.header:
        names = [c.strip() for c in cells]
        if "t" in wanted and wanted["t"] not in names:
            raise InputError(
                f"{path}: no time column {wanted['t']!r} in the header ({_shown(names)}); "
                "name it with --col t=NAME or [columns] t in the mapping"
            )
        absent = [f"{canon}->{raw!r}" for canon, raw in wanted.items() if raw not in names]
        if absent:
            raise InputError(
                f"{path}: mapping names column(s) absent from the header: {', '.join(absent)}; "
                f"the header has {_shown(names)}"
            )
        twice = sorted({raw for raw in wanted.values() if names.count(raw) > 1})
        if twice:
            raise InputError(f"{path}: the header names column(s) {', '.join(map(repr, twice))} more than once, "
                             "so which one is meant is unknown; rename them in the file or map by index "
                             "with header = false")
        return names, {canon: names.index(raw) for canon, raw in wanted.items()}
    names = [f"f{i}" for i in range(len(cells))]
    absent = [f"{canon}->{raw}" for canon, raw in wanted.items() if not 0 <= raw < len(cells)]
    if absent:
        raise InputError(
            f"{path}: mapping names field index(es) {', '.join(absent)} but line 1 has {len(cells)} fields"
        )
    return names, {canon: raw for canon, raw in wanted.items()}


def read_delimited(path: Path, mapping: Mapping) -> RawTable:
    scan = scan_text(path, "telemetry")
    skipped, first_line, first_number = _leading_lines(path, mapping.comment)
    if first_line is None:
        raise InputError(f"{path}: the file is empty (no header, no data rows); give a file with telemetry rows")
    names, index = _resolve_columns(path, mapping, first_line)
    table = None
    # Blank lines after the leading ones send the file to the row-level parser, which numbers
    # lines exactly and holds only real records (Arrow would hold a null row per blank line).
    # Arrow's parser takes a one-byte delimiter; a non-ASCII one (a UTF-8 sequence) goes row by row.
    if mapping.delimiter is not None and len(mapping.delimiter.encode()) == 1 and scan.blank_lines <= skipped:
        table = _read_delimited_arrow(path, mapping, names, index, skipped)
    if table is None:
        table = _read_delimited_lines(path, mapping, index, len(names))
    table.sha256 = scan.sha256
    return table


def _numeric_names(mapping: Mapping) -> list[str]:
    names = list(mapping.all_columns())
    if mapping.time_format == "iso8601" and "t" in names:
        names.remove("t")
    return names


def _read_delimited_arrow(
    path: Path, mapping: Mapping, names: list[str], index: dict[str, int], skipped: int
) -> RawTable | None:
    """pyarrow's multithreaded parser for a clean file; None when anything needs row-level care."""
    def on_invalid(row: object) -> str:
        return "error"  # any odd row: stop here, the row-level parser takes the file

    raw_names = {canon: names[i] for canon, i in index.items()}
    types = {raw_names[c]: pa.float64() for c in _numeric_names(mapping)}
    if mapping.time_format == "iso8601":
        # 23:59:60 does not convert: a file with a leap second takes the row-level path.
        types[raw_names["t"]] = pa.timestamp("ns", tz="UTC")
    try:
        table = pacsv.read_csv(
            path,
            read_options=pacsv.ReadOptions(
                skip_rows=skipped + (1 if mapping.header else 0),
                column_names=names,
                block_size=1 << 24,
            ),
            # Blank lines are kept (as null rows) so that no line goes uncounted: they send
            # the file to the row-level parser, which numbers lines exactly.
            parse_options=pacsv.ParseOptions(delimiter=mapping.delimiter, invalid_row_handler=on_invalid,
                                             ignore_empty_lines=False),
            convert_options=pacsv.ConvertOptions(
                include_columns=sorted(set(raw_names.values()), key=names.index),
                column_types=types,
                null_values=[""],
                strings_can_be_null=True,
            ),
        )
    except pa.ArrowException:  # anything Arrow cannot take: the row-level parser judges each line
        return None
    if any(table.column(n).null_count for n in table.column_names):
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
    raw_row = np.arange(first, first + n, dtype=np.int64)
    return RawTable(
        raw_row=raw_row,
        fields=fields,
        reason=np.full(n, None, dtype=object),
        text_of=lambda idx: lines_at(path, raw_row[idx]),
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
    with path.open("r", encoding=TEXT_ENCODING, newline="") as fh:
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


def _import_ccsdspy():
    """ccsdspy, imported with its INFO line on import silenced (stderr carries our one line only)."""
    previous = logging.root.manager.disable
    logging.disable(logging.INFO)
    try:
        import ccsdspy
    finally:
        logging.disable(previous)
    logging.getLogger("ccsdspy").setLevel(logging.WARNING)
    return ccsdspy


def read_ccsds(path: Path, mapping: Mapping) -> RawTable:
    """Fixed-length CCSDS packets, decoded by ccsdspy from the mapping's packet definition."""
    data = path.read_bytes()
    if not data:
        raise InputError(f"{path}: the file is empty; give a file of CCSDS packets")
    for f in mapping.ccsds_fields:
        if f.data_type == "float" and f.bit_length not in (32, 64):
            raise InputError(f"{path}: ccsds field {f.name!r} is a {f.bit_length}-bit float; packets are decoded "
                             "as IEEE 754 single (32) or double (64) only: fix [[ccsds.fields]]")
        if f.data_type in ("int", "uint") and f.bit_length > 64:
            raise InputError(f"{path}: ccsds field {f.name!r} has {f.bit_length} bits; integers of at most 64 "
                             "bits are decoded: fix [[ccsds.fields]]")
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
    ccsdspy = _import_ccsdspy()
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
        text_of=lambda idx: [raw[i].tobytes().hex() for i in idx],
        sha256=hashlib.sha256(data).hexdigest(),
    )


# ---- Parquet / Arrow --------------------------------------------------------------------


_NS_PER_UNIT = {"s": 10**9, "ms": 10**6, "us": 10**3, "ns": 1}


def _timestamps_ns(path: Path, raw: str, col: pa.ChunkedArray) -> pa.ChunkedArray:
    """A timestamp column as UTC nanoseconds; a row beyond what nanoseconds hold is refused, naming it."""
    counts = pc.cast(col, pa.int64()).to_numpy(zero_copy_only=False).astype(np.float64)
    ns = counts * _NS_PER_UNIT[col.type.unit]
    outside = timescales.outside_range(ns) & ~col.is_null().to_numpy(zero_copy_only=False)
    if outside.any():
        i = int(np.flatnonzero(outside)[0])
        raise InputError(f"{path}: row {i}, column {raw!r} (t): {int(counts[i])} {col.type.unit} since 1970 is "
                         f"outside {timescales.RANGE_TEXT}, the instants a UTC timestamp holds "
                         f"({int(outside.sum())} row(s) in all); check the column")
    return pc.cast(col, pa.timestamp("ns", tz="UTC"))


def read_columnar(path: Path, mapping: Mapping) -> RawTable:
    """Parquet or Arrow IPC (Feather v2) with columns named by the mapping."""
    try:
        table = pq.read_table(path) if mapping.format == "parquet" else feather.read_table(path)
        table.column_names  # noqa: B018 - names that are not UTF-8 fail here, not later
    except (pa.ArrowException, OSError, UnicodeDecodeError) as exc:
        detail = " ".join(str(exc).split())[:200]
        raise InputError(f"{path}: cannot be read as {mapping.format} ({detail}); check [file] format") from None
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
                col = _timestamps_ns(path, raw, col)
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
    raw_names = list(dict.fromkeys(wanted.values()))

    def text_of(idx: np.ndarray) -> list[str]:
        rows = table.select(raw_names).take(pa.array(idx, type=pa.int64())).to_pylist()
        return [json.dumps(r, default=str, allow_nan=True) for r in rows]

    return RawTable(raw_row=np.arange(n, dtype=np.int64), fields=fields, reason=reason, text_of=text_of)
