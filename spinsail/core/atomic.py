"""Write files so that a reader never sees a half-written one.

Everything is written to a temporary file in the destination's folder and
renamed over the destination only once it is complete; on any error the
temporary file is removed and the destination is left as it was.
"""

from __future__ import annotations

import contextlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; rename it to ``dest`` on success."""
    dest = Path(dest)
    if dest.is_dir():
        raise IsADirectoryError(errno.EISDIR, "is a folder", str(dest))
    dest.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    try:
        yield tmp_path
        # mkstemp creates the file 0600; give it the permissions a plain open() would.
        os.chmod(tmp_path, 0o666 & ~_umask())
        os.replace(tmp_path, dest)
    except BaseException:
        with contextlib.suppress(FileNotFoundError):
            tmp_path.unlink()
        raise


def write_text(dest: str | os.PathLike, text: str) -> None:
    """Atomically write a text file (UTF-8)."""
    with atomic_path(dest) as tmp:
        tmp.write_text(text, encoding="utf-8")


@contextlib.contextmanager
def atomic_group(dests: list[str | os.PathLike]) -> Iterator[list[Path]]:
    """Yield one temporary path per destination; rename them all only when the block succeeded.

    The files of one product (a run and its sidecars) are then never seen half old, half
    new after a failure or Ctrl-C in the block: on any error every temporary is removed
    and every destination is left as it was. The renames happen in the order given, so a
    reader that checks the last one (the main file) sees the others already complete.
    """
    paths = [Path(d) for d in dests]
    tmps: list[Path] = []
    try:
        for dest in paths:
            if dest.is_dir():
                raise IsADirectoryError(errno.EISDIR, "is a folder", str(dest))
            dest.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
            os.close(fd)
            tmps.append(Path(tmp))
        yield list(tmps)
        mode = 0o666 & ~_umask()
        for tmp in tmps:
            os.chmod(tmp, mode)
        for tmp, dest in zip(tmps, paths):
            os.replace(tmp, dest)
    except BaseException:
        for tmp in tmps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        raise
