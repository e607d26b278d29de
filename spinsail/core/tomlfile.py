"""Read a TOML input file with the project's one-line errors."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

from spinsail.core.errors import InputError

_BOMS = {b"\xff\xfe\x00\x00": "UTF-32", b"\x00\x00\xfe\xff": "UTF-32", b"\xff\xfe": "UTF-16",
         b"\xfe\xff": "UTF-16"}


def decode_text(data: bytes, path: str | os.PathLike, kind: str) -> str:
    """``data`` as UTF-8 text (a leading byte-order mark is dropped); InputError naming the file otherwise."""
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    for bom, name in _BOMS.items():
        if data.startswith(bom):
            raise InputError(f"{path}: the {kind} file is {name} encoded; save it as UTF-8")
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise InputError(f"{path}: the {kind} file is not UTF-8 text (byte 0x{data[exc.start]:02x} at offset "
                         f"{exc.start}); save it as UTF-8") from None


def parse_toml(data: bytes, path: str | os.PathLike, kind: str) -> dict[str, Any]:
    """The parsed TOML document in ``data`` (the bytes of ``path``)."""
    try:
        return tomllib.loads(decode_text(data, path, kind))
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc}); fix the syntax") from None


def read_toml(path: str | os.PathLike, kind: str) -> dict[str, Any]:
    """The parsed TOML document at ``path``; ``kind`` names it in errors ("config", "scenario")."""
    path = Path(path)
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise InputError(f"{path}: no such {kind} file; pass an existing TOML file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a {kind} file; pass a TOML file") from None
    except PermissionError:
        raise InputError(f"{path}: the {kind} file cannot be read (permission denied); check its permissions") from None
    return parse_toml(data, path, kind)
