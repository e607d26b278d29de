"""A quick look at any product: ``spinsail plot FILE`` draws what the file is.

The kind comes from the file itself: a peaks JSON; or, for Parquet, the ``product`` of its
``spinsail`` metadata (a window, a spectrum, an MPM run's diagnostics), or canonical telemetry
(ingested, surrogate or an MPM run) where there is none.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from spinsail.core import products
from spinsail.core.errors import InputError
from spinsail.core.telemetry import read_telemetry
from spinsail.pipeline.analysis.chain import read_peaks, read_spectrum, read_window
from spinsail.pipeline.analysis.results import Peaks
from spinsail.pipeline.report import figures

# What `spinsail plot` draws, by the kind of file.
KINDS = {
    "telemetry": "canonical telemetry or an MPM run: the body rates (thruster firings shaded where flagged)",
    "window": "a window: its rates (trend and spin fit removed)",
    "spectrum": "a spectrum: |wx| (amplitude spectrum) or the PSD of wx and wy (Welch)",
    "peaks": "a peaks JSON: each peak's amplitude at its frequency, with its rank",
    "mpm diagnostics": "an MPM run's diagnostics: each quantity against time",
    "tracks": "mode tracks (spinsail track): f/f_spin of each mode and the dampings against time, change points "
              "from the change-point CSV beside it",
}
HINT = "give a product spinsail wrote: " + "; ".join(KINDS)


def kind_of(path: Path) -> str:
    """Which of KINDS the file at ``path`` is; InputError naming the file otherwise."""
    if path.suffix == ".json":
        return "peaks"
    meta = products.read_metadata(path, "product", HINT)
    kind = meta.get("product", "telemetry")
    if kind not in KINDS:
        raise InputError(f"{path}: a {kind} file, which spinsail plot does not draw; {HINT}")
    return kind


def quick_look(path: str | Path, rate_unit: str = figures.DEFAULT_RATE_UNIT, kind: str | None = None):
    """The matplotlib Figure of the product at ``path`` (see KINDS; ``kind`` if the caller has read
    it already); rates in ``rate_unit``."""
    path = Path(path)
    figures.rate_scale(rate_unit)
    kind = kind_of(path) if kind is None else kind
    title = f"{path.name}"
    if kind == "peaks":
        frame, meta = read_peaks(path)
        ax = Peaks.from_product(frame, meta).plot(rate_unit=rate_unit)
        ax.set_title(f"{title}: {figures.source_label(meta)}", fontsize=11)
        ax.figure.tight_layout()
        return ax.figure
    if kind == "tracks":
        from spinsail.pipeline.compare.track import read_result

        return read_result(path).figure()
    if kind == "mpm diagnostics":
        frame, meta = products.read_product(path, kind, HINT)
        units = meta.get("columns") or {}
        cols = {c: (frame[c].to_numpy(), units.get(c, "")) for c in frame.columns if c != "t"}
        return figures.series_panels(frame["t"].to_numpy(), cols, f"{title}: MPM diagnostics ({meta.get('status')})")
    if kind == "spectrum":
        frame, meta = read_spectrum(path)
        spin = float(meta.get("spin_rate_hz") or 0.0) or None
        if "amp_wx" in frame:
            series = figures.SpectrumSeries(figures.source_label(meta), frame["f_hz"].to_numpy(),
                                            frame["amp_wx"].to_numpy(), spin or np.nan)
            return figures.spectra([series], {}, title, f_max_hz=float(frame["f_hz"].max()) if spin is None else None,
                                   rate_unit=rate_unit)
        unit = (meta.get("columns") or {}).get("psd_wx", "(rad/s)^2/Hz")
        cols = {c: (frame[c].to_numpy(), unit) for c in ("psd_wx", "psd_wy") if c in frame}
        return figures.series_panels(frame["f_hz"].to_numpy(), cols, f"{title}: PSD against frequency [Hz]")
    if kind == "window":
        frame, meta = read_window(path)
        time_label = "t [s since the telemetry epoch]"
    else:
        frame, meta = read_telemetry(path)
        time_label = ("t [s since the run's start]" if meta.get("source") == "mpm"
                      else "t [s since the epoch]" if meta.get("epoch_utc") else "t [s]")
    t = frame["t"].to_numpy()
    pulses = figures.pulse_intervals(t, frame["thruster_flag"].to_numpy()) if "thruster_flag" in frame else ()
    series = figures.RateSeries(figures.source_label(meta), t, frame["wx"].to_numpy(), frame["wy"].to_numpy(),
                                frame["wz"].to_numpy(), None, pulses)
    return figures.body_rates([series], title, rate_unit, time_label=time_label)
