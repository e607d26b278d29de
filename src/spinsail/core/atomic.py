"""Write files so that a reader never sees a half-written one.

Everything is written to a temporary file in the destination's folder and
renamed over the destination only once it is complete; on any error the
temporary file is removed and the destination is left as it was.

A temporary is named ``.NAME.PID.RANDOM.tmp`` beside ``NAME``. A process killed
while writing (kill -9, a power cut) cannot remove its temporary; the next
successful write of the same product removes every temporary of it whose process
is gone (:func:`remove_stale_temporaries`). An error while writing (a full disk)
names the destination, not the temporary nor "a file".
"""

from __future__ import annotations

import contextlib
import hashlib
import errno
import os
import re
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path

from spinsail.core.errors import InputError

TEMPORARY_SUFFIX = ".tmp"
# Temporaries written before their names held a pid (.NAME.RANDOM.tmp) are stale once older
# than this: longer than any write lasts (an MPM run, written as it goes, is limited to 12 h).
STALE_AGE_S = 24 * 3600.0
_RANDOM = r"[a-z0-9_]{8}"  # the part tempfile.mkstemp adds


def _temporary(dest: Path) -> Path:
    """A new empty temporary file beside ``dest``, its name holding this process's pid."""
    fd, tmp = tempfile.mkstemp(prefix=f".{dest.name}.{os.getpid()}.", suffix=TEMPORARY_SUFFIX, dir=dest.parent)
    os.close(fd)
    return Path(tmp)


def _process_alive(pid: int) -> bool:
    """Whether process ``pid`` runs on this machine (signal 0 is a check that sends nothing)."""
    if pid == os.getpid():
        return True
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:  # another user's process: alive
        return True
    except (OverflowError, ValueError):  # a pid no system has
        return False
    return True


def stale_temporaries(dest: str | os.PathLike, now: float | None = None) -> list[Path]:
    """The temporaries beside ``dest`` left by writes of it that can no longer finish.

    One with a pid in its name is stale when that process is gone; one without (the older
    naming) when it is older than :data:`STALE_AGE_S`. Temporaries of other files, and those
    of live processes (this one included), are never listed.
    """
    dest = Path(dest)
    now = time.time() if now is None else now
    pattern = re.compile(rf"\.{re.escape(dest.name)}\.(?:(\d+)\.)?{_RANDOM}{re.escape(TEMPORARY_SUFFIX)}")
    stale = []
    try:
        entries = list(os.scandir(dest.parent))
    except OSError:
        return []
    for entry in entries:
        match = pattern.fullmatch(entry.name)
        if match is None:
            continue
        try:
            if not entry.is_file(follow_symlinks=False):
                continue
            if match.group(1) is not None:
                gone = not _process_alive(int(match.group(1)))
            else:
                gone = now - entry.stat(follow_symlinks=False).st_mtime > STALE_AGE_S
        except OSError:
            continue
        if gone:
            stale.append(Path(entry.path))
    return stale


def remove_stale_temporaries(dest: str | os.PathLike) -> None:
    """Remove :func:`stale_temporaries` of ``dest``; never fails (a write that succeeded stays a success)."""
    for path in stale_temporaries(dest):
        with contextlib.suppress(OSError):
            path.unlink()


def _naming_destination(exc: OSError, temporaries: list[Path], dests: list[Path]) -> OSError:
    """``exc`` with the destination as its file name when it named a temporary or no file at all.

    A full disk is reported by pyarrow, numpy and file writes without the file's name (or with
    the temporary's, which the user never asked for); the one-line error must name the product.
    """
    named = None if exc.filename is None else str(exc.filename)
    if named is not None and named not in {str(t) for t in temporaries}:
        return exc
    dest = next((d for t, d in zip(temporaries, dests) if str(t) == named), None)
    where = dest if dest is not None else (dests[0] if len(dests) == 1 else ", ".join(str(d) for d in dests))
    renamed = OSError(exc.errno, exc.strerror or str(exc), str(where))
    renamed.__cause__ = exc
    return renamed


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


@contextlib.contextmanager
def atomic_path(dest: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``dest``; rename it to ``dest`` on success."""
    with atomic_paths(dest) as (tmp,):
        yield tmp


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
            temps.append(_temporary(dest))
        yield tuple(temps)
        # mkstemp creates the file 0600; give it the permissions a plain open() would.
        mode = 0o666 & ~_umask()
        for tmp in temps:
            os.chmod(tmp, mode)
        for tmp, dest in zip(temps, paths):
            os.replace(tmp, dest)
    except BaseException as exc:
        for tmp in temps:
            with contextlib.suppress(FileNotFoundError):
                tmp.unlink()
        if isinstance(exc, OSError):
            renamed = _naming_destination(exc, temps, paths)
            if renamed is not exc:
                raise renamed from exc
        raise
    for dest in paths:
        remove_stale_temporaries(dest)


def _file_key(path: str | os.PathLike) -> tuple[int, int] | None:
    """(device, inode) of the file at ``path`` (through symlinks), or None where there is none."""
    try:
        st = os.stat(path)
    except (FileNotFoundError, NotADirectoryError):
        return None
    return st.st_dev, st.st_ino


def refuse_overwrite_of_inputs(outs: str | os.PathLike | tuple | list, *inputs: str | os.PathLike,
                               option: str = "--out") -> None:
    """Raise InputError if any output would replace one of ``inputs``.

    ``outs`` is one output path or a sequence of them (a product and its companions).
    Files are compared by device and inode, so a symlink or a hard link to an input is
    caught as well as the same path written twice. Outputs that do not exist yet cannot
    be an input and pass.
    """
    out_list = [outs] if isinstance(outs, (str, os.PathLike)) else list(outs)
    # Each file is looked at once: a campaign of many events has many outputs and several inputs.
    files = {}
    for source in reversed([s for s in inputs if s is not None]):  # the first input named wins
        key = _file_key(source)
        if key is not None:
            files[key] = source
    if not files:
        return
    for out in out_list:
        source = files.get(_file_key(out))
        if source is not None:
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
