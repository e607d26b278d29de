"""The window stage: telemetry cut into a window on a uniform grid (in memory: :func:`window_product`;
file to file: :func:`cut_window`; reader: :func:`read_window`)."""

from __future__ import annotations

import math
import os
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import pandas as pd

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.core.products import json_safe, read_product, write_parquet
from spinsail.core.schemas import SPECTRUM_AXES, WINDOW_COLUMNS
from spinsail.core.telemetry import read_telemetry, source_label
from spinsail.pipeline.analysis import guards, windows
from spinsail.pipeline.analysis.events import Event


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


