"""Array formats (HDF5, NetCDF, CDF) to a RawTable: one variable per canonical column.

The mapping's ``[columns]`` name a variable for each of t, wx, wy, wz (an HDF5 dataset path,
a NetCDF variable, a CDF zVariable or rVariable); ``NAME[k]`` takes component k of a
two-dimensional variable (records x components, as a CDF vector is stored). Every mapped
variable must be one-dimensional after that, numeric (or text for ISO 8601 time), and of one
length: the records. Only the mapped variables are read, never the whole file, and their
sizes are checked from their shapes before a value is read (:data:`MAX_ARRAY_RECORDS`).

What the file says of its variables is used, and checked against the mapping:

- a fill value (``_FillValue``, ``missing_value``, ISTP's ``FILLVAL``) marks a record whose
  field is missing: it gets a reason and is quarantined, as an unparsable text field is;
- CF packing (``scale_factor``, ``add_offset``) is undone before the mapping's own
  ``[scale]`` and ``[offset]`` apply;
- a rate's ``units`` (``UNITS``) must be the unit the mapping gives it, unless the mapping
  scales that column (then the file holds counts and the mapping says what they are);
- a time's ``units`` of the form ``UNIT since EPOCH`` (CF) places every record in UTC; a CDF
  epoch variable (``CDF_EPOCH``, ``CDF_EPOCH16``, ``CDF_TIME_TT2000``) does so by its type.
  Such a file sets the time format itself: the reader says so in ``RawTable.time_format``.

Raw row numbers are 0-based record indices; a record's raw text is its mapped variables'
stored values as JSON, as for Parquet. Each format's library is an optional extra
(:data:`EXTRAS`); NetCDF classic files are read by scipy, which spinsail's core has.
"""

from __future__ import annotations

import importlib
import json
import re
import warnings
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core.arguments import MAX_SAMPLES
from spinsail.core.errors import InputError
from spinsail.core.inputs import INPUT_LIMITS_BYTES, input_file
from spinsail.ingest import timescales
from spinsail.ingest.mapping import RATE_COLUMNS, RATE_UNITS, Mapping
from spinsail.ingest.readers import RawTable

# format -> (the package that reads it, the extra that installs it)
EXTRAS = {"hdf5": ("h5py", "hdf5"), "netcdf": ("h5netcdf", "netcdf"), "cdf": ("cdflib", "cdf")}
# Most records read from one file: the mapped variables are held whole in memory (a few copies
# while cleaning), and a compressed variable's size is known from its shape only. 2**27 records
# are 15 days at 100 Hz or 4 years at 1 Hz; a longer record is split into several files.
MAX_ARRAY_RECORDS = MAX_SAMPLES  # the API's limit on one array (spinsail.core.arguments)
_COMPONENT = re.compile(r"^(.*)\[(\d+)\]$")
_KIND = {"hdf5": "HDF5", "netcdf": "NetCDF", "cdf": "CDF"}
# Units of a time variable, in seconds; CF and UDUNITS spellings.
_TIME_UNITS_S = {
    **dict.fromkeys(("s", "sec", "secs", "second", "seconds"), 1.0),
    **dict.fromkeys(("ms", "msec", "msecs", "millisecond", "milliseconds"), 1e-3),
    **dict.fromkeys(("us", "usec", "usecs", "microsecond", "microseconds"), 1e-6),
    **dict.fromkeys(("ns", "nanosecond", "nanoseconds"), 1e-9),
    **dict.fromkeys(("min", "mins", "minute", "minutes"), 60.0),
    **dict.fromkeys(("h", "hr", "hrs", "hour", "hours"), 3600.0),
    **dict.fromkeys(("d", "day", "days"), 86400.0),
}
# CF calendars in which "since" counts real UTC days; a model calendar (noleap, 360_day) is not telemetry.
_CF_CALENDARS = ("standard", "gregorian", "proleptic_gregorian", "utc")
_SINCE = re.compile(r"^\s*(\w+)\s+since\s+(.+?)\s*$", re.IGNORECASE)
# CDF data types of epoch variables
CDF_EPOCH, CDF_EPOCH16, CDF_TIME_TT2000 = 31, 32, 33
_CDF_EPOCH_NAMES = {CDF_EPOCH: "CDF_EPOCH", CDF_EPOCH16: "CDF_EPOCH16", CDF_TIME_TT2000: "CDF_TIME_TT2000"}


def extra_hint(fmt: str) -> str:
    return f"pip install 'spinsail[{EXTRAS[fmt][1]}]'"


def _import(fmt: str, path: Path):
    package = EXTRAS[fmt][0]
    try:
        return importlib.import_module(package)
    except ImportError:
        raise InputError(f"{path}: format {fmt} needs the optional package {package}, which is not installed: "
                         f"{extra_hint(fmt)}") from None


def rate_unit_of(text: str) -> str | None:
    """The RATE_UNITS key a unit attribute spells (``rad s-1``, ``degrees/second``, ``rev/min``), or None."""
    s = " ".join(str(text).strip().lower().split())
    s = s.replace("°", "deg").replace("radians", "rad").replace("radian", "rad")
    s = re.sub(r"\bdegrees?\b", "deg", s)
    s = re.sub(r"\s*(/|\bper\b)\s*(sec|second|s)\b", "/s", s)
    s = re.sub(r"[ .*·]?s(\^|\*\*)?-1$", "/s", s)
    s = s.replace("rev/min", "rpm").replace("r/min", "rpm").replace("/minute", "/min")
    return s if s in RATE_UNITS else None


@dataclass
class Variable:
    """One mapped variable as the file stores it, before anything of the mapping applies."""

    name: str  # as the mapping names it (NAME or NAME[k])
    shape: tuple[int, ...]
    dtype: np.dtype
    attrs: dict[str, object]  # attribute names in lower case, text decoded
    read: Callable[[], np.ndarray]
    cdf_type: int | None = None  # CDF data type (epoch types are times)


def _text(value: object) -> object:
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.dtype.kind == "S":
        return b"".join(value.ravel().tolist()).decode("utf-8", "replace")
    if isinstance(value, np.ndarray) and value.size == 1:
        return value.ravel()[0].item() if value.dtype.kind in "iuf" else value.ravel()[0]
    return value


def _attrs(items) -> dict[str, object]:
    return {str(k).lower(): _text(v) for k, v in items}


# ---- the formats: each gives a lookup of variables by name and the names it holds ---------------


@contextmanager
def _hdf5(path: Path) -> Iterator[tuple[Callable[[str], Variable | None], Callable[[], list[str]]]]:
    h5py = _import("hdf5", path)
    with _open_file(h5py, path, "HDF5") as f:
        def lookup(name: str) -> Variable | None:
            try:
                ds = f.get(name)
            except (KeyError, ValueError, OSError):
                return None
            if not isinstance(ds, h5py.Dataset):
                return None
            text = h5py.check_string_dtype(ds.dtype) is not None
            read = (lambda: ds.asstr()[()]) if text else (lambda: ds[()])
            return Variable(name, tuple(ds.shape), np.dtype("O") if text else ds.dtype, _attrs(ds.attrs.items()), read)

        def names() -> list[str]:
            found: list[str] = []
            f.visititems(lambda n, obj: found.append(n) if isinstance(obj, h5py.Dataset) else None)
            return found

        yield lookup, names


@contextmanager
def _netcdf(path: Path) -> Iterator[tuple[Callable[[str], Variable | None], Callable[[], list[str]]]]:
    with path.open("rb") as fh:
        magic = fh.read(8)
    if magic[:4] in (b"CDF\x01", b"CDF\x02"):
        with _netcdf_classic(path) as found:
            yield found
    elif magic[:4] == b"CDF\x05":
        raise InputError(f"{path}: a NetCDF-3 file in the 64-bit data format (CDF-5), which spinsail does not "
                         "read; convert it to NetCDF-4 (nccopy -k nc4 IN OUT)")
    elif magic == b"\x89HDF\r\n\x1a\n":
        with _netcdf4(path) as found:
            yield found
    else:
        raise InputError(f"{path}: not a NetCDF file (it begins with neither CDF nor the HDF5 signature); "
                         "check [file] format")


@contextmanager
def _netcdf_classic(path: Path):
    from scipy.io import netcdf_file

    try:  # mapped, not read: only the mapped variables are copied out
        f = netcdf_file(path, "r", mmap=True, maskandscale=False)
    except (OSError, ValueError, TypeError, IndexError) as exc:
        raise InputError(f"{path}: cannot be read as NetCDF classic ({_detail(exc)}); check the file") from None
    try:
        def lookup(name: str) -> Variable | None:
            var = f.variables.get(name)
            if var is None:
                return None
            data = var.data
            if data.dtype.kind == "S" and data.ndim == 2:  # a char array: one text per record
                def read():
                    return np.array([b"".join(row).decode("utf-8", "replace").rstrip("\0 ") for row in data.tolist()],
                                    dtype=object)
                return Variable(name, data.shape[:1], np.dtype("O"), _attrs(var._attributes.items()), read)
            return Variable(name, tuple(data.shape), data.dtype, _attrs(var._attributes.items()),
                            lambda: np.array(data))

        yield lookup, lambda: list(f.variables)
    finally:
        with warnings.catch_warnings():  # the variables still map the file; what was read is copied
            warnings.simplefilter("ignore", RuntimeWarning)
            f.close()


@contextmanager
def _netcdf4(path: Path):
    with _open_file(_import("netcdf", path), path, "NetCDF-4") as f:
        def lookup(name: str) -> Variable | None:
            group, *rest = f, *name.strip("/").split("/")
            for part in rest[:-1]:
                group = group.groups.get(part)
                if group is None:
                    return None
            var = group.variables.get(rest[-1]) if rest else None
            if var is None:
                return None
            text = var.dtype == str or np.dtype(var.dtype).kind in "OSU"
            read = (lambda: np.asarray(var[...], dtype=object)) if text else (lambda: np.asarray(var[...]))
            return Variable(name, tuple(var.shape), np.dtype("O") if text else np.dtype(var.dtype),
                            _attrs(var.attrs.items()), read)

        def names() -> list[str]:
            found: list[str] = []
            stack = [("", f)]
            while stack:
                prefix, group = stack.pop()
                found += [prefix + v for v in group.variables]
                stack += [(f"{prefix}{g}/", group.groups[g]) for g in group.groups]
            return found

        yield lookup, names


@contextmanager
def _cdf(path: Path):
    cdflib = _import("cdf", path)
    _check_cdf_compression(path)
    try:
        f = cdflib.CDF(str(path))
        info = f.cdf_info()
    except Exception as exc:  # cdflib raises OSError, ValueError and bare Exceptions for a bad file
        raise InputError(f"{path}: cannot be read as CDF ({_detail(exc)}); check [file] format") from None
    held = list(info.zVariables) + list(info.rVariables)

    def lookup(name: str) -> Variable | None:
        if name not in held:
            return None
        inq = f.varinq(name)
        records = inq.Last_Rec + 1 if inq.Rec_Vary else 1
        shape = (max(records, 0), *[int(d) for d in inq.Dim_Sizes])

        def read():
            data = f.varget(name) if records > 0 else None
            return np.zeros(shape) if data is None else np.asarray(data).reshape(shape)

        epoch = inq.Data_Type in _CDF_EPOCH_NAMES
        dtype = {CDF_EPOCH: np.float64, CDF_EPOCH16: np.complex128, CDF_TIME_TT2000: np.int64}.get(inq.Data_Type)
        if dtype is None:
            dtype = np.float64 if inq.Data_Type in (21, 22, 44, 45) else (
                np.int64 if inq.Data_Type in (1, 2, 4, 8, 11, 12, 14, 41) else np.dtype("O"))
        return Variable(name, shape, np.dtype(dtype), _attrs(f.varattsget(name).items()), read,
                        cdf_type=inq.Data_Type if epoch else None)

    yield lookup, lambda: held


def _check_cdf_compression(path: Path) -> None:
    """Refuse a whole-file compressed CDF that would inflate beyond the CDF limit: cdflib inflates it in memory."""
    with path.open("rb") as fh:
        head = fh.read(36)
    limit = INPUT_LIMITS_BYTES["CDF"]
    if len(head) < 24 or head[4:8] != b"\xcc\xcc\x00\x01" or limit is None:
        return
    # The compressed-CDF record right after the magic numbers holds the uncompressed size
    # (8-byte fields in CDF 3, 4-byte in CDF 2).
    v3 = head[:4] == b"\xcd\xf3\x00\x01"
    size = int.from_bytes(head[28:36] if v3 else head[20:24], "big")
    if size > limit:
        raise InputError(f"{path}: a compressed CDF of {size} bytes uncompressed, beyond the limit of "
                         f"{limit // 2**20} MiB (docs/errors.md, input limits); split it or read an uncompressed copy")


_OPENERS = {"hdf5": _hdf5, "netcdf": _netcdf, "cdf": _cdf}


def _open_file(library, path: Path, what: str):
    """``library.File(path, "r")`` (h5py, h5netcdf); a file that is not of the format is an InputError."""
    try:
        return library.File(path, "r")
    except (OSError, ValueError) as exc:
        raise InputError(f"{path}: cannot be read as {what} ({_detail(exc)}); check [file] format") from None


def _detail(exc: BaseException) -> str:
    return " ".join(str(exc).split())[:200] or type(exc).__name__


# ---- from variables to a RawTable ------------------------------------------------------------------


def _variable(path: Path, fmt: str, canon: str, name: str, lookup, names) -> tuple[Variable, int | None]:
    """The mapped variable of ``canon`` and the component taken from it (None: the whole variable)."""
    var = lookup(name) if isinstance(name, str) else None
    component = None
    if var is None and isinstance(name, str) and (m := _COMPONENT.match(name)):
        var, component = lookup(m.group(1)), int(m.group(2))
    if var is None:
        held = names()
        shown = ", ".join(held[:20]) + (f", ... ({len(held)} in all)" if len(held) > 20 else "")
        raise InputError(f"{path}: {canon} maps to {name!r}, which the {_KIND[fmt]} file does not hold; "
                         f"it holds {shown or 'no variables'}: fix [columns] {canon}")
    shape = var.shape
    where = f"{path}: {canon} -> {name!r}"
    if component is not None:
        if len(shape) != 2 or var.dtype == object:
            raise InputError(f"{where}: a component [k] is taken of a two-dimensional variable (records x "
                             f"components); {var.name.split('[')[0]!r} has shape {shape}")
        if component >= shape[1]:
            raise InputError(f"{where}: component {component} of a variable of shape {shape} (components 0 to "
                             f"{shape[1] - 1}); fix [columns] {canon}")
    elif len(shape) != 1:
        hint = f"; map one component as {name}[k] (k from 0 to {shape[1] - 1})" if len(shape) == 2 else \
            "; map a variable with one value per record"
        raise InputError(f"{where}: the variable has shape {shape}, not one value per record{hint}")
    if shape[0] == 0:
        raise InputError(f"{where}: the variable has no records; give a file with telemetry")
    if shape[0] > MAX_ARRAY_RECORDS:
        raise InputError(f"{where}: {shape[0]} records, more than the {MAX_ARRAY_RECORDS} read from one file "
                         "(docs/errors.md, input limits); split the file")
    if var.dtype != object and var.dtype.kind not in "iuf" and var.cdf_type is None:
        raise InputError(f"{where}: the variable is of type {var.dtype}, not numeric; map a numeric variable")
    return var, component


def _values(var: Variable, component: int | None) -> np.ndarray:
    data = var.read()
    return data[:, component] if component is not None else data


def _fill_mask(stored: np.ndarray, attrs: dict[str, object]) -> tuple[np.ndarray, object]:
    """Records whose stored value is the variable's fill value, and that value."""
    for key in ("_fillvalue", "missing_value", "fillval"):
        fill = attrs.get(key)
        if fill is None or isinstance(fill, str):
            continue
        fill = np.asarray(fill).ravel()
        if fill.size == 0:
            continue
        if stored.dtype.kind == "c":  # CDF_EPOCH16
            return stored == fill.astype(np.complex128)[0], fill[0]
        mask = np.isin(stored, fill)
        if np.issubdtype(fill.dtype, np.floating) and np.isnan(fill).any():
            mask |= np.isnan(stored)
        return mask, fill[0].item() if hasattr(fill[0], "item") else fill[0]
    return np.zeros(stored.shape, dtype=bool), None


def _unpacked(stored: np.ndarray, attrs: dict[str, object]) -> np.ndarray:
    """CF packing undone: stored x scale_factor + add_offset, as float64."""
    values = stored.astype(np.float64)
    scale, offset = attrs.get("scale_factor"), attrs.get("add_offset")
    if isinstance(scale, (int, float, np.number)):
        values = values * float(scale)
    if isinstance(offset, (int, float, np.number)):
        values = values + float(offset)
    return values


def _check_rate_units(where: str, canon: str, mapping: Mapping, attrs: dict[str, object]) -> None:
    unit = attrs.get("units")
    if not isinstance(unit, str) or not unit.strip() or canon in mapping.scale:
        return
    said = rate_unit_of(unit)
    if said is None:
        raise InputError(f"{where}: its units {unit!r} are not an angular rate spinsail knows "
                         f"({', '.join(RATE_UNITS)}); if the values are counts or in another unit, give "
                         f"[scale] {canon} and [units] {canon} for them")
    if said != mapping.units[canon]:
        raise InputError(f"{where}: the file gives its units as {unit!r} ({said}), the mapping as "
                         f"{mapping.units[canon]}: set [units] {canon} = \"{said}\" (or --unit {canon}={said})")


def _posix_ns_since(where: str, stored: np.ndarray, attrs: dict[str, object], valid: np.ndarray,
                    unit: str, epoch_text: str) -> np.ndarray:
    """POSIX nanoseconds of a CF time ``UNIT since EPOCH``."""
    calendar = attrs.get("calendar")
    if isinstance(calendar, str) and calendar.lower() not in _CF_CALENDARS:
        raise InputError(f"{where}: calendar {calendar!r} is a model calendar, not UTC; spinsail reads times "
                         f"in the {', '.join(_CF_CALENDARS)} calendars")
    try:
        epoch = pd.Timestamp(epoch_text.replace("UTC", "").strip())
        epoch = epoch.tz_localize("UTC") if epoch.tzinfo is None else epoch.tz_convert("UTC")
    except (ValueError, TypeError):
        raise InputError(f"{where}: the epoch {epoch_text!r} of its units is not a date and time") from None
    scale_ns = _TIME_UNITS_S[unit.lower()] * 1e9
    values = np.where(valid, stored.astype(np.float64), 0.0)
    return np.int64(epoch.as_unit("ns").value) + np.round(values * scale_ns).astype(np.int64)


def _cdf_times(where: str, stored: np.ndarray, cdf_type: int, valid: np.ndarray, mapping: Mapping
               ) -> tuple[np.ndarray, str | None, str | None]:
    """(t field, time format, epoch) of a CDF epoch variable; ``valid`` False where it is a fill value."""
    from cdflib import cdfepoch

    if cdf_type == CDF_TIME_TT2000:
        # TT2000 counts SI nanoseconds (leap seconds included): elapsed time is a difference of counts.
        tt = stored.astype(np.int64)
        if not valid.any():
            return np.full(tt.shape, np.nan), "seconds", mapping.epoch_utc
        first = int(tt[valid].min())
        first_tai, first_text = timescales.parse_utc_epoch(str(cdfepoch.encode_tt2000(first)))
        if mapping.epoch_utc is not None:
            epoch_tai, epoch = timescales.parse_utc_epoch(mapping.epoch_utc)
        else:
            epoch_tai, epoch = first_tai, first_text
        t = (first_tai - epoch_tai) / 1e9 + (tt - first) / 1e9
        return np.where(valid, t, np.nan), "seconds", epoch
    # CDF_EPOCH (ms) and CDF_EPOCH16 (s, ps) count UTC clock time since year 0 without leap seconds.
    safe = np.where(valid, stored, stored[valid][0] if valid.any() else 0)
    stamps = np.asarray(cdfepoch.to_datetime(safe), dtype="datetime64[ns]")
    return stamps, "iso8601", None


def read_array_file(path: Path, mapping: Mapping) -> RawTable:
    """An HDF5, NetCDF or CDF file with one variable per canonical column (module docstring)."""
    fmt = mapping.format
    input_file(path, _KIND[fmt])
    wanted = mapping.all_columns()
    with _OPENERS[fmt](path) as (lookup, names):
        found = {canon: _variable(path, fmt, canon, name, lookup, names) for canon, name in wanted.items()}
        lengths = {canon: var.shape[0] for canon, (var, _) in found.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{canon} {wanted[canon]!r} {n}" for canon, n in lengths.items())
            raise InputError(f"{path}: the mapped variables differ in length ({shown} records); map variables "
                             "of one record each")
        stored = {canon: _values(var, component) for canon, (var, component) in found.items()}
    n = next(iter(lengths.values()))
    reason = np.full(n, None, dtype=object)
    fields: dict[str, np.ndarray] = {}
    time_format = epoch = None
    described: dict[str, object] = {}
    for canon, (var, _) in found.items():
        where = f"{path}: {canon} -> {wanted[canon]!r}"
        data = stored[canon]
        fill, fill_value = _fill_mask(data, var.attrs) if data.dtype != object else (np.zeros(n, bool), None)
        for i in np.flatnonzero(fill & (reason == None)):  # noqa: E711
            reason[i] = f"field {canon} is the fill value ({fill_value})"
        if canon == "t":
            valid = ~fill
            if data.dtype != object:
                finite = np.isfinite(data)
                for i in np.flatnonzero(~finite & (reason == None)):  # noqa: E711
                    reason[i] = f"non-finite t ({data[i]})"
                valid &= finite
            fields["t"], time_format, epoch, described = _time_field(where, var, data, valid, mapping)
            continue
        if data.dtype == object:
            raise InputError(f"{where}: the variable holds text, not numbers; map a numeric variable")
        if canon in RATE_COLUMNS:
            _check_rate_units(where, canon, mapping, var.attrs)
        fields[canon] = np.where(fill, np.nan, _unpacked(data, var.attrs))

    def text_of(idx: np.ndarray) -> list[str]:
        rows = []
        for i in idx:
            rows.append(json.dumps({wanted[c]: _json_value(stored[c][i]) for c in wanted}, allow_nan=True))
        return rows

    metadata = {"raw_variables": {"format": fmt, "columns": dict(wanted), **described}}
    return RawTable(raw_row=np.arange(n, dtype=np.int64), fields=fields, reason=reason, text_of=text_of,
                    epoch_utc=epoch, time_format=time_format, metadata=metadata)


def _json_value(value: object) -> object:
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, complex):  # CDF_EPOCH16: seconds and picoseconds
        return [value.real, value.imag]
    if isinstance(value, bytes):
        return value.decode("utf-8", "replace")
    return value if isinstance(value, (int, float, str)) or value is None else str(value)


def _time_field(where: str, var: Variable, data: np.ndarray, valid: np.ndarray, mapping: Mapping):
    """(t field, the time format it is in when the file sets it, the epoch it sets, what the metadata records)."""
    unit = var.attrs.get("units")
    unit = unit.strip() if isinstance(unit, str) else ""
    since = _SINCE.match(unit)
    self_described = var.cdf_type is not None or (since is not None and since.group(1).lower() in _TIME_UNITS_S)
    if self_described:
        given = [name for name, on in (("[time] format counts", mapping.time_format == "counts"),
                                       ("[scale] t", "t" in mapping.scale), ("[offset] t", "t" in mapping.offset))
                 if on]
        what = _CDF_EPOCH_NAMES[var.cdf_type] if var.cdf_type is not None else f"its units {unit!r}"
        if given:
            raise InputError(f"{where}: the file places its times in UTC ({what}); {', '.join(given)} do(es) not "
                             "apply: drop them")
        if var.cdf_type is not None:
            t, fmt, epoch = _cdf_times(where, data, var.cdf_type, valid, mapping)
            return t, fmt, epoch, {"time": what}
        ns = _posix_ns_since(where, data, var.attrs, valid, since.group(1), since.group(2))
        return ns.astype("datetime64[ns]"), "iso8601", None, {"time": unit}
    if data.dtype == object:
        if mapping.time_format != "iso8601":
            raise InputError(f"{where}: the time variable holds text; set [time] format = \"iso8601\" for ISO 8601 "
                             "UTC tags")
        texts = [_text(s) for s in data]
        return np.asarray([s.strip() or None if isinstance(s, str) else None for s in texts], dtype=object), \
            None, None, {}
    if mapping.time_format == "iso8601":
        raise InputError(f"{where}: the time variable holds numbers, not ISO 8601 text; set [time] format "
                         "(seconds or counts) and epoch_utc, or give it CF units (\"seconds since 2010-06-09\")")
    if unit and mapping.time_format == "seconds" and "t" not in mapping.scale and unit.lower() not in (
            "s", "sec", "second", "seconds"):
        raise InputError(f"{where}: its units {unit!r} are not seconds; give [scale] t (seconds per unit), "
                         "[time] format = \"counts\" with scale_s, or CF units (\"seconds since EPOCH\")")
    return np.where(valid, _unpacked(data, var.attrs), np.nan), None, None, {}
