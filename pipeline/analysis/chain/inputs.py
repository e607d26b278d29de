"""What the in-memory :func:`~spinsail.pipeline.analysis.chain.spectrum` and
:func:`~spinsail.pipeline.analysis.chain.peaks` take besides the data: their keyword settings, a
start as seconds or a UTC instant, a duration, an event; and the window they cut of telemetry
held in memory."""

from __future__ import annotations

import math
from dataclasses import asdict
from typing import Any

import numpy as np
import pandas as pd

from spinsail.core import arguments
from spinsail.core.errors import InputError
from spinsail.core.schemas import SPECTRUM_AXES
from spinsail.core.telemetry import DEFAULT_SOURCE, SOURCES, make_metadata
from spinsail.pipeline.analysis import guards, windows
from spinsail.pipeline.analysis.chain.window import WindowParams, window_product
from spinsail.pipeline.analysis.events import Event
from spinsail.pipeline.analysis.guards import TELEMETRY_COLUMNS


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
    from spinsail.ingest.timescales import parse_utc_epoch, posix_to_tai_ns

    try:
        stamp = pd.Timestamp(value)
    except (ValueError, TypeError, OverflowError):
        raise arguments.BadValue(f"{name} = {value!r}: not an ISO 8601 instant; give e.g. "
                                 "'2010-06-09T07:42:00Z'") from None
    if stamp is pd.NaT:
        raise arguments.BadValue(f"{name} = {value!r}: not a time; give a UTC instant or seconds")
    stamp = stamp.tz_localize("UTC") if stamp.tzinfo is None else stamp.tz_convert("UTC")
    try:
        epoch_tai, _ = parse_utc_epoch(epoch_utc)  # the epoch may itself be a 23:59:60 tag
    except ValueError:
        raise arguments.BadValue(f"epoch_utc = {epoch_utc!r}: not an ISO 8601 UTC time; give the telemetry's "
                                 "metadata as spinsail ingest writes it") from None
    tai = int(posix_to_tai_ns(np.array([stamp.as_unit("ns").value], dtype=np.int64))[0])
    return float(tai - epoch_tai) / 1e9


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
        from spinsail.pipeline.analysis.events import bundled_catalogue, load_catalogue

        found = {e.name: e for e in load_catalogue(bundled_catalogue())}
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


def _one_of(name: str, value: Any, old: str, old_value: Any) -> tuple[Any, str]:
    """(value, the name it came under) of an argument given under its name or its earlier one, not both."""
    if value is not None and old_value is not None:
        raise arguments.BadValue(f"{name}, {old}: both given; they are one setting, give {name}")
    return (value, name) if value is not None or old_value is None else (old_value, old)
