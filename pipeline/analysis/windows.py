"""Event windows: cut, put on a uniform grid, estimate the spin rate, remove trends.

Pure functions of arrays and floats; the CLI (`spinsail window`) reads the
canonical telemetry and writes the window product.

A spectrum needs uniform sampling. Short telemetry gaps (missing rows,
quarantined rows) are filled by linear interpolation onto the uniform grid and
flagged; a gap longer than ``max_gap_s`` is refused, because a straight line
across more than a period or two of the modes (12 to 46 s here) would replace
signal by something that is not in the data. The share of filled samples is
capped by ``max_missing``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from spinsail.core import arguments
from spinsail.core.errors import InputError

# Where a window limit is set, for the messages that name it: the same limit in each way in.
KNOB_WHERE = "{option} of spinsail window, the key in a campaign's event, WindowParams in Python"

DEFAULT_MAX_GAP_S = 30.0  # about one nutation period at the deployment spin rate (1/0.0371 Hz = 27 s)
DEFAULT_MAX_MISSING = 0.05  # at most 5 % of a window filled by interpolation
DEFAULT_DETREND_DEGREE = 1  # removes bias offset and drift; the bias wanders over tens of thousands of s
MIN_SPIN_HZ = 1.0e-3  # below this (a 17-minute period) there is no spin to normalise by
SPIN_SNR = 10.0  # the mean of wz must exceed this many residual standard deviations
ON_GRID_TOLERANCE = 1.0e-3  # a sample within this fraction of the period from a grid point sits on it
MIN_SAMPLES = 8  # the fewest samples of a window: fewer give no spectrum worth a peak


@dataclass(frozen=True)
class SpinEstimate:
    """Straight-line fit of wz over the window."""

    rate_hz: float  # |mean wz| / 2 pi at the window centre; nan when there is no spin
    drift_hz_per_s: float  # d(spin rate)/dt
    sign: int  # +1 spin about +z, -1 about -z, 0 none
    rate_unc_hz: float  # standard error of the mean
    residual_rad_s: float  # rms of wz about the fit
    present: bool


@dataclass(frozen=True)
class Window:
    t: np.ndarray  # uniform grid [s since telemetry epoch]
    rates: dict[str, np.ndarray]  # wx, wy, wz [rad/s], trend removed
    interpolated: np.ndarray  # bool, filled sample
    sample_period_s: float
    gaps_filled: list[list[float]]  # [start, end] of each gap filled [s]
    spin: SpinEstimate
    trend: dict[str, list[float]]  # per axis: polynomial coefficients in powers of (t - t_mid) [rad/s, rad/s^2, ...]
    t_mid_s: float


def select(t: np.ndarray, start_s: float, duration_s: float, period_s: float) -> np.ndarray:
    """Boolean mask of samples in [start, start + duration); refuses a window not inside the data."""
    end_s = start_s + duration_s
    if duration_s <= 0:
        raise InputError(f"window duration {duration_s:g} s: give a positive duration")
    # The last sample of the data covers up to one period after its time tag.
    if start_s < t[0] - 0.5 * period_s or end_s > t[-1] + 1.5 * period_s:
        raise InputError(
            f"window [{start_s:g}, {end_s:g}] s (start_s, duration_s) lies outside the data [{t[0]:g}, {t[-1]:g}] s; "
            "move or shorten the window (times are seconds since the telemetry epoch)"
        )
    return (t >= start_s - ON_GRID_TOLERANCE * period_s) & (t < end_s - ON_GRID_TOLERANCE * period_s)


def to_uniform_grid(
    t: np.ndarray,
    columns: dict[str, np.ndarray],
    start_s: float,
    duration_s: float,
    period_s: float,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    max_missing: float = DEFAULT_MAX_MISSING,
) -> tuple[np.ndarray, dict[str, np.ndarray], np.ndarray, list[list[float]]]:
    """Resample columns onto ``start + k * period`` for the window; fill short gaps linearly.

    Returns (grid, columns on the grid, filled mask, gaps filled as [last sample before, first after]).
    """
    n = int(math.floor(duration_s / period_s + ON_GRID_TOLERANCE))
    if n < MIN_SAMPLES:
        raise InputError(f"window of {duration_s:g} s holds {n} samples at {period_s:g} s; give a longer window")
    # The grid runs through the first sample at or after the start, so that samples sit on it.
    first = int(np.searchsorted(t, start_s - ON_GRID_TOLERANCE * period_s))
    if first < t.size and t[first] - start_s < period_s:
        start_s = float(t[first])
    grid = start_s + period_s * np.arange(n)
    inside = (t >= grid[0] - period_s * 1.5 - max_gap_s) & (t <= grid[-1] + period_s * 1.5 + max_gap_s)
    ts = t[inside]
    if ts.size < 2:
        raise InputError(f"window [{grid[0]:g}, {grid[-1]:g}] s: fewer than two samples in it; move the window")
    # Every gap between consecutive samples that touches the window must be short enough.
    dt = np.diff(ts)
    gaps = []
    for i in np.nonzero(dt > 1.5 * period_s)[0]:
        a, b = float(ts[i]), float(ts[i + 1])
        if b <= grid[0] or a >= grid[-1]:
            continue
        if b - a - period_s > max_gap_s:
            raise InputError(
                f"telemetry gap of {b - a - period_s:g} s (no samples between t = {a:g} and {b:g} s) inside the "
                f"window exceeds the limit of {max_gap_s:g} s; move the window off the gap or raise "
                f"max_gap_s ({KNOB_WHERE.format(option='--max-gap-s')})"
            )
        gaps.append([a, b])
    if grid[0] < ts[0] - ON_GRID_TOLERANCE * period_s or grid[-1] > ts[-1] + ON_GRID_TOLERANCE * period_s:
        edge = ts[0] - grid[0] if grid[0] < ts[0] else grid[-1] - ts[-1]
        if edge > max_gap_s:
            raise InputError(
                f"window [{grid[0]:g}, {grid[-1]:g}] s runs {edge:g} s past the data [{ts[0]:g}, {ts[-1]:g}] s; "
                "move or shorten the window"
            )
    # A grid point is filled when no sample sits on it.
    pos = np.clip(np.searchsorted(ts, grid), 1, ts.size - 1)
    nearest = np.minimum(np.abs(ts[pos] - grid), np.abs(ts[pos - 1] - grid))
    filled = nearest > ON_GRID_TOLERANCE * period_s
    share = float(filled.mean())
    if share > max_missing:
        raise InputError(
            f"window [{grid[0]:g}, {grid[-1]:g}] s: {100 * share:.1f} % of its samples are missing "
            f"(limit {100 * max_missing:g} %); choose a window with more data or raise "
            f"max_missing ({KNOB_WHERE.format(option='--max-missing')})"
        )
    out = {name: np.interp(grid, ts, np.asarray(x)[inside]) for name, x in columns.items()}
    return grid, out, filled, gaps


def estimate_spin(t: np.ndarray, wz: np.ndarray) -> SpinEstimate:
    """Spin rate (mean wz) and its drift from a straight-line fit of wz(t)."""
    tc = t - 0.5 * (t[0] + t[-1])
    slope, mean = np.polyfit(tc, wz, 1)
    residual = wz - (mean + slope * tc)
    rms = float(np.sqrt(np.mean(residual**2)))
    rate = abs(float(mean)) / (2.0 * math.pi)
    present = bool(rate >= MIN_SPIN_HZ and abs(mean) > SPIN_SNR * rms)
    sign = int(np.sign(mean)) if present else 0
    return SpinEstimate(
        rate_hz=rate if present else math.nan,
        drift_hz_per_s=sign * float(slope) / (2.0 * math.pi) if present else math.nan,
        sign=sign,
        rate_unc_hz=rms / math.sqrt(t.size) / (2.0 * math.pi),
        residual_rad_s=rms,
        present=present,
    )


def detrend(t: np.ndarray, x: np.ndarray, degree: int) -> tuple[np.ndarray, list[float]]:
    """x minus its least-squares polynomial of ``degree`` in (t - t_mid); returns (residual, coefficients)."""
    if degree < 0:
        return x.copy(), []
    tc = t - 0.5 * (t[0] + t[-1])
    scale = max(float(np.max(np.abs(tc))), 1.0)
    coef = np.polynomial.polynomial.polyfit(tc / scale, x, degree)
    fit = np.polynomial.polynomial.polyval(tc / scale, coef)
    return x - fit, [float(c) / scale**k for k, c in enumerate(coef)]


def make_window(
    t: np.ndarray,
    wx: np.ndarray,
    wy: np.ndarray,
    wz: np.ndarray,
    start_s: float,
    duration_s: float,
    period_s: float,
    max_gap_s: float = DEFAULT_MAX_GAP_S,
    max_missing: float = DEFAULT_MAX_MISSING,
    detrend_degree: int = DEFAULT_DETREND_DEGREE,
) -> Window:
    """Cut [start, start + duration) from canonical rates [rad/s], uniform grid, spin estimate, detrended."""
    t = arguments.one_d_array("t", t, unit="s", finite=False)
    rates = {name: arguments.one_d_array(name, x, unit="rad/s", finite=False)
             for name, x in (("wx", wx), ("wy", wy), ("wz", wz))}
    arguments.same_length({"t": t, **rates})
    wx, wy, wz = rates["wx"], rates["wy"], rates["wz"]
    select(t, start_s, duration_s, period_s)
    grid, cols, filled, gaps = to_uniform_grid(
        t, {"wx": wx, "wy": wy, "wz": wz}, start_s, duration_s, period_s, max_gap_s, max_missing
    )
    spin = estimate_spin(grid, cols["wz"])
    rates, trend = {}, {}
    for name in ("wx", "wy"):
        rates[name], trend[name] = detrend(grid, cols[name], detrend_degree)
    # wz: the spin fit (mean and drift) is the trend, plus higher orders if asked.
    rates["wz"], trend["wz"] = detrend(grid, cols["wz"], max(detrend_degree, 1))
    return Window(
        t=grid,
        rates=rates,
        interpolated=filled,
        sample_period_s=period_s,
        gaps_filled=gaps,
        spin=spin,
        trend=trend,
        t_mid_s=float(0.5 * (grid[0] + grid[-1])),
    )
