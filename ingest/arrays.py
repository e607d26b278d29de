"""Array formats (HDF5, NetCDF, CDF) to a RawTable: one variable per canonical column.

The mapping's ``[columns]`` name a variable for each of t, wx, wy, wz (an HDF5 dataset path,
a NetCDF variable, a CDF zVariable or rVariable); ``NAME[k]`` takes component k of a
two-dimensional variable (records x components, as a CDF vector is stored). Every mapped
variable must be one-dimensional after that, numeric (or text for ISO 8601 time), and of one
length: the records. Only the mapped variables are read, never the whole file, and of a
two-dimensional one only the component mapped. Their sizes are checked from what the file
declares (records, and records x bytes per value: :data:`MAX_ARRAY_RECORDS`,
:data:`MAX_ARRAY_BYTES`) before a value is read: a compressed or unwritten variable can declare
far more than its file holds. An HDF5 or NetCDF-4 file may name other files (external links,
external storage, virtual datasets): :mod:`spinsail.ingest.hdf5_external` refuses or checks them.
A file the format's library cannot read (damaged, truncated, not of its format) is an
:class:`InputError` naming it, caught where the library is called.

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

import gc
import importlib
import json
import math
import re
import struct
import warnings
import zlib
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from spinsail.core.errors import InputError
from spinsail.core.inputs import INPUT_LIMITS_BYTES, input_file
from spinsail.ingest import hdf5_external, timescales
from spinsail.ingest.mapping import RATE_COLUMNS, RATE_UNITS, Mapping
from spinsail.ingest.readers import RawTable

# format -> (the package that reads it, the extra that installs it)
EXTRAS = {"hdf5": ("h5py", "hdf5"), "netcdf": ("h5netcdf", "netcdf"), "cdf": ("cdflib", "cdf")}
# Most records read from one file. Ingest holds each record several times over while it cleans
# and writes (the stored values, float64 columns, the reason, the sort order, the utc column), so
# this count, not the file's size, bounds its memory (docs/ingest-formats.md, Limits).
# 2**23 records are a day at 97 Hz or 97 days at 1 Hz; a longer record is split into several files.
MAX_ARRAY_RECORDS = 1 << 23
# Most bytes the mapped values of one file may declare (records x bytes per value, summed over the
# mapped variables, the component read of a 2-D one), and the most one record of a 2-D variable
# may declare: what is read before cleaning starts.
MAX_ARRAY_BYTES = 512 * 2**20
# A CDF variable is read by cdflib in blocks of records of about this size [bytes].
_CDF_BLOCK_BYTES = 32 * 2**20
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
    read: Callable[[int | None], np.ndarray]  # every record's value, or its component k
    itemsize: int  # bytes of one stored value, as the file declares it
    cdf_type: int | None = None  # CDF data type (epoch types are times)
    # What the library holds at once to read one component, where that is more than its values:
    # (bytes, what it is), e.g. an HDF5 chunk, which is inflated whole, or a CDF variable.
    held: tuple[int, str] | None = None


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


def _component(component: int | None):
    """The selection of every record (None) or of component k of each."""
    return np.s_[...] if component is None else np.s_[:, component]


def _guarded(call: Callable, path: Path, what: str, errors: tuple[type[BaseException], ...]) -> Callable:
    """``call``, with the format library's ``errors`` (a damaged, truncated or foreign file) as an InputError."""
    def guarded(*args):
        try:
            return call(*args)
        except InputError:
            raise
        except errors as exc:
            raise InputError(f"{path}: cannot be read as {what} ({_detail(exc)}): the file is damaged, truncated "
                             "or of another format; check the file and [file] format") from None
    return guarded


# What h5py raises for a file it cannot read: OSError (most), RuntimeError (a link it cannot
# follow), KeyError and ValueError (a damaged object header or dimension), TypeError (a datatype
# it cannot map).
_HDF5_ERRORS = (OSError, RuntimeError, KeyError, ValueError, TypeError, OverflowError)
# scipy.io's NetCDF classic reader on a damaged header: ValueError, TypeError, IndexError (fields
# beyond its end), OverflowError and struct.error (sizes that do not fit), OSError (the mapping).
_NETCDF3_ERRORS = (OSError, ValueError, TypeError, IndexError, KeyError, OverflowError, struct.error)
# cdflib raises OSError, ValueError, KeyError, TypeError and RuntimeError for a file it cannot
# read, and IndexError, OverflowError, EOFError, struct.error or zlib.error on a truncated or
# damaged record.
_CDF_ERRORS = (OSError, ValueError, KeyError, TypeError, RuntimeError, IndexError, OverflowError, EOFError,
               struct.error, zlib.error)


# ---- the formats: each gives a lookup of variables by name and the names it holds ---------------


@contextmanager
def _hdf5(path: Path, mapping: Mapping) -> Iterator[tuple[Callable[[str], Variable | None], Callable[[], list[str]]]]:
    h5py = _import("hdf5", path)
    with _open_file(h5py, path, "HDF5") as f:
        _guarded(hdf5_external.check_links, path, "HDF5", _HDF5_ERRORS)(h5py, f, path, mapping.allow_external, "HDF5")

        def lookup(name: str) -> Variable | None:
            try:
                ds = f.get(name)
            except (KeyError, ValueError):
                return None
            except RuntimeError as exc:  # HDF5: "too many links"
                raise InputError(f"{path}: {name!r} cannot be followed ({_detail(exc)}): a loop of soft links; "
                                 "map the dataset itself") from None
            if not isinstance(ds, h5py.Dataset):
                return None
            hdf5_external.check_storage(h5py, ds, path, name, mapping.allow_external, "HDF5")
            text = h5py.check_string_dtype(ds.dtype) is not None

            def read(component: int | None) -> np.ndarray:
                return (ds.asstr() if text else ds)[_component(component)]

            return Variable(name, tuple(ds.shape), np.dtype("O") if text else ds.dtype, _attrs(ds.attrs.items()),
                            _guarded(read, path, "HDF5", _HDF5_ERRORS), ds.dtype.itemsize, held=_chunk(ds))

        def names() -> list[str]:
            found: list[str] = []
            f.visititems(lambda n, obj: found.append(n) if isinstance(obj, h5py.Dataset) else None)
            return found

        yield _guarded(lookup, path, "HDF5", _HDF5_ERRORS), _guarded(names, path, "HDF5", _HDF5_ERRORS)


def _chunk(ds) -> tuple[int, str] | None:
    """(bytes, what) of the h5py dataset ``ds``'s chunk, which HDF5 reads and inflates whole; None if not chunked."""
    if ds.chunks is None:
        return None
    return math.prod(ds.chunks) * ds.dtype.itemsize, f"its chunk of shape {ds.chunks}, which HDF5 inflates whole,"


@contextmanager
def _netcdf(path: Path, mapping: Mapping) -> Iterator[tuple[Callable[[str], Variable | None], Callable[[], list[str]]]]:
    with path.open("rb") as fh:
        magic = fh.read(8)
    if magic[:4] in (b"CDF\x01", b"CDF\x02"):
        with _netcdf_classic(path) as found:
            yield found
    elif magic[:4] == b"CDF\x05":
        raise InputError(f"{path}: a NetCDF-3 file in the 64-bit data format (CDF-5), which spinsail does not "
                         "read; convert it to NetCDF-4 (nccopy -k nc4 IN OUT)")
    elif magic == b"\x89HDF\r\n\x1a\n":
        with _netcdf4(path, mapping) as found:
            yield found
    else:
        raise InputError(f"{path}: not a NetCDF file (it begins with neither CDF nor the HDF5 signature); "
                         "check [file] format")


@contextmanager
def _netcdf_classic(path: Path):
    from scipy.io import netcdf_file

    detail = None
    with warnings.catch_warnings():
        # A netcdf_file that fails half-made warns when it is collected, as its arrays still map
        # the file: it is collected here, silently, so that stderr carries one line.
        warnings.simplefilter("ignore", RuntimeWarning)
        try:  # mapped, not read: only the mapped variables are copied out
            f = netcdf_file(path, "r", mmap=True, maskandscale=False)
        except _NETCDF3_ERRORS as exc:
            detail = _detail(exc)
        if detail is not None:
            gc.collect()
    if detail is not None:
        raise InputError(f"{path}: cannot be read as NetCDF classic ({detail}); check the file")
    try:
        def lookup(name: str) -> Variable | None:
            var = f.variables.get(name)
            if var is None:
                return None
            data = var.data
            attrs = _attrs(var._attributes.items())
            if data.dtype.kind == "S" and data.ndim == 2:  # a char array: one text per record
                def read_text(component: int | None) -> np.ndarray:
                    return np.array([b"".join(row).decode("utf-8", "replace").rstrip("\0 ") for row in data.tolist()],
                                    dtype=object)
                return Variable(name, data.shape[:1], np.dtype("O"), attrs, read_text, data.shape[1])
            return Variable(name, tuple(data.shape), data.dtype, attrs,
                            lambda component: np.array(data[_component(component)]), data.dtype.itemsize)

        guarded = _guarded(lookup, path, "NetCDF classic", _NETCDF3_ERRORS)
        yield guarded, lambda: list(f.variables)
    finally:
        with warnings.catch_warnings():  # the variables still map the file; what was read is copied
            warnings.simplefilter("ignore", RuntimeWarning)
            f.close()


@contextmanager
def _netcdf4(path: Path, mapping: Mapping):
    h5py = _import("hdf5", path)
    library = _import("netcdf", path)
    # h5netcdf walks every group when it opens a file, following external links: they are
    # refused or checked first, through h5py, which also gives each variable's storage.
    with _open_file(h5py, path, "NetCDF-4") as h5:
        _guarded(hdf5_external.check_links, path, "NetCDF-4", _HDF5_ERRORS)(h5py, h5, path, mapping.allow_external,
                                                                           "NetCDF")
        with _guarded(_open_file, path, "NetCDF-4", _HDF5_ERRORS)(library, path, "NetCDF-4") as f:
            def lookup(name: str) -> Variable | None:
                group, *rest = f, *name.strip("/").split("/")
                for part in rest[:-1]:
                    group = group.groups.get(part)
                    if group is None:
                        return None
                var = group.variables.get(rest[-1]) if rest else None
                if var is None:
                    return None
                stored = h5[var.name]
                hdf5_external.check_storage(h5py, stored, path, name, mapping.allow_external, "NetCDF")
                text = var.dtype == str or np.dtype(var.dtype).kind in "OSU"

                def read(component: int | None) -> np.ndarray:
                    return np.asarray(var[_component(component)], dtype=object if text else None)

                return Variable(name, tuple(var.shape), np.dtype("O") if text else np.dtype(var.dtype),
                                _attrs(var.attrs.items()), _guarded(read, path, "NetCDF-4", _HDF5_ERRORS),
                                stored.dtype.itemsize, held=_chunk(stored))

            def names() -> list[str]:
                found: list[str] = []
                stack = [("", f)]
                while stack:
                    prefix, group = stack.pop()
                    found += [prefix + v for v in group.variables]
                    stack += [(f"{prefix}{g}/", group.groups[g]) for g in group.groups]
                return found

            yield _guarded(lookup, path, "NetCDF-4", _HDF5_ERRORS), _guarded(names, path, "NetCDF-4", _HDF5_ERRORS)


# Bytes of one value of each CDF data type (CDF_CHAR and CDF_UCHAR: of one character).
_CDF_SIZES = {1: 1, 2: 2, 4: 4, 8: 8, 11: 1, 12: 2, 14: 4, 21: 4, 22: 8, 31: 8, 32: 16, 33: 8, 41: 1, 44: 4, 45: 8,
              51: 1, 52: 1}


@contextmanager
def _cdf(path: Path, mapping: Mapping):
    cdflib = _import("cdf", path)
    _check_cdf_compression(path)
    try:
        f = cdflib.CDF(str(path))
        info = f.cdf_info()
    except _CDF_ERRORS as exc:
        raise InputError(f"{path}: cannot be read as CDF ({_detail(exc)}); check [file] format") from None
    held = list(info.zVariables) + list(info.rVariables)

    def lookup(name: str) -> Variable | None:
        if name not in held:
            return None
        inq = f.varinq(name)
        records = inq.Last_Rec + 1 if inq.Rec_Vary else 1
        dims = tuple(int(d) for d in inq.Dim_Sizes)
        shape = (max(records, 0), *dims)
        itemsize = _CDF_SIZES.get(inq.Data_Type, 8) * max(int(inq.Num_Elements), 1)
        per_record = math.prod(dims) * itemsize

        def records_of(start: int, stop: int) -> np.ndarray:
            """Records start to stop - 1, of shape (stop - start, *dims)."""
            data = f.varget(name, startrec=start, endrec=stop - 1) if inq.Rec_Vary else f.varget(name)
            return np.zeros((stop - start, *dims)) if data is None else np.asarray(data).reshape((stop - start, *dims))

        records_of = _guarded(records_of, path, "CDF", _CDF_ERRORS)

        def read(component: int | None) -> np.ndarray:
            if records <= 0:
                return np.zeros(shape)[_component(component)]
            step = max(1, _CDF_BLOCK_BYTES // max(per_record, 1)) if inq.Rec_Vary else records
            return np.concatenate([records_of(start, min(start + step, records))[_component(component)]
                                   for start in range(0, records, step)])

        epoch = inq.Data_Type in _CDF_EPOCH_NAMES
        dtype = {CDF_EPOCH: np.float64, CDF_EPOCH16: np.complex128, CDF_TIME_TT2000: np.int64}.get(inq.Data_Type)
        if dtype is None:
            dtype = np.float64 if inq.Data_Type in (21, 22, 44, 45) else (
                np.int64 if inq.Data_Type in (1, 2, 4, 8, 11, 12, 14, 41) else np.dtype("O"))
        # cdflib reads a variable's stored records whole (a VVR holds all components), whichever
        # records or component are asked for: the whole variable is held while it is read.
        return Variable(name, shape, np.dtype(dtype), _attrs(f.varattsget(name).items()), read, itemsize,
                        cdf_type=inq.Data_Type if epoch else None,
                        held=(max(records, 0) * per_record, f"the variable of shape {shape}, which cdflib reads whole,"))

    yield _guarded(lookup, path, "CDF", _CDF_ERRORS), lambda: held


def _check_cdf_compression(path: Path) -> None:
    """Refuse a whole-file compressed CDF that inflates beyond the CDF limit: cdflib inflates it in memory.

    The size the file declares is checked first; then the data are inflated here, in blocks and
    discarded, counting the bytes, since a file may declare less than it holds.
    """
    with path.open("rb") as fh:
        head = fh.read(40)
    limit = INPUT_LIMITS_BYTES["CDF"]
    if len(head) < 24 or head[4:8] != b"\xcc\xcc\x00\x01" or limit is None:
        return
    # The compressed-CDF record right after the magic numbers holds the uncompressed size
    # (8-byte fields in CDF 3, 4-byte in CDF 2), then the compressed data.
    v3 = head[:4] == b"\xcd\xf3\x00\x01"
    size = int.from_bytes(head[28:36] if v3 else head[20:24], "big")
    if size > limit:
        raise InputError(f"{path}: a compressed CDF of {size} bytes uncompressed, beyond the limit of "
                         f"{limit // 2**20} MiB (docs/errors.md, input limits); split it or read an uncompressed copy")
    record = int.from_bytes(head[8:16] if v3 else head[8:12], "big")
    cpr = int.from_bytes(head[20:28] if v3 else head[16:20], "big")
    start = 8 + (32 if v3 else 20)
    try:
        with path.open("rb") as fh:
            fh.seek(cpr + (12 if v3 else 8))
            ctype = int.from_bytes(fh.read(4), "big")
            fh.seek(start)
            inflated = _inflated_size(fh, max(record - (start - 8), 0), ctype, min(size, limit))
    except (OSError, ValueError, OverflowError) as exc:  # an offset beyond what a file can have
        raise InputError(f"{path}: cannot be read as CDF ({_detail(exc)}): its compressed-CDF record is damaged; "
                         "check the file") from None
    if inflated > size:
        raise InputError(f"{path}: a compressed CDF that inflates beyond the {size} bytes it declares; "
                         "the file is damaged or made to exhaust memory: check it")


def _inflated_size(fh, length: int, ctype: int, most: int) -> int:
    """Bytes that ``length`` bytes of CDF compressed data (GZIP 5, RLE 1) inflate to, counted up to ``most`` + 1."""
    total, left, carry = 0, length, 0
    inflater = zlib.decompressobj(wbits=47)  # gzip or zlib header
    while left > 0 and total <= most:
        block = fh.read(min(left, 1 << 20))
        if not block:
            break
        left -= len(block)
        if ctype == 1:
            counted, carry = _rle_size(block, carry)
            total += counted
            continue
        if ctype != 5:
            return 0  # cdflib reads no other compression: it refuses the file itself
        while block and total <= most:
            try:
                total += len(inflater.decompress(block, most + 1 - total))
            except zlib.error:
                return total  # damaged data: cdflib's own inflation fails on it, and is caught
            block = inflater.unconsumed_tail
            if inflater.eof:  # a gzip file may hold several members, inflated one after another
                block = inflater.unused_data + block
                inflater = zlib.decompressobj(wbits=47)
    return total


def _rle_size(block: bytes, carry: int) -> tuple[int, int]:
    """(bytes the CDF run-length code of ``block`` expands to, the state carried to the next block).

    A zero byte marks a run: the byte after it is the run's length less one (of zero bytes); any
    other byte stands for itself. ``carry`` is 1 when the previous block ended on a marker.
    """
    data = np.frombuffer(block, dtype=np.uint8)
    index = np.arange(data.size)
    nonzero = data != 0
    last = np.maximum.accumulate(np.where(nonzero, index, -1))
    before = np.r_[-1, last[:-1]]  # the last nonzero byte before each byte
    state = (np.where(before < 0, carry, 0) + index - before - 1) & 1  # 1: the byte is a run length
    size = int(data[state == 1].astype(np.int64).sum() + np.count_nonzero(state == 1)
               + np.count_nonzero((state == 0) & nonzero))
    return size, int(state[-1] == 0 and data[-1] == 0) if data.size else carry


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
    record_bytes = math.prod(shape[1:]) * var.itemsize
    if record_bytes > MAX_ARRAY_BYTES:
        raise InputError(f"{where}: one record of shape {shape[1:]} declares {record_bytes} bytes, more than the "
                         f"{_mib(MAX_ARRAY_BYTES)} read from one file (docs/errors.md, input limits); is it the "
                         "right variable?")
    if var.held is not None and var.held[0] > MAX_ARRAY_BYTES:
        raise InputError(f"{where}: {var.held[1]} declares {var.held[0]} bytes, more than the "
                         f"{_mib(MAX_ARRAY_BYTES)} read from one file (docs/errors.md, input limits); split the file "
                         "or store it in smaller chunks")
    if var.dtype != object and var.dtype.kind not in "iuf" and var.cdf_type is None:
        raise InputError(f"{where}: the variable is of type {var.dtype}, not numeric; map a numeric variable")
    return var, component


def _mib(n: int) -> str:
    return f"{n // 2**20} MiB" if n % 2**20 == 0 else f"{n} bytes"


def _check_declared_bytes(path: Path, found: dict[str, tuple[Variable, int | None]], wanted: dict) -> None:
    """Refuse mapped values that declare more than MAX_ARRAY_BYTES together, before any is read."""
    sizes = {canon: var.shape[0] * var.itemsize for canon, (var, _) in found.items()}
    if sum(sizes.values()) > MAX_ARRAY_BYTES:
        largest = max(sizes, key=sizes.get)
        var = found[largest][0]
        raise InputError(f"{path}: the mapped variables declare {sum(sizes.values())} bytes, more than the "
                         f"{_mib(MAX_ARRAY_BYTES)} read from one file (docs/errors.md, input limits); the largest is "
                         f"{largest} -> {wanted[largest]!r}, {var.shape[0]} records of {var.itemsize} bytes: "
                         "split the file")


def _values(var: Variable, component: int | None) -> np.ndarray:
    return var.read(component)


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


def _packing(where: str, attrs: dict[str, object]) -> tuple[float, float]:
    """(scale_factor, add_offset) of CF packing; a factor of 0, a non-finite one or text is refused, naming it."""
    factors = []
    for key, default in (("scale_factor", 1.0), ("add_offset", 0.0)):
        value = attrs.get(key, default)
        if isinstance(value, np.ndarray) and value.size == 1:
            value = value.ravel()[0]
        if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.number)) \
                or not math.isfinite(float(value)) or (key == "scale_factor" and value == 0):
            what = "0, which erases the values" if key == "scale_factor" and value == 0 else repr(value)
            raise InputError(f"{where}: its attribute {key} is {what}; CF packing needs a finite number"
                             f"{', not 0' if key == 'scale_factor' else ''}: fix the file's attribute")
        factors.append(float(value))
    return factors[0], factors[1]


def _unpacked(where: str, stored: np.ndarray, attrs: dict[str, object]) -> np.ndarray:
    """CF packing undone: stored x scale_factor + add_offset, as float64."""
    scale, offset = _packing(where, attrs)
    values = stored.astype(np.float64)
    if scale != 1.0:
        values = values * scale
    if offset != 0.0:
        values = values + offset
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
    """POSIX nanoseconds of a CF time ``UNIT since EPOCH``; a record beyond a timestamp's range is refused."""
    calendar = attrs.get("calendar")
    if isinstance(calendar, str) and calendar.lower() not in _CF_CALENDARS:
        raise InputError(f"{where}: calendar {calendar!r} is a model calendar, not UTC; spinsail reads times "
                         f"in the {', '.join(_CF_CALENDARS)} calendars")
    try:
        epoch = pd.Timestamp(epoch_text.replace("UTC", "").strip())
        epoch = epoch.tz_localize("UTC") if epoch.tzinfo is None else epoch.tz_convert("UTC")
        epoch_ns = int(epoch.as_unit("ns").value)
    except (ValueError, TypeError, OverflowError):  # pandas' OutOfBoundsDatetime is a ValueError
        raise InputError(f"{where}: the epoch {epoch_text!r} of its units is not a date and time from "
                         f"{timescales.RANGE_TEXT}") from None
    scale_ns = _TIME_UNITS_S[unit.lower()] * 1e9
    values = np.where(valid, _unpacked(where, stored, attrs), 0.0)
    _check_range(where, epoch_ns + values * scale_ns, valid, stored, f"{unit} since {epoch_text}")
    return np.int64(epoch_ns) + np.round(values * scale_ns).astype(np.int64)


def _check_range(where: str, posix_ns: np.ndarray, valid: np.ndarray, stored: np.ndarray, what: str) -> None:
    """Refuse the first valid record whose instant (approximate POSIX ns, float) a timestamp cannot hold."""
    bad = valid & timescales.outside_range(posix_ns)
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(f"{where}: record {i}: {_json_value(stored[i])} ({what}) is outside {timescales.RANGE_TEXT}, "
                         f"the instants a UTC timestamp holds ({int(bad.sum())} record(s) in all); check the variable")


# POSIX seconds of the CDF epochs' origins: CDF_EPOCH and CDF_EPOCH16 count from 0000-01-01 (UTC,
# no leap seconds), CDF_TIME_TT2000 from 2000-01-01T12:00:00 TT, which is 11:58:55.816 UTC.
_CDF_EPOCH_POSIX_S = -62167219200.0
_TT2000_POSIX_S = 946727935.816


def _cdf_times(where: str, stored: np.ndarray, cdf_type: int, valid: np.ndarray, mapping: Mapping
               ) -> tuple[np.ndarray, str | None, str | None]:
    """(t field, time format, epoch) of a CDF epoch variable; ``valid`` False where it is a fill value."""
    from cdflib import cdfepoch

    name = _CDF_EPOCH_NAMES[cdf_type]
    if cdf_type == CDF_TIME_TT2000:
        # TT2000 counts SI nanoseconds (leap seconds included): elapsed time is a difference of counts.
        tt = stored.astype(np.int64)
        _check_range(where, (tt / 1e9 + _TT2000_POSIX_S) * 1e9, valid, stored, name)
        if not valid.any():
            return np.full(tt.shape, np.nan), "seconds", mapping.epoch_utc
        first, last = int(tt[valid].min()), int(tt[valid].max())
        if last - first > np.iinfo(np.int64).max:
            raise InputError(f"{where}: the records span {(last - first) / 1e9 / 86400 / 365.25:.0f} years "
                             f"({name} {first} to {last}), more than a count of nanoseconds holds; check the variable")
        first_tai, first_text = timescales.parse_utc_epoch(str(cdfepoch.encode_tt2000(first)))
        if mapping.epoch_utc is not None:
            epoch_tai, epoch = timescales.parse_utc_epoch(mapping.epoch_utc)
        else:
            epoch_tai, epoch = first_tai, first_text
        elapsed = np.where(valid, tt, first) - first
        t = (first_tai - epoch_tai) / 1e9 + elapsed / 1e9
        return np.where(valid, t, np.nan), "seconds", epoch
    # CDF_EPOCH (ms) and CDF_EPOCH16 (s, ps) count UTC clock time since year 0 without leap seconds.
    seconds = stored.real + stored.imag * 1e-12 if cdf_type == CDF_EPOCH16 else stored / 1e3
    _check_range(where, (np.asarray(seconds, dtype=np.float64) + _CDF_EPOCH_POSIX_S) * 1e9, valid, stored, name)
    safe = np.where(valid, stored, stored[valid][0] if valid.any() else 0)
    stamps = np.asarray(cdfepoch.to_datetime(safe), dtype="datetime64[ns]")
    return stamps, "iso8601", None


def read_array_file(path: Path, mapping: Mapping) -> RawTable:
    """An HDF5, NetCDF or CDF file with one variable per canonical column (module docstring)."""
    fmt = mapping.format
    input_file(path, _KIND[fmt])
    wanted = mapping.all_columns()
    with _OPENERS[fmt](path, mapping) as (lookup, names):
        found = {canon: _variable(path, fmt, canon, name, lookup, names) for canon, name in wanted.items()}
        lengths = {canon: var.shape[0] for canon, (var, _) in found.items()}
        if len(set(lengths.values())) > 1:
            shown = ", ".join(f"{canon} {wanted[canon]!r} {n}" for canon, n in lengths.items())
            raise InputError(f"{path}: the mapped variables differ in length ({shown} records); map variables "
                             "of one record each")
        _check_declared_bytes(path, found, wanted)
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
        fields[canon] = np.where(fill, np.nan, _unpacked(where, data, var.attrs))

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
    return np.where(valid, _unpacked(where, data, var.attrs), np.nan), None, None, {}
