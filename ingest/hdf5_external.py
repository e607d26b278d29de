"""What an HDF5 file (NetCDF-4 included: it is HDF5 inside) names outside itself, checked before HDF5 opens it.

HDF5 follows three kinds of reference to other files on its own: an external link (a group member
that lives in another file), external storage (a dataset whose bytes are in raw files) and a
virtual dataset (one mapped from datasets of other files). Followed blindly, one naming a pipe
blocks ingest forever, and one naming a device or any other file of the machine reads that data
into the product. So they are refused, naming the file, the object and what it names, unless the
mapping allows them (``[file] allow_external = true``); then every file they may name is checked
as the HDF5 file itself is (:func:`spinsail.core.inputs.input_file`: a regular file within its
limit) before HDF5 may open it, and the files reached so are checked in turn.

HDF5 looks for such a file in several places: its name as given (relative to the working
folder), the folder of the file that names it, and the prefixes of the environment variables
``HDF5_EXT_PREFIX`` (links), ``HDF5_EXTFILE_PREFIX`` (external storage) and ``HDF5_VDS_PREFIX``
(virtual sources). Every place that holds something is checked, and a reference whose file is in
none of them is refused (HDF5 reads fill values for a missing virtual source, silently).
"""

from __future__ import annotations

import os
from pathlib import Path

from spinsail.core.errors import InputError
from spinsail.core.inputs import input_file

# Files and virtual sources reached through the references of one input, in all: telemetry that
# spreads over more is not what a mapping describes, and a chain or loop of references must end.
MAX_LINKED_FILES = 64
ALLOW_KEY = "[file] allow_external = true"
_ENV = {"link": "HDF5_EXT_PREFIX", "storage": "HDF5_EXTFILE_PREFIX", "virtual": "HDF5_VDS_PREFIX"}


def places(name: str, parent: Path, reference: str) -> list[Path]:
    """Where HDF5 may look for the file ``name`` that a ``reference`` (link, storage, virtual) in ``parent`` names."""
    given = Path(name)
    tails = [given, Path(given.name)] if given.is_absolute() else [given]
    prefixes = [Path(p.replace("${ORIGIN}", str(parent))) for p in os.environ.get(_ENV[reference], "").split(":")
                if p]
    found = [given, *(base / tail for base in (*prefixes, parent, Path.cwd()) for tail in tails
                      if not tail.is_absolute())]
    return list(dict.fromkeys(found))


def checked_places(name: str, parent: Path, reference: str, where: str, kind: str) -> list[Path]:
    """The places of ``name`` that hold something, each checked by ``input_file``; InputError if none does."""
    found = [p for p in places(name, parent, reference) if os.path.lexists(p)]
    if not found:
        raise InputError(f"{where} names the file {name!r}, which is not found (looked in "
                         f"{', '.join(map(str, places(name, parent, reference)))}); give the file beside it")
    for place in found:
        try:
            input_file(place, kind)
        except InputError as exc:
            raise InputError(f"{where} names {place}, which is refused: {exc}") from None
    return found


def _refused(where: str, what: str) -> InputError:
    return InputError(f"{where} is {what}; spinsail reads only the file it is given: copy the data into it "
                      f"(h5copy, nccopy) or, if you trust what it names, set {ALLOW_KEY} in the mapping")


def check_links(h5py, f, path: Path, allow: bool, kind: str, budget: list[int] | None = None) -> None:
    """Refuse the external links of the open file ``f`` (of ``path``), or check the files they name and theirs."""
    budget = [MAX_LINKED_FILES] if budget is None else budget
    external: list[bytes] = []
    # The links' kinds only, from HDF5's own walk (it follows no soft or external link); anything
    # that raised inside the walk's callback would reach Python as a SystemError.
    f.id.links.visit(lambda name, info: external.append(name) if info.type == h5py.h5l.TYPE_EXTERNAL else None,
                     info=True)
    for raw_name in external:
        filename, target_path = (part.decode("utf-8", "replace") for part in f.id.links.get_val(raw_name))
        where = f"{path}: {raw_name.decode('utf-8', 'replace')!r}"
        if not allow:
            raise _refused(where, f"an external link to {target_path!r} in the file {filename!r}")
        for target in checked_places(filename, Path(path).parent, "link", where, kind):
            with _open_linked(h5py, target, budget, where) as linked:
                check_links(h5py, linked, target, allow, kind, budget)


def _open_linked(h5py, target: Path, budget: list[int], where: str):
    _spend(budget, where)
    try:
        return h5py.File(target, "r")
    except (OSError, ValueError) as exc:
        raise InputError(f"{where} names {target}, which is not an HDF5 file ({' '.join(str(exc).split())[:200]})"
                         ) from None


def _spend(budget: list[int], where: str) -> None:
    budget[0] -= 1
    if budget[0] < 0:
        raise InputError(f"{where}: its references reach more than {MAX_LINKED_FILES} files and datasets; "
                         "give one file with the telemetry")


def check_storage(h5py, ds, path: Path, name: str, allow: bool, kind: str, budget: list[int] | None = None) -> None:
    """Refuse a dataset ``ds`` (``name`` in ``path``) stored outside the file, or check the files it is read from."""
    budget = [MAX_LINKED_FILES] if budget is None else budget
    where = f"{path}: {name!r}"
    external = ds.external
    if external:
        if not allow:
            raise _refused(where, f"a dataset stored in the external file(s) "
                                  f"{', '.join(repr(str(e[0])) for e in external)}")
        for stored_in, _offset, _size in external:
            checked_places(str(stored_in), Path(path).parent, "storage", where, kind)
    if not ds.is_virtual:
        return
    sources = ds.virtual_sources()
    if not allow:
        shown = ", ".join(f"{s.dset_name!r} in {s.file_name!r}" for s in sources[:5])
        raise _refused(where, f"a virtual dataset mapped from {shown or 'no source'}")
    for source in sources:
        _spend(budget, where)
        if source.file_name == ".":
            _check_source(h5py, ds.file, Path(path), source.dset_name, allow, kind, budget)
            continue
        for target in checked_places(source.file_name, Path(path).parent, "virtual", where, kind):
            with _open_linked(h5py, target, budget, where) as linked:
                check_links(h5py, linked, target, allow, kind, budget)
                _check_source(h5py, linked, target, source.dset_name, allow, kind, budget)


def _check_source(h5py, f, path: Path, name: str, allow: bool, kind: str, budget: list[int]) -> None:
    inner = f.get(name)
    if isinstance(inner, h5py.Dataset):
        check_storage(h5py, inner, path, name, allow, kind, budget)
