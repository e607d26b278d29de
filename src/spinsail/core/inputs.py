"""Open an input file safely: the one check every reader of a user's file makes before reading it.

An input is refused, naming the file and what is wrong, when it is missing, a dangling
symlink or a loop of them, a folder, not a regular file (a device such as ``/dev/zero``, a
pipe, a socket: a pipe would block the reader forever, a device never ends), or larger than
the limit of its kind. The limits are :data:`INPUT_LIMITS_BYTES`, the one table of them
(documented in ``docs/errors.md``); a kind whose reader streams (raw telemetry, Parquet
products) has no size limit here, only the regular-file check.

Parsed documents (TOML, JSON) are also refused when nested deeper than :data:`MAX_NESTING`:
no input of spinsail nests more than a few levels, and the parsers and the code that walks
their result recurse once per level.
"""

from __future__ import annotations

import errno
import json
import os
import stat
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from spinsail.core.errors import InputError

MIB = 2**20
# kind -> largest file accepted [bytes]; None: read by a streaming reader, any size.
# A TOML config of a craft, campaign or mapping is a few kilobytes; the limits leave a
# thousandfold headroom and stay far below what a shared machine can hold in memory.
INPUT_LIMITS_BYTES: dict[str, int | None] = {
    "campaign": 4 * MIB,
    "config": 4 * MIB,
    "scenario": 4 * MIB,
    "scenarios": 4 * MIB,
    "mapping": 4 * MIB,
    "sweep": 4 * MIB,
    # at most MAX_EVENTS events of a few hundred bytes each
    "event catalogue": 32 * MIB,
    # a peaks JSON holds at most a spectrum's peaks, a few hundred bytes each
    "peaks": 64 * MIB,
    # a sweep's result row (results/ID.json) is one flat record of a few dozen numbers
    "sweep result": 4 * MIB,
    # an AEM in XML is parsed whole (ccsds-ndm builds its tree in memory); KVN is streamed
    "AEM XML": 512 * MIB,
    # HDF5 and NetCDF are read by variable, never whole: the guard is on the records and bytes of
    # the mapped variables (ingest.arrays.MAX_ARRAY_RECORDS, MAX_ARRAY_BYTES), checked from the sizes
    # the file declares before a value is read.
    "HDF5": None,
    "NetCDF": None,
    # cdflib inflates a whole-file compressed CDF in memory: this limit holds for the file and for
    # the uncompressed size a compressed one declares.
    "CDF": 2048 * MIB,
    "telemetry": None,
    "product": None,
}
# Deepest nesting of tables, arrays or objects accepted in a parsed document.
MAX_NESTING = 32


def output_folder(out: Path, what: str, option: str = "--out") -> None:
    """Refuse an output folder that is a file or lies under one, naming it as given (``option``
    ``out``) and saying what to give instead (``what``: "the campaign's output folder")."""
    folder = out
    while not folder.exists() and not folder.is_symlink() and folder != folder.parent:
        folder = folder.parent
    if not folder.is_dir():
        where = "is a file" if folder == out else f"lies under {folder}, a file"
        raise InputError(f"{option} {out}: {where}, not a folder; give {what}")


def input_file(path: str | os.PathLike, kind: str) -> Path:
    """``path`` if it is a regular file within the size limit of ``kind``; InputError naming it otherwise.

    Nothing is opened: a pipe is refused before a read could block on it. ``kind`` is a key of
    :data:`INPUT_LIMITS_BYTES` and names the file in the message ("campaign", "mapping").
    """
    path = Path(path)
    limit = INPUT_LIMITS_BYTES[kind]
    try:
        st = os.stat(path)
    except FileNotFoundError:
        if path.is_symlink():
            raise InputError(f"{path}: a symlink to nothing (dangling); give the {kind} file itself") from None
        raise InputError(f"{path}: no such {kind} file; check the path") from None
    except NotADirectoryError:
        raise InputError(f"{path}: no such {kind} file (a part of the path is a file); check the path") from None
    except OSError as exc:
        if exc.errno == errno.ELOOP:
            raise InputError(f"{path}: a loop of symlinks; give the {kind} file itself") from None
        raise InputError(f"{path}: the {kind} file cannot be opened ({exc.strerror}); check the path") from None
    if stat.S_ISDIR(st.st_mode):
        raise InputError(f"{path}: is a folder; give the path of the {kind} file")
    if not stat.S_ISREG(st.st_mode):
        raise InputError(f"{path}: is not a regular file ({_file_type(st.st_mode)}); give the {kind} file itself, "
                         "stored on disk")
    if limit is not None and st.st_size > limit:
        raise InputError(f"{path}: the {kind} file has {st.st_size} bytes, beyond the limit of "
                         f"{_size(limit)} (docs/errors.md, input limits); give the right file")
    return path


def read_input(path: str | os.PathLike, kind: str) -> bytes:
    """The bytes of the input ``path`` of ``kind``, checked by :func:`input_file` before it is read.

    At most the limit plus one byte is read, so a file that grows after the check (or a file
    of the kernel's that reports size 0) cannot take more memory than the limit.
    """
    path = input_file(path, kind)
    limit = INPUT_LIMITS_BYTES[kind]
    try:
        with open(path, "rb") as fh:
            data = fh.read() if limit is None else fh.read(limit + 1)
    except PermissionError:
        raise InputError(f"{path}: the {kind} file cannot be read (permission denied); check its permissions") \
            from None
    if limit is not None and len(data) > limit:
        raise InputError(f"{path}: the {kind} file is beyond the limit of {_size(limit)} "
                         "(docs/errors.md, input limits); give the right file")
    return data


def check_nesting(doc: Any, path: str | os.PathLike, kind: str) -> Any:
    """``doc`` if no table, array or object in it is nested deeper than :data:`MAX_NESTING`."""
    stack = [(doc, 1)]
    while stack:  # iterative: the check itself must not recurse
        value, depth = stack.pop()
        children = value.values() if isinstance(value, Mapping) else value if isinstance(value, list) else ()
        for child in children:
            if isinstance(child, (Mapping, list)):
                if depth + 1 > MAX_NESTING:
                    raise nesting_error(path, kind)
                stack.append((child, depth + 1))
    return doc


def nesting_error(path: str | os.PathLike, kind: str) -> InputError:
    """The error for a document nested too deep for its parser or for :func:`check_nesting`."""
    return InputError(f"{path}: the {kind} file nests tables or arrays more than {MAX_NESTING} levels deep; "
                      "no spinsail input needs that, fix the file")


def parse_json(text: str, path: str | os.PathLike, kind: str) -> Any:
    """The JSON document ``text`` (the contents of ``path``), nesting checked; InputError otherwise."""
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(f"{path}: the {kind} file is not JSON ({exc}); fix or regenerate it") from None
    except RecursionError:
        raise nesting_error(path, kind) from None
    return check_nesting(doc, path, kind)


def _size(n: int) -> str:
    return f"{n // MIB} MiB" if n % MIB == 0 else f"{n} bytes"


def _file_type(mode: int) -> str:
    if stat.S_ISFIFO(mode):
        return "a named pipe"
    if stat.S_ISCHR(mode):
        return "a character device"
    if stat.S_ISBLK(mode):
        return "a block device"
    if stat.S_ISSOCK(mode):
        return "a socket"
    return "not a file"
