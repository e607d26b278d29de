"""Write files so that a reader never sees a half-written one.

Everything is written to a temporary file in the destination's folder and
renamed over the destination only once it is complete; on any error the
temporary file is removed and the destination is left as it was.
"""

from __future__ import annotations

import contextlib
import hashlib
import errno
import os
import tempfile
from collections.abc import Iterator
from pathlib import Path

from spinsail.core.errors import InputError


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
def atomic_paths(*dests: str | os.PathLike) -> Iterator[tuple[Path, ...]]:
    """Yield one temporary path beside each of ``dests``; rename them all only when all were written.

    The files are one unit (a product and its companions, e.g. canonical telemetry and its
    quarantine): if the body raises, every temporary is removed and every destination is
    left as it was. The renames follow each other once the body has returned; only a kill
    between two of those renames can leave a mixed set.
    """
    paths = [Path(d) for d in dests]
    temps: list[Path] = []
    try:
        for dest in paths:
            if dest.is_dir():
                raise IsADirectoryError(errno.EISDIR, "is a folder", str(dest))
            dest.parent.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.", suffix=".tmp", dir=dest.parent)
            os.close(fd)
            temps.append(Path(tmp))
        yield tuple(temps)
        mode = 0o666 & ~_umask()
        for tmp in temps:
            os.chmod(tmp, mode)
        for tmp, dest in zip(temps, paths):
            os.replace(tmp, dest)
    except BaseException:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        raise


def same_file(a: str | os.PathLike, b: str | os.PathLike) -> bool:
    """Whether ``a`` and ``b`` are one file on disk (same path, a symlink to it or a hard link)."""
    try:
        sa, sb = os.stat(a), os.stat(b)
    except (FileNotFoundError, NotADirectoryError):
        return False
    return (sa.st_dev, sa.st_ino) == (sb.st_dev, sb.st_ino)


def refuse_overwrite_of_inputs(outs: str | os.PathLike | tuple | list, *inputs: str | os.PathLike,
                               option: str = "--out") -> None:
    """Raise InputError if any output would replace one of ``inputs``.

    ``outs`` is one output path or a sequence of them (a product and its companions).
    Files are compared by device and inode, so a symlink or a hard link to an input is
    caught as well as the same path written twice. Outputs that do not exist yet cannot
    be an input and pass.
    """
    out_list = [outs] if isinstance(outs, (str, os.PathLike)) else list(outs)
    for out in out_list:
        for source in inputs:
            if source is not None and same_file(out, source):
                raise InputError(
                    f"{option} {out}: is the input file {source} (same file on disk); writing it would "
                    "destroy the input, choose another output path"
                )


def sha256_of(path: str | os.PathLike) -> str:
    """SHA-256 (hex) of a file's bytes, read in blocks."""
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()
