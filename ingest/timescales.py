"""UTC time tags to elapsed SI seconds, leap seconds included.

Canonical ``t`` is elapsed time in SI seconds since the dataset's epoch. UTC is not a
uniform count of seconds: a leap second (``23:59:60``) adds one, so the elapsed time
between two UTC instants is their POSIX difference plus the change of TAI - UTC
between them. Leap seconds and TAI - UTC come from astropy.time (ERFA and the leap
second table bundled with astropy), never from a table written here.

Internally an instant is an integer count of nanoseconds on a TAI-like scale:
``tai_ns = posix_ns + (TAI - UTC)`` at that instant. Differences of ``tai_ns`` are
elapsed SI nanoseconds; ``posix_ns`` alone is what pandas and Arrow hold (they cannot
represent ``23:59:60``).
"""

from __future__ import annotations

import contextlib
import re
import warnings
from collections.abc import Iterator, Sequence

import numpy as np
import pandas as pd

NS_PER_S = 1_000_000_000
NS_PER_DAY = 86_400 * NS_PER_S
# The instants a datetime64[ns] (pandas, Arrow timestamp[ns]) holds, 1677-09-21 to 2262-04-11, less a
# day at each end: TAI - UTC, a time scale's shift and float rounding then never carry a count past int64.
POSIX_NS_MIN = int(pd.Timestamp.min.value) + NS_PER_DAY
POSIX_NS_MAX = int(pd.Timestamp.max.value) - NS_PER_DAY
RANGE_TEXT = "1677-09-22 to 2262-04-10"
_LEAP_TAG = re.compile(r"^\s*(\d{4}-\d{2}-\d{2})[T ]23:59:60(\.\d+)?(Z|[+-]00:?00)?\s*$")


@contextlib.contextmanager
def offline_astropy() -> Iterator[None]:
    """astropy.time with no download of IERS or leap-second tables, ERFA warnings as errors.

    Other warnings (an old bundled leap-second table, say) are silenced: stderr carries
    spinsail's own one line only.
    """
    from astropy.utils import iers
    from erfa import ErfaWarning

    with iers.conf.set_temp("auto_download", False), warnings.catch_warnings():
        warnings.simplefilter("ignore")
        warnings.simplefilter("error", ErfaWarning)
        yield


def tai_minus_utc_ns(posix_ns: np.ndarray) -> np.ndarray:
    """TAI - UTC [ns] at each POSIX instant (the value in force from the start of its UTC day)."""
    from astropy.time import Time

    posix_ns = np.asarray(posix_ns, dtype=np.int64)
    if posix_ns.size == 0:
        return np.zeros(0, dtype=np.int64)
    days = np.floor_divide(posix_ns, NS_PER_DAY)
    unique, inverse = np.unique(days, return_inverse=True)
    with offline_astropy(), warnings.catch_warnings():
        # Days before 1960 or past the leap-second table are "dubious" to ERFA: their
        # offset is its best value, not an error.
        warnings.simplefilter("ignore")
        utc = Time(unique.astype(np.float64) * 86_400.0, format="unix", scale="utc")
        tai = utc.tai
        offset_s = ((tai.jd1 - utc.jd1) + (tai.jd2 - utc.jd2)) * 86_400.0
    return np.round(offset_s * NS_PER_S).astype(np.int64)[inverse]


def posix_to_tai_ns(posix_ns: np.ndarray) -> np.ndarray:
    """POSIX nanoseconds (no leap seconds) to the TAI-like count of this module."""
    posix_ns = np.asarray(posix_ns, dtype=np.int64)
    return posix_ns + tai_minus_utc_ns(posix_ns)


def tai_to_posix_ns(tai_ns: np.ndarray) -> np.ndarray:
    """The TAI-like count of this module back to POSIX nanoseconds.

    Inside a leap second there is no POSIX instant: such a sample gets the POSIX second that
    follows it, the one the clock repeats.
    """
    tai_ns = np.asarray(tai_ns, dtype=np.int64)
    guess = tai_ns - tai_minus_utc_ns(tai_ns)
    return tai_ns - tai_minus_utc_ns(guess)


def outside_range(ns: np.ndarray) -> np.ndarray:
    """Where instants in nanoseconds (POSIX or this module's TAI-like count; float for values not yet
    known to fit int64) fall outside POSIX_NS_MIN..POSIX_NS_MAX; NaN is outside."""
    ns = np.asarray(ns, dtype=np.float64)
    return ~((ns >= POSIX_NS_MIN) & (ns <= POSIX_NS_MAX))


def elapsed_outside_range(epoch_ns: int, t_s: np.ndarray) -> np.ndarray:
    """Where the instants ``t_s`` [s] after ``epoch_ns`` (its nanoseconds) fall outside what a
    timestamp holds, or where ``t_s`` itself is too long a time to count in int64 nanoseconds
    (about 292 years): the instant may be in range, the arithmetic that reaches it is not."""
    ns = np.asarray(t_s, dtype=np.float64) * NS_PER_S
    return outside_range(epoch_ns + ns) | ~(np.abs(ns) <= POSIX_NS_MAX)


def stamps_ns(stamps: pd.Series) -> pd.Series:
    """Timestamps of any resolution (pandas picks one from the strings it parses) at nanoseconds;
    those outside RANGE_TEXT become NaT, as a tag that is not a time does."""
    unit_ns = {"s": NS_PER_S, "ms": 1_000_000, "us": 1_000, "ns": 1}[stamps.dt.unit]
    counts = np.where(stamps.isna().to_numpy(), np.nan, stamps.array.asi8.astype(np.float64))
    return stamps.where(~outside_range(counts * unit_ns)).dt.as_unit("ns")


def iso_outside_range(text: object) -> bool:
    """Whether ``text`` is an ISO 8601 date and time (UTC: ``Z`` or no zone) outside RANGE_TEXT."""
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            second = np.datetime64(str(text).strip().removesuffix("Z"), "s")
    except (ValueError, TypeError, OverflowError):
        return False
    return not np.isnat(second) and bool(outside_range(np.array([second.astype(np.int64) * 1e9]))[0])


def utc_stamps(t_s: np.ndarray, epoch_utc: str) -> pd.Series:
    """UTC timestamps (datetime64[ns, UTC]) of the instants ``t_s`` [elapsed SI s] after ``epoch_utc``.

    Leap seconds between the epoch and a sample are counted (``t`` is elapsed time); the
    timestamps are POSIX, as pandas and Arrow hold them. An instant outside :data:`RANGE_TEXT`
    is a ValueError (ingest refuses such rows first, naming them: ``ingest.clean``).
    """
    epoch_tai, _ = parse_utc_epoch(epoch_utc)
    outside = elapsed_outside_range(epoch_tai, t_s)
    if outside.any():
        raise ValueError(f"t = {np.asarray(t_s)[outside][0]!r} s after {epoch_utc} is outside {RANGE_TEXT}")
    tai = epoch_tai + np.round(np.asarray(t_s, dtype=np.float64) * NS_PER_S).astype(np.int64)
    return pd.Series(pd.to_datetime(tai_to_posix_ns(tai), unit="ns", utc=True), name="utc")


def leap_second_tai_ns(text: str) -> tuple[int, str] | None:
    """(tai_ns, normalised ISO text) of a UTC tag inside a leap second, or None if it is not one.

    astropy.time accepts ``23:59:60`` only on a day that ends with a leap second; the
    instant is placed by its (sub-second) distance before the following midnight.
    """
    from astropy.time import Time

    match = _LEAP_TAG.match(text)
    if match is None:
        return None
    day, frac = match.group(1), match.group(2) or ""
    try:
        with offline_astropy():
            instant = Time(f"{day}T23:59:60{frac}", format="isot", scale="utc")
            next_day = (pd.Timestamp(day) + pd.Timedelta(days=1)).strftime("%Y-%m-%d")
            midnight = Time(next_day, format="iso", scale="utc")
            before_s = (midnight - instant).to_value("s")
    except (ValueError, Warning):
        return None
    midnight_posix = int(pd.Timestamp(next_day, tz="UTC").value)
    tai_ns = int(posix_to_tai_ns(np.array([midnight_posix]))[0]) - int(round(before_s * NS_PER_S))
    frac_text = frac.rstrip("0").rstrip(".")
    return tai_ns, f"{day}T23:59:60{frac_text}Z"


def format_posix_utc(ns: int) -> str:
    """ISO 8601 UTC of POSIX nanoseconds, trailing zeros of the fraction trimmed (whole seconds kept)."""
    stamp = pd.Timestamp(ns, unit="ns", tz="UTC")
    text = stamp.strftime("%Y-%m-%dT%H:%M:%S")
    frac = f"{stamp.microsecond * 1000 + stamp.nanosecond:09d}".rstrip("0")
    return f"{text}.{frac}Z" if frac else f"{text}Z"


def utc_texts_to_tai_ns(texts: Sequence[str | None]) -> tuple[np.ndarray, np.ndarray, "_Labels"]:
    """ISO 8601 UTC tags to (tai_ns, valid, label).

    Naive tags are taken as UTC and offsets are applied. A tag that is not ISO 8601,
    or a ``23:59:60`` on a day without a leap second, is invalid (``valid`` False,
    ``tai_ns`` 0). ``label[i]`` is the normalised ISO text of valid tag i (its UTC
    instant with a ``Z``), the form recorded as a dataset's epoch.
    """
    series = pd.Series(list(texts), dtype=object)
    # pandas picks the resolution from the strings: fix it at nanoseconds.
    stamps = stamps_ns(pd.to_datetime(series, utc=True, format="ISO8601", errors="coerce"))
    valid = ~stamps.isna().to_numpy()
    posix = np.where(valid, stamps.array.asi8, 0).astype(np.int64)
    tai = np.zeros(posix.size, dtype=np.int64)
    if valid.any():
        tai[valid] = posix_to_tai_ns(posix[valid])
    leap_text: dict[int, str] = {}
    for i in np.nonzero(~valid)[0]:
        text = series.iloc[i]
        leap = leap_second_tai_ns(text) if isinstance(text, str) else None
        if leap is not None:
            tai[i], leap_text[int(i)] = leap
            valid[i] = True
    label = _Labels(posix, leap_text)
    return tai, valid, label


class _Labels:
    """ISO text of sample i, made on demand (only the epoch's is ever needed)."""

    def __init__(self, posix: np.ndarray, leap_text: dict[int, str]):
        self._posix, self._leap = posix, leap_text

    def __getitem__(self, i: int) -> str:
        i = int(i)
        return self._leap[i] if i in self._leap else format_posix_utc(int(self._posix[i]))


def parse_utc_epoch(text: str) -> tuple[int, str]:
    """(tai_ns, normalised ISO text) of one UTC instant; ValueError if it is not ISO 8601 UTC."""
    tai, valid, label = utc_texts_to_tai_ns([text])
    if not valid[0]:
        raise ValueError(text)
    return int(tai[0]), label[0]
