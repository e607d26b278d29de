"""How a raw telemetry file maps onto the canonical columns.

A mapping is read from a small TOML file (docs/ingest-mapping.md) and may be
overridden field by field from the command line. It says what the file is
(delimited text, CCSDS packets, Parquet/Arrow, HDF5, NetCDF, CDF), which raw column (or variable) is which
canonical quantity, how time is encoded and which unit each rate is in.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spinsail.core.telemetry import DEFAULT_SOURCE, SOURCES
from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.core.tomltable import Table
from spinsail.core.tomlfile import read_toml
from spinsail.ingest import timescales

RATE_COLUMNS = ("wx", "wy", "wz")
FORMATS = ("delimited", "ccsds", "parquet", "arrow", "ccsds-aem", "hdf5", "netcdf", "cdf")
# Formats whose columns are variables named in the file (ingest.arrays).
ARRAY_FORMATS = ("hdf5", "netcdf", "cdf")
TIME_FORMATS = ("iso8601", "seconds", "counts", "index")
# Names the delimiter key accepts beside a literal one-character delimiter; None: any run of white space.
DELIMITERS = {"comma": ",", "tab": "\t", "space": None, "whitespace": None}
# One-character delimiters that cannot separate fields: line breaks end records, the double quote
# quotes fields, and digits, letters, '.', '+' and '-' are parts of numbers and column names.
_NOT_DELIMITERS = {"\n": "a line break", "\r": "a line break", '"': "the quote character", "\0": "a NUL byte"}


def parse_delimiter(value: object, where: str) -> str | None:
    """The field separator that ``value`` (a mapping's [file] delimiter, --delimiter) names.

    A name of :data:`DELIMITERS` or any one character that can separate fields; a literal space
    means any run of white space, as the name ``space`` does. ``where`` names the key in the error.
    """
    names = ", ".join(DELIMITERS)
    fix = f'give one character (e.g. ";" or "|") or one of the names {names}'
    if not isinstance(value, str):
        raise InputError(f"{where}: expected a string; got {value!r}; {fix}")
    if value in DELIMITERS:
        return DELIMITERS[value]
    shown = repr(value)
    if len(value) != 1:
        what = "empty" if not value else f"{len(value)} characters long"
        raise InputError(f"{where}: {shown} is {what}; {fix}")
    if value == " ":
        return None
    if value in _NOT_DELIMITERS:
        raise InputError(f"{where}: {shown} is {_NOT_DELIMITERS[value]}, which cannot separate fields; {fix}")
    if value.isalnum() or value in ".+-":
        raise InputError(f"{where}: {shown} is part of numbers or column names, so it cannot separate fields; {fix}")
    if not value.isprintable() and value != "\t":
        raise InputError(f"{where}: {shown} is a control character; {fix}")
    return value
# Conversion factors to rad/s.
RATE_UNITS = {
    "rad/s": 1.0,
    "deg/s": math.pi / 180.0,
    "rpm": 2.0 * math.pi / 60.0,
}
# A gyro rate beyond this is not physical for a spinning sail craft (IKAROS spun
# at most ~25 rpm = 2.6 rad/s before deployment); assumed, overridable.
# No packet field is longer than this [bits]; a larger bit_length is a typo.
MAX_CCSDS_BITS = 1 << 16
# Most [[ccsds.fields]] of a packet definition (docs/errors.md, input limits): a gyro packet has
# a handful; a longer list is a generated or mistaken file.
MAX_CCSDS_FIELDS = 4096
DEFAULT_MAX_RATE_RAD_S = 10.0
CCSDS_TYPES = ("uint", "int", "float", "str", "fill")
# Time format "index" ([time] period_s, start_s; --sample-period-s, --start-s). A gyro sampled
# faster than 1 MHz or slower than once in 11.6 days is not attitude telemetry of a spinning craft.
INDEX_PERIOD_MIN_S = 1e-6
INDEX_PERIOD_MAX_S = 1e6
# |start_s| of 1e10 s (317 years) holds any epoch in use (Unix, GPS, TAI, J2000, a mission's own).
INDEX_START_MAX_S = 1e10
# t = start_s + row x period_s is a float: its rounding at the start must stay below this share of
# the period, or consecutive rows get equal (duplicate) or unevenly spaced time tags.
INDEX_ROUNDING_SHARE = 1e-3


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
    source: str = DEFAULT_SOURCE
    spacecraft: str = "IKAROS"
    max_rate_rad_s: float = DEFAULT_MAX_RATE_RAD_S
    extra: dict[str, ExtraChannel] = field(default_factory=dict)
    ccsds_fields: tuple[CcsdsField, ...] = ()
    # HDF5 and NetCDF-4: follow external links, external storage and virtual datasets into the
    # files they name (checked as the raw file is: ingest.hdf5_external); refused when False.
    allow_external: bool = False
    origin: str = "<defaults>"

    def __post_init__(self) -> None:
        # Checked when made, so that a Mapping built in Python is held to what a mapping file is.
        self.validate()

    def rate_factor(self, name: str) -> float:
        return RATE_UNITS[self.units[name]]

    def replace(self, **changes: Any) -> "Mapping":
        """A copy with ``changes`` (checked as a whole: the copy is made through __post_init__)."""
        return dataclasses.replace(self, **changes)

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
                if timescales.iso_outside_range(self.epoch_utc):
                    raise InputError(f"{where}: epoch_utc {self.epoch_utc!r} is outside {timescales.RANGE_TEXT}, "
                                     "the instants a UTC timestamp holds; give the epoch of the data") from None
                raise InputError(f"{where}: epoch_utc {self.epoch_utc!r} is not an ISO 8601 UTC time "
                                 "(e.g. 2010-06-09T00:00:00Z)") from None
        if self.time_format == "index":
            self._check_index_time()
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
        if self.allow_external is not False and (self.allow_external is not True
                                                 or self.format not in ("hdf5", "netcdf")):
            raise InputError(f"{where}: [file] allow_external applies to formats hdf5 and netcdf only (as true or "
                             f"false); drop it for format {self.format}")
        self._check_delimiter()
        self._check_distinct()
        if self.format in ARRAY_FORMATS:
            bad = [k for k, v in self._all_columns().items() if not isinstance(v, str)]
            if bad:
                raise InputError(f"{where}: format {self.format} names its variables: columns {', '.join(bad)} "
                                 "must be variable names (strings), not field indices")
        if not self.header and self.format == "delimited":
            bad = [k for k, v in self._all_columns().items() if not isinstance(v, int)]
            if bad:
                raise InputError(f"{where}: header = false, so columns {', '.join(bad)} must be 0-based integer indices")

    def _check_index_time(self) -> None:
        """Refuse an index time (t = start_s + row x period_s) outside its physical range or unresolvable."""
        where, p, start = self.origin, self.sample_period_s, self.start_s
        period_range = f"{INDEX_PERIOD_MIN_S:g} s <= period <= {INDEX_PERIOD_MAX_S:g} s"
        if isinstance(p, bool) or not isinstance(p, (int, float)) or not math.isfinite(p) or p <= 0:
            raise InputError(f"{where}: time format index needs a positive, finite sample period "
                             f"([time] period_s or --sample-period-s, in s; {period_range})")
        if not INDEX_PERIOD_MIN_S <= p <= INDEX_PERIOD_MAX_S:
            raise InputError(f"{where}: [time] period_s (--sample-period-s) = {p:g} s is outside {period_range}; "
                             "give the gyro's sample period in s")
        if isinstance(start, bool) or not isinstance(start, (int, float)) or not math.isfinite(start):
            raise InputError(f"{where}: [time] start_s must be a finite number of seconds")
        if abs(start) > INDEX_START_MAX_S:
            raise InputError(f"{where}: [time] start_s (--start-s) = {start:g} s is beyond +-{INDEX_START_MAX_S:g} s "
                             "(317 years); give the first row's time in s since the epoch")
        if math.ulp(abs(start)) > INDEX_ROUNDING_SHARE * p:
            raise InputError(f"{where}: [time] start_s (--start-s) = {start:g} s is too large for period_s = {p:g} s: "
                             f"a float rounds t there by {math.ulp(abs(start)):.2g} s, more than "
                             f"{INDEX_ROUNDING_SHARE:g} of a period; count from a later epoch (epoch_utc) "
                             "so that start_s is smaller")

    def _check_delimiter(self) -> None:
        """A delimiter that can separate this mapping's fields (a Mapping built in Python included)."""
        where = f"{self.origin}: [file] delimiter"
        if self.delimiter is None or self.format != "delimited":
            return
        if self.delimiter == " ":
            raise InputError(f"{where}: ' ' here is one space exactly; give None for any run of white space, "
                             "as the names space and whitespace do")
        if parse_delimiter(self.delimiter, where) != self.delimiter:  # a name: the character itself is meant
            raise InputError(f"{where}: {self.delimiter!r} is a name; a Mapping holds the character itself "
                             f"({parse_delimiter(self.delimiter, where)!r})")
        if self.comment and self.comment.startswith(self.delimiter):
            raise InputError(f"{where}: {self.delimiter!r} also starts the comment marker {self.comment!r}, so "
                             "lines would be taken for comments; choose another delimiter or comment")
        if self.delimiter == ":" and self.time_format == "iso8601":
            raise InputError(f"{where}: ':' also separates the hours, minutes and seconds of ISO 8601 time tags; "
                             "choose another delimiter")

    def _check_distinct(self) -> None:
        seen: dict = {}
        for canon, raw in self._all_columns().items():
            if raw in seen:
                raise InputError(f"{self.origin}: {canon} and {seen[raw]} both map to raw column {raw!r}; "
                                 f"map each canonical column to its own raw column")
            seen[raw] = canon
        zero = [k for k, v in self.scale.items() if v == 0 or not math.isfinite(v)]
        if zero:
            raise InputError(f"{self.origin}: [scale] {zero[0]} = {self.scale[zero[0]]!r}: give a finite, "
                             f"nonzero factor (0 erases the channel)")

    def _all_columns(self) -> dict[str, str | int]:
        cols = dict(self.columns)
        if self.time_format == "index":
            cols.pop("t", None)  # time comes from the row index, not from a column
        cols.update({name: ch.column for name, ch in self.extra.items()})
        return cols

    def all_columns(self) -> dict[str, str | int]:
        """Canonical name -> raw column, rates and time first, then extra channels."""
        return self._all_columns()


def _column(t: Table, name: str) -> str | int:
    """A raw column: a name (string) or a 0-based field index (integer >= 0)."""
    value = t.raw(name)
    if isinstance(value, bool) or not isinstance(value, (str, int)):
        raise t.fail(name, f"expected a raw column name (string) or a 0-based index (integer); got {value!r}")
    if isinstance(value, int) and value < 0:
        raise t.fail(name, f"a column index is 0-based and >= 0; got {value}")
    if isinstance(value, str) and not value:
        raise t.fail(name, "the raw column name is empty")
    return value


MAPPING_TABLES = ("file", "columns", "time", "units", "scale", "offset", "dataset", "extra", "ccsds")


def load_mapping(path: str | Path) -> Mapping:
    """Read and validate a mapping TOML file: every key known, every value of its type, never coerced.

    Parameters
    ----------
    path : str or pathlib.Path
        The mapping (docs/ingest-mapping.md): the raw file's format, which raw column is which
        canonical quantity, how time is written, the raw units.

    Returns
    -------
    Mapping
        The checked mapping (frozen), for :func:`ingest_file`; ``units`` are the raw columns'
        units, converted to rad/s on ingest.

    Raises
    ------
    spinsail.InputError
        An unknown key (with the nearest known one), a value of the wrong type or range.

    Examples
    --------
    >>> import spinsail
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> mapping.format, mapping.columns["wx"], mapping.units["wx"], mapping.source
    ('delimited', 'gyro_x', 'deg/s', 'surrogate')
    """
    path = arguments.path("path", path)
    where = str(path)
    if not path.exists() and not path.is_symlink():
        raise InputError(f"{where}: mapping file not found; give --mapping a TOML file (docs/ingest-mapping.md)")
    top = Table(read_toml(path, "mapping"), "", where)
    kwargs: dict[str, Any] = {"origin": where}

    f = top.table("file", {})
    if f.has("format"):
        kwargs["format"] = f.string("format", choices=FORMATS)
    if f.has("delimiter"):
        kwargs["delimiter"] = parse_delimiter(f.raw("delimiter"), f"{where}: {f.key('delimiter')}")
    if f.has("header"):
        kwargs["header"] = f.boolean("header")
    if f.has("comment"):
        kwargs["comment"] = f.string("comment") or None
    if f.has("allow_external"):
        kwargs["allow_external"] = f.boolean("allow_external")
    f.done()

    if top.has("columns"):
        c = top.table("columns")
        # t defaults to a column named "t", as in the default mapping; with time format index
        # (possibly set on the command line) no time column is read at all.
        kwargs["columns"] = {"t": "t", **{name: _column(c, name) for name in ("t", *RATE_COLUMNS) if c.has(name)}}
        c.done()

    t = top.table("time", {})
    if t.has("format"):
        kwargs["time_format"] = t.string("format", choices=TIME_FORMATS)
    if t.has("epoch_utc"):
        kwargs["epoch_utc"] = t.string("epoch_utc", nonempty=True)
    if t.has("scale_s"):
        kwargs["counts_scale_s"] = t.number("scale_s", positive=True)
    if t.has("offset_counts"):
        kwargs["counts_offset"] = t.number("offset_counts")
    if t.has("period_s"):
        kwargs["sample_period_s"] = t.number("period_s", positive=True)
    if t.has("start_s"):
        kwargs["start_s"] = t.number("start_s")
    t.done()

    if top.has("units"):
        u = top.table("units")
        units = {c: "rad/s" for c in RATE_COLUMNS}
        units.update({name: u.string(name, choices=RATE_UNITS) for name in RATE_COLUMNS if u.has(name)})
        u.done()
        kwargs["units"] = units

    d = top.table("dataset", {})
    if d.has("source"):
        kwargs["source"] = d.string("source", choices=SOURCES)
    if d.has("spacecraft"):
        kwargs["spacecraft"] = d.string("spacecraft", nonempty=True)
    if d.has("max_rate_rad_s"):
        kwargs["max_rate_rad_s"] = d.number("max_rate_rad_s", positive=True)
    d.done()

    extra = {}
    e = top.table("extra", {})
    for name in e.names():
        spec = e.table(name)
        extra[name] = ExtraChannel(column=_column(spec, "column"), unit=spec.string("unit", "1"))
        spec.done()
    kwargs["extra"] = extra
    scalable = ("t", *RATE_COLUMNS, *extra)
    for key, nonzero in (("scale", True), ("offset", False)):
        if top.has(key):
            table = top.table(key)
            kwargs[key] = {name: table.number(name, nonzero=nonzero) for name in scalable if table.has(name)}
            table.done()

    if top.has("ccsds"):
        cc = top.table("ccsds")
        fields = []
        for spec in cc.tables("fields", maximum=MAX_CCSDS_FIELDS):
            fields.append(CcsdsField(
                name=spec.string("name", nonempty=True),
                data_type=spec.string("data_type", choices=CCSDS_TYPES),
                bit_length=spec.integer("bit_length", minimum=1, maximum=MAX_CCSDS_BITS),
                byte_order=spec.string("byte_order", "big", choices=("big", "little")),
            ))
            spec.done()
        cc.done()
        kwargs["ccsds_fields"] = tuple(fields)
    top.done(MAPPING_TABLES)
    return Mapping(**kwargs)
