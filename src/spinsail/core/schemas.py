"""The column schemas of every product, with the unit of each field.

One place for "what columns does a window (spectrum, peaks table, ...) have, of which
type and in which unit". Writers and readers in the stages take their schema from here.
"""

from __future__ import annotations

import math

import pyarrow as pa

# Canonical telemetry: required columns (extra channels keep their own units).
TELEMETRY_COLUMNS = {
    "t": (pa.float64(), "s"),  # seconds since the dataset's epoch, strictly increasing
    "wx": (pa.float64(), "rad/s"),  # body rates, body frame
    "wy": (pa.float64(), "rad/s"),
    "wz": (pa.float64(), "rad/s"),
}
TELEMETRY_UNITS = {name: unit for name, (_typ, unit) in TELEMETRY_COLUMNS.items()}

WINDOW_COLUMNS = {
    "t": (pa.float64(), "s"),  # seconds since the telemetry epoch, uniform grid
    "wx": (pa.float64(), "rad/s"),  # trend removed
    "wy": (pa.float64(), "rad/s"),
    "wz": (pa.float64(), "rad/s"),  # spin fit (mean and drift) removed
    "interpolated": (pa.bool_(), "1"),  # True where the sample was filled across a gap
}

SPECTRUM_AXES = ("wx", "wy")
# The units figures may draw rates and their spectra in (one for both), the first the default, with
# each one's factor from rad/s.
FIGURE_RATE_SCALES = {"deg/s": 180.0 / math.pi, "rad/s": 1.0}
FIGURE_RATE_UNITS = tuple(FIGURE_RATE_SCALES)
# A spectrum's method -> the quantity it gives: an amplitude spectrum [rad/s] or a PSD [(rad/s)^2/Hz].
SPECTRUM_QUANTITIES = {"fft": "amplitude", "welch": "psd"}


def spectrum_columns(method: str) -> dict[str, tuple[pa.DataType, str]]:
    """Columns of a spectrum product: an amplitude spectrum (``fft``) or a PSD (``welch``)."""
    cols = {"f_hz": (pa.float64(), "Hz"), "f_norm": (pa.float64(), "1")}  # f_norm: f / spin rate
    for axis in SPECTRUM_AXES:
        if method == "fft":
            cols[f"amp_{axis}"] = (pa.float64(), "rad/s")  # a steady sinusoid's amplitude
            cols[f"phase_{axis}"] = (pa.float64(), "rad")  # time origin at the window's first sample
        else:
            cols[f"psd_{axis}"] = (pa.float64(), "(rad/s)^2/Hz")
    return cols


# Peaks table (JSON or CSV): ranked by height. "{value}" is rad/s for an amplitude
# spectrum and (rad/s)^2/Hz for a PSD.
PEAK_COLUMNS = {
    "rank": "1 (1 = highest)",
    "f_hz": "Hz",
    "f_norm": "1 (f / spin rate)",
    "amplitude": "{value}",
    "prominence": "{value}",
    "f_unc_hz": "Hz (1 sigma)",
}
MODAL_COLUMNS = {"mode_f_hz": "Hz", "mode_f_norm": "1", "mode_zeta": "1 (damping ratio)"}
# Optional, when the window is given: the window-start sensitivity, a term separate from f_unc_hz.
START_COLUMNS = {"f_start_unc_hz": "Hz (1 sigma, spread over window starts)"}


def peak_units(quantity: str, modal: bool, start: bool = False) -> dict[str, str]:
    """Column -> unit of a peaks table of a spectrum of ``quantity`` ("amplitude" or "psd")."""
    value = "(rad/s)^2/Hz" if quantity == "psd" else "rad/s"
    units = {c: u.replace("{value}", value) for c, u in PEAK_COLUMNS.items()}
    return {**units, **(START_COLUMNS if start else {}), **(MODAL_COLUMNS if modal else {})}


# Comparison table of one event (CSV + Markdown): one row per peak of each source and per FMM mode.
MATCH_COLUMNS = {
    "event": "",
    "source": "",  # surrogate | flight | mpm | fmm
    "rank": "",  # by peak height, 1 = highest (FMM rows: none)
    "f_hz": "Hz",
    "f_norm": "f/f_spin",
    "f_unc_hz": "Hz",
    "f_start_unc_hz": "Hz",  # the window-start sensitivity, where the peaks carry it (telemetry)
    "amplitude": "rad/s",
    "spin_rate_hz": "Hz",
    "mode": "",
    "mode_f_norm": "f/f_spin",
    "dev_from_mode_pct": "%",
    "paper_f_hz": "Hz",
    "paper_f_norm": "f/f_spin",
    "dev_from_paper_pct": "%",
}

# Mode tracks (Parquet): one row per window and mode, in time order (spinsail track).
TRACK_COLUMNS = {
    "window": (pa.int64(), "1"),  # index of the window in the record, from 0
    "t_s": (pa.float64(), "s"),  # centre of the window [s since the telemetry epoch]
    "start_s": (pa.float64(), "s"),
    "duration_s": (pa.float64(), "s"),
    "spin_rate_hz": (pa.float64(), "Hz"),  # the window's own (mean wz)
    "mode": (pa.string(), ""),  # the FMM mode the line is followed as
    "f_hz": (pa.float64(), "Hz"),
    "f_norm": (pa.float64(), "1"),  # f / spin rate
    "f_unc": (pa.float64(), "1"),  # 1 sigma of f_norm
    "damping": (pa.float64(), "1"),  # damping ratio (matrix pencil)
    "damping_unc": (pa.float64(), "1"),  # 1 sigma
    "damping_span": (pa.float64(), "1"),  # damping ratio of the mean autocorrelation of the window's span
    "damping_span_unc": (pa.float64(), "1"),  # 1 sigma
    "amplitude": (pa.float64(), "rad/s"),
    "amplitude_unc": (pa.float64(), "rad/s"),  # 1 sigma
    "flags": (pa.string(), ""),  # empty: tracked; else comma-separated: thruster, gap, spin_change, no_spin, missing
}

# Change points of the mode tracks (CSV): one row per change found.
CHANGE_COLUMNS = {
    "mode": "",
    "kind": "",  # step (against the windows just before) or drift (against the reference since the last change)
    "time_s": "s",  # between the last window before the change and the first beyond it
    "window": "1",  # the first window of the new level
    "before_f_norm": "1",
    "before_f_norm_unc": "1",
    "after_f_norm": "1",
    "after_f_norm_unc": "1",
    "size_f_norm": "1",  # after - before
    "size_f_norm_unc": "1",
    "size_sigma": "1",  # size / its sigma
    "n_before": "1",  # windows averaged
    "n_after": "1",
}
