"""The analysis chain as library functions: window -> spectrum -> peaks.

Each stage has an in-memory form (``*_product``: frames and metadata in, a frame and
its metadata out), and the spectrum and peaks an array form besides (:func:`spectrum`,
:func:`peaks`: arrays or DataFrames in, a :class:`~spinsail.pipeline.analysis.results.Spectrum`
or :class:`~spinsail.pipeline.analysis.results.Peaks` out, numpy arrays with their units). The
file forms (``cut_window``, ``take_spectrum``, ``pick_peaks``: paths in, the product written,
the same result returned) are thin wrappers over them. The CLI,
the campaign runner and the sweep workers all call these, so a window, a spectrum or
a peaks table means the same thing wherever it is made.

Products and their readers:

- window (Parquet, :data:`spinsail.core.schemas.WINDOW_COLUMNS`): :func:`read_window`;
- spectrum (Parquet, :func:`spinsail.core.schemas.spectrum_columns`): :func:`read_spectrum`;
- peaks (JSON, or CSV for people; columns :data:`spinsail.core.schemas.PEAK_COLUMNS`):
  :func:`write_peaks`, :func:`read_peaks`.
"""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from spinsail.core import arguments
from spinsail.core import products
from spinsail.core.errors import InputError
from spinsail.core.products import json_safe, read_product, write_parquet
from spinsail.core.schemas import (PEAK_COLUMNS, SPECTRUM_AXES, SPECTRUM_QUANTITIES, WINDOW_COLUMNS, peak_units,
                                   spectrum_columns)
from spinsail.core.telemetry import DEFAULT_SOURCE, SOURCES, make_metadata
from spinsail.core.telemetry import read_telemetry, source_label
from spinsail.pipeline.analysis import guards, modal, windows
from spinsail.pipeline.analysis.guards import TELEMETRY_COLUMNS
from spinsail.pipeline.analysis.events import Event
from spinsail.pipeline.analysis.results import Peaks, Spectrum
from spinsail.pipeline.analysis.peaks import (DEFAULT_FLOOR_FACTOR, DEFAULT_MAX_PEAKS, DEFAULT_REL_PROMINENCE,
                                              find_spectral_peaks, window_start_spread)
from spinsail.pipeline.analysis.spectrum import (DEFAULT_PAD, DEFAULT_WELCH_SEGMENT_FRACTION, TAPERS,
                                                 amplitude_spectrum, check_resolution, welch_psd)

DEFAULT_F_MIN_BINS = 5.0  # below 5/T the detrending residue of the bias wander dominates
METHODS = tuple(SPECTRUM_QUANTITIES)
# The peaks CSV is for people and spreadsheets: nine significant digits (the JSON keeps every digit).
PEAKS_FLOAT_FORMAT = "%.9g"


# ---- window ----------------------------------------------------------------------------------

@dataclass(frozen=True)
class WindowParams:
    """How a window is cut: span [s since the telemetry epoch] and gap handling.

    Parameters
    ----------
    start_s : float
        First sample of the window [s since the telemetry epoch].
    duration_s : float
        Length of the window [s], > 0.
    max_gap_s : float
        Longest gap filled by linear interpolation [s]; a longer one inside the window is refused.
    max_missing : float
        Largest share of filled samples in the window [1], in [0, 1].
    detrend_degree : int
        Degree of the polynomial trend removed from wx and wy (-1: none, 0: the mean), at most 10;
        wz loses at least its mean and drift (degree 1), the spin fit.

    Raises
    ------
    TypeError, ValueError
        A value of the wrong kind or out of its range, naming the field and the range.

    Examples
    --------
    >>> import spinsail
    >>> spinsail.WindowParams(start_s=6120.0, duration_s=10000.0)
    WindowParams(start_s=6120.0, duration_s=10000.0, max_gap_s=30.0, max_missing=0.05, detrend_degree=1)
    >>> spinsail.WindowParams(start_s=0.0, duration_s=-1.0)
    Traceback (most recent call last):
    ...
    spinsail.core.arguments.BadValue: duration_s = -1.0: out of range; give a number 1e-09 <= x <= 1e+12 s
    """

    start_s: float
    duration_s: float
    max_gap_s: float = windows.DEFAULT_MAX_GAP_S
    max_missing: float = windows.DEFAULT_MAX_MISSING
    detrend_degree: int = windows.DEFAULT_DETREND_DEGREE

    def __post_init__(self) -> None:
        arguments.finite_number("start_s", self.start_s, unit="s")
        arguments.positive("duration_s", self.duration_s, unit="s")
        arguments.non_negative("max_gap_s", self.max_gap_s, unit="s")
        arguments.fraction("max_missing", self.max_missing)
        arguments.integer("detrend_degree", self.detrend_degree, min=-1, max=arguments.MAX_DETREND_DEGREE)


def event_span(event: Event, meta: dict[str, Any]) -> tuple[float, float, dict[str, Any]]:
    """(start [s], duration [s], event metadata) of ``event``'s window in telemetry with ``meta``."""
    t_event = event.time_s(meta.get("epoch_utc"))
    return t_event + event.window_start_s, event.window_duration_s, {
        "name": event.name, "kind": event.kind, "t_s": t_event, "utc": event.utc}


def window_product(frame: pd.DataFrame, meta: dict[str, Any], params: WindowParams, *, axis: str = "wx",
                   event: dict[str, Any] | None = None, telemetry: str | None = None
                   ) -> tuple[pd.DataFrame, dict[str, Any], windows.Window]:
    """Cut a window from canonical telemetry held in memory.

    Short gaps are filled by linear interpolation and flagged; the spin rate (mean wz [Hz])
    and its drift [Hz/s] are estimated; the trend is removed from wx, wy, wz.

    Parameters
    ----------
    frame : pandas.DataFrame
        Canonical telemetry: ``t`` [s], ``wx``, ``wy``, ``wz`` [rad/s], as :func:`read_telemetry` returns it.
    meta : dict
        Its metadata (``sample_period_s`` [s], ``source``, ...).
    params : WindowParams
        The span [s] and the gap handling.
    axis : str
        The transverse rate whose spectrum the later stages take by default: ``"wx"`` or ``"wy"``.
    event : dict, optional
        The event the window belongs to, recorded in the metadata.
    telemetry : str, optional
        The telemetry file's name, recorded in the metadata.

    Returns
    -------
    window : pandas.DataFrame
        ``t`` [s], ``wx``, ``wy``, ``wz`` [rad/s] (trend removed) and ``interpolated`` (bool).
    wmeta : dict
        The window's metadata (docs/data-products.md, Window): ``spin_rate_hz`` [Hz], ``start_s`` and
        ``duration_s`` [s], ``n_interpolated``, ``units``, ...
    w : spinsail.pipeline.analysis.windows.Window
        The window's arrays and spin estimate.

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
    >>> len(window), round(wmeta["spin_rate_hz"], 6), wmeta["n_interpolated"]
    (4000, 0.04, 0)
    >>> list(window.columns)
    ['t', 'wx', 'wy', 'wz', 'interpolated']
    """
    guards.telemetry_arguments(frame, meta)
    arguments.instance("params", params, WindowParams, "a spinsail.WindowParams")
    arguments.choice("axis", axis, SPECTRUM_AXES)
    arguments.optional(arguments.mapping, "event", event)
    arguments.optional(arguments.text, "telemetry", telemetry)
    period = math.nan if meta["sample_period_s"] is None else float(meta["sample_period_s"])
    if not math.isfinite(period) or period <= 0:
        raise InputError(f"{telemetry or 'meta'}: sample_period_s = {period!r}: no sample period in its metadata "
                         "(fewer than two samples?); re-run spinsail ingest")
    w = windows.make_window(frame["t"].to_numpy(), frame["wx"].to_numpy(), frame["wy"].to_numpy(),
                            frame["wz"].to_numpy(), params.start_s, params.duration_s, period, params.max_gap_s,
                            params.max_missing, params.detrend_degree)
    table = pd.DataFrame({"t": w.t, **w.rates, "interpolated": w.interpolated})
    wmeta = json_safe({
        "product": "window",
        "source": meta["source"],
        "spacecraft": meta.get("spacecraft"),
        "notes": source_label(meta["source"]) if meta["source"] == "surrogate" else meta.get("notes"),
        "telemetry": telemetry,
        "raw_file": meta.get("raw_file"),
        "epoch_utc": meta.get("epoch_utc"),
        "event": event,
        "axis": axis,
        "start_s": float(w.t[0]),
        "duration_s": float(w.t.size * period),
        "sample_period_s": period,
        "n_samples": int(w.t.size),
        "n_interpolated": int(w.interpolated.sum()),
        "interpolated": bool(w.interpolated.any()),
        "gaps_filled_s": w.gaps_filled,
        "max_gap_s": params.max_gap_s,
        "max_missing": params.max_missing,
        "spin": asdict(w.spin),
        "spin_rate_hz": w.spin.rate_hz,
        "detrend_degree": params.detrend_degree,
        "trend": w.trend,
        "trend_t_mid_s": w.t_mid_s,
        "units": {"spin_rate_hz": "Hz", "spin.drift_hz_per_s": "Hz/s", "start_s": "s", "duration_s": "s",
                  "trend": "rad/s per s^k (powers of t - trend_t_mid_s)"},
    })
    return table, wmeta, w


def cut_window(telemetry: str | os.PathLike, out: str | os.PathLike | None = None, *, event: Event | None = None,
               start_s: float | None = None, duration_s: float | None = None,
               max_gap_s: float = windows.DEFAULT_MAX_GAP_S, max_missing: float = windows.DEFAULT_MAX_MISSING,
               detrend_degree: int = windows.DEFAULT_DETREND_DEGREE, catalogue: str | None = None
               ) -> tuple[pd.DataFrame, dict[str, Any], windows.Window]:
    """Cut a window from a canonical telemetry file; write it to ``out`` (Parquet) if given.

    Parameters
    ----------
    telemetry : str or os.PathLike
        Canonical telemetry file (``t`` [s], rates [rad/s]).
    out : str or os.PathLike, optional
        Window file to write (the product "window", docs/data-products.md); None: nothing is written.
    event : spinsail.pipeline.analysis.events.Event, optional
        The event whose time and window are used; ``start_s`` / ``duration_s`` override them.
    start_s, duration_s : float, optional
        Window span [s since the telemetry epoch], when there is no event.
    max_gap_s, max_missing, detrend_degree
        As in :class:`WindowParams`: longest filled gap [s], largest filled share [1], trend degree.
    catalogue : str, optional
        Where the event came from, recorded in the metadata.

    Returns
    -------
    window : pandas.DataFrame
        ``t`` [s], ``wx``, ``wy``, ``wz`` [rad/s] and ``interpolated``, as written.
    wmeta : dict
        The window's metadata, as written (``spin_rate_hz`` [Hz], ``start_s`` [s], ...).
    w : spinsail.pipeline.analysis.windows.Window
        The window's arrays and spin estimate.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> tel = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet").out
    >>> window, wmeta, _ = spinsail.cut_window(tel, tmp / "w.parquet", start_s=6120.0, duration_s=10000.0)
    >>> len(window), round(wmeta["spin_rate_hz"], 4), wmeta["n_interpolated"]
    (10000, 0.0417, 30)
    >>> window, wmeta, _ = spinsail.cut_window(tel, start_s=6120.0, duration_s=10000.0)  # in memory only
    >>> wmeta["start_s"], wmeta["duration_s"]
    (6120.0, 10000.0)
    """
    arguments.path("telemetry", telemetry)
    arguments.optional(arguments.path, "out", out)
    arguments.optional(arguments.instance, "event", event, kind=Event,
                       what="a spinsail.pipeline.analysis.events.Event (from its catalogue)")
    arguments.optional(arguments.path, "catalogue", catalogue)
    # Every number now, before the file is read; an event gives start_s and duration_s when they are None.
    WindowParams(0.0 if start_s is None else start_s, 1.0 if duration_s is None else duration_s, max_gap_s,
                 max_missing, detrend_degree)
    if out is not None:
        guards.output_not_input(out, "--out",
                                [telemetry, catalogue if catalogue and Path(catalogue).is_file() else None])
    frame, meta = read_telemetry(telemetry)
    event_meta, axis = None, "wx"
    if event is not None:
        raw = meta.get("raw_file")
        if event.telemetry and raw and Path(event.telemetry).name != Path(raw).name:
            raise InputError(f"{catalogue or 'campaign'}: event {event.name!r} belongs to {event.telemetry}, but "
                             f"{telemetry} was ingested from {raw}; give the matching telemetry")
        ev_start, ev_duration, event_meta = event_span(event, meta)
        event_meta["catalogue"] = catalogue
        start_s = ev_start if start_s is None else start_s
        duration_s = ev_duration if duration_s is None else duration_s
        axis = event.axis
    if start_s is None or duration_s is None:
        missing = " and ".join(name for name, v in (("start_s", start_s), ("duration_s", duration_s)) if v is None)
        raise arguments.BadValue(f"{missing}: not given; give an event (from its catalogue) or both start_s and "
                                 "duration_s [s since the telemetry epoch]")
    params = WindowParams(start_s, duration_s, max_gap_s, max_missing, detrend_degree)
    table, wmeta, w = window_product(frame, meta, params, axis=axis, event=event_meta, telemetry=str(telemetry))
    if out is not None:
        write_parquet(table, wmeta, out, WINDOW_COLUMNS)
    return table, wmeta, w


def read_window(path: str | os.PathLike) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A window file as :func:`cut_window` writes it.

    Parameters
    ----------
    path : str or os.PathLike
        The window file (Parquet).

    Returns
    -------
    window : pandas.DataFrame
        ``t`` [s], ``wx``, ``wy``, ``wz`` [rad/s], ``interpolated``.
    wmeta : dict
        Its metadata; ``units`` gives the unit of each scalar field that has one.

    Raises
    ------
    spinsail.InputError
        Not a window file of this schema version (one line naming the file).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> tel = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet").out
    >>> _ = spinsail.cut_window(tel, tmp / "w.parquet", start_s=6120.0, duration_s=10000.0)
    >>> window, wmeta = spinsail.read_window(tmp / "w.parquet")
    >>> wmeta["product"], wmeta["start_s"], wmeta["duration_s"], wmeta["units"]["start_s"]
    ('window', 6120.0, 10000.0, 's')
    """
    arguments.path("path", path)
    return read_product(path, "window", "make one with spinsail window")


# ---- spectrum --------------------------------------------------------------------------------

@dataclass(frozen=True)
class SpectrumParams:
    """How a spectrum is taken: ``fft`` (amplitude [rad/s]) or ``welch`` (PSD [(rad/s)^2/Hz]).

    Parameters
    ----------
    method : str
        ``"fft"``: amplitude spectrum [rad/s] (a steady sinusoid of amplitude A peaks at A);
        ``"welch"``: power spectral density [(rad/s)^2/Hz].
    taper : str
        The window function (``"hann"``, ...).
    pad : float
        Zero padding factor [1], in [1, 64].
    segment_s : float, optional
        Welch segment [s]; default a quarter of the window.
    resolution_hz : float, optional
        Required resolution [Hz]; a shorter record is refused.
    spin_hz : float, optional
        Spin rate [Hz] to normalise by instead of the window's estimate.

    Examples
    --------
    >>> import spinsail
    >>> spinsail.SpectrumParams(method="welch", segment_s=2000.0)
    SpectrumParams(method='welch', taper='hann', pad=2, segment_s=2000.0, resolution_hz=None, spin_hz=None)
    """

    method: str = "fft"
    taper: str = "hann"
    pad: float = DEFAULT_PAD  # zero padding factor [1]
    segment_s: float | None = None  # Welch segment [s]; default a quarter of the window
    resolution_hz: float | None = None  # required resolution [Hz]; a shorter record is refused
    spin_hz: float | None = None  # spin rate [Hz] to normalise by instead of the window's estimate

    def __post_init__(self) -> None:
        arguments.choice("method", self.method, METHODS)
        arguments.choice("taper", self.taper, TAPERS)
        arguments.finite_number("pad", self.pad, min=1.0, max=arguments.MAX_PAD, unit="(zero padding factor)")
        arguments.optional(arguments.positive, "segment_s", self.segment_s, unit="s")
        arguments.optional(arguments.positive, "resolution_hz", self.resolution_hz, unit="Hz")
        arguments.optional(arguments.positive, "spin_hz", self.spin_hz, unit="Hz")


def spectrum_product(frame: pd.DataFrame, wmeta: dict[str, Any], params: SpectrumParams = SpectrumParams(),
                     *, window_file: str | None = None) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Spectrum of wx and wy of a window held in memory.

    Parameters
    ----------
    frame : pandas.DataFrame
        The window: ``wx``, ``wy`` [rad/s] on a uniform grid, as :func:`window_product` returns it.
    wmeta : dict
        Its metadata (``sample_period_s``, ``duration_s`` [s], ``spin_rate_hz`` [Hz]).
    params : SpectrumParams
        Method, taper, padding.
    window_file : str, optional
        The window's file name, recorded in the metadata.

    Returns
    -------
    spectrum : pandas.DataFrame
        ``f_hz`` [Hz], ``f_norm`` [1, f / f_spin] and per axis ``amp_*`` [rad/s] and ``phase_*``
        [rad] (fft) or ``psd_*`` [(rad/s)^2/Hz] (welch).
    smeta : dict
        Its metadata: ``resolution_hz`` = 1/T [Hz], ``spin_rate_hz`` [Hz], ``quantity``, ``units``, ...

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
    >>> spectrum, smeta = spinsail.spectrum_product(window, wmeta)
    >>> smeta["quantity"], smeta["resolution_hz"]
    ('amplitude', 0.00025)
    >>> top = spectrum.loc[spectrum["amp_wx"].idxmax()]
    >>> round(float(top["f_hz"]), 4), round(float(top["amp_wx"]), 4)  # [Hz], [rad/s]
    (0.0356, 0.001)
    """
    arguments.data_frame("frame", frame, SPECTRUM_AXES, real=True)
    arguments.optional(arguments.text, "window_file", window_file)
    guards.finite_columns(frame, SPECTRUM_AXES, window_file or "frame", "cut the window again with spinsail window")
    guards.window_arguments(frame, wmeta)
    arguments.instance("params", params, SpectrumParams, "a spinsail.SpectrumParams")
    where = f"window {window_file}" if window_file else "window"
    if params.spin_hz is not None:
        if not (math.isfinite(params.spin_hz) and params.spin_hz > 0):
            raise InputError(f"--spin-hz {params.spin_hz:g}: give a positive spin rate in Hz")
        spin, spin_from = float(params.spin_hz), "option --spin-hz"
    else:
        spin, spin_from = wmeta.get("spin_rate_hz"), "window (mean wz)"
        if spin is None or not math.isfinite(spin) or spin <= 0:
            residual = (wmeta.get("spin") or {}).get("residual_rad_s") or math.nan
            raise InputError(
                f"{window_file or 'window'}: no spin to normalise by (the window's mean wz is indistinguishable "
                f"from zero, residual {residual:.3g} rad/s); give the spin rate with --spin-hz [Hz]")
    dt = float(wmeta["sample_period_s"])
    duration = float(wmeta["duration_s"])
    data: dict[str, np.ndarray] = {}
    if params.method == "fft":
        guards.spectrum_memory(len(frame), params.pad, window_file or "window")
        check_resolution(duration, params.resolution_hz, params.taper, where)
        for axis in SPECTRUM_AXES:
            f, spec, info = amplitude_spectrum(frame[axis].to_numpy(), dt, params.taper, params.pad)
            data[f"amp_{axis}"] = np.abs(spec)
            data[f"phase_{axis}"] = np.angle(spec)
    else:
        seg = params.segment_s if params.segment_s is not None else DEFAULT_WELCH_SEGMENT_FRACTION * duration
        check_resolution(seg, params.resolution_hz, params.taper, f"Welch segment of {where}")
        for axis in SPECTRUM_AXES:
            f, psd, info = welch_psd(frame[axis].to_numpy(), dt, seg, params.taper)
            data[f"psd_{axis}"] = psd
    table = pd.DataFrame({"f_hz": f, "f_norm": f / spin, **data})
    meta = json_safe({
        "product": "spectrum",
        "source": wmeta["source"],
        "spacecraft": wmeta.get("spacecraft"),
        "notes": wmeta.get("notes"),
        "window_file": window_file,
        "window": {k: wmeta.get(k) for k in ("telemetry", "raw_file", "event", "start_s", "duration_s",
                                               "n_samples", "interpolated", "n_interpolated", "sample_period_s",
                                               "gaps_filled_s")},
        "axis": wmeta.get("axis", "wx"),
        "spin_rate_hz": spin,
        "spin_from": spin_from,
        "pad": params.pad if params.method == "fft" else None,
        **asdict(info),
        "units": {"spin_rate_hz": "Hz", "resolution_hz": "Hz", "bin_hz": "Hz", "duration_s": "s",
                  "segment_s": "s", "noise_spread_s": "s"},
    })
    return table, meta


# The settings spinsail.spectrum and spinsail.peaks take as keywords, by the record they belong to.
WINDOW_OPTIONS = ("max_gap_s", "max_missing", "detrend_degree")
SPECTRUM_OPTIONS = ("method", "taper", "pad", "segment_s", "resolution_hz", "spin_hz")
PEAK_OPTIONS = ("axis", "f_min_hz", "f_max_hz", "floor_factor", "rel_prominence", "min_prominence", "max_peaks",
                "modal_f_max_hz")


def _split_options(options: dict[str, Any], allowed: tuple[str, ...], function: str) -> dict[str, dict[str, Any]]:
    """The keyword settings of ``function`` by record ("window", "spectrum", "peaks"); a keyword that is
    none of ``allowed`` is refused naming it and the ones there are."""
    unknown = sorted(set(options) - set(allowed))
    if unknown:
        raise arguments.BadType(f"{', '.join(unknown)}: not a setting of {function}(); give any of "
                                f"{', '.join(allowed)}, or a WindowParams, SpectrumParams or PeakParams")
    return {"window": {k: v for k, v in options.items() if k in WINDOW_OPTIONS},
            "spectrum": {k: v for k, v in options.items() if k in SPECTRUM_OPTIONS},
            "peaks": {k: v for k, v in options.items() if k in PEAK_OPTIONS}}


def _with(record: Any, changes: dict[str, Any]) -> Any:
    """``record`` (a frozen parameter dataclass) with ``changes``, checked as the record checks itself."""
    return type(record)(**{**asdict(record), **changes}) if changes else record


def instant_s(name: str, value: Any, epoch_utc: str | None) -> float | None:
    """``value`` as seconds since ``epoch_utc`` (the data's time ``t``): a number is that already; a
    pandas.Timestamp, datetime, numpy.datetime64 or ISO 8601 string is a UTC instant (naive: UTC),
    leap seconds between it and the epoch counted as ``t`` counts them."""
    import datetime

    if value is None or (isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)):
        return arguments.optional(arguments.finite_number, name, value, unit="s")
    if not isinstance(value, (str, pd.Timestamp, datetime.datetime, np.datetime64)):
        raise arguments.BadType(f"{name} = {value!r}: {type(value).__name__}; give seconds since the data's epoch, "
                                "or a UTC instant (pandas.Timestamp, datetime, numpy.datetime64 or ISO 8601 text)")
    if not epoch_utc:
        raise arguments.BadValue(f"{name} = {value!r}: a UTC instant, but the data carry no epoch_utc; give {name} "
                                 "in s as t counts, or the telemetry's metadata (meta) with its epoch_utc")
    from spinsail.ingest.timescales import posix_to_tai_ns

    try:
        stamp = pd.Timestamp(value)
    except (ValueError, TypeError, OverflowError):
        raise arguments.BadValue(f"{name} = {value!r}: not an ISO 8601 instant; give e.g. "
                                 "'2010-06-09T07:42:00Z'") from None
    if stamp is pd.NaT:
        raise arguments.BadValue(f"{name} = {value!r}: not a time; give a UTC instant or seconds")
    stamp = stamp.tz_localize("UTC") if stamp.tzinfo is None else stamp.tz_convert("UTC")
    epoch = pd.Timestamp(epoch_utc.replace("Z", "+00:00")).tz_convert("UTC")
    tai = posix_to_tai_ns(np.array([stamp.value, epoch.value], dtype=np.int64))
    return float(tai[0] - tai[1]) / 1e9


def span_s(name: str, value: Any) -> float | None:
    """``value`` as a duration [s]: a number of seconds, a pandas.Timedelta, datetime.timedelta,
    numpy.timedelta64 or text pandas reads as one ("3h", "10000s")."""
    import datetime

    durations = (str, pd.Timedelta, datetime.timedelta, np.timedelta64)  # timedelta64 is an integer to numpy
    if value is None or (isinstance(value, (int, float, np.integer, np.floating))
                         and not isinstance(value, (bool, *durations))):
        return arguments.optional(arguments.positive, name, value, unit="s")
    if not isinstance(value, durations):
        raise arguments.BadType(f"{name} = {value!r}: {type(value).__name__}; give seconds, or a duration "
                                "(pandas.Timedelta, datetime.timedelta, numpy.timedelta64, text such as '3h')")
    try:
        seconds = pd.Timedelta(value).total_seconds()
    except (ValueError, TypeError, OverflowError):
        raise arguments.BadValue(f"{name} = {value!r}: not a duration; give e.g. '10000s' or '3h'") from None
    return arguments.positive(name, seconds, unit="s")


def _event_span(event: Any, epoch_utc: str | None) -> tuple[float, float]:
    """(start [s since the epoch], duration [s]) of ``event``'s analysis window: an Event, or the name of
    one in the bundled IKAROS catalogue (spinsail window's default)."""
    if isinstance(event, str):
        from importlib import resources

        from spinsail.pipeline.analysis.events import load_catalogue

        found = {e.name: e for e in load_catalogue(Path(str(resources.files("spinsail.data.ikaros") / "events.toml")))}
        if event not in found:
            raise arguments.BadValue(f"event = {event!r}: not in the bundled catalogue ({', '.join(found)}); give "
                                     "one of those names or an Event (spinsail.pipeline.analysis.events)")
        event = found[event]
    arguments.instance("event", event, Event, "an Event, or the name of an event of the bundled catalogue")
    try:
        at = event.time_s(epoch_utc)
    except InputError as exc:
        raise arguments.BadValue(f"event: {exc}") from None
    return at + event.window_start_s, event.window_duration_s


def _in_memory_window(data: Any, wx: Any, wy: Any, wz: Any, meta: dict[str, Any] | None,
                      start: tuple[Any, str] = (None, "start"), duration: tuple[Any, str] = (None, "duration"),
                      source: str = DEFAULT_SOURCE, data_name: str = "t", window_file: str | None = None,
                      window_options: dict[str, Any] | None = None, event: Any = None
                      ) -> tuple[pd.DataFrame, dict[str, Any]]:
    """(window frame, window metadata) of ``data``: a window already cut (``meta`` a window's), or telemetry
    (a DataFrame, or arrays t, wx, wy, wz) cut here over [start_s, start_s + duration_s), by default all of it.

    Every argument is checked before anything is copied; ``data_name`` is the name the caller gives ``data``,
    ``window_file`` the file a window was read from (named when it holds NaN).
    """
    arguments.optional(arguments.mapping, "meta", meta, what="the metadata of the DataFrame (a dict, as "
                                                              "read_telemetry or read_window returns it)")
    epoch = meta.get("epoch_utc") if isinstance(meta, dict) else None
    start_s = instant_s(start[1], start[0], epoch if isinstance(epoch, str) else None)
    duration_s = span_s(duration[1], duration[0])
    if event is not None:
        if start_s is not None or duration_s is not None:
            raise arguments.BadValue(f"event: given with {start[1]} or {duration[1]}; the event's catalogue entry "
                                     "sets the span: give one or the other")
        start_s, duration_s = _event_span(event, epoch if isinstance(epoch, str) else None)
    window_options = window_options or {}
    arguments.choice("source", source, SOURCES)
    if isinstance(data, pd.DataFrame):
        if any(x is not None for x in (wx, wy, wz)):
            raise arguments.BadValue(f"wx, wy, wz: given with {data_name} a DataFrame; give a DataFrame or the "
                                     f"arrays {data_name}, wx, wy, wz, not both")
        if meta is not None and meta.get("product") == "window":
            if start_s is not None or duration_s is not None or window_options or event is not None:
                given = [n for n, v in ((start[1], start_s), (duration[1], duration_s), ("event", event)) if v is not None]
                raise arguments.BadValue(f"{', '.join([*given, *window_options])}: the window is cut already; they "
                                         "apply to telemetry")
            arguments.data_frame(data_name, data, SPECTRUM_AXES, real=True)
            guards.finite_columns(data, SPECTRUM_AXES, window_file or data_name, "cut the window again with "
                                                                               "spinsail window")
            guards.window_arguments(data, meta, data_name, "meta")
            return data, meta
        guards.telemetry_frame(data, data_name)
        frame = data
    else:
        missing = [name for name, x in (("wx", wx), ("wy", wy), ("wz", wz)) if x is None]
        if missing:
            raise arguments.BadValue(f"{', '.join(missing)}: not given; give {data_name} [s] and the rates wx, wy, "
                                     f"wz [rad/s] as arrays, or {data_name} a DataFrame of telemetry or a window")
        columns = {"t": arguments.one_d_array(data_name, data, unit="s", increasing=True)}
        for name, x in (("wx", wx), ("wy", wy), ("wz", wz)):
            columns[name] = arguments.one_d_array(name, x, unit="rad/s")
        arguments.same_length({data_name: columns["t"], "wx": columns["wx"], "wy": columns["wy"],
                               "wz": columns["wz"]})
        frame = pd.DataFrame(columns)
    if frame["t"].size < windows.MIN_SAMPLES:
        raise arguments.BadValue(f"{data_name}: {frame['t'].size} sample(s); give at least {windows.MIN_SAMPLES}, "
                                 "what a window needs")
    if meta is None:
        meta = make_metadata(frame[list(TELEMETRY_COLUMNS)], source=source, spacecraft=None, epoch_utc=None)
    guards.telemetry_arguments(frame, meta, data_name, "meta")
    t = frame["t"].to_numpy()
    period = float(meta["sample_period_s"]) if meta["sample_period_s"] is not None else math.nan
    start = float(t[0]) if start_s is None else start_s
    duration = float(t[-1]) - start + period if duration_s is None else duration_s
    table, wmeta, _ = window_product(frame, meta, WindowParams(start, duration, **window_options),
                                     telemetry=meta.get("telemetry"))
    return table, wmeta


def spectrum(t: Any, wx: Any = None, wy: Any = None, wz: Any = None, *, meta: dict[str, Any] | None = None,
             start: Any = None, duration: Any = None, event: Any = None,
             params: SpectrumParams = SpectrumParams(), source: str = DEFAULT_SOURCE,
             window_file: str | None = None, start_s: float | None = None, duration_s: float | None = None,
             **options: Any) -> Spectrum:
    """Spectrum of wx and wy, from arrays or DataFrames held in memory.

    Telemetry (arrays, or a DataFrame with ``t``, ``wx``, ``wy``, ``wz``) is first cut into a
    window as :func:`window_product` cuts it: on a uniform grid, short gaps filled, the spin rate
    estimated from wz and the trends removed. A window already cut (the frame and metadata of
    :func:`read_window` or :func:`window_product`) is used as it is.

    Parameters
    ----------
    t : array_like or pandas.DataFrame
        Time [s, strictly increasing, near-uniform], or a DataFrame of telemetry (``t`` [s],
        ``wx``, ``wy``, ``wz`` [rad/s]) or of a window (with ``meta`` the window's metadata).
    wx, wy, wz : array_like, optional
        Body rates [rad/s], with ``t`` given as an array; wz is the spin axis.
    meta : dict, optional
        The metadata of the DataFrame: a window's (``product == "window"``) or the telemetry's
        (as :func:`read_telemetry` returns it). Default: measured from ``t``, with ``source``.
    start : float, pandas.Timestamp, datetime, numpy.datetime64 or str, optional
        Where the span of telemetry to cut starts: seconds as ``t`` counts them, or a UTC instant
        (ISO 8601 text such as ``"2010-06-09T07:42:00Z"``; needs ``meta`` with the epoch). Default:
        the data's first sample.
    duration : float, pandas.Timedelta, datetime.timedelta or str, optional
        The span's length: seconds, or a duration (``"10000s"``, ``"3h"``); default to the end.
    event : str or Event, optional
        Cut the event's analysis window instead (its time plus window_start_s, window_duration_s):
        an Event, or the name of one in the bundled catalogue (``"deployment"``).
    params : SpectrumParams
        Method (``fft``: amplitude [rad/s]; ``welch``: PSD [(rad/s)^2/Hz]), taper, padding.
    source : str
        What the arrays are, when ``meta`` is not given: ``"flight"``, ``"surrogate"``, ``"mpm"`` or
        ``"unknown"`` (the default: a default never claims flight data).
    window_file : str, optional
        The window's file name, recorded in the metadata.
    start_s, duration_s : float, optional
        The earlier names of ``start`` and ``duration`` (seconds); give one name or the other.
    **options
        Settings of the window and of the spectrum, as keywords: ``max_gap_s``, ``max_missing``,
        ``detrend_degree`` (:class:`WindowParams`); ``method``, ``taper``, ``pad``, ``segment_s``,
        ``resolution_hz``, ``spin_hz`` (:class:`SpectrumParams`, over ``params``).

    Returns
    -------
    Spectrum
        ``frequency_hz`` [Hz], ``f_norm`` [1, f / f_spin], ``amplitude`` per axis in ``amplitude_unit``
        (``"rad/s"``, or ``"(rad/s)^2/Hz"`` for a PSD), ``phase_rad`` [rad], ``spin_rate_hz`` [Hz],
        ``resolution_hz`` [Hz], ``metadata``; ``to_frame()`` is the spectrum product's table,
        ``to_xarray()`` a Dataset with CF ``units``.

    Examples
    --------
    >>> import numpy as np
    >>> import spinsail
    >>> t = np.arange(4000.0)  # [s], one sample a second
    >>> mode = 2 * np.pi * 0.0356 * t  # a mode at 0.0356 Hz
    >>> wz = np.full(t.size, 2 * np.pi * 0.04)  # [rad/s], spin 0.04 Hz
    >>> s = spinsail.spectrum(t, 1e-3 * np.sin(mode), 1e-3 * np.cos(mode), wz)
    >>> s.amplitude_unit, s.resolution_hz, round(s.spin_rate_hz, 6)
    ('rad/s', 0.00025, 0.04)
    >>> k = int(s.amplitude["wx"].argmax())
    >>> round(float(s.frequency_hz[k]), 4), round(float(s.f_norm[k]), 2), round(float(s.amplitude["wx"][k]), 4)
    (0.0356, 0.89, 0.001)
    """
    arguments.instance("params", params, SpectrumParams, "a spinsail.SpectrumParams")
    split = _split_options(options, WINDOW_OPTIONS + SPECTRUM_OPTIONS, "spectrum")
    return _spectrum(t, wx, wy, wz, meta, _one_of("start", start, "start_s", start_s),
                     _one_of("duration", duration, "duration_s", duration_s), _with(params, split["spectrum"]),
                     source, window_file, window_options=split["window"], event=event)


def _one_of(name: str, value: Any, old: str, old_value: Any) -> tuple[Any, str]:
    """(value, the name it came under) of an argument given under its name or its earlier one, not both."""
    if value is not None and old_value is not None:
        raise arguments.BadValue(f"{name}, {old}: both given; they are one setting, give {name}")
    return (value, name) if value is not None or old_value is None else (old_value, old)


def _spectrum(data: Any, wx: Any, wy: Any, wz: Any, meta: dict[str, Any] | None, start: tuple[Any, str],
              duration: tuple[Any, str], params: SpectrumParams, source: str, window_file: str | None,
              data_name: str = "t", *, window_options: dict[str, Any] | None = None, event: Any = None) -> Spectrum:
    """:func:`spectrum`, with ``data_name`` the name the caller gives its first argument (in messages);
    ``start`` and ``duration`` are (value, the argument's name)."""
    arguments.instance("params", params, SpectrumParams, "a spinsail.SpectrumParams")
    arguments.optional(arguments.text, "window_file", window_file)
    frame, wmeta = _in_memory_window(data, wx, wy, wz, meta, start, duration, source, data_name, window_file,
                                     window_options, event)
    table, smeta = spectrum_product(frame, wmeta, params, window_file=window_file)
    return Spectrum.from_product(table, smeta, window=(frame, wmeta))


def take_spectrum(window_file: str | os.PathLike, out: str | os.PathLike,
                  params: SpectrumParams = SpectrumParams()) -> tuple[pd.DataFrame, dict[str, Any]]:
    """Spectrum of a window file, written to ``out`` (Parquet).

    Parameters
    ----------
    window_file : str or os.PathLike
        A window file (:func:`cut_window`).
    out : str or os.PathLike
        The spectrum file to write (the product "spectrum", docs/data-products.md).
    params : SpectrumParams
        Method, taper, padding.

    Returns
    -------
    spectrum : pandas.DataFrame
        ``f_hz`` [Hz], ``f_norm`` [1], ``amp_*`` [rad/s] and ``phase_*`` [rad], or ``psd_*`` [(rad/s)^2/Hz].
    smeta : dict
        Its metadata, as written (``resolution_hz`` [Hz], ``spin_rate_hz`` [Hz], ...).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> tel = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet").out
    >>> _ = spinsail.cut_window(tel, tmp / "w.parquet", start_s=6120.0, duration_s=10000.0)
    >>> spectrum, smeta = spinsail.take_spectrum(tmp / "w.parquet", tmp / "s.parquet")
    >>> list(spectrum.columns)
    ['f_hz', 'f_norm', 'amp_wx', 'phase_wx', 'amp_wy', 'phase_wy']
    >>> smeta["method"], smeta["resolution_hz"]  # [Hz]: 1 / (10000 s)
    ('fft', 0.0001)
    """
    arguments.path("window_file", window_file)
    arguments.path("out", out)
    arguments.instance("params", params, SpectrumParams, "a spinsail.SpectrumParams")
    guards.output_not_input(out, "--out", [window_file])
    frame, wmeta = read_window(window_file)
    result = spectrum(frame, meta=wmeta, params=params, window_file=str(window_file))
    table = result.to_frame()
    write_parquet(table, result.metadata, out, spectrum_columns(params.method))
    return table, result.metadata


def read_spectrum(path: str | os.PathLike) -> tuple[pd.DataFrame, dict[str, Any]]:
    """A spectrum file as :func:`take_spectrum` writes it.

    Parameters
    ----------
    path : str or os.PathLike
        The spectrum file (Parquet).

    Returns
    -------
    spectrum : pandas.DataFrame
        ``f_hz`` [Hz], ``f_norm`` [1] and the per-axis columns (units under ``columns`` of the metadata).
    smeta : dict
        Its metadata.

    Raises
    ------
    spinsail.InputError
        Not a spectrum file of this schema version (one line naming the file).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> import spinsail
    >>> tmp = pathlib.Path(tempfile.mkdtemp())
    >>> mapping = spinsail.load_mapping("data/ikaros/surrogate_deployment.mapping.toml")
    >>> tel = spinsail.ingest_file("data/ikaros/surrogate_deployment.csv", mapping, tmp / "tel.parquet").out
    >>> _ = spinsail.cut_window(tel, tmp / "w.parquet", start_s=6120.0, duration_s=10000.0)
    >>> _ = spinsail.take_spectrum(tmp / "w.parquet", tmp / "s.parquet")
    >>> spectrum, smeta = spinsail.read_spectrum(tmp / "s.parquet")
    >>> smeta["product"], smeta["columns"]["amp_wx"], round(smeta["spin_rate_hz"], 4)
    ('spectrum', 'rad/s', 0.0417)
    """
    arguments.path("path", path)
    return read_product(path, "spectrum", "make one with spinsail spectrum")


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
