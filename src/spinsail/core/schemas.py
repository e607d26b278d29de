"""The column schemas of every product, with the unit of each field.

One place for "what columns does a window (spectrum, peaks table, ...) have, of which
type and in which unit". Writers and readers in the stages take their schema from here.
"""

from __future__ import annotations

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
