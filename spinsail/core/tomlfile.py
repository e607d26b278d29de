"""Read a TOML input file with the project's one-line errors."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

from spinsail.core.errors import InputError


def read_toml(path: str | os.PathLike, kind: str) -> dict[str, Any]:
    """The parsed TOML document at ``path``; ``kind`` names it in errors ("config", "scenario")."""
    path = Path(path)
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise InputError(f"{path}: no such {kind} file; pass an existing TOML file") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, not a {kind} file; pass a TOML file") from None
    except tomllib.TOMLDecodeError as exc:
        raise InputError(f"{path}: not valid TOML ({exc}); fix the syntax") from None
