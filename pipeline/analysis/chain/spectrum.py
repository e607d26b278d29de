"""The spectrum stage: a window's spectrum of wx and wy (in memory: :func:`spectrum_product`,
:func:`spectrum`; file to file: :func:`take_spectrum`; reader: :func:`read_spectrum`)."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import pandas as pd

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.core.products import json_safe, read_product, write_parquet
from spinsail.core.schemas import SPECTRUM_AXES, SPECTRUM_QUANTITIES, spectrum_columns
from spinsail.core.telemetry import DEFAULT_SOURCE
from spinsail.pipeline.analysis import guards
from spinsail.pipeline.analysis.chain.inputs import (SPECTRUM_OPTIONS, WINDOW_OPTIONS, _in_memory_window, _one_of,
                                                     _split_options, _with)
from spinsail.pipeline.analysis.chain.window import read_window
from spinsail.pipeline.analysis.results import Spectrum
from spinsail.pipeline.analysis.spectrum import (DEFAULT_PAD, DEFAULT_WELCH_SEGMENT_FRACTION, TAPERS,
                                                 amplitude_spectrum, check_resolution, welch_psd)


METHODS = tuple(SPECTRUM_QUANTITIES)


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


