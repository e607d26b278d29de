"""Read a TOML input file with the project's one-line errors."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

from spinsail.core.errors import InputError
from spinsail.core.inputs import check_nesting, nesting_error, read_input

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


def parse_toml(data: bytes | str, path: str | os.PathLike, kind: str) -> dict[str, Any]:
    """The parsed TOML document in ``data`` (the bytes, or the text, of ``path``), its nesting checked."""
    try:
        doc = tomllib.loads(decode_text(data, path, kind) if isinstance(data, bytes) else data)
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc}); fix the syntax") from None
    except RecursionError:
        raise nesting_error(path, kind) from None
    return check_nesting(doc, path, kind)


def read_toml(path: str | os.PathLike, kind: str) -> dict[str, Any]:
    """The parsed TOML document at ``path``; ``kind`` names it in errors ("config", "scenario").

    ``kind`` is a key of :data:`spinsail.core.inputs.INPUT_LIMITS_BYTES`: the file must be a regular
    file within that kind's size limit (:func:`spinsail.core.inputs.read_input`).
    """
    return parse_toml(read_input(path, kind), Path(path), kind)
