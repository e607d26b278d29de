"""The peaks stage: a spectrum's ranked peaks, with the window's modes where asked (in memory:
:func:`peaks_product`, :func:`peaks`; file to file: :func:`pick_peaks`; :func:`write_peaks`,
:func:`read_peaks`)."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spinsail.core import arguments, products
from spinsail.core.errors import InputError
from spinsail.core.products import json_safe
from spinsail.core.schemas import PEAK_COLUMNS, SPECTRUM_AXES, peak_units
from spinsail.core.telemetry import DEFAULT_SOURCE, source_label
from spinsail.pipeline.analysis import guards, modal
from spinsail.pipeline.analysis.chain.inputs import (PEAK_OPTIONS, SPECTRUM_OPTIONS, WINDOW_OPTIONS, _one_of,
                                                     _split_options, _with)
from spinsail.pipeline.analysis.chain.spectrum import SpectrumParams, _spectrum, read_spectrum
from spinsail.pipeline.analysis.chain.window import read_window
from spinsail.pipeline.analysis.peaks import (DEFAULT_FLOOR_FACTOR, DEFAULT_MAX_PEAKS, DEFAULT_REL_PROMINENCE,
                                              find_spectral_peaks, window_start_spread)
from spinsail.pipeline.analysis.results import Peaks, Spectrum
from spinsail.pipeline.analysis.spectrum import DEFAULT_PAD


DEFAULT_F_MIN_BINS = 5.0  # below 5/T the detrending residue of the bias wander dominates
# The peaks CSV is for people and spreadsheets: nine significant digits (the JSON keeps every digit).
PEAKS_FLOAT_FORMAT = "%.9g"


# ---- peaks -----------------------------------------------------------------------------------

@dataclass(frozen=True)
class PeakParams:
    """How peaks are picked (see :func:`spinsail.pipeline.analysis.peaks.find_spectral_peaks`).

    Parameters
    ----------
    axis : str, optional
        ``"wx"`` or ``"wy"``; default the event's axis, else wx.
    f_min_hz, f_max_hz : float, optional
        The band searched [Hz]; default from 5 / T to the Nyquist frequency.
    floor_factor : float
        A peak's prominence must exceed this many times the noise floor (the spectrum's median) [1].
    rel_prominence : float
        ... and this share of the highest peak [1], in [0, 1].
    min_prominence : float
        Smallest prominence in the spectrum's unit ([rad/s], or [(rad/s)^2/Hz] for a PSD).
    max_peaks : int
        At most this many peaks, the highest first.
    modal_f_max_hz : float, optional
        Upper edge of the matrix-pencil band [Hz]; default 1.25 times the highest peak's frequency.

    Examples
    --------
    >>> import spinsail
    >>> spinsail.PeakParams(max_peaks=5).max_peaks
    5
    """

    axis: str | None = None  # wx or wy; default the event's axis, else wx
    f_min_hz: float | None = None  # default DEFAULT_F_MIN_BINS / T
    f_max_hz: float | None = None  # default Nyquist
    floor_factor: float = DEFAULT_FLOOR_FACTOR
    rel_prominence: float = DEFAULT_REL_PROMINENCE
    min_prominence: float = 0.0
    max_peaks: int = DEFAULT_MAX_PEAKS
    modal_f_max_hz: float | None = None  # matrix pencil band; default 1.25 x the highest peak

    def __post_init__(self) -> None:
        arguments.optional(arguments.choice, "axis", self.axis, choices=SPECTRUM_AXES)
        # A band that lies outside the spectrum is refused against it, naming both edges.
        arguments.optional(arguments.non_negative, "f_min_hz", self.f_min_hz, unit="Hz")
        arguments.optional(arguments.positive, "f_max_hz", self.f_max_hz, unit="Hz")
        arguments.non_negative("floor_factor", self.floor_factor, unit="(times the noise floor)")
        arguments.fraction("rel_prominence", self.rel_prominence)
        arguments.non_negative("min_prominence", self.min_prominence, unit="(the spectrum's unit)")
        arguments.integer("max_peaks", self.max_peaks, min=1, max=arguments.MAX_COUNT)
        arguments.optional(arguments.positive, "modal_f_max_hz", self.modal_f_max_hz, unit="Hz")
        if self.f_min_hz is not None and self.f_max_hz is not None and self.f_min_hz >= self.f_max_hz:
            raise arguments.BadValue(f"f_min_hz = {self.f_min_hz:g}, f_max_hz = {self.f_max_hz:g}: an empty band; "
                                     "give f_min_hz < f_max_hz [Hz]")


def record_gaps(smeta: dict[str, Any]) -> tuple[float | None, np.ndarray | None]:
    """(sample period [s], filled gaps as rows n0, n1 [sample index]) of the record an FFT spectrum was taken of.

    Each gap is given by the known samples its filling was interpolated between, counted from
    the record's first sample. (None, None) for a Welch PSD; no gaps when the spectrum's
    metadata does not list them (a spectrum of a gap-free record, or one made before they were recorded).
    """
    if smeta.get("method") != "fft":
        return None, None
    window = smeta.get("window") or {}
    n = smeta.get("n_samples")
    dt = window.get("sample_period_s") or (float(smeta["duration_s"]) / n if n else None)
    if dt is None:
        return None, None
    filled = window.get("gaps_filled_s") or []
    start = window.get("start_s")
    if not filled or start is None:
        return float(dt), None
    rows = (np.asarray(filled, dtype=np.float64).reshape(-1, 2) - float(start)) / float(dt)
    return float(dt), rows


def peak_table(spectrum: pd.DataFrame, smeta: dict[str, Any], params: PeakParams = PeakParams()) -> pd.DataFrame:
    """Peaks of one axis of a spectrum (frame, metadata): rank, f_hz, f_norm, amplitude, prominence, f_unc_hz."""
    axis = params.axis or smeta.get("axis") or "wx"
    power = smeta["quantity"] == "psd"
    column = f"{'psd' if power else 'amp'}_{axis}"
    if column not in spectrum.columns:
        raise InputError(f"axis {axis!r}: the spectrum has no column {column}; choose wx or wy")
    phase = spectrum[f"phase_{axis}"].to_numpy() if f"phase_{axis}" in spectrum.columns else None
    resolution = float(smeta["resolution_hz"])
    dt, gaps = record_gaps(smeta)
    result = find_spectral_peaks(
        spectrum["f_hz"].to_numpy(), spectrum[column].to_numpy(), float(smeta["bin_hz"]), resolution,
        float(smeta["noise_spread_s"]), phase=phase, taper=smeta["taper"], power=power,
        f_min_hz=DEFAULT_F_MIN_BINS * resolution if params.f_min_hz is None else params.f_min_hz,
        f_max_hz=math.inf if params.f_max_hz is None else params.f_max_hz,
        floor_factor=params.floor_factor, rel_prominence=params.rel_prominence,
        min_prominence=params.min_prominence, max_peaks=params.max_peaks,
        sample_period_s=dt, gaps=gaps,
    )
    table = pd.DataFrame(result)
    table.insert(2, "f_norm", table["f_hz"] / float(smeta["spin_rate_hz"]))
    return table


def modal_estimates(window: pd.DataFrame, wmeta: dict[str, Any], smeta: dict[str, Any], table: pd.DataFrame,
                    axis: str, f_max_hz: float | None, window_file: str = "window") -> dict[str, np.ndarray]:
    """Matrix-pencil modes of the window a spectrum was taken from, as many as there are FFT peaks."""
    recorded = smeta.get("window") or {}
    for key in ("start_s", "duration_s", "raw_file"):
        if recorded.get(key) != wmeta.get(key):
            raise InputError(f"{window_file}: not the window the spectrum was taken from ({key} "
                             f"{wmeta.get(key)!r} vs {recorded.get(key)!r}); give --modal {smeta.get('window_file')}")
    if table.empty:
        raise InputError("no FFT peaks to put modes beside; lower --floor-factor or --rel-prominence")
    if f_max_hz is None:
        f_max_hz = min(1.25 * float(table["f_hz"].max()), 0.45 / float(wmeta["sample_period_s"]))
    return modal.estimate_modes(window[axis].to_numpy(), float(wmeta["sample_period_s"]), f_max_hz, len(table))


def start_sensitivity(window: pd.DataFrame, wmeta: dict[str, Any], smeta: dict[str, Any], table: pd.DataFrame,
                      axis: str, params: PeakParams = PeakParams()) -> np.ndarray:
    """Window-start sensitivity [Hz] of each peak of ``table``
    (:func:`spinsail.pipeline.analysis.peaks.window_start_spread`).

    The window's ``axis`` rate, cut at DEFAULT_START_SHIFTS starts over DEFAULT_START_SPAN of
    it, each spectrum taken with the spectrum's taper and padding; a peak is followed within
    max(3 f_unc, 1 / T) of its frequency.
    """
    dt = float(wmeta["sample_period_s"])
    tol = np.maximum(3.0 * table["f_unc_hz"].to_numpy(), float(smeta["resolution_hz"]))
    return window_start_spread(window[axis].to_numpy(), dt, table["f_hz"].to_numpy(), tol,
                               taper=smeta["taper"], pad=float(smeta.get("pad") or DEFAULT_PAD),
                               f_min_bins=DEFAULT_F_MIN_BINS, floor_factor=params.floor_factor,
                               rel_prominence=params.rel_prominence, max_peaks=params.max_peaks)


def peaks_product(spectrum: pd.DataFrame, smeta: dict[str, Any], params: PeakParams = PeakParams(), *,
                  window: tuple[pd.DataFrame, dict[str, Any]] | None = None, spectrum_file: str | None = None,
                  window_file: str | None = None) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Peaks of a spectrum held in memory, with matrix-pencil modes beside them when its ``window`` is given.

    Parameters
    ----------
    spectrum : pandas.DataFrame
        A spectrum (``f_hz`` [Hz] and the axis' amplitude [rad/s] or PSD), as :func:`spectrum_product` returns it.
    smeta : dict
        Its metadata.
    params : PeakParams
        How peaks are picked.
    window : tuple of (pandas.DataFrame, dict), optional
        The window the spectrum was taken of: adds the modes (``mode_f_hz`` [Hz], ``mode_zeta`` [1])
        and the window-start sensitivity ``f_start_unc_hz`` [Hz].
    spectrum_file, window_file : str, optional
        File names, recorded in the document.

    Returns
    -------
    peaks : pandas.DataFrame
        One row per peak, highest first: ``rank``, ``f_hz`` [Hz], ``f_norm`` [1], ``amplitude`` and
        ``prominence`` [rad/s, or (rad/s)^2/Hz], ``f_unc_hz`` [Hz, 1 sigma].
    doc : dict
        The peaks document :func:`write_peaks` writes: ``peaks`` records, ``columns`` (column -> unit),
        ``spin_rate_hz`` [Hz], source, axis, event, modes.

    Examples
    --------
    >>> import numpy as np, pandas as pd
    >>> import spinsail
    >>> from spinsail.core.telemetry import make_metadata
    >>> t = np.arange(4000.0)  # [s], one sample a second
    >>> mode = 2 * np.pi * 0.0356 * t  # a mode at 0.0356 Hz
    >>> frame = pd.DataFrame({"t": t, "wx": 1e-3 * np.sin(mode), "wy": 1e-3 * np.cos(mode),
    ...                       "wz": np.full(t.size, 2 * np.pi * 0.04)})  # [rad/s], spin 0.04 Hz
    >>> meta = make_metadata(frame, source="surrogate", spacecraft="demo", epoch_utc=None)
    >>> window, wmeta, _ = spinsail.window_product(frame, meta, spinsail.WindowParams(start_s=0.0, duration_s=4000.0))
    >>> peaks, doc = spinsail.peaks_product(*spinsail.spectrum_product(window, wmeta))
    >>> peaks[["rank", "f_hz", "f_norm", "amplitude"]].round(4)
       rank    f_hz  f_norm  amplitude
    0     1  0.0356    0.89      0.001
    >>> doc["product"], doc["columns"]["f_hz"]
    ('peaks', 'Hz')
    """
    guards.spectrum_arguments(spectrum, smeta)
    arguments.instance("params", params, PeakParams, "a spinsail.PeakParams")
    if window is not None:
        guards.window_pair(window)
    arguments.optional(arguments.text, "spectrum_file", spectrum_file)
    arguments.optional(arguments.text, "window_file", window_file)
    axis = params.axis or smeta.get("axis") or "wx"
    table = peak_table(spectrum, smeta, PeakParams(**{**asdict(params), "axis": axis}))
    modes = None
    if window is not None:
        modes = modal_estimates(window[0], window[1], smeta, table, axis, params.modal_f_max_hz,
                                window_file or "window")
        matched = modal.match_modes(table["f_hz"].to_numpy(),
                                    np.maximum(3.0 * table["f_unc_hz"].to_numpy(), float(smeta["resolution_hz"])),
                                    modes)
        table["mode_f_hz"] = matched["mode_f_hz"]
        table["mode_f_norm"] = matched["mode_f_hz"] / float(smeta["spin_rate_hz"])
        table["mode_zeta"] = matched["mode_zeta"]
    start = window is not None and smeta["method"] == "fft"
    if start:
        table["f_start_unc_hz"] = start_sensitivity(window[0], window[1], smeta, table, axis, params)
    units = peak_units(smeta["quantity"], modes is not None, start)
    columns = list(units)
    doc = json_safe({
        "product": "peaks",
        "source": smeta["source"],
        "notes": smeta.get("notes"),
        "spectrum_file": spectrum_file,
        "axis": axis,
        "method": smeta["method"],
        "spin_rate_hz": smeta["spin_rate_hz"],
        "resolution_hz": smeta["resolution_hz"],
        "event": (smeta.get("window") or {}).get("event"),
        "columns": units,
        "peaks": table[columns].to_dict(orient="records"),
        "modes": None if modes is None else pd.DataFrame(modes).to_dict(orient="records"),
    })
    return table[columns], doc


def peaks(data: Any, wx: Any = None, wy: Any = None, wz: Any = None, *, meta: dict[str, Any] | None = None,
          params: PeakParams = PeakParams(), modal: bool = False,
          window: tuple[pd.DataFrame, dict[str, Any]] | None = None, start: Any = None, duration: Any = None,
          event: Any = None, spectrum_params: SpectrumParams = SpectrumParams(),
          source: str = DEFAULT_SOURCE, spectrum_file: str | None = None, window_file: str | None = None,
          start_s: float | None = None, duration_s: float | None = None, **options: Any) -> Peaks:
    """Ranked peaks of a spectrum, or of telemetry held in memory (its spectrum taken first).

    Parameters
    ----------
    data : Spectrum, pandas.DataFrame or array_like
        A :class:`Spectrum` (from :func:`spectrum`); a spectrum DataFrame (``f_hz`` [Hz] ..., with
        ``meta`` its metadata, as :func:`read_spectrum` returns them); or anything
        :func:`spectrum` takes: time ``t`` [s] with ``wx``, ``wy``, ``wz`` [rad/s], or a
        telemetry or window DataFrame.
    wx, wy, wz : array_like, optional
        Body rates [rad/s], with ``data`` the time [s] as an array.
    meta : dict, optional
        The metadata of a DataFrame ``data`` (a spectrum's, a window's or the telemetry's).
    params : PeakParams
        How peaks are picked (band [Hz], thresholds, axis).
    modal : bool
        Also estimate the window's modes by matrix pencil (``mode_f_hz`` [Hz], ``mode_zeta`` [1]) and
        the window-start sensitivity ``f_start_unc_hz`` [Hz]; needs the window, which a Spectrum made
        in memory carries.
    window : tuple of (pandas.DataFrame, dict), optional
        The window the spectrum was taken of (as :func:`read_window` returns it): implies ``modal``.
    start, duration, event : optional
        The span of telemetry to cut, as :func:`spectrum` takes them; default all of it.
    spectrum_params : SpectrumParams
        How the spectrum of telemetry or a window is taken.
    source : str
        What arrays are, when no metadata is given: ``"flight"``, ``"surrogate"``, ``"mpm"`` or
        ``"unknown"`` (the default: a default never claims flight data).
    spectrum_file, window_file : str, optional
        File names, recorded in the document.
    start_s, duration_s : float, optional
        The earlier names of ``start`` and ``duration``.
    **options
        Settings as keywords: ``axis``, ``max_peaks``, ``f_min_hz``, ``f_max_hz``, ``floor_factor``,
        ``rel_prominence``, ``min_prominence``, ``modal_f_max_hz`` (:class:`PeakParams`, over
        ``params``); for telemetry also the window's and the spectrum's (``method``, ``max_gap_s``,
        ... as :func:`spectrum` takes them).

    Returns
    -------
    Peaks
        Highest first: ``rank``, ``frequency_hz`` [Hz], ``f_norm`` [1, f / f_spin], ``amplitude`` and
        ``prominence`` in ``amplitude_unit``, ``f_unc_hz`` [Hz, 1 sigma], ``spin_rate_hz`` [Hz],
        ``columns`` (all columns by name) and ``metadata`` (the peaks document); ``to_frame()`` is the
        peaks table, ``to_xarray()`` a Dataset with CF ``units``.

    Examples
    --------
    >>> import numpy as np
    >>> import spinsail
    >>> t = np.arange(4000.0)  # [s], one sample a second
    >>> mode = 2 * np.pi * 0.0356 * t  # a mode at 0.0356 Hz
    >>> wz = np.full(t.size, 2 * np.pi * 0.04)  # [rad/s], spin 0.04 Hz
    >>> p = spinsail.peaks(t, 1e-3 * np.sin(mode), 1e-3 * np.cos(mode), wz)
    >>> p.frequency_hz.round(4).tolist(), p.f_norm.round(3).tolist(), p.amplitude.round(4).tolist(), p.amplitude_unit
    ([0.0356], [0.89], [0.001], 'rad/s')
    >>> p.to_frame().columns.tolist()
    ['rank', 'f_hz', 'f_norm', 'amplitude', 'prominence', 'f_unc_hz']
    """
    arguments.instance("params", params, PeakParams, "a spinsail.PeakParams")
    arguments.instance("modal", modal, bool, "True or False")
    arguments.instance("spectrum_params", spectrum_params, SpectrumParams, "a spinsail.SpectrumParams")
    split = _split_options(options, PEAK_OPTIONS + WINDOW_OPTIONS + SPECTRUM_OPTIONS, "peaks")
    params = _with(params, split["peaks"])
    spectrum_params = _with(spectrum_params, split["spectrum"])
    span = _one_of("start", start, "start_s", start_s), _one_of("duration", duration, "duration_s", duration_s)
    arguments.optional(arguments.text, "spectrum_file", spectrum_file)
    arguments.optional(arguments.text, "window_file", window_file)
    if window is not None:
        guards.window_pair(window)
    made = None
    taken = [name for (x, name) in (*span, (event, "event")) if x is not None]
    taken += list(split["window"]) + list(split["spectrum"])
    if taken and (isinstance(data, Spectrum) or (isinstance(data, pd.DataFrame) and "f_hz" in data.columns)):
        raise arguments.BadValue(f"{', '.join(taken)}: given with a spectrum; they say how telemetry is cut and "
                                 "its spectrum taken: give them to spinsail.spectrum, or peaks of telemetry")
    if isinstance(data, Spectrum):
        given = [name for name, x in (("wx", wx), ("wy", wy), ("wz", wz), ("meta", meta)) if x is not None]
        if given:
            raise arguments.BadValue(f"{', '.join(given)}: given with a Spectrum, which carries its own metadata; "
                                     "give the Spectrum alone")
        made = data
    elif isinstance(data, pd.DataFrame) and "f_hz" in data.columns:
        if meta is None:
            raise arguments.BadValue("meta: not given; a spectrum DataFrame needs its metadata: meta=smeta, as "
                                     "read_spectrum returns it")
        guards.spectrum_arguments(data, meta, "data", "meta")
        table, smeta = data, meta
    else:
        made = _spectrum(data, wx, wy, wz, meta, *span, spectrum_params, source, None, "data",
                         window_options=split["window"], event=event)
    if made is not None:
        table, smeta = made.to_frame(), made.metadata
    if modal and window is None:
        window = made.window if made is not None else None
        if window is None:
            raise arguments.BadValue("modal=True needs the window the spectrum was taken of: give "
                                     "window=(frame, wmeta), as read_window returns it")
    frame, doc = peaks_product(table, smeta, params, window=window, spectrum_file=spectrum_file,
                               window_file=window_file)
    return Peaks.from_product(frame, doc)


def pick_peaks(spectrum_file: str | os.PathLike, out: str | os.PathLike | None = None,
               params: PeakParams = PeakParams(), *, modal_window: str | os.PathLike | None = None
               ) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Peaks of a spectrum file (with modes when ``modal_window`` is given), written to ``out`` if given.

    Parameters
    ----------
    spectrum_file : str or os.PathLike
        A spectrum file (:func:`take_spectrum`).
    out : str or os.PathLike, optional
        Where to write the peaks: ``.json`` (the machine form, :func:`read_peaks`) or ``.csv``.
    params : PeakParams
        How peaks are picked.
    modal_window : str or os.PathLike, optional
        The window file the spectrum was taken of: adds matrix-pencil modes and ``f_start_unc_hz`` [Hz].

    Returns
    -------
    peaks : pandas.DataFrame
        ``rank``, ``f_hz`` [Hz], ``f_norm`` [1, f / f_spin], ``amplitude``, ``prominence`` [rad/s],
        ``f_unc_hz`` [Hz, 1 sigma], highest first.
    doc : dict
        The peaks document (as written to ``out``).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> tel = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet").out
    >>> _ = spinsail.cut_window(tel, tmp / "w.parquet", start_s=6120.0, duration_s=10000.0)
    >>> _ = spinsail.take_spectrum(tmp / "w.parquet", tmp / "s.parquet")
    >>> peaks, doc = spinsail.pick_peaks(tmp / "s.parquet", tmp / "p.json")
    >>> peaks["f_norm"].round(3).tolist()  # [f / f_spin]: the surrogate's B0, B1, B2
    [0.89, 1.5, 1.99]
    """
    arguments.path("spectrum_file", spectrum_file)
    arguments.optional(arguments.path, "out", out)
    arguments.instance("params", params, PeakParams, "a spinsail.PeakParams")
    arguments.optional(arguments.path, "modal_window", modal_window)
    guards.output_not_input(out, "--out", [spectrum_file, modal_window])
    table, smeta = read_spectrum(spectrum_file)
    window = read_window(modal_window) if modal_window is not None else None
    result = peaks(table, meta=smeta, params=params, window=window, spectrum_file=str(spectrum_file),
                   window_file=None if modal_window is None else str(modal_window))
    table, doc = result.to_frame(), result.metadata
    if out is not None:
        write_peaks(table, doc, out)
    return table, doc


def write_peaks(table: pd.DataFrame, doc: dict[str, Any], out: str | os.PathLike) -> Path:
    """Write a peaks product: JSON (the machine form, read by :func:`read_peaks`) or CSV by the suffix."""
    out = Path(out)
    if out.suffix == ".json":
        return products.write_json(out, doc, kind="peaks")
    header = (f"spinsail peaks of {doc['axis']} ({source_label(doc['source'])}, source {doc['source']}), "
              f"spin {doc['spin_rate_hz']:.6g} Hz\n"
              "units: " + ", ".join(f"{k} [{v}]" for k, v in doc["columns"].items()))
    return products.write_csv(out, table, header_comment=header, float_format=PEAKS_FLOAT_FORMAT)


def read_peaks(path: str | os.PathLike) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A peaks JSON as :func:`write_peaks` writes it; strict about its shape.

    Parameters
    ----------
    path : str or os.PathLike
        The peaks JSON.

    Returns
    -------
    peaks : pandas.DataFrame
        ``rank``, ``f_hz`` [Hz], ``f_norm`` [1], ``amplitude``, ``prominence``, ``f_unc_hz`` [Hz]
        (and the modal columns where the file has them); units under ``doc["columns"]``.
    doc : dict
        The whole document (``spin_rate_hz`` [Hz], ``source``, ``axis``, ...).

    Raises
    ------
    spinsail.InputError
        Not a peaks JSON (not UTF-8, not JSON, a field missing or of the wrong type), naming the file.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> tel = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet").out
    >>> _ = spinsail.cut_window(tel, tmp / "w.parquet", start_s=6120.0, duration_s=10000.0)
    >>> _ = spinsail.take_spectrum(tmp / "w.parquet", tmp / "s.parquet")
    >>> _ = spinsail.pick_peaks(tmp / "s.parquet", tmp / "p.json")
    >>> peaks, doc = spinsail.read_peaks(tmp / "p.json")
    >>> doc["product"], doc["axis"], doc["columns"]["f_unc_hz"], len(peaks)
    ('peaks', 'wx', 'Hz (1 sigma)', 3)
    """
    path = arguments.path("path", path)
    doc = products.read_json(path, kind="peaks", hint=f"make it with spinsail peaks SPECTRUM --out {path.name}")
    guards.peaks_document(doc, path)
    frame = pd.DataFrame(doc["peaks"]) if doc["peaks"] else pd.DataFrame(
        {c: pd.Series(dtype=float) for c in PEAK_COLUMNS})
    for c in PEAK_COLUMNS:
        if c != "rank":
            frame[c] = frame[c].astype(float) if c in frame.columns else float("nan")
    return frame, doc

