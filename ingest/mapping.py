"""How a raw telemetry file maps onto the canonical columns.

A mapping is read from a small TOML file (docs/ingest-mapping.md) and may be
overridden field by field from the command line. It says what the file is
(delimited text, CCSDS packets, Parquet/Arrow), which raw column is which
canonical quantity, how time is encoded and which unit each rate is in.
"""

from __future__ import annotations

import dataclasses
import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spinsail.ingest.canonical import SOURCES
from spinsail.core.errors import InputError
from spinsail.ingest import timescales

RATE_COLUMNS = ("wx", "wy", "wz")
FORMATS = ("delimited", "ccsds", "parquet", "arrow", "ccsds-aem")
TIME_FORMATS = ("iso8601", "seconds", "counts", "index")
DELIMITERS = {",": ",", "comma": ",", "\t": "\t", "tab": "\t", "whitespace": None, "space": None}
# Conversion factors to rad/s.
RATE_UNITS = {
    "rad/s": 1.0,
    "deg/s": math.pi / 180.0,
    "rpm": 2.0 * math.pi / 60.0,
}
# A gyro rate beyond this is not physical for a spinning sail craft (IKAROS spun
# at most ~25 rpm = 2.6 rad/s before deployment); assumed, overridable.
DEFAULT_MAX_RATE_RAD_S = 10.0
CCSDS_TYPES = ("uint", "int", "float", "str", "fill")


@dataclass(frozen=True)
class CcsdsField:
    """One field of a fixed-length CCSDS packet's user data (after the primary header)."""

    name: str
    data_type: str
    bit_length: int
    byte_order: str = "big"


@dataclass(frozen=True)
class ExtraChannel:
    column: str | int
    unit: str = "1"


@dataclass(frozen=True)
class Mapping:
    """Everything ingest needs to know about one raw file."""

    format: str = "delimited"
    delimiter: str | None = ","  # None: any run of white space
    header: bool = True
    comment: str | None = None
    columns: dict[str, str | int] = field(default_factory=lambda: {"t": "t", "wx": "wx", "wy": "wy", "wz": "wz"})
    time_format: str = "seconds"
    epoch_utc: str | None = None
    counts_scale_s: float = 1.0
    counts_offset: float = 0.0
    # time_format "index": t = start_s + (data row index) * sample_period_s.
    sample_period_s: float | None = None
    start_s: float = 0.0
    units: dict[str, str] = field(default_factory=lambda: {c: "rad/s" for c in RATE_COLUMNS})
    # Raw value * scale + offset gives the value in `units` (integer counts in packets).
    scale: dict[str, float] = field(default_factory=dict)
    offset: dict[str, float] = field(default_factory=dict)
    source: str = "flight"
    spacecraft: str = "IKAROS"
    max_rate_rad_s: float = DEFAULT_MAX_RATE_RAD_S
    extra: dict[str, ExtraChannel] = field(default_factory=dict)
    ccsds_fields: tuple[CcsdsField, ...] = ()
    origin: str = "<defaults>"

    def rate_factor(self, name: str) -> float:
        return RATE_UNITS[self.units[name]]

    def replace(self, **changes: Any) -> "Mapping":
        merged = dataclasses.replace(self, **changes)
        merged.validate()
        return merged

    def validate(self) -> None:
        where = self.origin
        if self.format not in FORMATS:
            raise InputError(f"{where}: [file] format {self.format!r} is not one of {', '.join(FORMATS)}")
        needed = RATE_COLUMNS if self.time_format == "index" or self.format == "ccsds-aem" else ("t", *RATE_COLUMNS)
        missing = [c for c in needed if c not in self.columns]
        if missing:
            raise InputError(
                f"{where}: [columns] has no {', '.join(missing)}; name the raw column for each of t, wx, wy, wz"
            )
        if self.time_format not in TIME_FORMATS:
            raise InputError(f"{where}: [time] format {self.time_format!r} is not one of {', '.join(TIME_FORMATS)}")
        for name in RATE_COLUMNS:
            unit = self.units.get(name)
            if unit not in RATE_UNITS:
                raise InputError(
                    f"{where}: unknown unit {unit!r} for {name}; use one of {', '.join(RATE_UNITS)}"
                )
        if self.epoch_utc is not None:
            # Checked here, before any reader starts: a bad epoch is refused before work begins.
            try:
                timescales.parse_utc_epoch(str(self.epoch_utc))
            except ValueError:
                raise InputError(f"{where}: epoch_utc {self.epoch_utc!r} is not an ISO 8601 UTC time "
                                 "(e.g. 2010-06-09T00:00:00Z)") from None
        if self.time_format == "index":
            p = self.sample_period_s
            if p is None or not (isinstance(p, (int, float)) and math.isfinite(p) and p > 0):
                raise InputError(f"{where}: time format index needs a positive, finite sample period "
                                 "([time] period_s or --sample-period-s, in s)")
            if not (isinstance(self.start_s, (int, float)) and math.isfinite(self.start_s)):
                raise InputError(f"{where}: [time] start_s must be a finite number of seconds")
        elif self.sample_period_s is not None or self.start_s != 0.0:
            raise InputError(f"{where}: a sample period and start_s ([time] period_s, start_s, --sample-period-s, "
                             "--start-s) apply to time format index only; use --time-format index or drop them")
        if not (self.counts_scale_s > 0 and math.isfinite(self.counts_scale_s)):
            raise InputError(f"{where}: [time] scale_s must be a positive number of seconds per count")
        if not (self.max_rate_rad_s > 0):
            raise InputError(f"{where}: [dataset] max_rate_rad_s must be positive")
        if self.source not in SOURCES:
            raise InputError(f"{where}: [dataset] source {self.source!r} is not one of {', '.join(SOURCES)}")
        if self.format == "ccsds":
            if not self.ccsds_fields:
                raise InputError(f"{where}: format ccsds needs a [[ccsds.fields]] packet definition")
            names = {f.name for f in self.ccsds_fields}
            for canon, raw in self._all_columns().items():
                if raw not in names:
                    raise InputError(f"{where}: {canon} maps to {raw!r}, which the packet definition lacks")
            for f in self.ccsds_fields:
                if f.data_type not in CCSDS_TYPES:
                    raise InputError(f"{where}: ccsds field {f.name!r} has data_type {f.data_type!r}; use {CCSDS_TYPES}")
                if f.bit_length <= 0:
                    raise InputError(f"{where}: ccsds field {f.name!r} needs a positive bit_length")
        if not self.header and self.format == "delimited":
            bad = [k for k, v in self._all_columns().items() if not isinstance(v, int)]
            if bad:
                raise InputError(f"{where}: header = false, so columns {', '.join(bad)} must be 0-based integer indices")

    def _all_columns(self) -> dict[str, str | int]:
        cols = dict(self.columns)
        if self.time_format == "index":
            cols.pop("t", None)  # time comes from the row index, not from a column
        cols.update({name: ch.column for name, ch in self.extra.items()})
        return cols

    def all_columns(self) -> dict[str, str | int]:
        """Canonical name -> raw column, rates and time first, then extra channels."""
        return self._all_columns()


def _identity(value: Any) -> Any:
    return value


# (TOML table, key, Mapping field, conversion) for keys that are copied as they are.
_PLAIN_KEYS = (
    ("file", "format", "format", _identity),
    ("file", "header", "header", bool),
    ("file", "comment", "comment", lambda v: v or None),
    ("time", "format", "time_format", _identity),
    ("time", "epoch_utc", "epoch_utc", _identity),
    ("time", "scale_s", "counts_scale_s", float),
    ("time", "offset_counts", "counts_offset", float),
    ("time", "period_s", "sample_period_s", float),
    ("time", "start_s", "start_s", float),
    ("dataset", "source", "source", _identity),
    ("dataset", "spacecraft", "spacecraft", str),
    ("dataset", "max_rate_rad_s", "max_rate_rad_s", float),
)


def _table(doc: dict, key: str, where: str) -> dict:
    value = doc.get(key, {})
    if not isinstance(value, dict):
        raise InputError(f"{where}: [{key}] must be a table")
    return value


def load_mapping(path: str | Path) -> Mapping:
    """Read and validate a mapping TOML file (format: docs/ingest-mapping.md).

    Parameters
    ----------
    path : str or Path
        The mapping file.

    Returns
    -------
    Mapping
        The validated mapping; command-line options may override fields afterwards.

    Raises
    ------
    InputError
        Naming the file and the table or key when the file is missing, is not TOML, has an
        unknown table or a bad value.
    """
    path = Path(path)
    where = str(path)
    if not path.is_file():
        raise InputError(f"{where}: mapping file not found; give --mapping a TOML file (docs/ingest-mapping.md)")
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{where}: not valid TOML ({exc})") from None
    known = {"file", "columns", "time", "units", "scale", "offset", "dataset", "extra", "ccsds"}
    unknown = sorted(set(doc) - known)
    if unknown:
        raise InputError(f"{where}: unknown table(s) {', '.join(unknown)}; known: {', '.join(sorted(known))}")
    f = _table(doc, "file", where)
    t = _table(doc, "time", where)
    d = _table(doc, "dataset", where)
    table_of = {"file": f, "time": t, "dataset": d}
    kwargs: dict[str, Any] = {"origin": where}
    for table, key, name, convert in _PLAIN_KEYS:
        if key in table_of[table]:
            kwargs[name] = convert(table_of[table][key])
    if "delimiter" in f:
        if f["delimiter"] not in DELIMITERS:
            raise InputError(f"{where}: [file] delimiter {f['delimiter']!r}; use ',', '\\t' or 'whitespace'")
        kwargs["delimiter"] = DELIMITERS[f["delimiter"]]
    if "columns" in doc:
        # t defaults to a column named "t", as in the default mapping; with time format index
        # (possibly set on the command line) no time column is read at all.
        kwargs["columns"] = {"t": "t", **_table(doc, "columns", where)}
    if "units" in doc:
        units = {c: "rad/s" for c in RATE_COLUMNS}
        units.update(_table(doc, "units", where))
        kwargs["units"] = units
    for key in ("scale", "offset"):
        if key in doc:
            kwargs[key] = {k: float(v) for k, v in _table(doc, key, where).items()}
    extra = {}
    for name, spec in _table(doc, "extra", where).items():
        if not isinstance(spec, dict) or "column" not in spec:
            raise InputError(f"{where}: [extra.{name}] needs column = \"<raw column>\" (and unit)")
        extra[name] = ExtraChannel(column=spec["column"], unit=str(spec.get("unit", "1")))
    kwargs["extra"] = extra
    ccsds = _table(doc, "ccsds", where)
    if ccsds:
        fields = []
        for i, spec in enumerate(ccsds.get("fields", [])):
            try:
                fields.append(
                    CcsdsField(
                        name=str(spec["name"]),
                        data_type=str(spec["data_type"]),
                        bit_length=int(spec["bit_length"]),
                        byte_order=str(spec.get("byte_order", "big")),
                    )
                )
            except KeyError as exc:
                raise InputError(f"{where}: [[ccsds.fields]] entry {i} lacks {exc.args[0]!r}") from None
        kwargs["ccsds_fields"] = tuple(fields)
    mapping = Mapping(**kwargs)
    mapping.validate()
    return mapping
