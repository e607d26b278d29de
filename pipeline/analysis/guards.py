"""Checks run before any work: one call each, one-line errors.

The analysis' arguments held in memory (telemetry, windows, spectra and peaks with their
metadata), as the Python API and the stages take them, raise TypeError or ValueError
(:mod:`spinsail.core.arguments`) naming the argument, the column or the metadata key. The
commands' inputs raise :class:`~spinsail.core.errors.InputError` naming the file (or option) and
what to do.
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable, Mapping, Sequence
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spinsail.core import arguments, products
from spinsail.core.atomic import refuse_overwrite_of_inputs
from spinsail.core.errors import InputError
from spinsail.core.schemas import SPECTRUM_AXES, SPECTRUM_QUANTITIES, spectrum_columns
from spinsail.core.telemetry import SOURCES
from spinsail.pipeline.analysis.spectrum import TAPERS

PEAK_NUMBERS = ("f_hz", "f_norm", "amplitude")  # finite in every peak record
# A spectrum may take at most this much memory [bytes] (as an MPM run: a third of the shared machine).
SPECTRUM_MEMORY_LIMIT_BYTES = 8 * 2**30
# Bytes per FFT point of an amplitude spectrum of two axes: the transform and its copies, and the
# output table (f, f_norm, amplitude and phase of wx and wy per bin, half as many bins as points).
SPECTRUM_BYTES_PER_POINT = 64
TELEMETRY_COLUMNS = ("t", "wx", "wy", "wz")
PEAK_OPTIONAL_NUMBERS = ("prominence", "f_unc_hz", "f_start_unc_hz", "half_width_hz", "mode_f_hz", "mode_f_norm", "mode_zeta")


# ---- arguments of the Python API (TypeError / ValueError naming the argument) ---------------------

# What the analysis reads of each product's metadata: key -> check(name, value). A missing key or
# a value of the wrong kind is refused naming ``meta['key']`` before any work.
_SOURCE = partial(arguments.choice, choices=SOURCES)
_OPTIONAL_NUMBER = partial(arguments.optional, arguments.real_number)
TELEMETRY_METADATA = {"source": _SOURCE, "sample_period_s": _OPTIONAL_NUMBER}
WINDOW_METADATA = {"source": _SOURCE, "sample_period_s": partial(arguments.positive, unit="s"),
                   "duration_s": partial(arguments.positive, unit="s"), "spin_rate_hz": _OPTIONAL_NUMBER}
SPECTRUM_METADATA = {
    "source": _SOURCE, "method": partial(arguments.choice, choices=tuple(SPECTRUM_QUANTITIES)),
    "quantity": partial(arguments.choice, choices=tuple(SPECTRUM_QUANTITIES.values())),
    "taper": partial(arguments.choice, choices=TAPERS), "spin_rate_hz": partial(arguments.positive, unit="Hz"),
    "resolution_hz": partial(arguments.positive, unit="Hz"), "bin_hz": partial(arguments.positive, unit="Hz"),
    "noise_spread_s": partial(arguments.positive, unit="s"),
}


def telemetry_frame(frame: Any, name: str = "frame") -> None:
    """Refuse telemetry held in memory that is not ``t`` [s, finite, strictly increasing] with
    ``wx``, ``wy``, ``wz`` [rad/s] of real numbers (NaN in a rate passes: the window refuses it)."""
    arguments.data_frame(name, frame, TELEMETRY_COLUMNS, real=True)
    arguments.one_d_array(f"{name}['t']", frame["t"], unit="s", increasing=True)


def telemetry_arguments(frame: Any, meta: Any, frame_name: str = "frame", meta_name: str = "meta") -> None:
    """:func:`telemetry_frame`, and ``meta`` its metadata (TELEMETRY_METADATA), as read_telemetry returns them."""
    telemetry_frame(frame, frame_name)
    arguments.record(meta_name, meta, TELEMETRY_METADATA, "the telemetry's metadata (a dict, as read_telemetry "
                                                          "returns it)")


def window_arguments(frame: Any, meta: Any, frame_name: str = "frame", meta_name: str = "wmeta") -> None:
    """Refuse a window held in memory that is not finite ``wx``, ``wy`` [rad/s] with its metadata
    (WINDOW_METADATA), as read_window or window_product give them."""
    arguments.data_frame(frame_name, frame, SPECTRUM_AXES, real=True)
    for c in SPECTRUM_AXES:
        arguments.one_d_array(f"{frame_name}[{c!r}]", frame[c], unit="rad/s")
    arguments.record(meta_name, meta, WINDOW_METADATA, "the window's metadata (a dict, as read_window returns it)")


def spectrum_arguments(frame: Any, meta: Any, frame_name: str = "spectrum", meta_name: str = "smeta") -> None:
    """Refuse a spectrum held in memory that is not its product's table (``f_hz`` [Hz] and the
    columns of its method, real numbers) with its metadata (SPECTRUM_METADATA)."""
    meta = arguments.record(meta_name, meta, SPECTRUM_METADATA, "the spectrum's metadata (a dict, as "
                                                                "read_spectrum returns it)")
    if SPECTRUM_QUANTITIES[meta["method"]] != meta["quantity"]:
        raise arguments.BadValue(f"{meta_name}: method {meta['method']!r} with quantity {meta['quantity']!r}; give "
                                 "the metadata the spectrum was made with")
    arguments.data_frame(frame_name, frame, list(spectrum_columns(meta["method"])), real=True)
    arguments.one_d_array(f"{frame_name}['f_hz']", frame["f_hz"], unit="Hz", increasing=True)


def window_pair(window: Any, name: str = "window") -> None:
    """Refuse a ``window`` argument that is not (window frame, window metadata), as read_window returns it."""
    what = "(window frame, window metadata), as read_window returns it"
    arguments.instance(name, window, tuple, what)
    if len(window) != 2:
        raise arguments.BadValue(f"{name}: a tuple of {len(window)} items; give {what}")
    window_arguments(window[0], window[1], f"{name}[0]", f"{name}[1]")


PEAKS_METADATA = {"axis": partial(arguments.choice, choices=SPECTRUM_AXES),
                  "spin_rate_hz": partial(arguments.positive, unit="Hz"),
                  "columns": partial(arguments.mapping, what="column -> unit, as peaks_product gives it")}


def peaks_arguments(table: Any, doc: Any, table_name: str = "table", doc_name: str = "doc") -> None:
    """Refuse a peaks table and document that are not as :func:`spinsail.read_peaks` returns them."""
    arguments.data_frame(table_name, table, ["rank", *PEAK_NUMBERS, "prominence", "f_unc_hz"], real=True)
    doc = arguments.record(doc_name, doc, PEAKS_METADATA, "the peaks document (a dict, as read_peaks returns it)")
    missing = [c for c in table.columns if c not in doc["columns"]] + \
        [c for c in doc["columns"] if c not in table.columns] + \
        ([] if "amplitude" in doc["columns"] else ["amplitude"])
    if missing:
        raise arguments.BadValue(f"{doc_name}['columns']: does not list the table's columns ({', '.join(missing)}); "
                                 "give the document made with the table")


# ---- inputs of the commands (InputError naming the file or option) ---------------------------------

def output_not_input(out: str | os.PathLike | None, option: str, inputs: Iterable[str | os.PathLike | None]) -> None:
    """Refuse an output path that is one of the inputs (the same file by path, symlink or hard link).

    Parameters
    ----------
    out : path or None
        The output the command would write (None: nothing to check).
    option : str
        The option that named it, e.g. ``"--out"``.
    inputs : paths
        The files the command reads (None entries are skipped).
    """
    if out is not None:
        refuse_overwrite_of_inputs(out, *[p for p in inputs if p is not None], option=option)


def writable_output(out: str | os.PathLike | None, option: str) -> None:
    """Refuse, before any work, an output path that names a folder or lies where no file can be made."""
    if out is None:
        return
    out = Path(out)
    if out.is_dir():
        raise InputError(f"{option} {out}: is a folder; give a file name")
    parent = out.parent
    while not parent.exists() and parent != parent.parent:
        parent = parent.parent
    if not parent.is_dir():
        raise InputError(f"{option} {out}: {parent} is a file, not a folder; fix the path")
    if not os.access(parent, os.W_OK | os.X_OK):
        raise InputError(f"{option} {out}: the folder {parent} is not writable; choose another path")


def spectrum_memory(n_samples: int, pad: float, path: str | os.PathLike) -> None:
    """Refuse an FFT of ``n_samples`` padded ``pad`` times whose memory would pass the limit."""
    need = SPECTRUM_BYTES_PER_POINT * pad * n_samples
    if need > SPECTRUM_MEMORY_LIMIT_BYTES:
        raise InputError(f"{path}: a spectrum of {n_samples} samples padded x{pad:g} needs about "
                         f"{need / 2**30:.3g} GiB, beyond the limit of {SPECTRUM_MEMORY_LIMIT_BYTES / 2**30:g} GiB; "
                         "lower --pad or cut a shorter window (docs/errors.md, limits)")


def read_table(path: str | os.PathLike, columns: Sequence[str], hint: str) -> pd.DataFrame:
    """A CSV table with at least ``columns``; InputError naming the file (and what is missing) otherwise."""
    frame = products.read_csv(path, kind="a CSV table", hint=hint)
    missing = [c for c in columns if c not in frame.columns]
    if missing or frame.empty:
        what = f"no column(s) {', '.join(missing)}" if missing else "no rows"
        raise InputError(f"{path}: {what}; {hint}")
    return frame


def snapshot_arrays(t: np.ndarray, x: np.ndarray, triangles: np.ndarray, path: str | os.PathLike) -> None:
    """Refuse snapshot arrays that are not (n,) times [s], (n, N, 3) positions [m] and (M, 3) node indices."""
    hint = "give the RUN.snapshots.npz written by spinsail mpm run"
    if t.ndim != 1 or t.size < 1 or x.ndim != 3 or x.shape[0] != t.size or x.shape[2] != 3 or x.shape[1] < 3:
        raise InputError(f"{path}: snapshots of shapes t {t.shape}, x {x.shape}: expected (n,) and (n, N, 3) with "
                         f"n >= 1; {hint}")
    if (triangles.ndim != 2 or triangles.shape[1] != 3 or triangles.shape[0] < 1
            or not np.issubdtype(triangles.dtype, np.integer)
            or triangles.min() < 0 or triangles.max() >= x.shape[1]):
        raise InputError(f"{path}: triangles {triangles.shape} are not (M, 3) indices of the {x.shape[1]} "
                         f"particles; {hint}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(x))):
        raise InputError(f"{path}: snapshots hold non-finite times or positions; {hint}")


def enough_rows(frame: pd.DataFrame, minimum: int, path: str | os.PathLike, what: str) -> None:
    """Refuse a table with fewer than ``minimum`` rows; ``what`` says what needs them."""
    if len(frame) < minimum:
        raise InputError(f"{path}: {len(frame)} row(s); {what} needs at least {minimum}; give a longer record")


def finite_columns(frame: pd.DataFrame, columns: Sequence[str], path: str | os.PathLike, hint: str) -> None:
    """Refuse NaN or infinite values in ``columns`` (naming the first bad row)."""
    for c in columns:
        if c not in frame.columns:
            continue
        values = frame[c].to_numpy(dtype=np.float64)
        bad = ~np.isfinite(values)
        if bad.any():
            row = int(np.argmax(bad))
            raise InputError(f"{path}: column {c!r} has {int(bad.sum())} non-finite value(s), first at row {row} "
                             f"({float(values[row])!r}); {hint}")


def _is_number(value: Any) -> bool:
    return not isinstance(value, bool) and isinstance(value, (int, float))


def peaks_document(doc: Any, path: str | os.PathLike, full: bool = True) -> None:
    """Refuse anything that is not a peaks JSON as ``spinsail peaks --out X.json`` writes it.

    The document must be an object with ``product = "peaks"``, a positive ``spin_rate_hz`` [Hz]
    and ``peaks``: a list of records whose ``rank`` is an integer >= 1 and whose ``f_hz`` [Hz],
    ``f_norm`` [1] and ``amplitude`` are finite numbers (the optional numeric fields are numbers
    or null). With ``full`` False only ``peaks`` with finite ``f_norm`` and ``amplitude`` is required.
    """
    hint = "give the .json written by spinsail peaks --out"
    if not isinstance(doc, Mapping):
        raise InputError(f"{path}: a peaks file is a JSON object, not {type(doc).__name__}; {hint}")
    if full and doc.get("product") != "peaks":
        raise InputError(f"{path}: not a peaks file (product {doc.get('product')!r}); {hint}")
    spin = doc.get("spin_rate_hz")
    if full and not (_is_number(spin) and math.isfinite(spin) and spin > 0):
        raise InputError(f"{path}: spin_rate_hz {spin!r}: expected a positive number of Hz; rerun spinsail peaks "
                         "on a spectrum with a spin estimate")
    if "peaks" not in doc:
        raise InputError(f"{path}: no 'peaks' key; {hint}")
    peaks = doc["peaks"]
    if not isinstance(peaks, list):
        raise InputError(f"{path}: peaks: expected a list of records; got {type(peaks).__name__}; {hint}")
    for i, rec in enumerate(peaks):
        if not isinstance(rec, Mapping):
            raise InputError(f"{path}: peaks[{i}]: expected a record; got {rec!r}")
        rank = rec.get("rank", 1 if not full else None)
        if isinstance(rank, bool) or not isinstance(rank, int) or rank < 1:
            raise InputError(f"{path}: peaks[{i}].rank: expected an integer >= 1; got {rank!r}")
        for key in PEAK_NUMBERS if full else ("f_norm", "amplitude"):
            v = rec.get(key)
            if not (_is_number(v) and math.isfinite(v)):
                raise InputError(f"{path}: peaks[{i}].{key}: expected a finite number; got {v!r}")
        if rec.get("f_hz", 0.0) < 0 or rec["f_norm"] < 0:
            raise InputError(f"{path}: peaks[{i}]: negative frequency; {hint}")
        for key in PEAK_OPTIONAL_NUMBERS:
            v = rec.get(key)
            if v is not None and not (_is_number(v) and math.isfinite(v)):
                raise InputError(f"{path}: peaks[{i}].{key}: expected a finite number or null; got {v!r}")
